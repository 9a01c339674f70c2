"""Hostile input (issue 7): 100,000 random and mutated datagrams (garbage, valid headers with bad
payloads and valid CRCs, bad CRCs, oversized, truncated, wrong versions, a command flood with
valid CRCs) sent to a vehicle flying OFFBOARD on a setpoint streamed by the test. Afterwards it
still answers a command, still holds the setpoint within 5 cm, has counted the drops, and has
not panicked."""
import math
import os
import random
import socket
import struct
import time

from pymavlink.generator.mavcrc import x25crc

from helpers import Vehicle, mavlink, takeoff

N = 100_000
HOLD = (0.0, 0.0, -2.5, 0.0)
HOSTILE_SYSID = 66


def v2(msgid, payload, seq=0, sysid=HOSTILE_SYSID, compid=1, incompat=0, crc_ok=True, extra=None):
    hdr = struct.pack("<BBBBBBB", len(payload), incompat, 0, seq, sysid, compid, msgid & 0xFF) + struct.pack(
        "<H", msgid >> 8
    )
    if extra is None:
        extra = mavlink.mavlink_map[msgid].crc_extra if msgid in mavlink.mavlink_map else 0
    crc = x25crc(hdr + payload)
    crc.accumulate(bytes([extra]))
    c = crc.crc if crc_ok else crc.crc ^ 0x5A5A
    return b"\xfd" + hdr + payload + struct.pack("<H", c)


def command_long(cmd, p, target=1):
    # COMMAND_LONG payload: 7 floats, command u16, target_system, target_component, confirmation.
    return struct.pack("<7fHBBB", *p, cmd, target, 1, 0)


def pool(rng):
    """About 4,000 distinct hostile datagrams; the flood cycles through them in random order."""
    out = []
    ids = sorted(mavlink.mavlink_map)
    for i in range(4000):
        k = i % 10
        if k == 0:  # garbage
            out.append(os.urandom(rng.randrange(1, 300)))
        elif k == 1:  # valid header and CRC, random payload of a random known message
            mid = rng.choice(ids)
            if mid in (mavlink.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED, mavlink.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET,
                       mavlink.MAVLINK_MSG_ID_SET_MODE, mavlink.MAVLINK_MSG_ID_COMMAND_LONG,
                       mavlink.MAVLINK_MSG_ID_COMMAND_INT, mavlink.MAVLINK_MSG_ID_PARAM_SET):
                # These would be obeyed if random bytes happened to be valid: see k == 2..4.
                mid = mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_READ
            out.append(v2(mid, os.urandom(rng.randrange(0, 255)), seq=i & 0xFF))
        elif k == 2:  # setpoint with NaN in a used field (rejected whole)
            p = struct.pack("<I11fHBBB", 0, math.nan, 0, -2.5, 0, 0, 0, 0, 0, 0, 0, 0, 2552, 1, 1, 1)
            out.append(v2(mavlink.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED, p, seq=i & 0xFF))
        elif k == 3:  # PARAM_SET with a non-ASCII name, and one addressed to another system
            name = bytes(rng.randrange(128, 256) for _ in range(16))
            out.append(v2(mavlink.MAVLINK_MSG_ID_PARAM_SET, struct.pack("<fBB16sB", 1.0, 1, 1, name, 9)))
            out.append(v2(mavlink.MAVLINK_MSG_ID_PARAM_SET, struct.pack("<fBB16sB", 1.0, 99, 1, b"VEH_MASS", 9)))
        elif k == 4:  # command flood with valid CRCs: unsupported, invalid params, another system
            choice = rng.randrange(4)
            if choice == 0:
                pl = command_long(rng.randrange(30000, 40000), [0] * 7)
            elif choice == 1:
                pl = command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, [math.nan] + [0] * 6)
            elif choice == 2:
                pl = command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, [float(rng.randrange(1000, 60000))] + [0] * 6)
            else:
                pl = command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, [0] * 7, target=7)
            out.append(v2(mavlink.MAVLINK_MSG_ID_COMMAND_LONG, pl, seq=i & 0xFF))
        elif k == 5:  # bad CRC
            pl = command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, [0] * 7)
            out.append(v2(mavlink.MAVLINK_MSG_ID_COMMAND_LONG, pl, crc_ok=False))
        elif k == 6:  # truncated: a valid frame cut short
            pl = command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, [0] * 7)
            f = v2(mavlink.MAVLINK_MSG_ID_COMMAND_LONG, pl)
            out.append(f[: rng.randrange(1, len(f) - 1)])
        elif k == 7:  # oversized datagram: a frame followed by kilobytes of junk
            out.append(v2(0, bytes(9)) + os.urandom(rng.randrange(2000, 9000)))
        elif k == 8:  # wrong versions / unknown incompat flags / unknown message ids
            f = bytearray(os.urandom(rng.randrange(8, 280)))
            f[0] = rng.choice([0xFE, 0xFD, 0x55, 0x00])
            out.append(bytes(f))
            out.append(v2(mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_LIST, bytes([99, 1]), incompat=0x80))
            out.append(v2(0xFFFF00 + rng.randrange(256), bytes(8), extra=0))
        else:  # a valid frame with bit flips (CRC now wrong)
            f = bytearray(v2(mavlink.MAVLINK_MSG_ID_SET_MODE, struct.pack("<IBB", 0, 1, 1)))
            for _ in range(rng.randrange(1, 4)):
                f[rng.randrange(len(f))] ^= 1 << rng.randrange(8)
            out.append(bytes(f))
    return out


def test_hostile_flood_while_flying(sitl_factory):
    rng = random.Random(7)
    hostile = pool(rng)
    s = sitl_factory(instances=1)
    v = Vehicle(s.api_remote)
    takeoff(v, timeout=40)
    nxt = [0.0]

    def stream(v):
        if v.sim_s >= nxt[0]:
            x, y, z, yaw = HOLD
            v.send_position(x, y, z, yaw)
            nxt[0] = v.sim_s + 0.05

    stream(v)
    ack = v.set_mode_px4(6)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, ack

    def err(v):
        p = v.pos()
        return math.inf if p is None else math.dist(p, HOLD[:3])

    assert v.pump_until(lambda v: v.mode() == "OFFBOARD" and err(v) < 0.02, timeout=30, every=stream), v.pos()
    errors0 = v.wait("SYS_STATUS", timeout=5).errors_comm

    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
    t0 = time.monotonic()
    worst = 0.0
    for i in range(N):
        sock.sendto(hostile[rng.randrange(len(hostile))], ("127.0.0.1", s.api_bind))
        if i % 40 == 39:
            # Pace by the vehicle's own telemetry (the kernel buffer would otherwise just drop the
            # flood before the parser sees it), and keep the setpoint stream going.
            for _ in range(20):
                if v.recv(timeout=0.0005) is None:
                    break
            stream(v)
            if v.mode() == "OFFBOARD":
                worst = max(worst, err(v))
    flood_s = time.monotonic() - t0
    sock.close()
    print(f"hostile flood: {N} datagrams in {flood_s:.1f} s wall, worst position error {worst * 1000:.2f} mm")
    assert flood_s < 60
    assert s.proc.poll() is None, "sitl died"

    # Our own ACK: the flood's REQUEST_MESSAGE commands get DENIED ACKs addressed to sysid 66,
    # which every peer of the link sees too.
    ack = None
    for _ in range(4):
        v.m.mav.command_long_send(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
        ack = v.wait("COMMAND_ACK", timeout=0.5, cond=lambda a: a.command == mavlink.MAV_CMD_REQUEST_MESSAGE
                     and a.target_system == 245)
        if ack is not None:
            break
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
    t1 = v.sim_s
    assert v.pump_until(lambda v: v.sim_s > t1 + 1.0, timeout=10, every=stream)
    assert v.mode() == "OFFBOARD" and v.armed()
    assert err(v) < 0.05, v.pos()
    assert worst < 0.05, worst
    st = v.wait("SYS_STATUS", cond=lambda m: m.errors_comm > errors0 + 1000, timeout=5)
    assert st is not None
    print(f"SYS_STATUS errors_comm {errors0} -> {st.errors_comm}")
    assert v.pump_until(lambda v: any("malformed" in t for t in v.statustexts), timeout=15, every=stream)
    v.close()
    assert s.proc.poll() is None
    s.stop()
    assert not any("panicked" in line for line in s.stderr_lines), "".join(s.stderr_lines)
