"""`sitl --lockstep` as a pymavlink script sees it (docs/lockstep.md): GCS heartbeats (on the GCS
and the API link), a GCS's SYSTEM_TIME and a second sender's SYSTEM_TIME never advance the clock,
while commands and parameters are still answered at once; the clock master's SYSTEM_TIME grant
is answered by LOCAL_POSITION_NED + ATTITUDE stamped with the granted instant, a repeated or
older grant is answered again without moving the clock."""
import time

from pymavlink import mavutil

mavlink = mavutil.mavlink

LOCAL_POSITION_NED = mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED


def conn(addr, sysid, compid):
    return mavutil.mavlink_connection(addr, source_system=sysid, source_component=compid, dialect="common")


def recv_until(m, pred, timeout):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        msg = m.recv_match(blocking=True, timeout=0.05)
        if msg is not None and msg.get_srcSystem() == 1 and pred(msg):
            return msg
    return None


def request_position_ms(gcs):
    """REQUEST_MESSAGE(LOCAL_POSITION_NED) on the GCS link: the vehicle's current time_boot_ms."""
    gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, LOCAL_POSITION_NED, 0, 0, 0, 0, 0, 0)
    ack = recv_until(gcs, lambda m: m.get_type() == "COMMAND_ACK" and m.command == mavlink.MAV_CMD_REQUEST_MESSAGE, 3)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
    p = recv_until(gcs, lambda m: m.get_type() == "LOCAL_POSITION_NED", 3)
    assert p is not None, "no LOCAL_POSITION_NED answer"
    return p.time_boot_ms


def grant(master, ms):
    """SYSTEM_TIME(time_boot_ms = ms) from the master. Returns the latest stamp of
    LOCAL_POSITION_NED and ATTITUDE once both answered (the streams due on the way come first),
    after 0.3 s more of listening (nothing must come past the grant)."""
    master.mav.system_time_send(0, ms)
    got = {}
    deadline = time.monotonic() + 5
    done = None
    while time.monotonic() < (done or deadline):
        m = recv_until(master, lambda m: m.get_type() in ("LOCAL_POSITION_NED", "ATTITUDE"), 0.05)
        if m is not None:
            got[m.get_type()] = max(got.get(m.get_type(), 0), m.time_boot_ms)
            if done is None and len(got) == 2 and min(got.values()) >= ms:
                done = time.monotonic() + 0.3
    return got


def test_gcs_traffic_never_advances_the_lockstep_clock_the_master_grant_does(sitl_factory):
    s = sitl_factory(instances=1, extra=("--lockstep",))
    # The clock master listens where the vehicle sends its API link (PX4 style); the held
    # vehicle heart-beats at 1 Hz wall, so the master learns its address.
    master = conn(f"udpin:127.0.0.1:{s.api_remote}", 250, 191)
    gcs = conn(f"udpout:127.0.0.1:{s.gcs_bind}", 255, 190)
    api_gcs = conn(f"udpout:127.0.0.1:{s.api_bind}", 254, 190)  # e.g. MAVProxy on the API link
    assert recv_until(master, lambda m: m.get_type() == "HEARTBEAT", 5) is not None

    # A GCS heartbeat stream on both links for 1.5 s wall, plus a GCS's SYSTEM_TIME on the GCS
    # link (QGC sends one on connect): no clock.
    t_end = time.monotonic() + 1.5
    while time.monotonic() < t_end:
        for c in (gcs, api_gcs):
            c.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE)
        gcs.mav.system_time_send(int(time.time() * 1e6), 5000)
        recv_until(gcs, lambda m: False, 0.05)
    assert request_position_ms(gcs) == 0

    # Parameters are served while held.
    gcs.mav.param_request_read_send(1, 1, b"COM_OF_LOSS_T", -1)
    pv = recv_until(gcs, lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == "COM_OF_LOSS_T", 3)
    assert pv is not None and abs(pv.param_value - 1.0) < 1e-6

    # The master's grant: stepped to 100 ms and answered with both stamps at 100.
    assert grant(master, 100) == {"LOCAL_POSITION_NED": 100, "ATTITUDE": 100}
    assert request_position_ms(gcs) == 100

    # Another sender's SYSTEM_TIME on the API link is not a grant (one master per vehicle).
    api_gcs.mav.system_time_send(0, 1000)
    gcs.mav.param_request_read_send(1, 1, b"COM_OF_LOSS_T", -1)  # something answered after it
    assert recv_until(gcs, lambda m: m.get_type() == "PARAM_VALUE", 3) is not None
    assert request_position_ms(gcs) == 100

    # A repeated grant (the master lost the answer) and an older one: answered, clock unmoved.
    assert grant(master, 100) == {"LOCAL_POSITION_NED": 100, "ATTITUDE": 100}
    assert grant(master, 60) == {"LOCAL_POSITION_NED": 100, "ATTITUDE": 100}
    assert grant(master, 160) == {"LOCAL_POSITION_NED": 160, "ATTITUDE": 160}
    for c in (master, gcs, api_gcs):
        c.close()
