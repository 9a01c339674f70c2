"""Sensor profiles seen as a pymavlink user sees them (issue 15): with `sitl --profile vision`
the vehicle reports its EKF estimate (LOCAL_POSITION_NED, ATTITUDE), ESTIMATOR_STATUS carries
the innovation test ratios, the truth is HIL_STATE_QUATERNION (off until requested), and a
lost position source raises PX4's failsafe (announced, then AUTO.LAND)."""
import math
import struct
import time

from helpers import Vehicle, mavlink, takeoff

R = 6378137.0


def set_param(v, name, value, ptype=mavlink.MAV_PARAM_TYPE_REAL32, tries=20):
    """PARAM_SET; INT32 values travel bytewise in the float field (PX4's encoding)."""
    as_int = ptype == mavlink.MAV_PARAM_TYPE_INT32
    wire = struct.unpack("<f", struct.pack("<i", int(value)))[0] if as_int else value
    for _ in range(tries):
        v.m.mav.param_set_send(v.sysid, 1, name.encode(), wire, ptype)
        pv = v.wait("PARAM_VALUE", cond=lambda m: m.param_id == name, timeout=0.3)
        if pv is None:
            continue
        got = struct.unpack("<i", struct.pack("<f", pv.param_value))[0] if as_int else pv.param_value
        if abs(got - value) < 1e-3:
            return True
    return False


def test_default_profile_is_ideal_and_truth_stream_is_off(sitl_factory):
    s = sitl_factory(instances=1)
    v = Vehicle(s.api_remote)
    v.m.mav.param_request_read_send(1, 1, b"SIM_SENS_PROF", -1)
    pv = v.wait("PARAM_VALUE", cond=lambda m: m.param_id == "SIM_SENS_PROF", timeout=5)
    assert pv is not None and struct.unpack("<i", struct.pack("<f", pv.param_value))[0] == 0
    es = v.wait("ESTIMATOR_STATUS", timeout=5)
    assert es is not None and es.pos_horiz_ratio == 0 and es.flags & 1
    assert v.wait("HIL_STATE_QUATERNION", timeout=2) is None


def test_vision_reports_the_estimate_and_streams_the_truth_on_request(sitl_factory):
    s = sitl_factory(instances=1, speedup=2.0, extra=["--profile", "vision"])
    v = Vehicle(s.api_remote)
    takeoff(v)
    ack = v.set_interval(115, 50)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
    home = v.wait("HOME_POSITION", timeout=10)
    assert home is not None
    diffs, ratios, hgt_ratios = [], [], []
    deadline = time.monotonic() + 20
    while len(diffs) < 100 and time.monotonic() < deadline:
        m = v.recv(timeout=0.05)
        if m is None or m.get_srcSystem() != 1:
            continue
        if m.get_type() == "HIL_STATE_QUATERNION" and "LOCAL_POSITION_NED" in v.last:
            lp = v.last["LOCAL_POSITION_NED"]
            north = math.radians(m.lat * 1e-7 - home.latitude * 1e-7) * R
            down = -(m.alt - home.altitude) * 1e-3
            diffs.append(math.hypot(lp.x - (home.x + north), lp.z - (home.z + down)))
        if m.get_type() == "ESTIMATOR_STATUS":
            ratios.append(m.pos_horiz_ratio)
            # Height: the motion capture's and the fused barometer's ratios (docs/sensors.md).
            hgt_ratios.append(m.pos_vert_ratio)
            assert m.flags & 0x3F == 0x3F, m.flags
    assert len(diffs) == 100
    # Estimate vs truth (the truth is quantised to 1e-7 deg, ~1.1 cm, on the wire; the two
    # messages are up to 20 ms apart): not equal, and within a few centimetres.
    print(f"|estimate - truth| over 100 samples: median {sorted(diffs)[50]:.4f} m, max {max(diffs):.4f} m; test ratios {ratios}")
    assert max(diffs) < 0.05
    assert ratios and all(0 <= r < 1 for r in ratios) and any(r > 0 for r in ratios)
    assert all(0 <= r < 1 for r in hgt_ratios) and any(r > 0 for r in hgt_ratios), hgt_ratios


def test_lost_position_aiding_triggers_announced_land_failsafe(sitl_factory):
    s = sitl_factory(instances=1, speedup=4.0, extra=["--profile", "vision"])
    v = Vehicle(s.api_remote)
    assert set_param(v, "EKF2_NOAID_TOUT", 1_000_000, mavlink.MAV_PARAM_TYPE_INT32)
    takeoff(v)
    assert set_param(v, "SIM_POS_DROPOUT", 1, mavlink.MAV_PARAM_TYPE_INT32)
    assert v.pump_until(lambda v: v.mode() == "LAND", timeout=20), v.mode()
    texts = " | ".join(v.statustexts)
    print(texts)
    assert "Estimator: position aiding lost" in texts
    assert "Failsafe: no valid local position, activating land" in texts
    es = v.wait("ESTIMATOR_STATUS", timeout=5)
    assert es is not None and es.flags & 128  # CONST_POS_MODE: dead reckoning


def test_a_baro_jump_is_rejected_and_the_baro_stopped(sitl_factory):
    """gnss: the baro is the height reference (EKF2_HGT_REF falls back to it); a 2 m baro jump
    (SIM_BARO_FAULT = 2) fails its gate (ESTIMATOR_STATUS pos_vert_ratio > 1), the reported
    height does not follow it, and after 5 s of rejections the baro is stopped (ratio back
    inside the gate, the GNSS height the reference)."""
    s = sitl_factory(instances=1, speedup=2.0, extra=["--profile", "gnss"])
    v = Vehicle(s.api_remote)
    takeoff(v)
    es = v.wait("ESTIMATOR_STATUS", timeout=5)
    assert es is not None and 0 < es.pos_vert_ratio < 1, es
    z0 = v.wait("LOCAL_POSITION_NED", timeout=2).z
    assert set_param(v, "SIM_BARO_JUMP", 2.0)
    assert set_param(v, "SIM_BARO_FAULT", 2, mavlink.MAV_PARAM_TYPE_INT32)
    ratios, zs = [], []
    deadline = time.monotonic() + 12  # 24 s of sim time at speed-up 2
    while time.monotonic() < deadline:
        m = v.recv(timeout=0.05)
        if m is None or m.get_srcSystem() != 1:
            continue
        if m.get_type() == "ESTIMATOR_STATUS":
            ratios.append(m.pos_vert_ratio)
        if m.get_type() == "LOCAL_POSITION_NED":
            zs.append(m.z)
    print(f"pos_vert_ratio after a 2 m baro jump: {[round(r, 2) for r in ratios]}; "
          f"reported z {z0:.3f} -> min {min(zs):.3f} / max {max(zs):.3f} m")
    assert any(r > 1 for r in ratios[:4]), ratios
    assert all(r < 1 for r in ratios[-3:]), ratios
    # The jump is 2 m up (z -2 m): the reported height stays within the GNSS-class wander.
    assert max(abs(z - z0) for z in zs) < 0.5, (z0, min(zs), max(zs))
