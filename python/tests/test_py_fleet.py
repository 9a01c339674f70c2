"""tiltswarm.Fleet against the Rust core itself (the core_trajectory example steps
sitl::core::Vehicle directly): bit-for-bit equal states over 10 s for a set of vehicles with
non-default parameters, wind gusts and full 18-column setpoints; and bad input raising clear
exceptions, never crashing the interpreter."""
import subprocess

import numpy as np
import pytest

import tiltswarm
from tiltswarm_testbins import core_trajectory_bin  # noqa: F401 (fixtures)

PARAMS = "VEH_MASS = 1.6\nSMC_LAW = 0\nWIND_N = 1.0\nWIND_DRAG = 0.1\nWIND_GUST = 0.5\nWIND_SEED = 7\n"
N, SEED, SEGMENTS, STEPS, DT = 5, 3, 20, 500, 1e-3  # 20 x 0.5 s = 10 s


def spawn(i):
    return [2.5 * i, -1.5 * i, -2.0 - 0.5 * i], 0.25 * i - 0.5


def setpoints(s):
    """The schedule of core_trajectory.rs, (N, 18) in Fleet.SETPOINT_COLUMNS order."""
    rows = []
    for i in range(N):
        p0, _ = spawn(i)
        m = lambda a, k: float(a % k)  # noqa: E731
        rows.append(
            [p0[0] + 0.5 * m(s + i, 3) - 0.5, p0[1] + 0.25 * m(2 * s + i, 5) - 0.5, p0[2] - 0.125 * m(s, 4)]
            + [0.0625 * m(s + i, 3) - 0.0625, 0.0625 * m(s + 2 * i, 3) - 0.0625, 0.25 * m(s + i, 7) - 0.75]
            + [0.125 * m(s + i, 3) - 0.125, 0.0, 0.0625 * m(s, 2)]
            + [0.0, 0.0625 * m(s + i, 2), 0.0]
            + [0.0, 0.0, 0.03125 * m(s + i, 3) - 0.03125]
            + [0.015625 * m(i, 2), 0.0, 0.0]
        )
    return np.array(rows)


@pytest.mark.parametrize("profile", ["ideal", "vision", "gnss"])
def test_fleet_is_bit_for_bit_the_rust_core_over_10_s(tmp_path, core_trajectory_bin, profile):
    params = tmp_path / "params.toml"
    # SIM_SPREAD: each vehicle's plant is drawn from its sensor seed too (as sitl does).
    params.write_text(PARAMS + ("SIM_SPREAD = 0.05\nSIM_SENS_SEED = 21\n" if profile != "ideal" else ""))
    out = subprocess.run(
        [str(core_trajectory_bin), "--profile", profile, str(params), str(N), str(SEED), str(SEGMENTS), str(STEPS), repr(DT)],
        capture_output=True, text=True, timeout=120, check=True,
    ).stdout
    ref = {}
    for line in out.splitlines():
        f = line.split()
        ref[(int(f[0]), int(f[1]))] = (float(f[2]), [float(x) for x in f[3:]])
    assert len(ref) == SEGMENTS * N

    pos = np.array([spawn(i)[0] for i in range(N)])
    yaw = np.array([spawn(i)[1] for i in range(N)])
    fleet = tiltswarm.Fleet(N, params=str(params), profile=profile, seed=SEED, dt=DT, positions=pos, yaw=yaw)
    assert fleet.params["VEH_MASS"] == pytest.approx(1.6)
    assert fleet.profile == profile
    moved, est_err = 0.0, 0.0
    for s in range(SEGMENTS):
        fleet.step(setpoints(s), steps=STEPS)
        state = fleet.state
        for i in range(N):
            t, row = ref[(s, i)]
            assert fleet.time == t
            # Exact equality of every bit, column by column, so a failure names the column.
            for c, name in enumerate(tiltswarm.Fleet.STATE_COLUMNS):
                assert state[i, c] == row[c], f"segment {s} vehicle {i} {name}: {state[i, c]!r} != {row[c]!r}"
        moved = max(moved, float(np.max(np.abs(state[:, 0:3] - pos))))
        est_err = max(est_err, float(np.max(np.abs(fleet.estimate[:, 0:3] - state[:, 0:3]))))
    # The comparison is not of vehicles at rest: they flew the schedule.
    assert moved > 0.4
    # With sensors the SMC flew on an estimate that is not the truth (and is the truth with ideal).
    if profile == "ideal":
        assert est_err == 0.0
    else:
        assert 0.0 < est_err < 2.0
    assert fleet.time == pytest.approx(10.0)


def test_fleet_is_deterministic_and_one_call_equals_k_calls():
    sp = np.tile([1.0, -0.5, -2.5, 0.0, 0.0, 0.3], (4, 1))
    a = tiltswarm.Fleet(4, params={"WIND_DRAG": 0.2, "WIND_GUST": 1.0}, seed=11)
    b = tiltswarm.Fleet(4, params={"WIND_DRAG": 0.2, "WIND_GUST": 1.0}, seed=11)
    a.step(sp, steps=300)
    for _ in range(300):
        b.step(sp)
    assert np.array_equal(a.state, b.state)
    # Another seed gives other gusts.
    c = tiltswarm.Fleet(4, params={"WIND_DRAG": 0.2, "WIND_GUST": 1.0}, seed=12)
    c.step(sp, steps=300)
    assert not np.array_equal(a.state, c.state)


def test_hold_at_spawn_is_an_equilibrium_and_setpoints_are_tracked():
    f = tiltswarm.Fleet(3)
    start = f.state.copy()
    f.step(f.outputs, steps=1000)
    assert np.max(np.abs(f.state[:, 0:3] - start[:, 0:3])) < 1e-9
    target = f.outputs + np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    f.step(target, steps=5000)  # 5 s: 1 m steps settle in ~2.2 s
    assert np.max(np.abs(f.state[:, 0] - target[:, 0])) < 0.02
    assert f.actuators.shape == (3, 6) and f.wrench.shape == (3, 6) and f.saturated.dtype == bool


def test_reset_with_states_and_disarmed_start():
    f = tiltswarm.Fleet(2)
    s = f.state
    s[:, 3] = [0.5, -0.5]  # vx
    f.reset(states=s)
    assert np.array_equal(f.state[:, 3], [0.5, -0.5]) and f.time == 0.0
    g = tiltswarm.Fleet(2, hovering=False)
    assert not g.armed.any() and g.on_ground.all()
    g.step(np.zeros((2, 6)), steps=100)
    assert g.on_ground.all()  # disarmed: stays on the ground
    g.set_armed(np.array([True, False]))
    assert list(g.armed) == [True, False]


@pytest.mark.parametrize(
    "call, exc, words",
    [
        (lambda f: f.step(np.zeros((3, 6))), ValueError, ["setpoints", "(2, 6)", "(3, 6)"]),
        (lambda f: f.step(np.zeros((2, 7))), ValueError, ["setpoints", "(2, 18)"]),
        (lambda f: f.step(np.zeros(6)), ValueError, ["setpoints", "shape"]),
        (lambda f: f.step(np.zeros((2, 6), dtype=np.float32)), TypeError, ["float64", "float32"]),
        (lambda f: f.step(np.zeros((2, 6), dtype=np.int64)), TypeError, ["float64", "int64"]),
        (lambda f: f.step("north"), TypeError, ["setpoints", "str"]),
        (lambda f: f.step(np.array([[0, 0, -2, 0, 0, np.nan]] * 2)), ValueError, ["setpoints[0, 5]", "NaN", "finite"]),
        (lambda f: f.step(np.array([[0, 0, -2, 0, 0, 0], [np.inf, 0, -2, 0, 0, 0]])), ValueError, ["setpoints[1, 0]", "inf"]),
        (lambda f: f.step(np.zeros((2, 6)), steps=0), ValueError, ["steps"]),
        (lambda f: f.reset(positions=np.zeros((2, 2))), ValueError, ["positions", "(2, 3)"]),
        (lambda f: f.reset(states=np.full((2, 18), np.nan)), ValueError, ["states[0, 0]", "finite"]),
        (lambda f: f.set_armed("yes"), TypeError, ["set_armed"]),
    ],
)
def test_bad_input_raises_clear_exceptions(call, exc, words):
    f = tiltswarm.Fleet(2)
    before = f.state
    with pytest.raises(exc) as e:
        call(f)
    for w in words:
        assert w in str(e.value), f"{w!r} not in {e.value}"
    # Nothing was stepped by the refused call.
    assert np.array_equal(f.state, before) and f.time == 0.0


def test_bad_construction_raises(tmp_path):
    with pytest.raises(ValueError, match=r"params: unknown parameter VEH_MASSS|VEH_MASSS: unknown parameter"):
        tiltswarm.Fleet(1, params={"VEH_MASSS": 1.0})
    with pytest.raises(ValueError, match=r"VEH_MASS: -1 outside"):
        tiltswarm.Fleet(1, params={"VEH_MASS": -1.0})
    with pytest.raises(ValueError, match=r"VEH_MASS: value not finite"):
        tiltswarm.Fleet(1, params={"VEH_MASS": float("nan")})
    with pytest.raises(TypeError, match=r'params\["VEH_MASS"\]: expected a number, got str'):
        tiltswarm.Fleet(1, params={"VEH_MASS": "heavy"})
    with pytest.raises(ValueError, match=r"omega_max"):
        tiltswarm.Fleet(1, params={"ACT_OMEGA_MIN": 900.0, "ACT_OMEGA_MAX": 800.0})
    bad = tmp_path / "bad.toml"
    bad.write_text("VEH_MASSS = 1.0\n")
    with pytest.raises(ValueError, match=r"bad.toml: VEH_MASSS: unknown parameter"):
        tiltswarm.Fleet(1, params=bad)
    with pytest.raises(ValueError, match=r"profile \"lidar\": unknown sensor profile; accepted: ideal, vision, gnss"):
        tiltswarm.Fleet(1, profile="lidar")
    with pytest.raises(ValueError, match=r"profile \"\": unknown sensor profile"):
        tiltswarm.Fleet(1, profile="")
    with pytest.raises(TypeError):
        tiltswarm.Fleet(1, profile=1)
    with pytest.raises(ValueError, match=r"dt = 0.5"):
        tiltswarm.Fleet(1, dt=0.5)
    with pytest.raises(ValueError, match=r"at least one vehicle"):
        tiltswarm.Fleet(0)
    assert "VEH_MASS" in tiltswarm.param_names() and "SMC_X_K" in tiltswarm.param_names()


def test_step_releases_the_gil():
    """While one thread is inside Fleet.step, the main thread runs Python and finds the fleet
    borrowed by that step (PyO3 refuses the access with RuntimeError). With the GIL held through
    the step, the main thread could only run before or after it and would never see the borrow."""
    import threading

    fleet = tiltswarm.Fleet(1000)
    sp = fleet.outputs
    done = threading.Event()

    def work():
        fleet.step(sp, steps=300)
        done.set()

    t = threading.Thread(target=work)
    t.start()
    borrowed = 0
    while not done.is_set():
        try:
            fleet.time
        except RuntimeError:
            borrowed += 1
    t.join()
    assert borrowed > 0
    assert fleet.time == pytest.approx(0.3)


def test_reset_defaults_to_the_constructors_poses():
    pos = np.array([[1.0, 2.0, -3.0], [4.0, 5.0, -6.0]])
    f = tiltswarm.Fleet(2, positions=pos, yaw=np.array([0.5, -0.5]))
    f.step(np.zeros((2, 6)) + [0, 0, -2, 0, 0, 0], steps=500)
    f.reset()
    assert np.array_equal(f.state[:, 0:3], pos) and np.allclose(f.state[:, 8], [0.5, -0.5]) and f.time == 0.0
    g = tiltswarm.Fleet(2, hovering=False)
    g.reset()
    assert not g.armed.any()


def test_profiles_estimate_shapes_seeds_and_the_params_profile():
    sp = np.tile([0.0, 0.0, -2.0, 0.0, 0.0, 0.0], (3, 1))
    a = tiltswarm.Fleet(3, profile="vision", seed=5)
    b = tiltswarm.Fleet(3, profile="vision", seed=5)
    a.step(sp, steps=400)
    b.step(sp, steps=400)
    assert a.estimate.shape == (3, 18) and a.estimated_outputs.shape == (3, 6)
    assert np.array_equal(a.state, b.state) and np.array_equal(a.estimate, b.estimate)
    assert not np.array_equal(a.estimate, a.state)
    # Actuator columns of the estimate are the plant's own.
    assert np.array_equal(a.estimate[:, 12:18], a.state[:, 12:18])
    assert np.array_equal(a.estimated_outputs, a.estimate[:, [0, 1, 2, 6, 7, 8]])
    # Each vehicle its own noise stream.
    assert not np.array_equal(a.estimate[0, 0:3] - a.state[0, 0:3], a.estimate[1, 0:3] - a.state[1, 0:3])
    # reset keeps the seed (the same episode again) unless given one.
    a.reset()
    a.step(sp, steps=400)
    assert np.array_equal(a.estimate, b.estimate)
    a.reset(seed=6)
    a.step(sp, steps=400)
    assert a.seed == 6 and not np.array_equal(a.estimate, b.estimate)
    # profile=None takes SIM_SENS_PROF from the params, as sitl does without --profile.
    assert tiltswarm.Fleet(1, params={"SIM_SENS_PROF": 2}).profile == "gnss"
    assert tiltswarm.Fleet(1, params={"SIM_SENS_PROF": 2}, profile="ideal").profile == "ideal"
    assert tiltswarm.Fleet(1).profile == "ideal"
    i = tiltswarm.Fleet(2)
    i.step(np.zeros((2, 6)) + [0, 0, -2, 0, 0, 0], steps=10)
    assert np.array_equal(i.estimate, i.state)
    assert tiltswarm.Fleet.PROFILES == ["ideal", "vision", "gnss"]
