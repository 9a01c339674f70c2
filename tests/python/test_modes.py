"""Mode changes in the three forms clients use (MAVLINK_CLIENTS.md §0.2): DO_SET_MODE with PX4
main/sub (pymavlink set_mode, MAVSDK), SET_MODE #11 (QGC's PX4 plugin, no ACK), DO_SET_MODE with a
packed custom_mode in p2; COMMAND_INT as well. Bad command lines exit 2 with a message."""
import subprocess

from conftest import sitl_binary
from helpers import Vehicle, mavlink

LOITER = (4 << 16) | (3 << 24)
POSCTL = 3 << 16


def test_mode_change_forms(sitl1):
    v = Vehicle(sitl1.api_remote)
    assert v.mode() == "POSCTL"
    # pymavlink's own PX4 path: DO_SET_MODE p1=29 p2=4 p3=3, target component 0.
    v.m.target_component = 0
    v.m.set_mode("LOITER")
    ack = v.wait("COMMAND_ACK", cond=lambda a: a.command == mavlink.MAV_CMD_DO_SET_MODE, timeout=3)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
    assert v.pump_until(lambda v: v.mode() == "LOITER", timeout=5)
    # SET_MODE message (no ACK expected).
    v.m.mav.set_mode_send(1, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, POSCTL)
    assert v.pump_until(lambda v: v.mode() == "POSCTL", timeout=5)
    # Packed custom_mode in p2 (QGC's APM path, third-party tools).
    ack = v.command(mavlink.MAV_CMD_DO_SET_MODE, 1, float(LOITER))
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
    assert v.pump_until(lambda v: v.mode() == "LOITER", timeout=5)
    # COMMAND_INT form.
    v.m.mav.command_int_send(1, 1, 0, mavlink.MAV_CMD_DO_SET_MODE, 0, 0, 1, 3, 0, 0, 0, 0, 0)
    ack = v.wait("COMMAND_ACK", cond=lambda a: a.command == mavlink.MAV_CMD_DO_SET_MODE, timeout=3)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
    assert v.pump_until(lambda v: v.mode() == "POSCTL", timeout=5)
    # A mode this vehicle does not have: refused, mode unchanged.
    ack = v.set_mode_px4(1)  # MANUAL
    assert ack.result != mavlink.MAV_RESULT_ACCEPTED
    v.close()


def test_bad_flags_exit_2(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("COM_OF_LOSS_T = 100.0\n")
    for args in (["--instances", "0"], ["--spawn", "1,2"], ["--params", str(bad)], ["--no-such-flag"]):
        r = subprocess.run([str(sitl_binary()), *args], capture_output=True, text=True, timeout=20)
        assert r.returncode == 2, (args, r)
        assert r.stderr.strip(), args
        assert "panicked" not in r.stderr
    # The fleet link's flags: each bad value named (docs/fleet-link.md).
    for args, flag in (
        (["--fleet-link", "127.0.0.1:30990", "--lockstep"], "--fleet-link"),
        (["--fleet-link", "127.0.0.1:30990", "--fleet-max-datagram", "100"], "--fleet-max-datagram"),
        (["--fleet-link", "127.0.0.1:30990", "--fleet-max-datagram", "70000"], "--fleet-max-datagram"),
        (["--fleet-link", "no port"], "--fleet-link"),
        (["--fleet-link", "127.0.0.1:30990", "--fleet-remote", "x"], "--fleet-remote"),
    ):
        r = subprocess.run([str(sitl_binary()), *args], capture_output=True, text=True, timeout=20)
        assert r.returncode == 2, (args, r)
        assert flag in r.stderr, (args, r.stderr)
        assert "panicked" not in r.stderr
    r = subprocess.run([str(sitl_binary()), "--help"], capture_output=True, text=True, timeout=20)
    assert r.returncode == 0
    for flag in ["--instances", "--speedup", "--rate-hz", "--spawn", "--params", "--tlog", "--gcs",
                 "--api-base", "--bind-base", "--gcs-bind-base", "--home",
                 "--fleet-link", "--fleet-remote", "--fleet-max-datagram"]:
        assert flag in r.stdout, flag


def test_params_file_applies(sitl_factory, tmp_path):
    f = tmp_path / "p.toml"
    f.write_text("MIS_TAKEOFF_ALT = 3.5\nCOM_OBL_RC_ACT = 4\n")
    s = sitl_factory(instances=1, extra=["--params", str(f)])
    v = Vehicle(s.api_remote)
    v.m.mav.param_request_read_send(1, 1, b"MIS_TAKEOFF_ALT", -1)
    pv = v.wait("PARAM_VALUE", cond=lambda p: p.param_id == "MIS_TAKEOFF_ALT", timeout=3)
    assert pv is not None and abs(pv.param_value - 3.5) < 1e-6
    v.close()


def test_sigterm_exits_cleanly(sitl_factory):
    s = sitl_factory(instances=2)
    s.proc.terminate()
    assert s.proc.wait(timeout=20) == 0
