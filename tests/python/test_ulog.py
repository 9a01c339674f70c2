"""`sitl --ulog DIR`: the .ulg of a flight reads in pyulog like a PX4 log (info, parameters,
PX4-named topics with their fields, failsafe events as logged strings, parameter changes), its
vehicle_local_position is the tlog's LOCAL_POSITION_NED sample for sample, and pyulog's own
command-line tools (ulog_info, ulog_params, ulog_messages) run on it."""
import signal
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
from pyulog import ULog

from helpers import Vehicle, mavlink, takeoff

# Topic -> fields a PX4 log user looks for (names as in PX4's msg/*.msg; arrays as pyulog flattens them).
EXPECTED = {
    "vehicle_local_position": ["timestamp", "x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az", "heading",
                               "xy_valid", "z_valid", "ref_lat", "ref_lon", "ref_alt", "dist_bottom"],
    "vehicle_attitude": ["timestamp", "q[0]", "q[1]", "q[2]", "q[3]"],
    "vehicle_angular_velocity": ["timestamp", "xyz[0]", "xyz[2]"],
    "vehicle_local_position_setpoint": ["timestamp", "x", "y", "z", "vx", "vy", "vz", "yaw", "yawspeed",
                                        "acceleration[0]"],
    "vehicle_attitude_setpoint": ["timestamp", "q_d[0]", "q_d[3]", "thrust_body[2]"],
    "actuator_motors": ["timestamp", "control[0]", "control[2]", "control[11]", "reversible_flags"],
    "actuator_servos": ["timestamp", "control[0]", "control[2]", "control[7]"],
    "actuator_outputs": ["timestamp", "noutputs", "output[0]", "output[5]", "output[15]"],
    "vehicle_status": ["timestamp", "arming_state", "nav_state", "failsafe", "system_id", "system_type",
                       "gcs_connection_lost", "nav_state_timestamp"],
    "vehicle_land_detected": ["timestamp", "landed", "ground_contact", "maybe_landed"],
    "vehicle_gps_position": ["timestamp", "latitude_deg", "longitude_deg", "altitude_msl_m", "lat", "lon", "alt", "fix_type",
                             "time_utc_usec", "vel_n_m_s", "eph"],
    "vehicle_global_position": ["timestamp", "lat", "lon", "alt"],
    "battery_status": ["timestamp", "voltage_v", "current_a", "discharged_mah", "remaining"],
    "home_position": ["timestamp", "lat", "lon", "alt", "x", "y", "z"],
    "tiltrotor_smc": ["timestamp"] + [f"{f}[{i}]" for f in ("e", "e_dot", "s", "sat") for i in range(6)]
                     + ["literal_fallback"],
    "tiltrotor_allocation": ["timestamp"] + [f"u_demanded[{i}]" for i in range(6)]
                            + [f"u_achieved[{i}]" for i in range(6)]
                            + [f"{f}[{i}]" for f in ("omega_cmd", "alpha_cmd", "omega", "alpha") for i in range(3)]
                            + [f"saturated[{i}]" for i in range(6)] + ["achieved_fraction", "any_saturated"],
    "control_allocator_status": ["timestamp", "unallocated_torque[0]", "unallocated_thrust[2]",
                                 "actuator_saturation[0]", "actuator_saturation[15]", "torque_setpoint_achieved",
                                 "thrust_setpoint_achieved"],
}

TARGET = (1.5, -1.0, -3.0, 0.3)  # x, y, z (NED), yaw
# Tilt limit during the OFFBOARD move (rad): above the hover tilt (about 2.78 deg, DESIGN §3),
# well below what a 1.5 m step asks for, so the allocation saturates the servos on the way.
TILT_MAX = 0.1


def tlog_records(path):
    """(Unix µs, message) per record: the 8-byte big-endian timestamp read exactly (not as a float)."""
    data = Path(path).read_bytes()
    mav = mavlink.MAVLink(None)
    out = []
    i = 0
    while i + 8 < len(data):
        (us,) = struct.unpack(">Q", data[i:i + 8])
        i += 8
        stx = data[i]
        if stx == 0xFD:
            n = 12 + data[i + 1] + (13 if data[i + 2] & 1 else 0)
        elif stx == 0xFE:
            n = 8 + data[i + 1]
        else:
            raise AssertionError(f"tlog record at {i} does not start a frame")
        msgs = mav.parse_buffer(bytes(data[i:i + n])) or []
        assert len(msgs) == 1, f"record at {i}: {msgs}"
        out.append((us, msgs[0]))
        i += n
    assert i == len(data)
    return out


def param_set(v, name, value):
    v.m.mav.param_set_send(1, 1, name.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32)
    pv = v.wait("PARAM_VALUE", cond=lambda p: p.param_id == name, timeout=5)
    assert pv is not None and abs(pv.param_value - value) < 1e-6, pv


def fly(v):
    """Takeoff, OFFBOARD to TARGET with the tilt servos limited to TILT_MAX (the move saturates
    them), PARAM_SETs, then silence: the offboard-loss failsafe."""
    takeoff(v, timeout=40)
    param_set(v, "ACT_TILT_MAX", TILT_MAX)
    nxt = [0.0]

    def stream(v):
        if v.sim_s >= nxt[0]:
            x, y, z, yaw = TARGET
            v.send_position(x, y, z, yaw)
            nxt[0] = v.sim_s + 0.05

    assert v.pump_until(lambda v: nxt[0] > 0, timeout=5, every=stream)
    ack = v.set_mode_px4(6)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, ack
    t_off = v.sim_s
    # 4 s of sim time in OFFBOARD (most of the way to the target).
    assert v.pump_until(lambda v: v.mode() == "OFFBOARD" and v.sim_s > t_off + 4.0, timeout=40, every=stream)
    param_set(v, "MPC_TKO_SPEED", 1.25)
    # Silence: COM_OF_LOSS_T later the failsafe holds position (POSCTL) and says so.
    assert v.pump_until(lambda v: v.mode() == "POSCTL", timeout=30)
    assert v.pump_until(lambda v: any("Failsafe" in t for t in v.statustexts), timeout=5), v.statustexts
    t_fs = v.sim_s
    assert v.pump_until(lambda v: v.sim_s > t_fs + 0.5, timeout=10)


def assert_lpos_is_tlogs(lpos, records, offset, duration_s):
    """vehicle_local_position equals the tlog's LOCAL_POSITION_NED wherever both sampled the same
    physics step (tlog record time - `offset` = the frame's sim µs), to the f32 bit."""
    ulog_at = {int(t): k for k, t in enumerate(lpos["timestamp"])}
    tlog_lpn = [(us - offset, m) for us, m in records
                if m.get_type() == "LOCAL_POSITION_NED" and m.get_srcSystem() == 1]
    assert len(tlog_lpn) > 100
    matched = 0
    for sim_us, m in tlog_lpn:
        k = ulog_at.get(sim_us)
        if k is None:
            continue
        matched += 1
        for f in ("x", "y", "z", "vx", "vy", "vz"):
            a, b = np.float32(lpos[f][k]), np.float32(getattr(m, f))
            assert abs(a - b) <= abs(np.spacing(b)), (sim_us, f, a, b)
    # Both streams run at 50 Hz on the same due-time arithmetic: (nearly) every sample pairs up.
    distinct = len({t for t, _ in tlog_lpn})
    print(f"{duration_s:.2f} s logged: {matched} of {len(tlog_lpn)} tlog LOCAL_POSITION_NED frames "
          f"({distinct} distinct sample times) paired with a vehicle_local_position sample, all equal")
    assert matched >= 0.9 * len(tlog_lpn) and distinct > 0.9 * 50 * (duration_s - 1), (matched, distinct, duration_s)


def test_ulog_flight_reads_like_px4(sitl_factory, tmp_path):
    s = sitl_factory(instances=1, speedup=2.0, extra=["--ulog", str(tmp_path), "--tlog", str(tmp_path)])
    v = Vehicle(s.api_remote)
    fly(v)
    texts = list(v.statustexts)
    last_seen_s = v.sim_s
    v.close()
    assert s.interrupt() == 0
    path = tmp_path / "vehicle-0.ulg"
    log = ULog(str(path))
    def changes_at(name):
        return min(t for t, n, _ in log.changed_parameters if n == name)

    # Flushed at exit: the log reaches at least the last telemetry the client saw.
    assert log.last_timestamp / 1e6 >= last_seen_s - 0.05, (log.last_timestamp, last_seen_s)

    # Info as PX4 writes it (Flight Review shows these).
    assert log.msg_info_dict["sys_name"] == "tiltswarm"
    assert log.msg_info_dict["ver_hw"] == "TILTSWARM_SITL"
    assert log.msg_info_dict["ver_sw"]
    assert not log.dropouts

    # Every topic, each with its fields, sampled through the flight.
    topics = {d.name: d for d in log.data_list}
    assert set(EXPECTED) <= set(topics), set(EXPECTED) - set(topics)
    for name, fields in EXPECTED.items():
        data = topics[name].data
        missing = [f for f in fields if f not in data]
        assert not missing, (name, missing)
        assert len(data["timestamp"]) >= 5, name
        assert np.all(np.diff(data["timestamp"].astype(np.int64)) > 0), name
        assert list(topics[name].field_data)[0].field_name == "timestamp", name
    duration_s = (log.last_timestamp - log.start_timestamp) / 1e6
    lpos = topics["vehicle_local_position"].data
    # 50 Hz of sim time (the default --ulog-rate-hz).
    assert abs(len(lpos["x"]) - 50 * duration_s) <= 2, (len(lpos["x"]), duration_s)

    # The flight as PX4 states: POSCTL (2), TAKEOFF (17), LOITER (4), OFFBOARD (14), back to POSCTL.
    status = topics["vehicle_status"].data
    nav = [int(n) for n in status["nav_state"]]
    order = [n for k, n in enumerate(nav) if k == 0 or n != nav[k - 1]]
    assert order == [2, 17, 4, 14, 2], order
    assert 2 in status["arming_state"] and 1 in status["arming_state"]
    assert status["failsafe"][-1] == 1 and status["system_id"][0] == 1 and status["system_type"][0] == 15

    # The offboard target reached and echoed in the setpoint topic.
    sp = topics["vehicle_local_position_setpoint"].data
    off = [k for k, t in enumerate(sp["timestamp"]) if abs(sp["x"][k] - TARGET[0]) < 1e-6]
    assert off, "no OFFBOARD setpoint logged"
    assert abs(sp["y"][off[0]] - TARGET[1]) < 1e-6 and abs(sp["z"][off[0]] - TARGET[2]) < 1e-6
    assert abs(lpos["z"][-1] - TARGET[2]) < 0.3 and lpos["x"][-1] > 0.5 and lpos["y"][-1] < -0.3

    # Tilt-rotor signals: the allocation commands the six actuators, hover needs tilt (tan alpha
    # = k_d / (k_t l_0), DESIGN §3), the position surfaces are the law's s = e' + lambda e.
    alloc = topics["tiltrotor_allocation"].data
    assert np.max(alloc["omega_cmd[0]"]) > 500 and np.max(np.abs(alloc["alpha_cmd[0]"])) > 0.01
    # control_allocator_status is the same allocation in PX4's shape: unallocated = demanded -
    # achieved, a saturation code exactly where tiltrotor_allocation says saturated.
    cas = topics["control_allocator_status"].data
    assert np.array_equal(cas["timestamp"], alloc["timestamp"])
    for k in range(3):
        assert np.allclose(cas[f"unallocated_thrust[{k}]"], alloc[f"u_demanded[{k}]"] - alloc[f"u_achieved[{k}]"], atol=1e-3)
        assert np.allclose(cas[f"unallocated_torque[{k}]"], alloc[f"u_demanded[{k + 3}]"] - alloc[f"u_achieved[{k + 3}]"], atol=1e-4)
    n_sat = int(np.sum(alloc["any_saturated"]))
    print(f"allocation samples with a saturated actuator: {n_sat} of {len(alloc['any_saturated'])}")
    # The limited servos saturated during the move (their unscaled demand beyond TILT_MAX; the
    # commands stay within it), and nothing saturated before the limit was set.
    assert n_sat >= 5
    for k in range(3):
        sat = alloc[f"saturated[{k + 3}]"] != 0
        after = alloc["timestamp"] >= changes_at("ACT_TILT_MAX")
        assert np.all(np.abs(alloc[f"alpha_cmd[{k}]"][after]) <= TILT_MAX + 1e-6), k
        print(f"servo {k + 1}: saturated in {int(np.sum(sat))} samples, |alpha_cmd| there "
              f"{np.min(np.abs(alloc[f'alpha_cmd[{k}]'][sat])) if sat.any() else 0:.4f}..{np.max(np.abs(alloc[f'alpha_cmd[{k}]'][sat])) if sat.any() else 0:.4f} rad")
    assert not np.any(alloc["any_saturated"][alloc["timestamp"] < changes_at("ACT_TILT_MAX")])
    for k in range(16):
        code = cas[f"actuator_saturation[{k}]"]
        assert set(code.tolist()) <= {-2, 0, 2}
        want = alloc[f"saturated[{k}]"] if k < 6 else np.zeros_like(code)
        assert np.array_equal(code != 0, want != 0), k
    smc = topics["tiltrotor_smc"].data
    for axis, name in ((0, "SMC_X_LAMBDA"), (2, "SMC_Z_LAMBDA"), (5, "SMC_YAW_LAMBDA")):
        lam = np.float64(log.initial_parameters[name])
        s_check = smc[f"e_dot[{axis}]"] + lam * smc[f"e[{axis}]"]
        assert np.allclose(s_check, smc[f"s[{axis}]"], rtol=1e-5, atol=1e-5), name
    # The climb and the OFFBOARD step left the z and x surfaces non-zero at some point.
    assert np.max(np.abs(smc["s[2]"])) > 0.05 and np.max(np.abs(smc["s[0]"])) > 0.05

    # Parameters: the whole table up front, the PARAM_SET as a change.
    params = log.initial_parameters
    assert len(params) > 30 and params["COM_OF_LOSS_T"] == 1.0 and params["MAV_SYS_ID"] == 1
    changes = [(name, value) for _, name, value in log.changed_parameters]
    assert ("MPC_TKO_SPEED", 1.25) in changes and ("ACT_TILT_MAX", np.float32(TILT_MAX)) in changes, changes

    # STATUSTEXT events are logged strings, with their severity.
    logged = [m.message for m in log.logged_messages]
    failsafe = [t for t in texts if "Failsafe" in t]
    assert failsafe and all(t in logged for t in failsafe), (failsafe, logged)
    # ... each with its STATUSTEXT's severity (MAV_SEVERITY is the syslog scale ULog uses).
    names = ["EMERGENCY", "ALERT", "CRITICAL", "ERROR", "WARNING", "NOTICE", "INFO", "DEBUG"]
    ulog_levels = {(m.message, m.log_level_str()) for m in log.logged_messages}
    records = tlog_records(tmp_path / "vehicle-0.tlog")
    sent = {(m.text, names[m.severity]) for _, m in records if m.get_type() == "STATUSTEXT" and m.get_srcSystem() == 1}
    assert any("Failsafe" in t for t, _ in sent) and sent <= ulog_levels, (sent, ulog_levels)

    # The tlog's LOCAL_POSITION_NED, sample for sample: vehicle_gps_position's time_utc_usec -
    # timestamp is the tlog's clock offset (start wall time), so tlog record time - offset is the
    # sim µs of each frame. Where both logs sampled the same physics step the f32 values are equal.
    gps = topics["vehicle_gps_position"].data
    # The integer fields (PX4 < 1.14, Flight Review's map) are the same position.
    assert np.allclose(gps["lat"] / 1e7, gps["latitude_deg"], atol=1e-7)
    assert np.allclose(gps["alt"] / 1e3, gps["altitude_msl_m"], atol=1e-3)
    # sitl's default home (--home 47.397742,8.545594,488.0) with the vehicle 2 m+ up at the end.
    assert abs(gps["latitude_deg"][0] - 47.397742) < 1e-4 and gps["altitude_msl_m"][-1] > 490.0
    offsets = set((gps["time_utc_usec"].astype(np.int64) - gps["timestamp"].astype(np.int64)).tolist())
    assert len(offsets) == 1, offsets
    offset = offsets.pop()
    assert offset == log.msg_info_dict["start_time_utc_usec"]
    assert_lpos_is_tlogs(lpos, records, offset, duration_s)
    # The flight covered metres, so equality is not a constant position compared with itself.
    assert np.ptp(lpos["x"]) > 1.0 and np.ptp(lpos["z"]) > 2.0
    # The ideal profile reports the truth: the groundtruth topics repeat the reported ones, and
    # there is no estimator to log.
    gt = topics["vehicle_local_position_groundtruth"].data
    for f in ("timestamp", "x", "y", "z", "vx", "vy", "vz"):
        assert np.array_equal(gt[f], lpos[f]), f
    att, att_gt = topics["vehicle_attitude"].data, topics["vehicle_attitude_groundtruth"].data
    assert all(np.array_equal(att[f"q[{i}]"], att_gt[f"q[{i}]"]) for i in range(4))
    assert "estimator_status" not in topics

    # pyulog's command-line tools, as a user runs them.
    bindir = Path(sys.executable).parent
    info = subprocess.run([str(bindir / "ulog_info"), str(path)], capture_output=True, text=True, timeout=60)
    assert info.returncode == 0, info.stderr
    assert "sys_name: tiltswarm" in info.stdout and "vehicle_local_position" in info.stdout
    prm = subprocess.run([str(bindir / "ulog_params"), str(path)], capture_output=True, text=True, timeout=60)
    assert prm.returncode == 0, prm.stderr
    assert any(line.startswith("COM_OF_LOSS_T,") for line in prm.stdout.splitlines()), prm.stdout[:500]
    msgs = subprocess.run([str(bindir / "ulog_messages"), str(path)], capture_output=True, text=True, timeout=60)
    assert msgs.returncode == 0, msgs.stderr
    assert failsafe[0] in msgs.stdout


def test_ulog_vision_logs_estimate_and_truth(sitl_factory, tmp_path):
    """`--profile vision` (mocap + EKF): vehicle_local_position is the estimate telemetry reports
    (the tlog's LOCAL_POSITION_NED sample for sample), the groundtruth topics are the plant,
    off the estimate by the estimate error (non-zero, millimetres), and estimator_status is
    logged with finite test ratios and the vision aiding flag."""
    s = sitl_factory(instances=1, speedup=2.0,
                     extra=["--profile", "vision", "--ulog", str(tmp_path), "--tlog", str(tmp_path)])
    v = Vehicle(s.api_remote)
    takeoff(v, timeout=40)
    t_up = v.sim_s
    assert v.pump_until(lambda v: v.sim_s > t_up + 2.0, timeout=20)
    v.close()
    assert s.interrupt() == 0
    log = ULog(str(tmp_path / "vehicle-0.ulg"))
    assert not log.dropouts
    topics = {d.name: d.data for d in log.data_list}
    lpos, gt = topics["vehicle_local_position"], topics["vehicle_local_position_groundtruth"]
    att, att_gt = topics["vehicle_attitude"], topics["vehicle_attitude_groundtruth"]
    assert np.array_equal(lpos["timestamp"], gt["timestamp"])
    assert np.array_equal(att["timestamp"], att_gt["timestamp"])
    for f in EXPECTED["vehicle_local_position"]:
        assert f in gt, f
    records = tlog_records(tmp_path / "vehicle-0.tlog")
    offset = log.msg_info_dict["start_time_utc_usec"]
    duration_s = (log.last_timestamp - log.start_timestamp) / 1e6
    assert_lpos_is_tlogs(lpos, records, offset, duration_s)
    # The estimate is not the truth (it would be with `ideal`), and it is close: mocap is mm-level.
    err = np.sqrt(sum((lpos[f].astype(np.float64) - gt[f]) ** 2 for f in ("x", "y", "z")))
    print(f"|estimate - truth| over {len(err)} samples: median {np.median(err) * 1e3:.2f} mm, "
          f"max {np.max(err) * 1e3:.2f} mm")
    assert np.median(err) > 1e-5 and np.max(err) < 0.02, (np.median(err), np.max(err))
    assert np.ptp(gt["z"]) > 1.5, "the flight climbed"
    q = np.stack([att[f"q[{i}]"] for i in range(4)])
    q_gt = np.stack([att_gt[f"q[{i}]"] for i in range(4)])
    assert np.any(np.abs(q - q_gt) > 0) and np.max(np.abs(q - q_gt)) < 0.05
    est = topics["estimator_status"]
    assert abs(len(est["timestamp"]) - len(lpos["timestamp"])) <= 1
    for f in ("pos_test_ratio", "vel_test_ratio", "mag_test_ratio", "hgt_test_ratio",
              "pos_horiz_accuracy", "pos_vert_accuracy"):
        assert np.all(np.isfinite(est[f])), f
    # Position fused (ratios non-zero, mostly inside the gate); healthy and vision-aided at the end.
    assert np.max(est["pos_test_ratio"]) > 0 and np.median(est["pos_test_ratio"]) < 1.0
    assert est["filter_fault_flags"][-1] == 0 and est["solution_status_flags"][-1] == 0b111111
    assert int(est["control_mode_flags"][-1]) & (1 << 12) and est["timeout_flags"][-1] == 0
    assert 0 < est["pos_horiz_accuracy"][-1] < 0.05


def test_ulog_one_file_per_vehicle(sitl_factory, tmp_path):
    """Three vehicles: three files, each its own sysid, all readable, complete after SIGTERM;
    a bad rate is exit 2."""
    s = sitl_factory(instances=3, speedup=4.0, extra=["--ulog", str(tmp_path), "--ulog-rate-hz", "100"])
    vs = [Vehicle(s.api_remote + i, sysid=i + 1) for i in range(3)]
    # 2 s of sim time of every vehicle.
    for v in vs:
        assert v.pump_until(lambda v: v.sim_s > 2.0, timeout=20)
    seen = [v.sim_s for v in vs]
    for v in vs:
        v.close()
    s.proc.send_signal(signal.SIGTERM)
    assert s.proc.wait(timeout=20) == 0
    files = sorted(tmp_path.glob("*.ulg"))
    assert [f.name for f in files] == ["vehicle-0.ulg", "vehicle-1.ulg", "vehicle-2.ulg"]
    for i, f in enumerate(files):
        log = ULog(str(f))
        st = log.get_dataset("vehicle_status").data
        assert set(st["system_id"].tolist()) == {i + 1}
        assert log.initial_parameters["MAV_SYS_ID"] == i + 1
        assert log.last_timestamp / 1e6 >= seen[i] - 0.05, (i, log.last_timestamp, seen[i])
        lpos = log.get_dataset("vehicle_local_position").data
        dur = (log.last_timestamp - log.start_timestamp) / 1e6
        assert abs(len(lpos["x"]) - 100 * dur) <= 2, (len(lpos["x"]), dur)
    from conftest import sitl_binary
    bad = subprocess.run([str(sitl_binary()), "--ulog", str(tmp_path), "--ulog-rate-hz", "5000"],
                         capture_output=True, text=True, timeout=20)
    assert bad.returncode == 2 and "--ulog-rate-hz" in bad.stderr, bad.stderr


RUN_CONTROLLER = """
[controller]
beta = 1.0
rate_hz = 50.0
feedforward = true
[controller.x]
gain = 2.0
poles = [-2.0]
[controller.y]
gain = 2.0
poles = [-2.0]
[controller.z]
gain = 2.0
poles = [-2.0]
[controller.roll]
gain = 5.0
poles = [-5.0, -10.0]
[controller.pitch]
gain = 5.0
poles = [-5.0, -10.0]
[controller.yaw]
gain = 5.0
poles = [-5.0, -10.0]
"""


def test_offboard_run_asks_its_fleet_for_ulogs(tmp_path):
    """`[plant.sitl] ulog = true`: the fleet `offboard run` starts writes one .ulg per vehicle into
    the run folder beside the tlogs; each holds the whole flight (take-off, OFFBOARD, landing)."""
    from conftest import free_port_block, sitl_binary
    offboard = sitl_binary().with_name("offboard")
    assert offboard.is_file(), f"{offboard} not found: cargo build --release -p offboard"
    base = free_port_block(7)
    scn = tmp_path / "ulog-run.toml"
    scn.write_text(f"""name = "ulog-run"
duration_s = 5.0
speedup = 2.0
log_hz = 20.0
[agents]
count = 2
spawn = [[0.0, 0.0, 0.0], [0.0, 3.0, 0.0]]
[graph]
kind = "path"
pinning = [1.0, 0.0]
[plant]
kind = "sitl"
[plant.sitl]
api_base_port = {base}
bind_base_port = {base + 2}
gcs_bind_base_port = {base + 4}
takeoff_alt_m = 2.0
ulog = true
{RUN_CONTROLLER}
[[phases]]
start_s = 0.0
reference = [0.5, 1.5, -2.5, 0.0, 0.0, 0.0]
offsets = [[0.0, -1.5, 0.0], [0.0, 1.5, 0.0]]
""")
    out = tmp_path / "run"
    r = subprocess.run([str(offboard), "run", str(scn), "--out", str(out)], capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stdout + r.stderr
    assert sorted(p.name for p in out.glob("*.tlog")) == ["vehicle-1.tlog", "vehicle-2.tlog"]
    assert sorted(p.name for p in out.glob("*.ulg")) == ["vehicle-0.ulg", "vehicle-1.ulg"]
    for i, want_y in ((0, 0.0), (1, 3.0)):
        log = ULog(str(out / f"vehicle-{i}.ulg"))
        st = log.get_dataset("vehicle_status").data
        nav = [int(n) for n in st["nav_state"]]
        assert 17 in nav and 14 in nav, nav  # TAKEOFF, OFFBOARD
        assert st["arming_state"][-1] == 1 and 2 in st["arming_state"], "landed and disarmed at the end"
        assert set(st["system_id"].tolist()) == {i + 1}
        sp = log.get_dataset("vehicle_local_position_setpoint").data
        lpos = log.get_dataset("vehicle_local_position").data
        # The formation target (reference + offset) was commanded and flown to.
        assert np.any(np.abs(sp["y"] - want_y) < 0.3) and np.min(lpos["z"]) < -1.5
    # --ulog on a linear plant is bad input.
    bad = subprocess.run([str(offboard), "run", "scenarios/paper-linear.toml", "--ulog", "--out", str(tmp_path / "lin")],
                         capture_output=True, text=True, timeout=60, cwd=Path(__file__).resolve().parents[2])
    assert bad.returncode == 2 and "--ulog" in bad.stderr, bad.stderr


def test_ulog_mission_progress(sitl_factory, tmp_path):
    """A 3-item mission (take-off, waypoint, land) flown in AUTO.MISSION: vehicle_status shows
    nav_state 3, mission_result's seq_reached follows the MISSION_ITEM_REACHED the client saw
    and the mission ends finished."""
    from test_mission import home_of, item, latlon, upload
    s = sitl_factory(instances=1, speedup=3.0, extra=["--ulog", str(tmp_path)])
    v = Vehicle(s.gcs_port)
    rel = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    lat, lon = latlon(home_of(v), 5.0, 0.0)
    items = [
        item(0, mavlink.MAV_CMD_NAV_TAKEOFF, rel, p4=float("nan"), z=3.0, current=1),
        item(1, mavlink.MAV_CMD_NAV_WAYPOINT, rel, p2=0.5, p4=float("nan"), x=round(lat * 1e7), y=round(lon * 1e7), z=3.0),
        item(2, mavlink.MAV_CMD_NAV_LAND, rel, p4=float("nan"), x=round(lat * 1e7), y=round(lon * 1e7)),
    ]
    ack = upload(v, items)
    assert ack is not None and ack.type == mavlink.MAV_MISSION_ACCEPTED, ack
    assert v.arm().result == mavlink.MAV_RESULT_ACCEPTED
    assert v.set_mode_px4(4, 4).result == mavlink.MAV_RESULT_ACCEPTED
    reached = []

    def watch(v):
        m = v.last.pop("MISSION_ITEM_REACHED", None)
        if m is not None and (not reached or reached[-1] != m.seq):
            reached.append(m.seq)

    assert v.pump_until(lambda v: len(reached) == 3 and not v.armed(), timeout=40, every=watch), (reached, v.mode())
    v.close()
    assert s.interrupt() == 0
    log = ULog(str(tmp_path / "vehicle-0.ulg"))
    nav = log.get_dataset("vehicle_status").data["nav_state"].tolist()
    assert 3 in nav, nav
    mr = log.get_dataset("mission_result").data
    seq = mr["seq_reached"].tolist()
    changes = [x for k, x in enumerate(seq) if k == 0 or x != seq[k - 1]]
    assert changes == [-1] + reached == [-1, 0, 1, 2], (changes, reached)
    # No mission until the upload, then 3 items; valid and finished at the end.
    assert mr["seq_total"][0] == 0 and mr["valid"][0] == 0 and mr["seq_total"][-1] == 3
    assert mr["valid"][-1] == 1 and mr["finished"][-1] == 1
