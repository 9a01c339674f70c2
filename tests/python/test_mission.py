"""Missions with pymavlink, as a user's script against PX4 SITL does it (the mission
microservice: MISSION_COUNT / MISSION_REQUEST_INT / MISSION_ITEM_INT / MISSION_ACK):

- upload a 6-item mission (takeoff, speed change, 3 waypoints one of them with a hold, Return),
  read it back identical, switch to AUTO.MISSION, see MISSION_ITEM_REACHED for every item in
  order with the vehicle inside each waypoint's acceptance radius, MISSION_CURRENT following,
  and the vehicle back home, landed and disarmed;
- the protocol's edge cases as PX4 answers them: a lost item is requested again, an
  out-of-sequence item is ignored and the expected one re-requested, an upload abandoned by the
  ground station times out and leaves the previous mission, an unsupported command is rejected
  with MAV_MISSION_UNSUPPORTED, and the legacy MISSION_ITEM / MISSION_REQUEST path works.
"""
import math
import struct
import time

from helpers import Vehicle, mavlink

EARTH_R = 6378137.0
SPEEDUP = 3.0


def set_param(v, name, value, tries=10):
    for _ in range(tries):
        v.m.mav.param_set_send(v.sysid, 1, name.encode(), float(value), mavlink.MAV_PARAM_TYPE_REAL32)
        pv = v.wait("PARAM_VALUE", cond=lambda m: m.param_id == name, timeout=0.5)
        if pv is not None and abs(pv.param_value - value) < 1e-4:
            return True
    return False


def home_of(v):
    v.m.mav.command_long_send(v.sysid, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 242, 0, 0, 0, 0, 0, 0)
    h = v.wait("HOME_POSITION", timeout=5)
    assert h is not None
    return h.latitude * 1e-7, h.longitude * 1e-7


def latlon(home, n, e):
    lat0, lon0 = home
    return (lat0 + math.degrees(n / EARTH_R), lon0 + math.degrees(e / (EARTH_R * math.cos(math.radians(lat0)))))


def item(seq, command, frame, p1=0.0, p2=0.0, p3=0.0, p4=0.0, x=0, y=0, z=0.0, current=0):
    """The fields of one MISSION_ITEM_INT (x, y already scaled)."""
    return dict(seq=seq, frame=frame, command=command, current=current, autocontinue=1,
                param1=p1, param2=p2, param3=p3, param4=p4, x=x, y=y, z=z, mission_type=0)


def send_item(v, it):
    v.m.mav.mission_item_int_send(v.sysid, 1, it["seq"], it["frame"], it["command"], it["current"], it["autocontinue"],
                                  it["param1"], it["param2"], it["param3"], it["param4"], it["x"], it["y"], it["z"],
                                  it["mission_type"])


def upload(v, items, timeout=10.0, skip=None):
    """Answers every MISSION_REQUEST(_INT) with the item asked for; returns the MISSION_ACK."""
    v.m.mav.mission_count_send(v.sysid, 1, len(items), 0)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        msg = v.recv(timeout=0.05)
        if msg is None or msg.get_srcSystem() != v.sysid:
            continue
        t = msg.get_type()
        if t in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            send_item(v, items[msg.seq])
        elif t == "MISSION_ACK":
            return msg
    return None


def download(v, timeout=10.0):
    """MISSION_REQUEST_LIST, then MISSION_REQUEST_INT for each item (resent on a miss), MISSION_ACK."""
    for _ in range(3):
        v.m.mav.mission_request_list_send(v.sysid, 1, 0)
        c = v.wait("MISSION_COUNT", timeout=2)
        if c is not None:
            break
    assert c is not None, "no MISSION_COUNT"
    got = []
    for seq in range(c.count):
        for _ in range(5):
            v.m.mav.mission_request_int_send(v.sysid, 1, seq, 0)
            m = v.wait("MISSION_ITEM_INT", cond=lambda m, s=seq: m.seq == s, timeout=timeout / 5)
            if m is not None:
                break
        assert m is not None, f"item {seq} never came"
        got.append(m)
    v.m.mav.mission_ack_send(v.sysid, 1, 0, 0)
    return got


def same(sent, got):
    keys = ("seq", "frame", "command", "current", "autocontinue", "x", "y", "mission_type")
    for k in keys:
        assert getattr(got, k) == sent[k], (k, sent, got)
    for k in ("param1", "param2", "param3", "param4", "z"):
        a, b = sent[k], getattr(got, k)
        assert (math.isnan(a) and math.isnan(b)) or a == b, (k, sent, got)


def six_items(home):
    rel = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    wps = [(8.0, 0.0, 5.0, 0.0), (8.0, 8.0, 6.0, 1.5), (0.0, 8.0, 5.0, 0.0)]
    items = [
        item(0, mavlink.MAV_CMD_NAV_TAKEOFF, rel, p4=math.nan, z=5.0, current=1),
        item(1, mavlink.MAV_CMD_DO_CHANGE_SPEED, mavlink.MAV_FRAME_MISSION, p1=1.0, p2=4.0, p3=-1.0),
    ]
    ned = {}
    for k, (n, e, alt, hold) in enumerate(wps):
        lat, lon = latlon(home, n, e)
        x, y = round(lat * 1e7), round(lon * 1e7)
        items.append(item(2 + k, mavlink.MAV_CMD_NAV_WAYPOINT, rel, p1=hold, p2=1.0, p4=math.nan, x=x, y=y, z=alt))
        # Where the vehicle will be asked to go, from the integers it receives.
        ln, le = x * 1e-7, y * 1e-7
        ned[2 + k] = (math.radians(ln - home[0]) * EARTH_R,
                      math.radians(le - home[1]) * EARTH_R * math.cos(math.radians(home[0])), -alt)
    items.append(item(5, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, mavlink.MAV_FRAME_MISSION))
    return items, ned


def test_six_item_mission_upload_read_back_fly_and_return(sitl_factory):
    s = sitl_factory(instances=1, speedup=SPEEDUP)
    v = Vehicle(s.gcs_port)
    try:
        assert set_param(v, "RTL_RETURN_ALT", 6.0)
        home = home_of(v)
        items, ned = six_items(home)
        ack = upload(v, items)
        assert ack is not None and ack.type == mavlink.MAV_MISSION_ACCEPTED, ack
        got = download(v)
        assert len(got) == 6
        for a, b in zip(items, got):
            same(a, b)
        ack = v.arm()
        assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, ack
        ack = v.set_mode_px4(4, 4)
        assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, ack
        reached, at, currents, max_up = [], {}, [], 0.0
        hold_arrival = None

        def watch(v):
            nonlocal max_up, hold_arrival
            m = v.last.pop("MISSION_ITEM_REACHED", None)
            if m is not None and (not reached or reached[-1] != m.seq):
                reached.append(m.seq)
                at[m.seq] = (v.pos(), v.sim_s)
            c = v.last.pop("MISSION_CURRENT", None)
            if c is not None and (not currents or currents[-1] != c.seq):
                currents.append(c.seq)
            p = v.pos()
            if p is not None:
                max_up = max(max_up, -p[2])
                if hold_arrival is None and math.dist(p, ned[3]) < 1.0:
                    hold_arrival = v.sim_s

        assert v.pump_until(lambda v: v.mode() == "MISSION", timeout=5)
        done = v.pump_until(lambda v: len(reached) == 6 and not v.armed(), timeout=120 / SPEEDUP + 30, every=watch)
        assert done, (reached, v.mode(), v.armed(), v.pos(), v.statustexts[-5:])
        assert reached == [0, 1, 2, 3, 4, 5]
        assert currents[:1] == [0] and currents == sorted(currents), currents
        for seq, p_wp in ned.items():
            assert math.dist(at[seq][0], p_wp) <= 1.0, (seq, at[seq][0], p_wp)
        # Item 3 held 1.5 s (sim) inside its radius before it counted as reached.
        assert at[3][1] - hold_arrival >= 1.5 - 0.1, (at[3][1], hold_arrival)
        # The Return climbed to RTL_RETURN_ALT (6 m), landed at home and disarmed.
        assert 5.8 < max_up < 6.5, max_up
        p = v.pos()
        assert math.hypot(p[0], p[1]) < 0.5 and abs(p[2]) < 0.1, p
    finally:
        v.close()


def base_mission(home):
    rel = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    lat, lon = latlon(home, 5.0, 0.0)
    return [
        item(0, mavlink.MAV_CMD_NAV_TAKEOFF, rel, p4=math.nan, z=3.0, current=1),
        item(1, mavlink.MAV_CMD_NAV_WAYPOINT, rel, p2=1.0, x=round(lat * 1e7), y=round(lon * 1e7), z=3.0),
        item(2, mavlink.MAV_CMD_NAV_LAND, rel, p4=math.nan),
    ]


def requests(v, timeout):
    """MISSION_REQUEST(_INT) seqs seen within `timeout` (wall s)."""
    seen = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m = v.recv(timeout=0.05)
        if m is not None and m.get_srcSystem() == v.sysid and m.get_type() in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            seen.append(m.seq)
    return seen


def test_protocol_edge_cases_as_px4(sitl_factory):
    s = sitl_factory(instances=1)
    v = Vehicle(s.gcs_port)
    try:
        home = home_of(v)
        base = base_mission(home)
        ack = upload(v, base)
        assert ack is not None and ack.type == mavlink.MAV_MISSION_ACCEPTED, ack

        # A lost MISSION_ITEM_INT: the vehicle asks for it again (every 250 ms).
        new = base_mission(latlon(home, 1.0, 1.0))
        v.m.mav.mission_count_send(v.sysid, 1, 3, 0)
        assert v.wait("MISSION_REQUEST_INT", cond=lambda m: m.seq == 0, timeout=2) is not None
        send_item(v, new[0])
        assert v.wait("MISSION_REQUEST_INT", cond=lambda m: m.seq == 1, timeout=2) is not None
        again = requests(v, 0.8)  # item 1 "lost": not sent
        assert again.count(1) >= 2 and set(again) == {1}, again

        # An out-of-sequence item (2 instead of 1): ignored, and 1 asked for again.
        send_item(v, new[2])
        after = requests(v, 0.6)
        assert after and set(after) == {1}, after
        send_item(v, new[1])
        assert v.wait("MISSION_REQUEST_INT", cond=lambda m: m.seq == 2, timeout=2) is not None

        # The ground station gives up: after the 5 s protocol timeout the transfer is abandoned
        # ("Operation timeout") and the previous mission is what a download returns.
        assert v.pump_until(lambda v: "Operation timeout" in v.statustexts, timeout=8), v.statustexts[-3:]
        got = download(v)
        assert len(got) == 3
        for a, b in zip(base, got):
            same(a, b)

        # An unsupported command (DO_SET_SERVO) ends the upload with MAV_MISSION_UNSUPPORTED.
        bad = [dict(base[0]), item(1, mavlink.MAV_CMD_DO_SET_SERVO, mavlink.MAV_FRAME_MISSION, p1=5, p2=1500)]
        ack = upload(v, bad)
        assert ack is not None and ack.type == mavlink.MAV_MISSION_UNSUPPORTED, ack
        # An unsupported frame (BODY_NED) gets MAV_MISSION_UNSUPPORTED_FRAME.
        odd = [dict(base[0], frame=mavlink.MAV_FRAME_BODY_NED)]
        ack = upload(v, odd)
        assert ack is not None and ack.type == mavlink.MAV_MISSION_UNSUPPORTED_FRAME, ack
        assert [m.seq for m in download(v)] == [0, 1, 2]

        # Legacy MISSION_ITEM answers: the vehicle goes on with MISSION_REQUEST and stores them;
        # a legacy download gets MISSION_ITEM floats.
        v.m.mav.mission_count_send(v.sysid, 1, 2, 0)
        stored = []
        deadline = time.monotonic() + 5
        ack = None
        while ack is None and time.monotonic() < deadline:
            m = v.recv(timeout=0.05)
            if m is None or m.get_srcSystem() != v.sysid:
                continue
            if m.get_type() in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
                if m.get_type() == "MISSION_REQUEST":
                    stored.append(m.seq)
                lat, lon = latlon(home, 2.0 * (m.seq + 1), 0.0)
                v.m.mav.mission_item_send(v.sysid, 1, m.seq, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_CMD_NAV_WAYPOINT,
                                          0, 1, 0, 1.0, 0, math.nan, lat, lon, 4.0, 0)
            elif m.get_type() == "MISSION_ACK":
                ack = m
        assert ack is not None and ack.type == mavlink.MAV_MISSION_ACCEPTED, ack
        assert stored == [1], stored
        v.m.mav.mission_request_list_send(v.sysid, 1, 0)
        c = v.wait("MISSION_COUNT", timeout=2)
        assert c is not None and c.count == 2
        for seq in (0, 1):
            v.m.mav.mission_request_send(v.sysid, 1, seq, 0)
            m = v.wait("MISSION_ITEM", cond=lambda m, s=seq: m.seq == s, timeout=2)
            assert m is not None and m.frame == mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
            # The float sent comes back as the same float.
            lat = latlon(home, 2.0 * (seq + 1), 0.0)[0]
            assert m.x == struct.unpack("<f", struct.pack("<f", lat))[0], (m.x, lat)
        v.m.mav.mission_ack_send(v.sysid, 1, 0, 0)
        # A request out of order ends a download with MAV_MISSION_ERROR, as PX4.
        v.m.mav.mission_request_list_send(v.sysid, 1, 0)
        assert v.wait("MISSION_COUNT", timeout=2) is not None
        v.m.mav.mission_request_int_send(v.sysid, 1, 1, 0)
        a = v.wait("MISSION_ACK", timeout=2)
        assert a is not None and a.type == mavlink.MAV_MISSION_ERROR, a

        # MISSION_CLEAR_ALL empties it; AUTO.MISSION is then refused.
        v.m.mav.mission_clear_all_send(v.sysid, 1, 0)
        a = v.wait("MISSION_ACK", timeout=2)
        assert a is not None and a.type == mavlink.MAV_MISSION_ACCEPTED
        v.m.mav.mission_request_list_send(v.sysid, 1, 0)
        c = v.wait("MISSION_COUNT", timeout=2)
        assert c is not None and c.count == 0
        ack = v.set_mode_px4(4, 4)
        assert ack is not None and ack.result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
        assert v.bad == 0
    finally:
        v.close()


def test_fence_and_rally_plans_are_stored_apart_and_the_fence_is_used(sitl_factory):
    s = sitl_factory(instances=1)
    v = Vehicle(s.gcs_port)
    try:
        home = home_of(v)

        def up(items, ty):
            for it in items:
                it["mission_type"] = ty
            v.m.mav.mission_count_send(v.sysid, 1, len(items), ty)
            deadline = time.monotonic() + 5
            while time.monotonic() < deadline:
                m = v.recv(timeout=0.05)
                if m is None or m.get_srcSystem() != v.sysid:
                    continue
                if m.get_type() == "MISSION_REQUEST_INT":
                    assert m.mission_type == ty
                    send_item(v, items[m.seq])
                elif m.get_type() == "MISSION_ACK":
                    return m
            return None

        def down(ty):
            v.m.mav.mission_request_list_send(v.sysid, 1, ty)
            c = v.wait("MISSION_COUNT", cond=lambda m: m.mission_type == ty, timeout=2)
            assert c is not None
            got = []
            for seq in range(c.count):
                v.m.mav.mission_request_int_send(v.sysid, 1, seq, ty)
                m = v.wait("MISSION_ITEM_INT", cond=lambda m, q=seq: m.seq == q, timeout=2)
                assert m is not None and m.mission_type == ty
                got.append(m)
            v.m.mav.mission_ack_send(v.sysid, 1, 0, ty)
            return got

        fence = []
        for k, (n, e) in enumerate([(-4.0, -4.0), (4.0, -4.0), (4.0, 4.0), (-4.0, 4.0)]):
            lat, lon = latlon(home, n, e)
            fence.append(item(k, mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, mavlink.MAV_FRAME_GLOBAL_INT,
                              p1=4, x=round(lat * 1e7), y=round(lon * 1e7)))
        lat, lon = latlon(home, 2.0, 2.0)
        rally = [item(0, mavlink.MAV_CMD_NAV_RALLY_POINT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                      x=round(lat * 1e7), y=round(lon * 1e7), z=10.0)]
        mission = base_mission(home)
        for items, ty in ((mission, 0), (fence, 1), (rally, 2)):
            a = up(items, ty)
            assert a is not None and a.type == mavlink.MAV_MISSION_ACCEPTED and a.mission_type == ty, (ty, a)
        # A triangle needs 3 vertices: a polygon of 2 is refused (MAV_MISSION_ERROR, as PX4).
        two = [dict(fence[0], param1=2), dict(fence[1], param1=2, seq=1)]
        a = up(two, 1)
        assert a is not None and a.type == mavlink.MAV_MISSION_ERROR, a
        for items, ty in ((mission, 0), (fence, 1), (rally, 2)):
            got = down(ty)
            assert len(got) == len(items), (ty, got)
            for x, y in zip(items, got):
                same(x, y)
        # The fence is in force: a position setpoint outside the square is rejected.
        v.send_position(6.0, 0.0, -2.0, 0.0)
        assert v.pump_until(lambda v: any(t.startswith("Setpoint rejected (outside geofence)") for t in v.statustexts),
                            timeout=3), v.statustexts
        # Clearing only the fence leaves the mission and the rally point.
        v.m.mav.mission_clear_all_send(v.sysid, 1, 1)
        a = v.wait("MISSION_ACK", timeout=2)
        assert a is not None and a.type == mavlink.MAV_MISSION_ACCEPTED and a.mission_type == 1
        assert (len(down(0)), len(down(1)), len(down(2))) == (3, 0, 1)
    finally:
        v.close()
