"""The environments against the suites their APIs ship (gymnasium's check_env, PettingZoo's
parallel_api_test and parallel_seed_test), and the (19) baseline flying the formation env to
the scenario's final-error check."""
import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test, parallel_seed_test

import tiltswarm
from tiltswarm.envs import formation_v0, hover_v0


def test_hover_env_passes_gymnasium_check_env():
    check_env(hover_v0.HoverEnv(), skip_render_check=True)
    check_env(gymnasium.make("tiltswarm/Hover-v0").unwrapped, skip_render_check=True)


def test_hover_env_seeding_and_spaces():
    env = hover_v0.HoverEnv()
    o1, _ = env.reset(seed=5)
    o2, _ = env.reset(seed=5)
    o3, _ = env.reset(seed=6)
    assert np.array_equal(o1, o2) and not np.array_equal(o1, o3)
    assert env.observation_space.shape == (12,) and env.observation_space.dtype == np.float64
    assert env.action_space.shape == (6,) and env.action_space.dtype == np.float64
    # a = 0 asks for the target: the vehicle gets there.
    for _ in range(250):
        obs, r, term, trunc, info = env.step(np.zeros(6))
    assert not term and info["error_m"] < 0.05
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.nan, 0, 0, 0, 0, 0]))
    with pytest.raises(ValueError, match=r"shape \(6,\)"):
        env.step(np.zeros(4))


@pytest.mark.parametrize("mode", ["setpoint", "residual"])
def test_formation_env_passes_parallel_api_test(mode):
    parallel_api_test(formation_v0.parallel_env(action_mode=mode), num_cycles=300)


@pytest.mark.parametrize("mode", ["setpoint", "residual"])
def test_formation_env_passes_parallel_seed_test(mode):
    parallel_seed_test(lambda: formation_v0.parallel_env(action_mode=mode))


def test_formation_env_seeding_is_reproducible_over_an_episode_stretch():
    def run(seed):
        env = formation_v0.parallel_env(action_mode="residual")
        obs, _ = env.reset(seed=seed)
        for a in env.agents:
            env.action_space(a).seed(seed)
        for _ in range(50):
            obs, *_ = env.step({a: env.action_space(a).sample() for a in env.agents})
        return np.concatenate([obs[a] for a in env.possible_agents])

    assert np.array_equal(run(3), run(3))
    assert not np.array_equal(run(3), run(4))


def test_formation_observation_layout_is_the_information_of_19():
    env = formation_v0.parallel_env()
    obs, _ = env.reset(seed=0)
    y = env.fleet.outputs
    h = env.formation.offsets(0.0)
    # agent_2 on the path 1-2-3-4-5-6: neighbours 1 and 3, not pinned.
    o = obs["agent_2"]
    assert env.max_degree == 2 and o.shape == (12 + 6 + 6 + 1 + 14,)
    assert np.array_equal(o[0:12], env.fleet.state[1, 0:12])
    assert np.array_equal(o[12:18], h[1])
    assert np.array_equal(o[18:25], np.zeros(7))  # w_02 = 0: no reference
    assert np.array_equal(o[25:31], y[0] - h[0]) and o[31] == 1.0
    assert np.array_equal(o[32:38], y[2] - h[2]) and o[38] == 1.0
    # agent_1 is pinned: it sees r.
    assert np.array_equal(env.observation_space("agent_1").shape, (39,))
    assert obs["agent_1"][24] == 1.0 and np.array_equal(obs["agent_1"][18:24], env.formation.reference(0.0))


def test_the_19_baseline_flies_the_case_study_formation():
    """Zero residuals fly (19) itself: the formation error at the end of each phase is inside
    the scenario's own check (final_max_error_m), with no separation violation."""
    env = formation_v0.parallel_env(action_mode="residual")
    scn = env.scenario
    obs, _ = env.reset(seed=0)
    # The last tick of each phase (at end_s the next phase and its targets have begun).
    ends = {round(p["end_s"] / env.control_dt) - 1 for p in scn.phases}
    worst, min_sep, k = {}, np.inf, 0
    while env.agents:
        obs, rew, term, trunc, info = env.step(env.baseline_actions())
        k += 1
        assert not any(term.values())
        min_sep = min(min_sep, info["agent_1"]["min_separation_m"])
        if k in ends:
            worst[k] = max(i["error_m"] for i in info.values())
    assert k == env.max_cycles == round(scn.duration_s * scn.rate_hz)
    assert len(worst) == len(scn.phases)
    assert max(worst.values()) < scn.final_max_error_m, worst
    assert min_sep > scn.min_separation_m


def test_formation_env_bad_input():
    with pytest.raises(ValueError, match="action_mode"):
        formation_v0.parallel_env(action_mode="torque")
    with pytest.raises(ValueError, match="physics_dt"):
        formation_v0.parallel_env(physics_dt=0.003)
    with pytest.raises(ValueError, match="reward_weights"):
        formation_v0.parallel_env(reward_weights={"speed": 1.0})
    with pytest.raises(tiltswarm.ScenarioError):
        formation_v0.parallel_env(scenario={"name": "x"})
    env = formation_v0.parallel_env()
    env.reset(seed=0)
    acts = env.baseline_actions()
    acts["agent_3"] = np.array([np.nan, 0, -2, 0, 0, 0])
    with pytest.raises(ValueError, match="agent_3"):
        env.step(acts)
    del acts["agent_3"]
    with pytest.raises(ValueError, match="no action for agent_3"):
        env.step(acts)


def test_formation_law_bad_input_and_phases():
    f = tiltswarm.Formation(tiltswarm.Scenario.builtin("paper-case-study"))
    with pytest.raises(ValueError, match=r"outputs: expected shape \(6, 6\), got \(5, 6\)"):
        f.step(np.zeros((5, 6)), 0.0)
    with pytest.raises(ValueError, match=r"outputs\[2, 1\] = NaN"):
        y = np.zeros((6, 6))
        y[2, 1] = np.nan
        f.step(y, 0.0)
    with pytest.raises(ValueError, match="t = NaN"):
        f.step(np.zeros((6, 6)), float("nan"))
    # Phases switch at start_s (20 s for the case study), targets = r + h_i.
    assert (f.phase_at(19.98), f.phase_at(20.0)) == (0, 1)
    assert np.array_equal(f.targets(20.0), np.asarray(f.reference(20.0)) + f.offsets(20.0))


def test_envs_with_sensor_profiles_pass_the_api_suites():
    check_env(hover_v0.HoverEnv(profile="vision"), skip_render_check=True)
    parallel_api_test(formation_v0.parallel_env(action_mode="residual", profile="vision"), num_cycles=100)
    parallel_seed_test(lambda: formation_v0.parallel_env(action_mode="residual", profile="gnss"))
    with pytest.raises(ValueError, match="accepted: ideal, vision, gnss"):
        hover_v0.HoverEnv(profile="lidar")
    with pytest.raises(ValueError, match="accepted: ideal, vision, gnss"):
        formation_v0.parallel_env(profile="lidar")


def test_formation_observations_are_the_estimates_and_rewards_the_truth():
    env = formation_v0.parallel_env(action_mode="residual", profile="vision")
    assert env.profile == "vision"
    env.reset(seed=1)
    for _ in range(25):
        obs, rew, term, trunc, info = env.step(env.baseline_actions())
    est, truth = env.fleet.estimate, env.fleet.state
    assert not np.array_equal(est[:, 0:12], truth[:, 0:12])
    h = env.formation.offsets(env.t)
    y = env.fleet.estimated_outputs
    o = obs["agent_2"]
    assert np.array_equal(o[0:12], est[1, 0:12])
    assert np.array_equal(o[25:31], y[0] - h[0]) and np.array_equal(o[32:38], y[2] - h[2])
    targets = env.formation.targets(env.t)[:, 0:3]
    assert info["agent_2"]["error_m"] == float(np.linalg.norm(truth[1, 0:3] - targets[1]))
    # Another seed, other sensor noise from the same start draw's generator.
    env.reset(seed=2)
    for _ in range(25):
        obs2, *_ = env.step(env.baseline_actions())
    assert not np.array_equal(obs2["agent_2"], o)


def test_the_19_baseline_flies_the_case_study_formation_on_vision():
    """(19) on the EKF's estimates (vision profile) still meets the scenario's final-error check."""
    env = formation_v0.parallel_env(action_mode="residual", profile="vision")
    scn = env.scenario
    env.reset(seed=0)
    ends = {round(p["end_s"] / env.control_dt) - 1 for p in scn.phases}
    worst, k = {}, 0
    while env.agents:
        obs, rew, term, trunc, info = env.step(env.baseline_actions())
        k += 1
        assert not any(term.values())
        if k in ends:
            worst[k] = max(i["error_m"] for i in info.values())
    assert len(worst) == len(scn.phases)
    assert max(worst.values()) < scn.final_max_error_m, worst
