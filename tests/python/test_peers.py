"""Peer admission (DESIGN §2 "answers every peer", docs/hardening.md): a source address earns a
link's telemetry only by a valid frame (CRC passed; signed where signing is required), the peer
table holds at most MAX_PEERS (8) addresses with least-recently-heard eviction, and the link's
default remote keeps its stream through a flood of new addresses.

Each sender is its own UDP socket, as an attacker spoofing many source addresses would use."""
import os
import re
import selectors
import socket
import time

from helpers import Vehicle, mavlink

MAX_PEERS = 8
KEY = bytes(range(100, 132))


def _sockets(n):
    out = []
    for _ in range(n):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        s.setblocking(False)
        out.append(s)
    return out


def _heartbeat(sysid, key=None):
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=190)
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.link_id = 3
        mav.signing.timestamp = int((time.time() - 1_420_070_400) * 1e5)
        mav.signing.sign_outgoing = True
    return mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0).pack(mav)


def _garbage(rng_bytes):
    # Never a MAVLink start byte first, so not even a lucky CRC can make it a frame.
    b = bytearray(rng_bytes)
    if b[0] in (0xFD, 0xFE):
        b[0] = 0x00
    return bytes(b)


class Receivers:
    """Counts datagrams per socket; `v` (the link's default remote) is pumped meanwhile."""

    def __init__(self, groups, v):
        self.sel = selectors.DefaultSelector()
        self.count = {}
        for name, socks in groups.items():
            for i, s in enumerate(socks):
                self.sel.register(s, selectors.EVENT_READ, (name, i))
                self.count[(name, i)] = 0
        self.v = v

    def pump(self, seconds):
        """Reads for `seconds` wall; returns {(group, index): datagrams} received in that time."""
        got = {}
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            for key, _ in self.sel.select(timeout=0.005):
                while True:
                    try:
                        key.fileobj.recv(65536)
                    except BlockingIOError:
                        break
                    got[key.data] = got.get(key.data, 0) + 1
                    self.count[key.data] += 1
            self.v.recv(timeout=0.001)
        return got

    def served(self, name):
        return sorted(i for (g, i), n in self.count.items() if g == name and n > 0)


def _local_positions(v, seconds):
    n = 0
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        m = v.recv(timeout=0.01)
        if m is not None and m.get_type() == "LOCAL_POSITION_NED" and m.get_srcSystem() == 1:
            n += 1
    return n


def test_garbage_earns_nothing_heartbeats_are_bounded_default_remote_keeps_stream(sitl_factory):
    s = sitl_factory(instances=1)
    v = Vehicle(s.api_remote)  # the offboard link's default remote
    garbage, beats = _sockets(200), _sockets(300)
    rx = Receivers({"garbage": garbage, "beat": beats}, v)
    for sock in garbage:
        sock.sendto(_garbage(os.urandom(64)), ("127.0.0.1", s.api_bind))
    rx.pump(0.5)
    assert rx.served("garbage") == [], "a garbage sender received telemetry"
    for i, sock in enumerate(beats):
        sock.sendto(_heartbeat(100 + i % 100), ("127.0.0.1", s.api_bind))
        if i % 20 == 19:
            rx.pump(0.02)  # paced, so that the vehicle's socket buffer drops none of them
    rx.pump(0.5)  # the flood's own traffic: newcomers are served until evicted
    # Now, with nobody new arriving: at most MAX_PEERS heartbeat senders are served, and they
    # are the last ones admitted (least recently heard evicted first).
    window = rx.pump(1.5)
    live = sorted(i for (g, i) in window if g == "beat")
    print(f"heartbeat senders served after the flood: {live}")
    assert 1 <= len(live) <= MAX_PEERS, live
    # The last admitted, in arrival order (a loaded host's kernel may drop a few of the 300
    # datagrams: those senders were never admitted and received nothing).
    served = rx.served("beat")
    assert len(served) >= MAX_PEERS
    assert live == served[-len(live):], (live, served[-MAX_PEERS:])
    assert rx.served("garbage") == [], "a garbage sender received telemetry"
    # The default remote kept its 50 Hz LOCAL_POSITION_NED.
    n = _local_positions(v, 1.0)
    assert n >= 30, n
    # The vehicle's own account: 300 admitted, 292 evicted, at most 8 live on the API link.
    report = None
    deadline = time.monotonic() + 15
    while report is None and time.monotonic() < deadline:
        rx.pump(0.1)
        for t in v.statustexts:
            r = re.search(r"Peers: admitted (\d+) evicted (\d+) live (\d+)/(\d+) max (\d+)", t)
            if r:
                report = tuple(int(x) for x in r.groups())
    print(f"peers (admitted, evicted, live api, live gcs, max): {report}")
    assert report is not None
    admitted, evicted, live_api, _, bound = report
    assert bound == MAX_PEERS and live_api <= MAX_PEERS, report
    # Every heartbeat that arrived was admitted once, and all but the live ones were evicted.
    assert len(served) <= admitted <= 300 and admitted >= 250, report
    assert evicted == admitted - MAX_PEERS, report
    assert rx.served("garbage") == []
    for sock in garbage + beats:
        sock.close()
    v.close()
    assert s.proc.poll() is None


def test_unsigned_senders_get_nothing_on_a_signing_link(sitl_factory, tmp_path):
    keyfile = tmp_path / "key.hex"
    keyfile.write_text(KEY.hex())
    s = sitl_factory(instances=1, extra=["--signing-key", str(keyfile), "--require-signing"])
    v = Vehicle(s.api_remote)
    v.m.setup_signing(KEY, sign_outgoing=True)
    unsigned, signed = _sockets(300), _sockets(1)
    rx = Receivers({"unsigned": unsigned, "signed": signed}, v)
    # On the GCS link: HEARTBEAT is on PX4's unsigned allow-list (accepted as input), yet it
    # earns no telemetry; one correctly signed HEARTBEAT does.
    for i, sock in enumerate(unsigned):
        sock.sendto(_heartbeat(100 + i % 100), ("127.0.0.1", s.gcs_bind))
    signed[0].sendto(_heartbeat(99, key=KEY), ("127.0.0.1", s.gcs_bind))
    rx.pump(2.0)
    assert rx.served("unsigned") == [], "an unsigned sender on a signing link received telemetry"
    assert rx.served("signed") == [0], "the signed sender was not admitted"
    n = _local_positions(v, 1.0)
    assert n >= 30, n
    for sock in unsigned + signed:
        sock.close()
    v.close()
    assert s.proc.poll() is None
