#!/usr/bin/env python3
"""A MAVSDK (PyPI `mavsdk` 4.x, native binding, sync API) flight as in MAVSDK's examples:
connect, wait for health, arm, takeoff, offboard position setpoints, land. Each step prints one
`KEY value` line the test reads; exit 0 on success. Argument: the connection URL
(PX4 SITL: udpin://0.0.0.0:14540)."""
import json
import math
import sys
import time

from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.action import Action
from mavsdk.plugins.offboard import Offboard, PositionNedYaw
from mavsdk.plugins.telemetry import FlightMode, Telemetry

url = sys.argv[1] if len(sys.argv) > 1 else "udpin://0.0.0.0:14540"


def say(key, value):
    print(key, json.dumps(value), flush=True)


def wait(cond, timeout, what):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return
        time.sleep(0.05)
    sys.exit(f"timeout waiting for {what}")


def ned(t):
    p = t.position_velocity_ned().position
    return [p.north_m, p.east_m, p.down_m]


mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
say("VERSION", mavsdk.version())
say("CONNECTION", str(mavsdk.add_any_connection(url)))
system = mavsdk.first_autopilot(15.0)
if system is None:
    sys.exit("no autopilot found")
say("SYSID", system.get_system_id())
action, offboard, telemetry = Action(system), Offboard(system), Telemetry(system)

wait(lambda: telemetry.health_all_ok(), 15, "health_all_ok")
h = telemetry.health()
say("HEALTH", {k: getattr(h, k) for k in dir(h) if k.startswith("is_")})
say("TAKEOFF_ALT", action.get_takeoff_altitude())

action.arm()
wait(lambda: telemetry.armed(), 5, "armed")
say("ARMED", True)
action.takeoff()
wait(lambda: telemetry.in_air() and -ned(telemetry)[2] > 2.0, 30, "takeoff")
wait(lambda: telemetry.flight_mode() == FlightMode.HOLD, 30, "hold after takeoff")
say("TAKEOFF_POS", ned(telemetry))

target = [3.0, -2.0, -4.0]
offboard.set_position_ned(PositionNedYaw(target[0], target[1], target[2], 0.0))
offboard.start()
wait(lambda: telemetry.flight_mode() == FlightMode.OFFBOARD, 5, "offboard mode")
say("MODE", telemetry.flight_mode().name)
wait(lambda: math.dist(ned(telemetry), target) < 0.1, 30, f"reaching {target}")
say("OFFBOARD_POS", ned(telemetry))
offboard.stop()

action.land()
wait(lambda: not telemetry.in_air(), 40, "landing")
say("LANDED_POS", ned(telemetry))
wait(lambda: not telemetry.armed(), 15, "auto-disarm")
say("DONE", True)
