"""Compatibility with MAVProxy (PyPI MAVProxy, driven non-interactively: commands piped to its
stdin, each sent once the output shows the previous step, MAVLINK_CLIENTS §7.1): it connects on
the GCS port, downloads the parameters, arms, and switches to OFFBOARD with
`long DO_SET_MODE 1 6 0` (`mode OFFBOARD` is broken for PX4 in MAVProxy, §0.10) while a pymavlink
script streams position setpoints on the API port, as PX4 requires."""
import queue
import re
import subprocess
import threading
import time
from pathlib import Path

import pytest

from conftest import mavproxy_cmd
from helpers import Vehicle


class Proc:
    def __init__(self, cmd):
        self.p = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                  bufsize=1)
        self.q = queue.Queue()
        self.out = []
        threading.Thread(target=self._pump, daemon=True).start()

    def _pump(self):
        for line in self.p.stdout:
            self.q.put(line)

    def expect(self, pattern, timeout):
        """Wait for an output line matching `pattern` (regex); returns the match or None."""
        rx = re.compile(pattern)
        for line in self.out:
            if m := rx.search(line):
                return m
        deadline = time.monotonic() + timeout
        while (left := deadline - time.monotonic()) > 0:
            try:
                line = self.q.get(timeout=min(left, 0.2))
            except queue.Empty:
                continue
            self.out.append(line)
            if m := rx.search(line):
                return m
        return None

    def send(self, line):
        self.p.stdin.write(line + "\n")
        self.p.stdin.flush()

    def text(self):
        while not self.q.empty():
            self.out.append(self.q.get())
        return "".join(self.out)

    def stop(self):
        try:
            self.send("exit")
        except (BrokenPipeError, OSError):
            pass
        try:
            self.p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.p.kill()
            self.p.wait(timeout=10)


class SetpointStream(threading.Thread):
    """20 Hz position setpoints on the API link (the proof of life OFFBOARD needs)."""

    def __init__(self, v, target):
        super().__init__(daemon=True)
        self.v, self.target, self.stop_flag = v, target, threading.Event()
        self.seen_offboard_armed = False
        self.sent = 0

    def run(self):
        next_t = 0.0
        while not self.stop_flag.is_set():
            if time.monotonic() >= next_t:
                self.v.send_position(*self.target, 0.0)
                self.sent += 1
                next_t = time.monotonic() + 0.05
            self.v.recv(timeout=0.02)
            if self.v.mode() == "OFFBOARD" and self.v.armed():
                self.seen_offboard_armed = True


def test_mavproxy_params_arm_offboard(sitl_factory, tmp_path):
    cmd = mavproxy_cmd()
    s = sitl_factory(instances=1)
    v = Vehicle(s.api_remote)
    stream = SetpointStream(v, (0.0, 0.0, -1.5))
    mp = Proc(cmd + [f"--master=udpin:127.0.0.1:{s.gcs_port}", "--no-state", f"--state-basedir={tmp_path}",
                     "--default-modules=cmdlong,arm,mode,param"])
    try:
        assert mp.expect(r"Detected vehicle 1:1", 20), mp.text()
        m = mp.expect(r"Received (\d+) parameters", 20)
        assert m and int(m.group(1)) > 20, mp.text()
        mp.send("param show MIS_TAKEOFF_ALT")
        assert mp.expect(r"MIS_TAKEOFF_ALT\s+\d", 5), mp.text()
        assert mp.expect(r"Mode POSCTL|POSCTL>", 5), mp.text()
        mp.send("arm throttle")
        assert mp.expect(r"Got COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED", 10), mp.text()
        assert mp.expect(r"^ARMED|AP: Armed", 5), mp.text()
        stream.start()
        # OFFBOARD is accepted once a setpoint arrived; give the stream its first sends.
        deadline = time.monotonic() + 5
        while stream.sent < 3 and time.monotonic() < deadline:
            time.sleep(0.02)
        mp.send("long DO_SET_MODE 1 6 0")
        assert mp.expect(r"Got COMMAND_ACK: DO_SET_MODE: ACCEPTED", 10), mp.text()
        assert mp.expect(r"Mode OFFBOARD|OFFBOARD>", 10), mp.text()
        deadline = time.monotonic() + 10
        while not stream.seen_offboard_armed and time.monotonic() < deadline:
            time.sleep(0.05)
        assert stream.seen_offboard_armed
    finally:
        stream.stop_flag.set()
        if stream.is_alive():
            stream.join(timeout=5)
        mp.stop()
        v.close()
