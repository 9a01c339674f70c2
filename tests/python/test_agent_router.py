"""Per-agent deployment through MAVProxy (docs/deployment.md, "Through mavlink-router or MAVProxy"), set up
the way a user would: one `sitl --instances 3` fleet, MAVProxy on vehicle 2's API link fanning
its stream out to agent 2 and to agents 1 and 3's `listen` sockets, agent 2 configured with
`vehicle` = MAVProxy's output and `forward = []`, and three `offboard run --agent K` processes
with a common `--start-at`. Vehicle 2's telemetry can reach agents 1 and 3 only through
MAVProxy, so their hearing agent 2 (and the formation converging) is what is checked."""
import json
import subprocess
import time
from pathlib import Path

import pytest

from conftest import free_port_block, mavproxy_cmd, sitl_binary

SPEEDUP = 2.0
SPAWN = "1,0,0;-1,2,0;-1,-2,0"
FINAL_MAX_ERROR_M = 0.1  # the scenario's own [checks] limit, asserted per agent and phase

# Outer loop of offboard/tests/runner_common CONTROLLER (paper-case-study gains, 50 Hz).
CONTROLLER = """
[controller]
beta = 1.0
rate_hz = 50.0
feedforward = true
[controller.x]
gain = 2.0
poles = [-2.0]
[controller.y]
gain = 2.0
zeros = [-1.0]
poles = [-4.0]
[controller.z]
gain = 2.0
zeros = [-1.0]
poles = [-4.0]
[controller.roll]
gain = 5.0
poles = [-5.0, -10.0]
[controller.pitch]
gain = 5.0
poles = [-5.0, -10.0]
[controller.yaw]
gain = 5.0
poles = [-5.0, -10.0]
"""


def offboard_binary():
    p = sitl_binary().with_name("offboard")
    if not p.is_file():
        pytest.fail(f"{p} not found: build it (cargo build --release -p offboard)")
    return p


def scenario_text(sitl, listen_base, mavproxy_to_agent2):
    """The 3-agent path of runner_agents.rs's dead-agent test, two short phases (14 s of
    scenario time, 7 s wall at speed-up 2), agent 2 behind MAVProxy."""
    return f"""name = "agent-router"
duration_s = 14.0
speedup = {SPEEDUP}
log_hz = 50.0
[agents]
count = 3
spawn = [[1.0, 0.0, 0.0], [-1.0, 2.0, 0.0], [-1.0, -2.0, 0.0]]
[graph]
kind = "path"
pinning = [1.0, 0.0, 0.0]
[plant]
kind = "sitl"
[plant.sitl]
api_base_port = {sitl.api_remote}
bind_base_port = {sitl.api_bind}
gcs_bind_base_port = {sitl.gcs_bind}
takeoff_alt_m = 2.0
[deployment]
listen_base_port = {listen_base}
[[deployment.agents]]
agent = 2
vehicle = "udpin:127.0.0.1:{mavproxy_to_agent2}"
forward = []
{CONTROLLER}
[[phases]]
start_s = 0.0
reference = [1.0, 1.0, -2.5, 0.0, 0.0, 0.0]
offsets = [[1.5, 0.0, 0.0], [-0.75, 1.3, 0.0], [-0.75, -1.3, 0.0]]
[[phases]]
start_s = 7.0
reference = [2.0, 0.0, -3.0, 0.0, 0.0, 0.0]
offsets = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, -1.0, 0.0]]
[checks]
final_max_error_m = {FINAL_MAX_ERROR_M}
"""


def wait_for_line(path, needle, proc, timeout):
    """True once the file `path` (a process's captured output) contains `needle`."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if needle in path.read_text(errors="replace"):
            return True
        if proc.poll() is not None:
            return False
        time.sleep(0.1)
    return False


def stop(p):
    if p.poll() is None:
        p.terminate()
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=10)


def test_three_agents_with_agent2_behind_mavproxy(sitl_factory, tmp_path):
    mp_cmd = mavproxy_cmd()
    offboard = offboard_binary()
    s = sitl_factory(instances=3, speedup=SPEEDUP, extra=["--spawn", SPAWN])
    # Three listen ports (agents 1..3), then the port MAVProxy sends agent 2's link to.
    listen_base = free_port_block(4)
    to_agent2 = listen_base + 3
    scn = tmp_path / "agent-router.toml"
    scn.write_text(scenario_text(s, listen_base, to_agent2))

    vehicle2_api = s.api_remote + 1  # sitl sends vehicle k's API stream to api_base + k - 1
    mp_log = tmp_path / "mavproxy.out"
    mp = subprocess.Popen(
        mp_cmd + [
            f"--master=udpin:127.0.0.1:{vehicle2_api}",
            f"--out=udpout:127.0.0.1:{to_agent2}",
            f"--out=udpout:127.0.0.1:{listen_base}",
            f"--out=udpout:127.0.0.1:{listen_base + 2}",
            "--non-interactive", "--no-state", f"--state-basedir={tmp_path}",
        ],
        cwd=tmp_path, stdin=subprocess.DEVNULL, stdout=mp_log.open("w"), stderr=subprocess.STDOUT,
    )
    agents = []
    try:
        assert wait_for_line(mp_log, "Detected vehicle 2:1", mp, 30), mp_log.read_text()
        start_at = time.time() + 8.0
        for k in (1, 2, 3):
            out = tmp_path / f"agent-{k}"
            log = (tmp_path / f"agent-{k}.log").open("w")
            p = subprocess.Popen(
                [str(offboard), "run", str(scn), "--agent", str(k), "--start-at", f"{start_at:.3f}", "--out", str(out)],
                stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
            )
            agents.append((k, out, p))
        codes = {}
        for k, out, p in agents:
            try:
                codes[k] = p.wait(timeout=90)
            except subprocess.TimeoutExpired:
                codes[k] = None
        logs = "\n".join(f"--- agent {k}:\n" + (tmp_path / f"agent-{k}.log").read_text() for k, _, _ in agents)
        assert codes == {1: 0, 2: 0, 3: 0}, f"{codes}\n{logs}\n--- mavproxy:\n{mp_log.read_text()}"
        assert mp.poll() is None, "MAVProxy died during the flight:\n" + mp_log.read_text()

        for k, out, _ in agents:
            summ = json.loads((out / "summary.json").read_text())
            assert summ["agent"] == k and summ["completed"] is True, summ
            assert summ["joined_at_s"] == 0.0, f"agent {k} was late for the common start: {summ}"
            assert summ["lost_agents"] == [] and summ["checks_passed"] is True, summ
            nbs = {nb["agent"]: nb for nb in summ["neighbours"]}
            assert set(nbs) == ({1: {2}, 2: {1, 3}, 3: {2}}[k]), summ
            for j, nb in nbs.items():
                # Agent 2's datagrams reach 1 and 3 only through MAVProxy (agent 2 forwards none).
                assert nb["heard"] is True and nb["telemetry_received"] > 100, f"agent {k} about {j}: {summ}"
            for ph, phase in enumerate(summ["phases"], 1):
                rms, mx = phase["final_rms_error_m"], phase["final_max_error_m"]
                heard = ", ".join(f"{j}: {nb['telemetry_received']}" for j, nb in nbs.items())
                print(f"agent {k} phase {ph}: final rms {rms:.3e} m, max {mx:.3e} m (frames heard from {heard})")
                assert rms <= mx < FINAL_MAX_ERROR_M, f"agent {k} phase {ph}: {summ}"
            if k == 2:
                assert summ["forward"] == [] and summ["datagrams_forwarded"] == 0, summ
                assert summ["vehicle"] == f"udpin:127.0.0.1:{to_agent2}", summ
    finally:
        for _, _, p in agents:
            stop(p)
        stop(mp)
