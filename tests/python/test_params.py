"""PARAM protocol as QGC/MAVSDK use it: full list exactly once with right count/index, read by
name, bytewise INT32, PARAM_SET echoed and effective at once, refused writes echo the old value."""
import math
import struct
import time

from helpers import Vehicle, mavlink, takeoff


def f2i(f):
    return struct.unpack("<i", struct.pack("<f", f))[0]


def i2f(i):
    return struct.unpack("<f", struct.pack("<i", i))[0]


def fetch_all(v, timeout=15.0):
    v.m.mav.param_request_list_send(1, 0)  # component 0, as QGC
    got = {}
    dupes = 0
    count = None
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and (count is None or len(got) < count):
        msg = v.recv(timeout=0.1)
        if msg is None or msg.get_type() != "PARAM_VALUE":
            continue
        count = msg.param_count if count is None else count
        assert msg.param_count == count
        if msg.param_index in got:
            dupes += 1
        got[msg.param_index] = msg
    return count, got, dupes


def test_param_list_exactly_once(sitl1):
    v = Vehicle(sitl1.api_remote)
    count, got, dupes = fetch_all(v)
    assert count is not None and count > 40
    assert sorted(got) == list(range(count))
    assert dupes == 0
    # A few more messages: nothing else from the list arrives late.
    t_end = time.monotonic() + 0.5
    while time.monotonic() < t_end:
        msg = v.recv(timeout=0.05)
        assert msg is None or msg.get_type() != "PARAM_VALUE"
    names = [got[i].param_id for i in range(count)]
    assert len(set(names)) == count
    for n in names:
        assert len(n) <= 16 and n == n.upper()
    by_name = {got[i].param_id: got[i] for i in range(count)}
    for n in ["COM_OF_LOSS_T", "COM_OBL_RC_ACT", "COM_DISARM_LAND", "MIS_TAKEOFF_ALT", "GF_MAX_HOR_DIST",
              "GF_MAX_VER_DIST", "MAV_SYS_ID", "MAV_TYPE", "COM_RC_IN_MODE", "SYS_AUTOSTART", "SMC_Z_LAMBDA",
              "SMC_LAW", "VEH_MASS", "VEH_IXX", "VEH_ARM_L", "VEH_K_T", "VEH_K_D", "ACT_OMEGA_MAX",
              "ACT_MOTOR_TAU", "WIND_N"]:
        assert n in by_name, n
    assert by_name["MAV_TYPE"].param_type == mavlink.MAV_PARAM_TYPE_INT32
    assert f2i(by_name["MAV_TYPE"].param_value) == 15  # bytewise
    assert f2i(by_name["COM_RC_IN_MODE"].param_value) == 4
    assert f2i(by_name["MAV_SYS_ID"].param_value) == 1
    assert abs(by_name["COM_OF_LOSS_T"].param_value - 1.0) < 1e-6
    assert abs(by_name["MIS_TAKEOFF_ALT"].param_value - 2.5) < 1e-6
    # Read by name (index -1) and by index.
    v.m.mav.param_request_read_send(1, 1, b"COM_DISARM_LAND", -1)
    pv = v.wait("PARAM_VALUE", cond=lambda p: p.param_id == "COM_DISARM_LAND", timeout=3)
    assert pv is not None and abs(pv.param_value - 2.0) < 1e-6
    v.m.mav.param_request_read_send(1, 1, b"", 3)
    pv = v.wait("PARAM_VALUE", cond=lambda p: p.param_index == 3, timeout=3)
    assert pv is not None and pv.param_id == names[3]
    v.close()


def test_param_set_echo_effect_and_refusal(sitl_factory):
    s = sitl_factory(instances=1, speedup=2.0)
    v = Vehicle(s.api_remote)
    # INT32 bytewise write.
    v.m.mav.param_set_send(1, 1, b"COM_OBL_RC_ACT", i2f(4), mavlink.MAV_PARAM_TYPE_INT32)
    pv = v.wait("PARAM_VALUE", cond=lambda p: p.param_id == "COM_OBL_RC_ACT", timeout=3)
    assert pv is not None and f2i(pv.param_value) == 4
    # Out of range: refused, echo of the old value, STATUSTEXT.
    v.m.mav.param_set_send(1, 1, b"COM_OF_LOSS_T", 100.0, mavlink.MAV_PARAM_TYPE_REAL32)
    pv = v.wait("PARAM_VALUE", cond=lambda p: p.param_id == "COM_OF_LOSS_T", timeout=3)
    assert pv is not None and abs(pv.param_value - 1.0) < 1e-6
    assert v.pump_until(lambda v: any("COM_OF_LOSS_T" in t for t in v.statustexts), timeout=3)
    v.m.mav.param_set_send(1, 1, b"SMC_Z_K", math.nan, mavlink.MAV_PARAM_TYPE_REAL32)
    pv = v.wait("PARAM_VALUE", cond=lambda p: p.param_id == "SMC_Z_K", timeout=3)
    assert pv is not None and math.isfinite(pv.param_value)
    # MIS_TAKEOFF_ALT takes effect at once: the next takeoff goes to 1.5 m.
    v.m.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", 1.5, mavlink.MAV_PARAM_TYPE_REAL32)
    pv = v.wait("PARAM_VALUE", cond=lambda p: p.param_id == "MIS_TAKEOFF_ALT", timeout=3)
    assert pv is not None and abs(pv.param_value - 1.5) < 1e-6
    takeoff(v, timeout=30)
    t0 = v.sim_s
    assert v.pump_until(lambda v: v.sim_s > t0 + 1.0, timeout=10)
    assert abs(v.pos()[2] + 1.5) < 0.1, v.pos()
    # An SMC gain change is applied in flight (and the vehicle keeps holding).
    v.m.mav.param_set_send(1, 1, b"SMC_Z_LAMBDA", 3.0, mavlink.MAV_PARAM_TYPE_REAL32)
    pv = v.wait("PARAM_VALUE", cond=lambda p: p.param_id == "SMC_Z_LAMBDA", timeout=3)
    assert pv is not None and abs(pv.param_value - 3.0) < 1e-6
    t0 = v.sim_s
    assert v.pump_until(lambda v: v.sim_s > t0 + 1.0, timeout=10)
    assert abs(v.pos()[2] + 1.5) < 0.1
    v.close()
