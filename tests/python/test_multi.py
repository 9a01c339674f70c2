"""Three vehicles in one process, each on its own API link (14540+i scheme), taken off and flown
in OFFBOARD at the same time to different targets."""
import math
import time

from helpers import Vehicle, mavlink


def test_three_vehicles_offboard_together(sitl_factory):
    s = sitl_factory(instances=3, speedup=2.0)
    vs = [Vehicle(s.api_remote + i, sysid=i + 1) for i in range(3)]
    targets = [None] * 3
    next_send = [0.0] * 3
    acks = {}

    def pump_all(cond, timeout):
        """Round-robin receive on every link (no backlog builds up), streaming setpoints once
        targets are set; True once cond() holds."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if cond():
                return True
            for i, v in enumerate(vs):
                msg = v.recv(timeout=0.001)
                if msg is not None and msg.get_type() == "COMMAND_ACK" and msg.get_srcSystem() == v.sysid:
                    acks[(i, msg.command)] = msg.result
                if targets[i] is not None and v.sim_s >= next_send[i]:
                    v.send_position(*targets[i], 0.0)
                    next_send[i] = v.sim_s + 0.05
        return cond()

    assert pump_all(lambda: all(v.pos() is not None for v in vs), timeout=10)
    homes = [v.pos() for v in vs]
    assert len({(round(h[0]), round(h[1])) for h in homes}) == 3, homes

    def send_all(cmd, *p):
        for v in vs:
            v.m.mav.command_long_send(v.sysid, 1, cmd, 0, *(list(p) + [0.0] * (7 - len(p))))

    def acked(cmd):
        return all(acks.get((i, cmd)) == mavlink.MAV_RESULT_ACCEPTED for i in range(3))

    send_all(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert pump_all(lambda: acked(mavlink.MAV_CMD_COMPONENT_ARM_DISARM), timeout=5), acks
    send_all(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)
    assert pump_all(lambda: acked(mavlink.MAV_CMD_NAV_TAKEOFF), timeout=5), acks
    assert pump_all(lambda: all(v.mode() == "LOITER" for v in vs), timeout=30)
    for i, h in enumerate(homes):
        targets[i] = (h[0] + 1.0, h[1] - 1.0, -2.0 - i * 0.5)
    t0 = [v.sim_s for v in vs]
    assert pump_all(lambda: all(v.sim_s > t + 0.2 for v, t in zip(vs, t0)), timeout=5)
    send_all(mavlink.MAV_CMD_DO_SET_MODE, 1, 6, 0)
    assert pump_all(lambda: acked(mavlink.MAV_CMD_DO_SET_MODE), timeout=5), acks

    def all_there():
        return all(v.mode() == "OFFBOARD" and math.dist(v.pos(), targets[i]) < 0.05 for i, v in enumerate(vs))

    assert pump_all(all_there, timeout=60), [(v.mode(), v.pos()) for v in vs]
    for v in vs:
        v.close()
