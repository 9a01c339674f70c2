#!/usr/bin/env python3
"""A MAVSDK (PyPI `mavsdk` 4.x, native binding, sync API) mission as in MAVSDK's mission
example: connect, wait for health, upload a plan with the mission plugin (takeoff item, two
waypoints, a speed, Return after the mission), download it back, arm, start, follow
mission_progress to the end, wait for the disarm. Each step prints one `KEY value` line the test
reads; exit 0 on success. Arguments: the connection URL, then home latitude and longitude."""
import json
import math
import sys
import time

from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.action import Action
from mavsdk.plugins.mission import Mission, MissionItem, MissionPlan
from mavsdk.plugins.telemetry import Telemetry

url = sys.argv[1]
lat0, lon0 = float(sys.argv[2]), float(sys.argv[3])
R = 6378137.0


def say(key, value):
    print(key, json.dumps(value), flush=True)


def wait(cond, timeout, what):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return
        time.sleep(0.05)
    sys.exit(f"timeout waiting for {what}")


def at(n, e):
    return lat0 + math.degrees(n / R), lon0 + math.degrees(e / (R * math.cos(math.radians(lat0))))


def item(n, e, alt, action=MissionItem.VehicleAction.NONE, speed=None):
    lat, lon = at(n, e)
    return MissionItem(latitude_deg=lat, longitude_deg=lon, relative_altitude_m=alt, speed_m_s=speed,
                       is_fly_through=False, acceptance_radius_m=1.0, vehicle_action=action)


mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
say("CONNECTION", str(mavsdk.add_any_connection(url)))
system = mavsdk.first_autopilot(15.0)
if system is None:
    sys.exit("no autopilot found")
action, mission, telemetry = Action(system), Mission(system), Telemetry(system)
wait(lambda: telemetry.health_all_ok(), 15, "health_all_ok")
action.set_return_to_launch_altitude(5.0)

plan = MissionPlan([
    item(0.0, 0.0, 4.0, action=MissionItem.VehicleAction.TAKEOFF),
    item(6.0, 0.0, 4.0, speed=3.0),
    item(6.0, 6.0, 4.0),
])
mission.set_return_to_launch_after_mission(True)
mission.upload_mission(plan)
say("UPLOADED", len(plan.mission_items))
back = mission.download_mission()
say("DOWNLOADED", [[round(i.latitude_deg, 7), round(i.longitude_deg, 7), round(i.relative_altitude_m, 2)] for i in back.mission_items])

action.arm()
wait(lambda: telemetry.armed(), 5, "armed")
mission.start_mission()
seen = []
deadline = time.monotonic() + 150
while time.monotonic() < deadline:
    p = mission.mission_progress()
    if not seen or seen[-1] != [p.current, p.total]:
        seen.append([p.current, p.total])
    if mission.is_mission_finished() and not telemetry.armed():
        break
    time.sleep(0.05)
say("PROGRESS", seen)
say("FINISHED", mission.is_mission_finished())
say("ARMED", telemetry.armed())
pv = telemetry.position_velocity_ned().position
say("FINAL_POS", [pv.north_m, pv.east_m, pv.down_m])
