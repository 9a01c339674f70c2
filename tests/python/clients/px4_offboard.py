#!/usr/bin/env python3
"""A plain pymavlink offboard script of the kind written for PX4 SITL (not for tiltswarm): wait
for the vehicle, stream position setpoints, switch to OFFBOARD, arm, fly two waypoints, land.
The only argument is the connection string (PX4 SITL: udpin:0.0.0.0:14540). Prints one
`WAYPOINT x y z` line per reached waypoint and `LANDED` at the end; exit 0 on success."""
import sys
import time

from pymavlink import mavutil

url = sys.argv[1] if len(sys.argv) > 1 else "udpin:0.0.0.0:14540"
master = mavutil.mavlink_connection(url)
if master.wait_heartbeat(timeout=15) is None:
    sys.exit("no heartbeat")
print(f"HEARTBEAT from system {master.target_system} component {master.target_component}", flush=True)

MASK_POSITION = 0b0000_1111_1111_1000  # position only (2552 with yaw: 0b100111111000)
boot = time.monotonic()
pos = None


def send_setpoint(x, y, z):
    master.mav.set_position_target_local_ned_send(
        int((time.monotonic() - boot) * 1000), master.target_system, master.target_component,
        mavutil.mavlink.MAV_FRAME_LOCAL_NED, 0b100111111000, x, y, z, 0, 0, 0, 0, 0, 0, 0, 0)


def fly_to(x, y, z, tol=0.2, timeout=30):
    global pos
    deadline = time.monotonic() + timeout
    last_sp = 0
    while time.monotonic() < deadline:
        if time.monotonic() - last_sp > 0.05:   # 20 Hz proof of life, as PX4 wants
            send_setpoint(x, y, z)
            last_sp = time.monotonic()
        m = master.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=0.05)
        if m is not None:
            pos = (m.x, m.y, m.z)
            if ((m.x - x) ** 2 + (m.y - y) ** 2 + (m.z - z) ** 2) ** 0.5 < tol and abs(m.vz) < 0.2:
                return True
    return False


# PX4 accepts OFFBOARD only with a live setpoint stream.
for _ in range(10):
    send_setpoint(0, 0, -2)
    time.sleep(0.05)
master.set_mode("OFFBOARD")
ack = master.recv_match(type="COMMAND_ACK", blocking=True, timeout=3)
print(f"MODE ack {ack.command if ack else None} {ack.result if ack else None}", flush=True)
master.arducopter_arm()
t0 = time.monotonic()
while not master.motors_armed() and time.monotonic() - t0 < 5:
    send_setpoint(0, 0, -2)
    master.recv_match(type="HEARTBEAT", blocking=True, timeout=0.1)
if not master.motors_armed():
    sys.exit("not armed")
print(f"ARMED mode {master.flightmode}", flush=True)

for wp in [(0.0, 0.0, -2.0), (2.0, 1.0, -2.5)]:
    if not fly_to(*wp):
        sys.exit(f"waypoint {wp} not reached, at {pos}")
    print("WAYPOINT %.3f %.3f %.3f" % pos, flush=True)

master.set_mode("LAND")
t0 = time.monotonic()
while time.monotonic() - t0 < 30:
    m = master.recv_match(type=["EXTENDED_SYS_STATE", "LOCAL_POSITION_NED"], blocking=True, timeout=0.5)
    if m is not None and m.get_type() == "EXTENDED_SYS_STATE" and m.landed_state == mavutil.mavlink.MAV_LANDED_STATE_ON_GROUND:
        print(f"LANDED mode {master.flightmode}", flush=True)
        sys.exit(0)
sys.exit("did not land")
