"""Compatibility with pymavlink as PX4 users use it: an offboard script written for PX4 SITL
(tests/python/clients/px4_offboard.py, PX4 connection string style) flies a tiltswarm vehicle
unchanged, and pymavlink's own mavlogdump.py reads the vehicle's .tlog."""
import json
import math
import subprocess
import sys
from pathlib import Path

from conftest import missing_tool

HERE = Path(__file__).resolve().parent


def test_px4_offboard_script_flies_unchanged(sitl_factory):
    s = sitl_factory(instances=1)
    out = subprocess.run([sys.executable, str(HERE / "clients" / "px4_offboard.py"), f"udpin:0.0.0.0:{s.api_remote}"],
                         capture_output=True, text=True, timeout=90)
    assert out.returncode == 0, out.stdout + out.stderr
    lines = out.stdout.splitlines()
    assert "ARMED mode OFFBOARD" in lines, out.stdout
    wps = [tuple(map(float, line.split()[1:])) for line in lines if line.startswith("WAYPOINT")]
    assert len(wps) == 2
    assert math.dist(wps[0], (0.0, 0.0, -2.0)) < 0.2 and math.dist(wps[1], (2.0, 1.0, -2.5)) < 0.2, wps
    assert "LANDED mode LAND" in lines, out.stdout


def test_mavlogdump_reads_our_tlog(sitl_factory, tmp_path):
    from helpers import Vehicle

    s = sitl_factory(instances=1, extra=["--tlog", str(tmp_path)])
    v = Vehicle(s.api_remote)
    # One second of vehicle time: about 50 LOCAL_POSITION_NED at the default rate.
    assert v.pump_until(lambda v: v.sim_s >= 1.0 and {"LOCAL_POSITION_NED", "SYS_STATUS", "ATTITUDE"} <= v.types, timeout=10)
    v.close()
    assert s.interrupt() == 0
    logs = sorted(tmp_path.glob("*.tlog"))
    assert logs, list(tmp_path.iterdir())
    tool = Path(sys.executable).parent / "mavlogdump.py"
    if not tool.exists():
        missing_tool(f"mavlogdump.py not installed next to {sys.executable}")
    out = subprocess.run([sys.executable, str(tool), "--format", "json", "--types", "HEARTBEAT,LOCAL_POSITION_NED",
                          "--no-bad-data", str(logs[0])], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    recs = [json.loads(line) for line in out.stdout.splitlines() if line.startswith("{")]
    hbs = [r["data"] for r in recs if r["meta"]["type"] == "HEARTBEAT"]
    lps = [r["data"] for r in recs if r["meta"]["type"] == "LOCAL_POSITION_NED"]
    assert hbs and lps, out.stdout[:500]
    assert all(h["autopilot"] == 12 and h["type"] == 15 for h in hbs), hbs[0]
    # Timestamps are Unix seconds in order (8-byte big-endian microseconds per record).
    ts = [r["meta"]["timestamp"] for r in recs]
    assert ts == sorted(ts) and ts[0] > 1.6e9, ts[:3]
    assert len(lps) > 10
