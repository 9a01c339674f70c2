"""MAVProxy's waypoint module against a tiltswarm vehicle (MAVProxy driven non-interactively as in
test_mavproxy.py): `wp load` of a QGC WPL 110 file uploads it (the vehicle's MISSION_REQUEST_INT
answered with MAVProxy's items, MISSION_ACK accepted), and `wp list` downloads the same items
back, field for field."""
import math
import re

from conftest import mavproxy_cmd
from test_mavproxy import Proc

# seq, current, frame, command, p1..p4, x (lat), y (lon), z, autocontinue
ROWS = [
    (0, 1, 3, 22, 0, 0, 0, 0, 0.0, 0.0, 5.0, 1),
    (1, 0, 3, 16, 0, 1.5, 0, 0, 47.3978320, 8.5455940, 5.0, 1),
    (2, 0, 3, 16, 2, 1.5, 0, 90, 47.3978320, 8.5457270, 6.0, 1),
    (3, 0, 3, 19, 3, 0, 0, 0, 47.3977420, 8.5457270, 6.0, 1),
    (4, 0, 2, 178, 1, 3, -1, 0, 0.0, 0.0, 0.0, 1),
    (5, 0, 2, 20, 0, 0, 0, 0, 0.0, 0.0, 0.0, 1),
]

LINE = re.compile(r"^(\d+) (\d+) (-?[\d.]+) (-?[\d.]+) (-?[\d.]+) p1=(-?[\d.]+) p2=(-?[\d.]+) p3=(-?[\d.]+) p4=(-?[\d.]+) "
                  r"cur=(\d) auto=(\d)")


def test_mavproxy_wp_load_qgc_wpl_110_and_wp_list_round_trip(sitl_factory, tmp_path):
    cmd = mavproxy_cmd()
    plan = tmp_path / "plan.txt"
    plan.write_text("QGC WPL 110\n" + "".join("\t".join(str(c) for c in r) + "\n" for r in ROWS))
    s = sitl_factory(instances=1)
    mp = Proc(cmd + [f"--master=udpin:127.0.0.1:{s.gcs_port}", "--no-state", f"--state-basedir={tmp_path}",
                     "--default-modules=wp"])
    try:
        assert mp.expect(r"Detected vehicle 1:1", 20), mp.text()
        mp.send(f"wp load {plan}")
        assert mp.expect(r"Loaded 6 waypoints? from", 10), mp.text()
        assert mp.expect(r"Sent all 6 waypoints", 15), mp.text()
        mp.send("wp list")
        assert mp.expect(r"^20 2 ", 15), mp.text()
        got = [LINE.match(line) for line in mp.out]
        got = [m for m in got if m]
        assert len(got) >= 6, mp.text()
        got = got[-6:]
        for row, m in zip(ROWS, got):
            _, cur, frame, command, p1, p2, p3, p4, x, y, z, auto = row
            g = m.groups()
            assert (int(g[0]), int(g[1])) == (command, frame), (row, g)
            assert abs(float(g[2]) - x) < 2e-7 and abs(float(g[3]) - y) < 2e-7, (row, g)
            assert math.isclose(float(g[4]), z, abs_tol=1e-4), (row, g)
            for k, p in enumerate((p1, p2, p3, p4)):
                assert math.isclose(float(g[5 + k]), p, abs_tol=0.05), (row, g)
            assert (int(g[9]), int(g[10])) == (cur, auto), (row, g)
        assert "Mission upload failed" not in mp.text()
    finally:
        mp.stop()
