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
