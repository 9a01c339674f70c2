"""Arm -> takeoff to MIS_TAKEOFF_ALT (2.5 m) -> hold -> land -> auto-disarm, each step ACKed and
visible in HEARTBEAT and EXTENDED_SYS_STATE."""
import math

from helpers import Vehicle, mavlink, takeoff

ON_GROUND, IN_AIR, TAKEOFF, LANDING = 1, 2, 3, 4


def landed_state(v):
    e = v.last.get("EXTENDED_SYS_STATE")
    return e.landed_state if e is not None else None


def test_takeoff_hold_land_disarm(sitl_factory):
    s = sitl_factory(instances=1, speedup=2.0)
    v = Vehicle(s.api_remote)
    assert v.pump_until(lambda v: landed_state(v) == ON_GROUND, timeout=10)
    # 20 Hz HEARTBEAT and EXTENDED_SYS_STATE, so state changes are timed to 50 ms of sim time.
    for msg_id in (mavlink.MAVLINK_MSG_ID_HEARTBEAT, mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE):
        assert v.set_interval(msg_id, 20).result == mavlink.MAV_RESULT_ACCEPTED
    ack = v.arm()
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    assert v.pump_until(lambda v: v.armed(), timeout=5)
    ack = v.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    states = set()
    assert v.pump_until(lambda v: v.mode() == "TAKEOFF", timeout=5)
    assert v.pump_until(lambda v: v.mode() == "LOITER", timeout=30, every=lambda v: states.add(landed_state(v)))
    assert TAKEOFF in states
    # Hold: 2 s of sim time at 2.5 m within 10 cm.
    t0 = v.sim_s
    worst = 0.0
    def track(v):
        nonlocal worst
        if v.pos():
            worst = max(worst, abs(v.pos()[2] + 2.5))
    assert v.pump_until(lambda v: v.sim_s > t0 + 2.0, timeout=20, every=track)
    assert worst < 0.1, worst
    assert landed_state(v) == IN_AIR
    ack = v.command(mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    assert v.pump_until(lambda v: v.mode() == "LAND", timeout=5)
    assert v.pump_until(lambda v: landed_state(v) == LANDING, timeout=5)
    assert v.pump_until(lambda v: landed_state(v) == ON_GROUND, timeout=30)
    t_land = v.sim_s
    assert v.armed()
    # Auto-disarm COM_DISARM_LAND = 2 s (sim) after touchdown; both reports are 20 Hz.
    assert v.pump_until(lambda v: not v.armed(), timeout=30)
    assert 1.9 <= v.sim_s - t_land <= 2.2, v.sim_s - t_land
    assert abs(v.pos()[2]) < 0.05
    assert any("Disarmed" in t for t in v.statustexts)
    v.close()


def test_arm_refused_when_not_armable(sitl1):
    v = Vehicle(sitl1.api_remote)
    # AUTO.LAND is not an armable mode -> LAND denied while disarmed anyway; try arming in OFFBOARD
    # without a setpoint stream: switching is refused first.
    ack = v.set_mode_px4(6)
    assert ack.result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    # A pre-arm failure from a parameter: ACT_OMEGA_MAX too low to hover.
    v.m.mav.param_set_send(1, 1, b"ACT_OMEGA_MAX", 100.0, mavlink.MAV_PARAM_TYPE_REAL32)
    pv = v.wait("PARAM_VALUE", cond=lambda p: p.param_id == "ACT_OMEGA_MAX", timeout=3)
    assert pv is not None and abs(pv.param_value - 100.0) < 1e-3
    ack = v.arm()
    assert ack.result in (mavlink.MAV_RESULT_TEMPORARILY_REJECTED, mavlink.MAV_RESULT_DENIED)
    assert v.pump_until(lambda v: any(t.startswith("PreArm") for t in v.statustexts), timeout=3)
    assert not v.armed()
    v.close()
