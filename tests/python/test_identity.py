"""A 3-vehicle process seen on the GCS port like QGC/MAVProxy see PX4 SITL: distinct sysids,
PX4 tricopter identity, mode names via mavutil, valid frames; the request/reply services."""
import time

from pymavlink import mavutil

from helpers import Vehicle, mavlink


def test_gcs_port_sees_every_vehicle(sitl_factory):
    s = sitl_factory(instances=3)
    assert [s.ready[i]["sysid"] for i in range(3)] == ["1", "2", "3"]
    m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{s.gcs_port}", source_system=255)
    seen = {}
    bad = 0
    deadline = time.monotonic() + 15
    while len(seen) < 3 and time.monotonic() < deadline:
        msg = m.recv_match(blocking=True, timeout=0.2)
        if msg is None:
            continue
        if msg.get_type() == "BAD_DATA":
            bad += 1
        elif msg.get_type() == "HEARTBEAT":
            seen[msg.get_srcSystem()] = msg
    assert sorted(seen) == [1, 2, 3]
    for sysid, hb in seen.items():
        assert hb.type == mavlink.MAV_TYPE_TRICOPTER
        assert hb.autopilot == mavlink.MAV_AUTOPILOT_PX4
        assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        assert hb.system_status == mavlink.MAV_STATE_STANDBY
        assert mavutil.mode_string_v10(hb) == "POSCTL"
        assert hb.get_srcComponent() == 1
    assert m.mavlink20()
    assert bad == 0
    # A command addressed to sysid 2 on the shared GCS port is answered by vehicle 2 only.
    m.mav.command_long_send(2, 0, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
    acks = {}
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline and not acks:
        msg = m.recv_match(type=["COMMAND_ACK"], blocking=True, timeout=0.2)
        if msg is not None:
            acks[msg.get_srcSystem()] = msg
    assert list(acks) == [2], acks
    assert acks[2].result == mavlink.MAV_RESULT_ACCEPTED and acks[2].target_system == 255
    m.close()


def test_services(sitl1):
    v = Vehicle(sitl1.api_remote)
    # SYS_STATUS health bits MAVSDK and QGC look at.
    st = v.wait("SYS_STATUS", timeout=5)
    need = 1 | 2 | 4 | 32 | 0x10000000
    assert st.onboard_control_sensors_present & need == need
    assert st.onboard_control_sensors_health & need == need
    # REQUEST_MESSAGE AUTOPILOT_VERSION and HOME_POSITION, then the legacy capabilities request.
    ack = v.command(mavlink.MAV_CMD_REQUEST_MESSAGE, 148)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    ver = v.wait("AUTOPILOT_VERSION", timeout=3)
    assert ver is not None and ver.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    ack = v.command(mavlink.MAV_CMD_REQUEST_MESSAGE, 242)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    assert v.wait("HOME_POSITION", timeout=3) is not None
    ack = v.command(mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    assert v.wait("AUTOPILOT_VERSION", timeout=3) is not None
    ack = v.command(mavlink.MAV_CMD_REQUEST_MESSAGE, 9999)
    assert ack.result == mavlink.MAV_RESULT_DENIED
    # Mission: count 0 on request.
    v.m.mav.mission_request_list_send(1, 1, mavlink.MAV_MISSION_TYPE_MISSION)
    mc = v.wait("MISSION_COUNT", timeout=3)
    assert mc is not None and mc.count == 0
    # PING request (target 0/0) is answered to us with the same seq.
    v.m.mav.ping_send(123456, 77, 0, 0)
    ping = v.wait("PING", cond=lambda p: p.seq == 77, timeout=3)
    assert ping is not None and ping.time_usec == 123456 and ping.target_system == 245
    v.m.mav.timesync_send(0, 42)
    ts = v.wait("TIMESYNC", cond=lambda t: t.ts1 == 42, timeout=3)
    assert ts is not None and ts.tc1 > 0
    # Unknown command: UNSUPPORTED.
    ack = v.command(31999)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_UNSUPPORTED
    # The telemetry set of DESIGN.md §2 arrives.
    want = {
        "HEARTBEAT", "SYS_STATUS", "EXTENDED_SYS_STATE", "ATTITUDE", "ATTITUDE_QUATERNION",
        "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "GPS_RAW_INT", "VFR_HUD", "HOME_POSITION",
        "BATTERY_STATUS", "ACTUATOR_OUTPUT_STATUS", "SERVO_OUTPUT_RAW", "POSITION_TARGET_LOCAL_NED",
        "ATTITUDE_TARGET",
    }
    assert v.pump_until(lambda v: want <= v.types, timeout=10), want - v.types
    assert v.bad == 0
    v.close()
