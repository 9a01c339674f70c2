"""Fixtures for the cross-process tests: start the real `sitl` binary on free UDP ports.

The binary comes from $TILTSWARM_BIN_DIR (default target/release, falling back to target/debug).
Each test gets its own port block; every wait is a loop with a timeout (no fixed sleeps).
"""
import os
import queue
import random
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

import pytest  # noqa: E402

REPO = Path(__file__).resolve().parents[2]


def sitl_binary():
    env = os.environ.get("TILTSWARM_BIN_DIR")
    dirs = [Path(env)] if env else [REPO / "target" / "release", REPO / "target" / "debug"]
    for d in dirs:
        p = d / "sitl"
        if p.is_file() and os.access(p, os.X_OK):
            return p
    pytest.fail(f"sitl binary not found in {', '.join(map(str, dirs))}: run `cargo build --release` first")


def strict():
    """Strict mode: tests/run.sh sets TILTSWARM_STRICT=1 (CI=true counts too)."""
    return any(os.environ.get(k, "") not in ("", "0", "false") for k in ("TILTSWARM_STRICT", "CI"))


def missing_tool(what):
    """A tool the test needs is absent: a failure naming it in strict mode, else a loud skip."""
    if strict():
        pytest.fail(f"missing tool: {what} (strict mode: TILTSWARM_STRICT or CI set)", pytrace=False)
    pytest.skip(f"SKIPPED (not a pass): {what}; TILTSWARM_STRICT=1 makes this a failure")


def mavproxy_cmd():
    """The command that starts MAVProxy from this venv (or PATH); skips the test without it."""
    p = Path(sys.executable).parent / "mavproxy.py"
    if p.exists():
        return [sys.executable, str(p)]
    w = shutil.which("mavproxy.py")
    if w:
        return [w]
    missing_tool("MAVProxy is not installed (pip install -r tests/requirements.txt)")


def _ports_free(base, count):
    socks = []
    try:
        for p in range(base, base + count):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            socks.append(s)
            s.bind(("127.0.0.1", p))
        return True
    except OSError:
        return False
    finally:
        for s in socks:
            s.close()


def free_port_block(count):
    """A block of `count` consecutive free UDP ports on 127.0.0.1."""
    rng = random.Random(os.getpid() ^ time.monotonic_ns())
    for _ in range(200):
        # Below Linux's ephemeral range (32768+), so no client socket grabs a port meanwhile.
        base = rng.randrange(20000, 32000 - count)
        if _ports_free(base, count):
            return base
    raise RuntimeError("no free UDP port block")


class Sitl:
    """A running `sitl` process and its ports."""

    def __init__(self, instances=1, speedup=1.0, extra=(), ready_timeout=30.0):
        self.instances = instances
        self.speedup = speedup
        n = instances
        base = free_port_block(3 * n + 1)
        self.api_bind = base
        self.gcs_bind = base + n
        self.api_remote = base + 2 * n
        self.gcs_port = base + 3 * n
        cmd = [
            str(sitl_binary()),
            "--instances", str(n),
            "--speedup", str(speedup),
            "--bind-base", str(self.api_bind),
            "--gcs-bind-base", str(self.gcs_bind),
            "--api-base", f"127.0.0.1:{self.api_remote}",
            "--gcs", f"127.0.0.1:{self.gcs_port}",
            *extra,
        ]
        self.cmd = cmd
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.lines = queue.Queue()
        self.stderr_lines = []
        threading.Thread(target=self._pump, args=(self.proc.stdout, self.lines.put), daemon=True).start()
        threading.Thread(target=self._pump, args=(self.proc.stderr, self.stderr_lines.append), daemon=True).start()
        self.ready = {}
        deadline = time.monotonic() + ready_timeout
        while len(self.ready) < n:
            left = deadline - time.monotonic()
            if left <= 0 or self.proc.poll() is not None:
                self.stop()
                raise RuntimeError(f"sitl not ready: {self.ready} stderr={''.join(self.stderr_lines)}")
            try:
                line = self.lines.get(timeout=min(left, 0.5))
            except queue.Empty:
                continue
            if line.startswith("READY "):
                fields = dict(kv.split("=", 1) for kv in line.split()[1:])
                self.ready[int(fields["vehicle"])] = fields

    @staticmethod
    def _pump(stream, put):
        for line in stream:
            put(line)

    def interrupt(self, timeout=20.0):
        """SIGINT and wait for a clean exit; returns the exit code."""
        self.proc.send_signal(signal.SIGINT)
        return self.proc.wait(timeout=timeout)

    def stop(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)


@pytest.fixture
def sitl_factory():
    started = []

    def start(**kw):
        s = Sitl(**kw)
        started.append(s)
        return s

    yield start
    for s in started:
        s.stop()


@pytest.fixture
def sitl1(sitl_factory):
    return sitl_factory(instances=1)
