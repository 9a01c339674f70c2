"""OFFBOARD like a MAVSDK/pymavlink script: stream position + attitude targets at 20 Hz (sim),
reach x_d..psi_d, follow changing targets, fail safe on silence, reject NaN setpoints."""
import math

import pytest

from helpers import Vehicle, mavlink, takeoff

TARGET = (1.0, -2.0, -3.0, 0.1, -0.1, 0.5)


class Streamer:
    """Sends the current target every 50 ms of sim time (20 Hz), paced by received telemetry."""

    def __init__(self, v, target):
        self.v = v
        self.target = target
        self.next = 0.0
        self.enabled = True
        self.last_sent = None

    def __call__(self, v):
        if self.enabled and v.sim_s >= self.next:
            x, y, z, r, p, yaw = self.target
            v.send_position(x, y, z, yaw)
            v.send_attitude(r, p, yaw)
            self.next = v.sim_s + 0.05
            self.last_sent = v.sim_s


def errors(v, target):
    p = v.last.get("LOCAL_POSITION_NED")
    a = v.last.get("ATTITUDE")
    if p is None or a is None:
        return math.inf, math.inf
    x, y, z, r, pi, yaw = target
    dp = math.dist((p.x, p.y, p.z), (x, y, z))
    da = max(abs(a.roll - r), abs(a.pitch - pi), abs(math.remainder(a.yaw - yaw, 2 * math.pi)))
    return dp, da


def settled(v, target, tol_m=0.05, tol_rad=math.radians(1.0), hold_s=1.0):
    """True once the errors stayed inside tolerance for hold_s of sim time (state kept on `v`)."""
    dp, da = errors(v, target)
    if dp < tol_m and da < tol_rad:
        if getattr(v, "in_tol_since", None) is None:
            v.in_tol_since = v.sim_s
        return v.sim_s - v.in_tol_since >= hold_s
    v.in_tol_since = None
    return False


def enter_offboard(v, streamer):
    # Stream first (PX4 rule), then switch.
    assert v.pump_until(lambda v: streamer.last_sent is not None, timeout=5, every=streamer)
    ack = v.set_mode_px4(6)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, ack
    assert v.pump_until(lambda v: v.mode() == "OFFBOARD", timeout=5, every=streamer)


@pytest.mark.parametrize("speedup", [1.0, 10.0])
def test_offboard_tracking_and_failsafe(sitl_factory, speedup):
    s = sitl_factory(instances=1, speedup=speedup)
    v = Vehicle(s.api_remote)
    wall = 3.0 / min(speedup, 1.0) + 30.0
    takeoff(v, timeout=wall)
    st = Streamer(v, TARGET)
    enter_offboard(v, st)
    v.in_tol_since = None
    assert v.pump_until(lambda v: settled(v, TARGET), timeout=wall, every=st), errors(v, TARGET)
    dp, da = errors(v, TARGET)
    print(f"speed-up {speedup}: settled at sim {v.sim_s:.2f} s, |dp| = {dp * 100:.2f} cm, max |d angle| = {math.degrees(da):.3f} deg")
    # The echoed active setpoint is the target.
    pt = v.wait("POSITION_TARGET_LOCAL_NED", timeout=5)
    assert abs(pt.x - 1.0) < 1e-4 and abs(pt.y + 2.0) < 1e-4 and abs(pt.z + 3.0) < 1e-4 and abs(pt.yaw - 0.5) < 1e-4

    # Targets that change: a second pose, reached too.
    second = (-0.5, 0.5, -2.0, -0.05, 0.05, -0.3)
    st.target = second
    v.in_tol_since = None
    assert v.pump_until(lambda v: settled(v, second), timeout=wall, every=st), errors(v, second)

    # Stop streaming: failsafe (COM_OBL_RC_ACT 0 = position hold) within COM_OF_LOSS_T + 0.2 s.
    ack = v.set_interval(mavlink.MAVLINK_MSG_ID_HEARTBEAT, 50)  # 50 Hz heartbeats to time the switch
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    hold_p = v.pos()
    st.enabled = False
    t_last = st.last_sent
    assert v.pump_until(lambda v: v.mode() != "OFFBOARD", timeout=wall)
    dt = v.sim_s - t_last
    assert 1.0 <= dt <= 1.2, dt
    assert v.mode() == "POSCTL" and v.armed()
    assert any("Failsafe" in t for t in v.statustexts), v.statustexts
    t0 = v.sim_s
    worst = 0.0

    def track(v):
        nonlocal worst
        worst = max(worst, math.dist(v.pos(), hold_p))

    assert v.pump_until(lambda v: v.sim_s > t0 + 2.0, timeout=wall, every=track)
    assert worst < 0.3, worst
    assert v.mode() == "POSCTL"
    v.close()


def test_offboard_disarmed_entry_and_nan_rejected(sitl1):
    v = Vehicle(sitl1.api_remote)
    # OFFBOARD may be entered disarmed given a fresh setpoint; without one it is refused.
    ack = v.set_mode_px4(6)
    assert ack.result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    st = Streamer(v, (0.0, 0.0, -1.0, 0.0, 0.0, 0.0))
    enter_offboard(v, st)
    assert not v.armed()
    assert v.pump_until(lambda v: v.wait("POSITION_TARGET_LOCAL_NED", timeout=1) is not None, timeout=5, every=st)
    # A NaN in a used field: rejected whole, the last valid setpoint stays, reported by STATUSTEXT.
    v.m.mav.set_position_target_local_ned_send(
        0, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, 2552, math.nan, 5.0, -4.0, 0, 0, 0, 0, 0, 0, 1.0, 0
    )
    assert v.pump_until(lambda v: any("rejected" in t for t in v.statustexts), timeout=5, every=st), v.statustexts
    t0 = v.sim_s
    ok = True

    def check(v):
        nonlocal ok
        pt = v.last.get("POSITION_TARGET_LOCAL_NED")
        if pt is not None and (abs(pt.y) > 1e-6 or abs(pt.z + 1.0) > 1e-6):
            ok = False
        st(v)

    assert v.pump_until(lambda v: v.sim_s > t0 + 0.5, timeout=10, every=check)
    assert ok
    assert v.mode() == "OFFBOARD"
    v.close()
