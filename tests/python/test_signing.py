"""MAVLink 2 signing (--signing-key, 64 hex characters): a signing pymavlink client is answered,
an unsigned one is ignored."""
import time

from pymavlink import mavutil

from helpers import mavlink

KEY = bytes(range(32))


def test_signed_link(sitl_factory, tmp_path):
    keyfile = tmp_path / "key.hex"
    keyfile.write_text(KEY.hex() + "\n")
    s = sitl_factory(instances=1, extra=["--signing-key", str(keyfile)])
    # Unsigned client on the GCS link: its command is dropped (no ACK).
    g = mavutil.mavlink_connection(f"udpin:127.0.0.1:{s.gcs_port}", source_system=255)
    assert g.wait_heartbeat(timeout=10) is not None
    g.mav.command_long_send(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
    ack = g.recv_match(type="COMMAND_ACK", blocking=True, timeout=2)
    assert ack is None
    g.close()
    # Signing client on the API link: answered, and the vehicle's frames verify.
    m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{s.api_remote}", source_system=245, source_component=190)
    m.setup_signing(KEY, sign_outgoing=True)
    hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=10)
    assert hb is not None and hb.get_signed()
    m.mav.command_long_send(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
    deadline = time.monotonic() + 5
    ack = None
    while time.monotonic() < deadline and ack is None:
        ack = m.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.2)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED and ack.get_signed()
    m.close()


# --- issue 7: signing end to end with --require-signing -------------------------------------

import math  # noqa: E402
import re  # noqa: E402
import socket  # noqa: E402

from helpers import Vehicle  # noqa: E402

# A key with no structure, so finding it in a log could not be a coincidence.
KEY2 = bytes.fromhex("9f3b7c21e4a05d88c6f1027b3e9a4d5c0b8e7f6a1d2c3b4a59687766554433a1")
WRONG = bytes.fromhex("11" * 32)
PARAM = "MPC_XY_CRUISE"
HOVER = (0.5, -0.5, -2.0, 0.3)


def _param_value(v, name, timeout=3.0, tries=3):
    # Resent like a ground station resends PARAM_REQUEST_READ: one lost reply is UDP, not a refusal.
    for _ in range(tries):
        v.m.mav.param_request_read_send(v.sysid, 1, name.encode(), -1)
        pv = v.wait("PARAM_VALUE", cond=lambda m: m.param_id == name, timeout=timeout)
        if pv is not None:
            return pv.param_value
    return None


def _hostile_client(port, sysid, key=None):
    """A client that is not the good one, on its own socket talking to the vehicle's bound port
    `port`: unsigned (key None) or signing with a foreign key. Its first frame is an unsigned
    HEARTBEAT (allowed as input), which earns it no telemetry on a signing link (test_peers.py)."""
    m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=sysid, source_component=190)
    m.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    assert m.recv_match(type="HEARTBEAT", blocking=True, timeout=1) is None
    if key is not None:
        m.setup_signing(key, sign_outgoing=True)
    return m


def _attempt_everything(m):
    """Arm, setpoint + OFFBOARD, SET_MODE, PARAM_SET: 6 frames, none of them allow-listed."""
    m.mav.command_long_send(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    m.mav.set_position_target_local_ned_send(0, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, 2552, 0, 0, -2, 0, 0, 0, 0, 0, 0, 0, 0)
    m.mav.command_long_send(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0)
    m.mav.set_mode_send(1, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6 << 16)
    m.mav.param_set_send(1, 1, PARAM.encode(), 7.5, mavlink.MAV_PARAM_TYPE_REAL32)
    m.mav.command_long_send(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 21196, 0, 0, 0, 0, 0)


def _no_ack(m, seconds=1.0):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        msg = m.recv_match(blocking=True, timeout=0.1)
        if msg is not None and msg.get_type() in ("COMMAND_ACK", "PARAM_VALUE") and msg.get_srcSystem() == 1:
            return False
    return True


def _sign_counts(v):
    for text in reversed(v.statustexts):
        r = re.search(r"Sign rej: unsigned (\d+) badsig (\d+) replay (\d+)", text)
        if r:
            return tuple(int(x) for x in r.groups())
    return None


def test_require_signing_end_to_end(sitl_factory, tmp_path):
    keyfile = tmp_path / "key.bin"
    keyfile.write_bytes(KEY2)  # 32 raw bytes (the other test uses 64 hex characters)
    tlogs = tmp_path / "tlogs"
    import os

    os.environ["RUST_LOG"] = "debug"
    try:
        s = sitl_factory(instances=1, extra=["--signing-key", str(keyfile), "--require-signing", "--tlog", str(tlogs)])
    finally:
        del os.environ["RUST_LOG"]
    v = Vehicle(s.api_remote)
    v.m.setup_signing(KEY2, sign_outgoing=True)
    cruise0 = _param_value(v, PARAM)
    assert cruise0 is not None and abs(cruise0 - 7.5) > 0.1
    st = v.wait("SYS_STATUS", timeout=5)
    assert st is not None and st.errors_comm == 0, st

    # 1. Unsigned HEARTBEAT and RADIO_STATUS pass; everything else unsigned is refused.
    bad = _hostile_client(s.gcs_bind, 251)
    for _ in range(5):
        bad.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        bad.mav.radio_status_send(200, 190, 100, 50, 40, 0, 0)
    _attempt_everything(bad)
    assert _no_ack(bad)
    # 2. A client signing with a foreign key: refused as bad signatures.
    wrong = _hostile_client(s.api_bind, 250, key=WRONG)
    _attempt_everything(wrong)
    assert _no_ack(wrong)
    assert _param_value(v, PARAM) == cruise0
    assert not v.armed() and v.mode() != "OFFBOARD"

    # 3. The good client's signed datagrams, captured on the way out.
    captured = []
    send = v.m.write

    def record(buf):
        captured.append(bytes(buf))
        send(buf)

    v.m.write = record
    v.m.mav.param_set_send(1, 1, PARAM.encode(), 7.5, mavlink.MAV_PARAM_TYPE_REAL32)
    assert v.wait("PARAM_VALUE", cond=lambda m: m.param_id == PARAM and abs(m.param_value - 7.5) < 1e-4, timeout=3)
    ack = v.arm()
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, ack
    assert v.pump_until(lambda v: v.armed(), timeout=5)
    v.m.write = send
    assert all(b[0] == 0xFD and b[2] & 1 for b in captured), "good client frames are signed"
    # Undo both (signed, fresh timestamps), then replay the captured datagrams verbatim.
    v.m.mav.param_set_send(1, 1, PARAM.encode(), cruise0, mavlink.MAV_PARAM_TYPE_REAL32)
    assert v.wait("PARAM_VALUE", cond=lambda m: m.param_id == PARAM and abs(m.param_value - cruise0) < 1e-4, timeout=3)
    ack = v.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, ack
    assert v.pump_until(lambda v: not v.armed(), timeout=5)
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for d in captured:
        raw.sendto(d, ("127.0.0.1", s.api_bind))
    raw.close()
    t0 = v.sim_s
    assert v.pump_until(lambda v: v.sim_s > t0 + 1.0, timeout=10)
    assert not v.armed(), "a replayed ARM was obeyed"
    assert _param_value(v, PARAM) == cruise0, "a replayed PARAM_SET was obeyed"

    # 4. The counters: exactly what was sent (6 unsigned, 6 foreign, the captured replays).
    want = (6, 6, len(captured))
    assert v.pump_until(lambda v: _sign_counts(v) == want, timeout=15), (_sign_counts(v), want)
    print(f"signing rejections (unsigned, badsig, replay): {_sign_counts(v)}")
    # SYS_STATUS errors_comm counts the same refusals (no malformed input was sent): exactly.
    st = v.wait("SYS_STATUS", cond=lambda m: m.errors_comm >= sum(want), timeout=5)
    assert st is not None and st.errors_comm == sum(want), (st, want)
    print(f"SYS_STATUS errors_comm = {st.errors_comm}")

    # 5. SETUP_SIGNING (even signed, with a new key) changes nothing: the old key still works.
    v.m.mav.setup_signing_send(1, 1, list(WRONG), 0)
    v.m.mav.setup_signing_send(1, 1, list(WRONG), 0)

    # 6. The good client flies: arm, stream a setpoint, OFFBOARD, reach it within 5 cm.
    nxt = [0.0]

    def stream(v):
        if v.sim_s >= nxt[0]:
            x, y, z, yaw = HOVER
            v.send_position(x, y, z, yaw)
            nxt[0] = v.sim_s + 0.05

    ack = v.arm()
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, ack
    assert v.pump_until(lambda v: v.sim_s > 0.2 + t0, timeout=5, every=stream)
    stream(v)
    ack = v.set_mode_px4(6)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, ack

    def reached(v):
        p = v.pos()
        return p is not None and v.mode() == "OFFBOARD" and math.dist(p, HOVER[:3]) < 0.05

    assert v.pump_until(reached, timeout=40, every=stream), v.pos()
    v.close()
    bad.close()
    wrong.close()
    s.stop()

    # 7. The key never shows: not on stdout/stderr (RUST_LOG=debug), not in the tlog.
    out = "".join(s.stderr_lines) + "".join(list(s.lines.queue))
    # Only meaningful if debug events are really emitted (each command handled is one).
    assert any(" DEBUG " in line and "command 400" in line for line in s.stderr_lines), "".join(s.stderr_lines)[-2000:]
    for k in (KEY2, WRONG):
        assert k.hex() not in out.lower()
    blob = b"".join(p.read_bytes() for p in tlogs.iterdir())
    assert blob, "tlog written"
    for k in (KEY2, WRONG):
        assert k not in blob and k.hex().encode() not in blob


def test_unsigned_link_for_mavsdk(sitl_factory, tmp_path):
    """--signing-unsigned-link api: an unsigned client (as MAVSDK) is served on the API link while
    the GCS link still refuses unsigned commands."""
    keyfile = tmp_path / "key.hex"
    keyfile.write_text(KEY2.hex())
    s = sitl_factory(instances=1, extra=["--signing-key", str(keyfile), "--signing-unsigned-link", "api"])
    api = Vehicle(s.api_remote)
    ack = api.command(mavlink.MAV_CMD_REQUEST_MESSAGE, 148, timeout=3.0, tries=3)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
    gcs = _hostile_client(s.gcs_bind, 251)
    for _ in range(3):
        gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
    assert _no_ack(gcs, seconds=1.5)
    api.close()
    gcs.close()
