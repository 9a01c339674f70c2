"""Vehicle failsafes of issue 7, end to end like a user's scripts against PX4 SITL:

- GCS data-link loss: a ground station (HEARTBEAT type GCS on the GCS link) goes silent while an
  offboard script keeps flying the vehicle (and sends its own ONBOARD_CONTROLLER heartbeats, which
  must not count); after COM_DL_LOSS_T the vehicle switches to Hold (NAV_DLL_ACT 1), says so by
  STATUSTEXT, reports it in HEARTBEAT custom_mode and system_status (MAV_STATE_CRITICAL while the
  failsafe holds, as PX4; ACTIVE before and after), announces the regain, and goes back to
  OFFBOARD on a mode command. The events are in the tlog as well.
- Geofence: GF_MAX_HOR_DIST shrunk under a flying vehicle: STATUSTEXT, Hold at the fence (inside
  it, within 0.6 m of it after settling), system_status CRITICAL until the operator's OFFBOARD;
  the old, now outside, setpoint is not flown back to.
"""
import math
import struct
import time

from pymavlink import mavutil

from helpers import Vehicle, mavlink

HOLD = (4 << 16) | (3 << 24)  # PX4 AUTO.LOITER custom_mode
OFFBOARD = 6 << 16


def i2f(i):
    return struct.unpack("<f", struct.pack("<i", i))[0]


def set_param(v, name, value, int32=False, tries=10):
    wire = i2f(value) if int32 else float(value)
    ptype = mavlink.MAV_PARAM_TYPE_INT32 if int32 else mavlink.MAV_PARAM_TYPE_REAL32
    for _ in range(tries):
        v.m.mav.param_set_send(v.sysid, 1, name.encode(), wire, ptype)
        pv = v.wait("PARAM_VALUE", cond=lambda m: m.param_id == name, timeout=0.5)
        if pv is not None:
            got = struct.unpack("<i", struct.pack("<f", pv.param_value))[0] if int32 else pv.param_value
            return got == value if int32 else abs(got - value) < 1e-4
    return False


class Script:
    """What the user's processes do, called after every received message: the offboard script
    streams its position target at 20 Hz (sim) and a 1 Hz ONBOARD_CONTROLLER heartbeat; the
    ground station (when `gcs` is set and `gcs_alive`) sends its 1 Hz GCS heartbeat."""

    def __init__(self, v, gcs=None):
        self.v = v
        self.gcs = gcs
        self.gcs_alive = gcs is not None
        self.target = None
        self.next_sp = 0.0
        self.next_hb = 0.0
        self.next_gcs = 0.0
        self.last_gcs_sim = None
        self.sent = 0

    def __call__(self, v):
        now = time.monotonic()
        if self.target is not None and v.sim_s >= self.next_sp:
            x, y, z, yaw = self.target
            v.send_position(x, y, z, yaw)
            self.next_sp = v.sim_s + 0.05
            self.sent += 1
        if now >= self.next_hb:
            v.m.mav.heartbeat_send(mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self.next_hb = now + 1.0
        if self.gcs_alive and now >= self.next_gcs:
            self.gcs.m.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self.last_gcs_sim = v.sim_s
            self.next_gcs = now + 1.0


def custom_mode(v):
    hb = v.heartbeat()
    return hb.custom_mode if hb is not None else None


def system_status(v):
    hb = v.heartbeat()
    return hb.system_status if hb is not None else None


def fly_offboard(v, script, target, timeout=40.0):
    """Arm, take off, stream `target`, switch to OFFBOARD, wait until within 0.2 m of it."""
    ack = v.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, ack
    ack = v.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, ack
    assert v.pump_until(lambda v: v.mode() == "LOITER", timeout=timeout, every=script), v.mode()
    script.target = target
    n = script.sent
    assert v.pump_until(lambda v: script.sent >= n + 3, timeout=5, every=script)
    ack = v.set_mode_px4(6)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, ack
    near = lambda v: v.pos() is not None and math.dist(v.pos(), target[:3]) < 0.2  # noqa: E731
    assert v.pump_until(lambda v: v.mode() == "OFFBOARD" and near(v), timeout=timeout, every=script), v.pos()


def tlog_texts(path):
    log = mavutil.mavlink_connection(str(path))
    texts = []
    while True:
        m = log.recv_match(type="STATUSTEXT")
        if m is None:
            return texts
        texts.append(m.text)


def test_gcs_heartbeat_loss_holds_then_regain(sitl_factory, tmp_path):
    s = sitl_factory(instances=1, extra=["--tlog", str(tmp_path)])
    v = Vehicle(s.api_remote)  # the offboard script, on the API link
    g = Vehicle(s.gcs_port)  # the ground station, on the GCS link
    assert set_param(v, "NAV_DLL_ACT", 1, int32=True)
    assert set_param(v, "COM_DL_LOSS_T", 3, int32=True)
    # 50 Hz heartbeats on the API link, to time the mode switch.
    assert v.set_interval(mavlink.MAVLINK_MSG_ID_HEARTBEAT, 50).result == mavlink.MAV_RESULT_ACCEPTED
    script = Script(v, gcs=g)
    fly_offboard(v, script, (2.0, 1.0, -3.0, 0.0))
    assert any("GCS heard" in t for t in v.statustexts), v.statustexts
    assert system_status(v) == mavlink.MAV_STATE_ACTIVE

    # The ground station goes silent; the offboard script (and its heartbeats) carry on.
    script.gcs_alive = False
    t_last = script.last_gcs_sim
    hold_p = v.pos()
    assert v.pump_until(lambda v: v.mode() != "OFFBOARD", timeout=20, every=script), v.mode()
    waited = v.sim_s - t_last
    print(f"GCS silent for {waited:.2f} s (sim) before the switch; COM_DL_LOSS_T = 3")
    assert 2.95 <= waited <= 3.5, waited
    assert custom_mode(v) == HOLD and v.armed()
    # The heartbeat that first says Hold also says CRITICAL (both come from one commander state).
    assert system_status(v) == mavlink.MAV_STATE_CRITICAL, system_status(v)
    assert v.pump_until(lambda v: any(t == "Failsafe: GCS lost, activating hold" for t in v.statustexts),
                        timeout=3, every=script), v.statustexts
    assert any(t.startswith("Connection to ground station lost") for t in v.statustexts)
    t0 = v.sim_s
    worst = 0.0

    def track(v):
        nonlocal worst
        script(v)
        worst = max(worst, math.dist(v.pos(), hold_p))

    assert v.pump_until(lambda v: v.sim_s > t0 + 2.0, timeout=10, every=track)
    assert worst < 0.3, worst

    # The GCS is back: announced; the vehicle stays in Hold until told otherwise.
    script.gcs_alive = True
    assert v.pump_until(lambda v: "Data link regained" in v.statustexts, timeout=5, every=script), v.statustexts
    t0 = v.sim_s
    assert v.pump_until(lambda v: v.sim_s > t0 + 1.5, timeout=10, every=script)
    assert custom_mode(v) == HOLD
    assert system_status(v) == mavlink.MAV_STATE_CRITICAL, "the failsafe's hold lasts until a mode command"
    ack = v.set_mode_px4(6)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, ack
    assert v.pump_until(lambda v: custom_mode(v) == OFFBOARD, timeout=5, every=script)
    assert system_status(v) == mavlink.MAV_STATE_ACTIVE, system_status(v)
    v.close()
    g.close()
    assert s.interrupt() == 0
    texts = tlog_texts(tmp_path / "vehicle-0.tlog")
    for want in ("Connection to ground station lost", "Failsafe: GCS lost, activating hold", "Data link regained"):
        assert any(t.startswith(want) for t in texts), (want, texts)


def test_geofence_shrunk_holds_at_the_fence(sitl_factory):
    s = sitl_factory(instances=1)
    v = Vehicle(s.api_remote)
    script = Script(v)
    fly_offboard(v, script, (6.0, 0.0, -3.0, 0.0))
    # The operator shrinks the fence to 4 m; the script keeps sending its (now outside) target.
    assert set_param(v, "GF_MAX_HOR_DIST", 4.0)
    assert v.pump_until(lambda v: custom_mode(v) == HOLD, timeout=5, every=script), v.mode()
    assert v.pump_until(lambda v: any(t.startswith("Geofence breached") for t in v.statustexts),
                        timeout=3, every=script), v.statustexts
    assert "Failsafe: geofence, activating hold at fence" in v.statustexts, v.statustexts

    def r(v):
        p = v.pos()
        return math.hypot(p[0], p[1])

    # Settled: inside the fence and within 0.6 m of it for 2 s of sim time.
    state = {"since": None}

    def settled(v):
        ok = r(v) <= 4.0 and 4.0 - r(v) <= 0.6
        if not ok:
            state["since"] = None
            return False
        state["since"] = state["since"] if state["since"] is not None else v.sim_s
        return v.sim_s - state["since"] >= 2.0

    assert v.pump_until(settled, timeout=30, every=script), (v.pos(), r(v))
    print(f"geofence hold: {r(v):.3f} m from home (fence 4.0 m), position {v.pos()}")
    assert custom_mode(v) == HOLD and v.armed()
    assert system_status(v) == mavlink.MAV_STATE_CRITICAL, system_status(v)
    assert any(t == "Geofence: back inside" for t in v.statustexts), v.statustexts
    assert abs(v.pos()[1]) < 0.2 and abs(v.pos()[2] + 3.0) < 0.2  # same bearing and altitude
    # Leaving the hold is a mode command, with a target inside the fence.
    script.target = (2.0, 0.0, -3.0, 0.0)
    n = script.sent
    assert v.pump_until(lambda v: script.sent >= n + 3, timeout=5, every=script)
    ack = v.set_mode_px4(6)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, ack
    assert v.pump_until(lambda v: custom_mode(v) == OFFBOARD and abs(v.pos()[0] - 2.0) < 0.2, timeout=20, every=script)
    assert system_status(v) == mavlink.MAV_STATE_ACTIVE, system_status(v)
    v.close()
