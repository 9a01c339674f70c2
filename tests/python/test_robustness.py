"""10,000 garbage datagrams on the API port: counted and dropped; the vehicle answers the next
command and keeps flying."""
import os
import random
import socket

from helpers import Vehicle, mavlink, takeoff


def test_garbage_then_command(sitl_factory):
    s = sitl_factory(instances=1, speedup=2.0)
    v = Vehicle(s.api_remote)
    takeoff(v, timeout=30)
    rng = random.Random(1234)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for i in range(10_000):
        n = rng.randrange(1, 300)
        data = bytearray(os.urandom(n))
        if i % 3 == 0:
            data[0] = 0xFD  # looks like a MAVLink 2 start
        elif i % 3 == 1:
            data[0] = 0xFE
        sock.sendto(bytes(data), ("127.0.0.1", s.api_bind))
        if i % 50 == 49:
            # Pace the flood by the vehicle's own telemetry so the kernel's receive buffer does
            # not simply drop most of it (we want the parser to see the garbage).
            v.recv(timeout=0.01)
    sock.close()
    # Like MAVSDK: up to 4 sends, 0.5 s each (the last garbage may still fill the socket buffer).
    ack = v.command(mavlink.MAV_CMD_REQUEST_MESSAGE, 148, timeout=2.0, tries=4)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
    t0 = v.sim_s
    assert v.pump_until(lambda v: v.sim_s > t0 + 1.5, timeout=10)
    assert v.mode() == "LOITER" and v.armed()
    assert abs(v.pos()[2] + 2.5) < 0.15
    st = v.wait("SYS_STATUS", cond=lambda m: m.errors_comm > 0, timeout=5)
    assert st is not None
    print(f"SYS_STATUS errors_comm after 10000 garbage datagrams: {st.errors_comm}")
    assert st.errors_comm > 1000
    assert v.pump_until(lambda v: any("malformed" in t for t in v.statustexts), timeout=15)
    assert v.bad == 0
    v.close()
