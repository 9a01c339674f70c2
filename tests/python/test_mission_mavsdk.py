"""MAVSDK's mission plugin (PyPI `mavsdk` 4.x, the native binding) against a tiltswarm vehicle:
tests/python/clients/mavsdk_mission.py uploads a plan (takeoff, two waypoints, a speed change,
Return after the mission), downloads it back, arms, starts it and follows mission_progress; the
progress runs to the end, is_mission_finished says so, and the vehicle is back home, disarmed."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import missing_tool
from helpers import Vehicle, mavlink

HERE = Path(__file__).resolve().parent


def test_mavsdk_mission_upload_fly_progress_to_the_end(sitl_factory):
    try:
        import mavsdk  # noqa: F401  (loads the bundled native libcmavsdk)
    except Exception as e:  # ImportError, or OSError from the native library
        missing_tool(f"mavsdk (PyPI, native binding) cannot be imported here: {e!r}")
    s = sitl_factory(instances=1, speedup=2.0)
    v = Vehicle(s.gcs_port)
    try:
        v.m.mav.command_long_send(v.sysid, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 242, 0, 0, 0, 0, 0, 0)
        h = v.wait("HOME_POSITION", timeout=5)
        assert h is not None
        v.close()  # reopened below: no backlog of telemetry while MAVSDK flies
        out = subprocess.run([sys.executable, str(HERE / "clients" / "mavsdk_mission.py"), f"udpin://0.0.0.0:{s.api_remote}",
                              str(h.latitude * 1e-7), str(h.longitude * 1e-7)], capture_output=True, text=True, timeout=200)
        res = {}
        for line in out.stdout.splitlines():
            key, _, val = line.partition(" ")
            if key.isupper() and val:
                res[key] = json.loads(val)
        assert out.returncode == 0, out.stdout + out.stderr
        assert res["UPLOADED"] == 3
        down = res["DOWNLOADED"]
        assert len(down) == 3 and down[1][2] == pytest.approx(4.0), down
        prog = res["PROGRESS"]
        total = prog[-1][1]
        assert total == 3, prog
        currents = [c for c, _ in prog]
        assert currents == sorted(currents) and currents[-1] == total, prog
        assert res["FINISHED"] is True and res["ARMED"] is False
        p = res["FINAL_POS"]
        assert (p[0] ** 2 + p[1] ** 2) ** 0.5 < 0.5 and abs(p[2]) < 0.1, p
        # The vehicle saw the whole plan: NAV_TAKEOFF, DO_CHANGE_SPEED, waypoints, Return.
        v = Vehicle(s.gcs_port)
        v.m.mav.mission_request_list_send(v.sysid, 1, 0)
        c = v.wait("MISSION_COUNT", timeout=3)
        assert c is not None and c.count >= 5, c
    finally:
        v.close()
