"""pymavlink helpers used like a user's script against PX4 SITL: every wait loops with a timeout."""
import math
import time

from pymavlink import mavutil

mavlink = mavutil.mavlink


class Vehicle:
    """A pymavlink connection to one vehicle's link, tracking sim time from telemetry."""

    def __init__(self, port, sysid=1, wall_timeout=30.0):
        self.m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=245, source_component=190)
        self.sysid = sysid
        self.sim_ms = 0
        self.last = {}
        self.types = set()
        self.bad = 0
        self.statustexts = []
        hb = self.wait("HEARTBEAT", timeout=wall_timeout)
        assert hb is not None, "no HEARTBEAT"
        self.m.target_system = sysid
        self.m.target_component = 1

    def recv(self, timeout=0.05):
        msg = self.m.recv_match(blocking=True, timeout=timeout)
        if msg is None:
            return None
        t = msg.get_type()
        if t == "BAD_DATA":
            self.bad += 1
            return None
        if msg.get_srcSystem() != self.sysid:
            return msg
        self.types.add(t)
        self.last[t] = msg
        tb = getattr(msg, "time_boot_ms", None)
        if tb is not None:
            self.sim_ms = max(self.sim_ms, tb)
        if t == "STATUSTEXT":
            self.statustexts.append(msg.text)
        return msg

    @property
    def sim_s(self):
        return self.sim_ms / 1000.0

    def wait(self, type_, cond=None, timeout=10.0):
        """First message of `type_` (from this vehicle) satisfying cond, or None after timeout (wall s)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            msg = self.recv(timeout=0.05)
            if msg is None or msg.get_srcSystem() != self.sysid:
                continue
            if msg.get_type() == type_ and (cond is None or cond(msg)):
                return msg
        return None

    def pump_until(self, cond, timeout=30.0, every=None):
        """Receive until cond(self) holds; `every(self)` runs after each message. Returns bool."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if cond(self):
                return True
            self.recv(timeout=0.02)
            if every is not None:
                every(self)
        return cond(self)

    def command(self, cmd, *params, timeout=3.0, tries=3):
        """COMMAND_LONG (unused params 0, like pymavlink users); returns the COMMAND_ACK.

        Resent on timeout like MAVSDK (handlers are idempotent), so a datagram lost while the
        test process is busy does not fail a test.
        """
        p = list(params) + [0.0] * (7 - len(params))
        for _ in range(tries):
            self.m.mav.command_long_send(self.sysid, 1, cmd, 0, *p)
            ack = self.wait("COMMAND_ACK", cond=lambda a: a.command == cmd, timeout=timeout / tries)
            if ack is not None:
                return ack
        return None

    def heartbeat(self):
        return self.last.get("HEARTBEAT")

    def mode(self):
        hb = self.heartbeat()
        return mavutil.mode_string_v10(hb) if hb is not None else None

    def armed(self):
        hb = self.heartbeat()
        return hb is not None and bool(hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    def pos(self):
        p = self.last.get("LOCAL_POSITION_NED")
        return (p.x, p.y, p.z) if p is not None else None

    def set_mode_px4(self, main, sub=0):
        return self.command(mavlink.MAV_CMD_DO_SET_MODE, 1, main, sub)

    def arm(self):
        return self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)

    def send_position(self, x, y, z, yaw):
        # 2552: position + yaw (ignore velocity, acceleration, yaw rate), as MAVSDK set_position_ned.
        self.m.mav.set_position_target_local_ned_send(
            self.sim_ms, self.sysid, 1, mavlink.MAV_FRAME_LOCAL_NED, 2552, x, y, z, 0, 0, 0, 0, 0, 0, yaw, 0
        )

    def send_attitude(self, roll, pitch, yaw):
        q = euler_to_quat(roll, pitch, yaw)
        # 7: ignore body rates.
        self.m.mav.set_attitude_target_send(self.sim_ms, self.sysid, 1, 7, q, 0, 0, 0, 0.5)

    def set_interval(self, msg_id, hz):
        us = -1 if hz < 0 else (0 if hz == 0 else int(1e6 / hz))
        return self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, us)

    def close(self):
        self.m.close()


def euler_to_quat(r, p, y):
    cr, sr = math.cos(r / 2), math.sin(r / 2)
    cp, sp = math.cos(p / 2), math.sin(p / 2)
    cy, sy = math.cos(y / 2), math.sin(y / 2)
    return [
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ]


def takeoff(v, alt=None, timeout=30.0):
    """Arm and NAV_TAKEOFF (p7 NaN = MIS_TAKEOFF_ALT); waits until hovering in LOITER."""
    ack = v.arm()
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, ack
    ack = v.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, math.nan if alt is None else alt)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, ack
    assert v.pump_until(lambda v: v.mode() == "LOITER", timeout=timeout), v.mode()
