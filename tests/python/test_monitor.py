"""`offboard monitor` against a real 6-vehicle sitl: three vehicles take off (pymavlink on their
API ports), three stay on the ground; the monitor listens on the fleet's GCS port and must show
all six sysids with the modes and positions the vehicles report themselves. Plain mode
(`--once`) needs nothing; the TUI is read back through tmux capture-pane."""
import math
import os
import shutil
import subprocess
import time
from pathlib import Path

import pytest

from conftest import REPO, Sitl, missing_tool, sitl_binary
from helpers import Vehicle, mavlink

N = 6
FLYING = (0, 2, 4)


def offboard_binary():
    """`offboard` beside the `sitl` the fixtures use (same $TILTSWARM_BIN_DIR rules)."""
    env = os.environ.get("TILTSWARM_OFFBOARD")
    cands = [Path(env)] if env else [sitl_binary().parent / "offboard", REPO / "target" / "release" / "offboard",
                                     REPO / "target" / "debug" / "offboard"]
    for p in cands:
        if p.is_file() and os.access(p, os.X_OK):
            return p
    pytest.fail(f"offboard binary not found in {', '.join(map(str, cands))}: run `cargo build --release` first")


@pytest.fixture(scope="module")
def fleet():
    """Six vehicles; 0, 2, 4 armed and hovering in LOITER after NAV_TAKEOFF."""
    s = Sitl(instances=N)
    vs = []
    try:
        vs = [Vehicle(s.api_remote + i, sysid=i + 1) for i in range(N)]
        for i in FLYING:
            ack = vs[i].arm()
            assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, ack
            ack = vs[i].command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)
            assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, ack
        for i in FLYING:
            # Hovering: in LOITER and no longer climbing, so positions compare across processes.
            assert vs[i].pump_until(
                lambda v: v.mode() == "LOITER" and v.last.get("LOCAL_POSITION_NED") is not None
                and abs(v.last["LOCAL_POSITION_NED"].vz) < 0.05,
                timeout=40,
            ), (i, vs[i].mode())
        yield s, vs
    finally:
        for v in vs:
            v.close()
        s.stop()


def refresh(vs):
    """Fresh HEARTBEAT and LOCAL_POSITION_NED from every vehicle."""
    for v in vs:
        v.last.pop("LOCAL_POSITION_NED", None)
        assert v.pump_until(lambda v: "LOCAL_POSITION_NED" in v.last, timeout=5)


def expected(vs):
    return {v.sysid: (v.mode(), v.armed(), v.pos()) for v in vs}


def check_rows(rows, vs, tol=0.15):
    """rows: sysid -> (mode, armed_text, x, y, z) parsed from the monitor's table."""
    exp = expected(vs)
    assert sorted(rows) == sorted(exp), (rows, exp)
    for sysid, (mode, armed, pos) in exp.items():
        m, a, x, y, z = rows[sysid]
        assert m == mode, (sysid, m, mode)
        assert a == ("ARMED" if armed else "disarm"), (sysid, a, armed)
        assert math.dist((x, y, z), pos) < tol, (sysid, (x, y, z), pos)


def parse_table(lines):
    """Rows of the monitor table: LINK SYS MODE ARM LAND X Y Z ... (TUI lines have │ borders)."""
    rows = {}
    for line in lines:
        f = line.replace("│", " ").split()
        if len(f) < 8 or not f[0].isdigit() or not f[1].isdigit():
            continue
        try:
            rows[int(f[1])] = (f[2], f[3], float(f[5]), float(f[6]), float(f[7]))
        except ValueError:
            continue
    return rows


def test_plain_once_shows_every_vehicle(fleet):
    s, vs = fleet
    out = subprocess.run(
        [str(offboard_binary()), "monitor", "--listen", f"udpin:127.0.0.1:{s.gcs_port}", "--once", "2", "--sort", "sysid"],
        capture_output=True, text=True, timeout=30,
    )
    assert out.returncode == 0, out.stderr
    refresh(vs)
    lines = out.stdout.splitlines()
    assert lines[0].startswith("LINK"), out.stdout
    rows = parse_table(lines)
    check_rows(rows, vs)
    # Sorted by sysid, and each vehicle on its own GCS source port 18570+i-style.
    sysids = [int(line.split()[1]) for line in lines[1:1 + N]]
    ports = [int(line.split()[0]) for line in lines[1:1 + N]]
    assert sysids == list(range(1, N + 1))
    assert ports == [s.gcs_bind + i for i in range(N)]
    fl = lines[-1]
    assert fl.startswith(f"fleet: {N} vehicles (0 stale), {len(FLYING)} armed"), fl
    assert f"LOITER={len(FLYING)}" in fl and f"POSCTL={N - len(FLYING)}" in fl, fl


def test_plain_once_with_nothing_heard_exits_1():
    from conftest import free_port_block

    port = free_port_block(1)
    out = subprocess.run([str(offboard_binary()), "monitor", "--listen", f"udpin:127.0.0.1:{port}", "--once", "0.3"],
                         capture_output=True, text=True, timeout=20)
    assert out.returncode == 1
    assert "no vehicle heard" in out.stderr
    bad = subprocess.run([str(offboard_binary()), "monitor", "--listen", "udpin:nowhere"], capture_output=True, text=True, timeout=20)
    assert bad.returncode == 2 and "--listen" in bad.stderr, bad.stderr


def test_tui_in_tmux(fleet, tmp_path):
    tmux = shutil.which("tmux")
    if tmux is None:
        missing_tool("tmux is not installed (apt package tmux); the plain-mode test covers the table")
    s, vs = fleet
    sock = f"tsmon{os.getpid()}"
    cmd = f"{offboard_binary()} monitor --listen udpin:127.0.0.1:{s.gcs_port} --sort sysid"
    base = [tmux, "-L", sock, "-f", "/dev/null"]
    subprocess.run(base + ["new-session", "-d", "-s", "mon", "-x", "230", "-y", "40", cmd], check=True,
                   env={**os.environ, "TERM": "xterm-256color"}, timeout=10)
    try:
        screen, rows = "", {}
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline:
            cap = subprocess.run(base + ["capture-pane", "-p", "-t", "mon"], capture_output=True, text=True, timeout=5)
            screen = cap.stdout
            rows = parse_table(screen.splitlines())
            if len(rows) == N and f"fleet: {N} vehicles" in screen:
                break
            time.sleep(0.2)
        refresh(vs)
        check_rows(rows, vs)
        assert "tiltswarm monitor" in screen and "sort: sysid" in screen, screen
        # s cycles the sort column; Enter opens the detail view of the selected vehicle.
        subprocess.run(base + ["send-keys", "-t", "mon", "s"], check=True, timeout=5)
        subprocess.run(base + ["send-keys", "-t", "mon", "Enter"], check=True, timeout=5)
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline:
            screen = subprocess.run(base + ["capture-pane", "-p", "-t", "mon"], capture_output=True, text=True, timeout=5).stdout
            if "position NED" in screen and "sort: mode" in screen:
                break
            time.sleep(0.2)
        assert "position NED" in screen and "sort: mode" in screen, screen
        subprocess.run(base + ["send-keys", "-t", "mon", "Escape"], check=True, timeout=5)
        subprocess.run(base + ["send-keys", "-t", "mon", "q"], check=True, timeout=5)
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline:
            if subprocess.run(base + ["has-session", "-t", "mon"], capture_output=True, timeout=5).returncode != 0:
                break
            time.sleep(0.1)
        else:
            pytest.fail("monitor did not quit on q")
    finally:
        subprocess.run(base + ["kill-server"], capture_output=True, timeout=5)
