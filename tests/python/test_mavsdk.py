"""Compatibility with MAVSDK (PyPI `mavsdk` 4.x, the native binding): the flight in
tests/python/clients/mavsdk_flight.py (connect on the API port, health_all_ok, arm, takeoff,
offboard position setpoint, land, auto-disarm) runs against a tiltswarm vehicle, and where MAVSDK
says the vehicle is matches the target and what the vehicle itself reports on its GCS link."""
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import missing_tool
from helpers import Vehicle

HERE = Path(__file__).resolve().parent


def test_mavsdk_health_arm_takeoff_offboard_land(sitl_factory):
    try:
        import mavsdk  # noqa: F401  (loads the bundled native libcmavsdk)
    except Exception as e:  # ImportError, or OSError from the native library
        missing_tool(f"mavsdk (PyPI, native binding) cannot be imported here: {e!r}")
    s = sitl_factory(instances=1)
    out = subprocess.run([sys.executable, str(HERE / "clients" / "mavsdk_flight.py"), f"udpin://0.0.0.0:{s.api_remote}"],
                         capture_output=True, text=True, timeout=100)
    res = {}
    for line in out.stdout.splitlines():
        key, _, val = line.partition(" ")
        if key.isupper() and val:
            res[key] = json.loads(val)
    assert out.returncode == 0, out.stdout + out.stderr
    assert res["SYSID"] == 1
    assert all(res["HEALTH"].values()) and len(res["HEALTH"]) >= 7, res["HEALTH"]
    assert res["TAKEOFF_ALT"] == pytest.approx(2.5)
    # NAV_TAKEOFF without altitude climbs to MIS_TAKEOFF_ALT above home.
    assert math.dist(res["TAKEOFF_POS"], (0.0, 0.0, -2.5)) < 0.1, res["TAKEOFF_POS"]
    assert res["MODE"] == "OFFBOARD"
    assert math.dist(res["OFFBOARD_POS"], (3.0, -2.0, -4.0)) < 0.1, res["OFFBOARD_POS"]
    landed = res["LANDED_POS"]
    assert math.dist(landed[:2], (3.0, -2.0)) < 0.3 and abs(landed[2]) < 0.05, landed
    # The vehicle's own report (pymavlink on the GCS link) agrees with MAVSDK's position.
    v = Vehicle(s.gcs_port)
    try:
        assert v.pump_until(lambda v: v.pos() is not None, timeout=5)
        assert math.dist(v.pos(), landed) < 0.05, (v.pos(), landed)
        assert not v.armed()
    finally:
        v.close()
