"""The .tlog of a flight is readable by pymavlink and holds every message type the vehicle sent."""
from pymavlink import mavutil

from helpers import Vehicle, mavlink, takeoff


def test_tlog_roundtrip(sitl_factory, tmp_path):
    s = sitl_factory(instances=1, speedup=2.0, extra=["--tlog", str(tmp_path)])
    v = Vehicle(s.api_remote)
    takeoff(v, timeout=30)
    ack = v.command(mavlink.MAV_CMD_REQUEST_MESSAGE, 148)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    assert v.wait("AUTOPILOT_VERSION", timeout=3) is not None
    live = set(v.types)
    v.close()
    assert s.interrupt() == 0
    path = tmp_path / "vehicle-0.tlog"
    assert path.stat().st_size > 0
    log = mavutil.mavlink_connection(str(path))
    types = set()
    n = 0
    bad = 0
    while True:
        m = log.recv_match()
        if m is None:
            break
        if m.get_type() == "BAD_DATA":
            bad += 1
            continue
        if m.get_srcSystem() == 1:
            types.add(m.get_type())
        n += 1
    assert bad == 0
    assert n > 100
    assert live <= types, live - types
    assert "COMMAND_ACK" in types and "STATUSTEXT" in types
