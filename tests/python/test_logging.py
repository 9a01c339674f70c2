"""`sitl`'s own log flags, as a user runs it: with RUST_LOG=debug every command it handles is a
debug event on stderr; `-q` (with the same RUST_LOG) leaves stderr empty, start and stop lines
included, while the READY lines stay on stdout. (offboard/tests/logging_levels.rs checks the same
through `offboard run`.)"""
import os

from helpers import Vehicle, mavlink


def _one_command(sitl_factory, extra):
    os.environ["RUST_LOG"] = "debug"
    try:
        s = sitl_factory(instances=1, extra=extra)
    finally:
        del os.environ["RUST_LOG"]
    v = Vehicle(s.api_remote)
    ack = v.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, ack
    v.close()
    assert s.interrupt() == 0
    return s


def test_rust_log_debug_shows_each_command(sitl_factory):
    s = _one_command(sitl_factory, [])
    debug = [line for line in s.stderr_lines if " DEBUG " in line]
    want = f"command {mavlink.MAV_CMD_REQUEST_MESSAGE} from"
    assert any(want in line and "Accepted" in line for line in debug), "".join(s.stderr_lines)
    assert any(" INFO " in line and "sitl: 1 vehicle(s)" in line for line in s.stderr_lines), "".join(s.stderr_lines)


def test_quiet_leaves_stderr_empty(sitl_factory):
    s = _one_command(sitl_factory, ["-q"])
    assert s.stderr_lines == [], "".join(s.stderr_lines)
    assert s.ready, "READY lines are on stdout"
