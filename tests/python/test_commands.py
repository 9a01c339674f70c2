"""Command protocol: one ACK per command, resends idempotent; SET/GET_MESSAGE_INTERVAL with the
rate measured in sim time (time_boot_ms)."""
import math

from helpers import Vehicle, mavlink, takeoff


def test_resent_command_one_more_ack_no_double_action(sitl1):
    v = Vehicle(sitl1.api_remote)
    acks = []
    for _ in range(2):
        v.m.mav.command_long_send(1, 0, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    t_end = v.sim_s + 1.0
    assert v.pump_until(lambda v: v.sim_s > t_end, timeout=10,
                        every=lambda v: acks.append(v.last.pop("COMMAND_ACK")) if "COMMAND_ACK" in v.last else None)
    assert [a.result for a in acks] == [mavlink.MAV_RESULT_ACCEPTED] * 2
    assert v.pump_until(lambda v: v.armed(), timeout=3)
    assert sum(1 for t in v.statustexts if t == "Armed") == 1, v.statustexts
    # A resent takeoff mid-climb does not restart it: it still reaches LOITER at 2.5 m.
    for _ in range(2):
        ack = v.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    assert v.pump_until(lambda v: v.mode() == "LOITER", timeout=30)
    assert abs(v.pos()[2] + 2.5) < 0.15
    v.close()


def test_unknown_command_unsupported(sitl1):
    v = Vehicle(sitl1.api_remote)
    for cmd in (31999, mavlink.MAV_CMD_DO_SET_SERVO):
        ack = v.command(cmd)
        assert ack is not None and ack.result == mavlink.MAV_RESULT_UNSUPPORTED
    v.close()


def test_message_interval_10hz(sitl1):
    v = Vehicle(sitl1.api_remote)
    ack = v.set_interval(mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 10)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    ack = v.command(mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    mi = v.wait("MESSAGE_INTERVAL", timeout=3)
    assert mi is not None and mi.interval_us == 100000
    # Skip what was already in flight, then measure over 3 s of sim time.
    first = v.wait("LOCAL_POSITION_NED", timeout=3)
    t_start = first.time_boot_ms + 200
    stamps = []
    def collect(v):
        p = v.last.pop("LOCAL_POSITION_NED", None)
        if p is not None and p.time_boot_ms >= t_start:
            stamps.append(p.time_boot_ms)
    assert v.pump_until(lambda v: stamps and stamps[-1] - stamps[0] >= 3000, timeout=15, every=collect)
    rate = (len(stamps) - 1) / ((stamps[-1] - stamps[0]) / 1000.0)
    assert 9.0 <= rate <= 11.0, rate
    # Unknown message id: refused; -1 disables.
    ack = v.set_interval(9999, 10)
    assert ack.result in (mavlink.MAV_RESULT_DENIED, mavlink.MAV_RESULT_FAILED)
    v.close()
