"""Injected link faults (issue 7): `sitl --api-loss 20` drops about a fifth of the API link's
datagrams in each direction (the telemetry rate falls by about 20 %, commands still get their
ACK when resent); SIM_* params change the faults at run time; latency delays both directions."""
import math
import statistics
import time

from helpers import Vehicle, mavlink


def lp_rate(v, sim_s=10.0):
    """LOCAL_POSITION_NED frames received per second of vehicle time (from time_boot_ms)."""
    first = v.wait("LOCAL_POSITION_NED", timeout=5)
    assert first is not None
    t0, n, last = first.time_boot_ms, 0, first.time_boot_ms
    deadline = time.monotonic() + 3 * sim_s + 10
    while last - t0 < sim_s * 1000 and time.monotonic() < deadline:
        m = v.recv(timeout=0.05)
        if m is not None and m.get_type() == "LOCAL_POSITION_NED" and m.get_srcSystem() == v.sysid:
            n += 1
            last = m.time_boot_ms
    return n / ((last - t0) / 1000.0)


def set_param(v, name, value, tries=20):
    for _ in range(tries):
        v.m.mav.param_set_send(v.sysid, 1, name.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32)
        pv = v.wait("PARAM_VALUE", cond=lambda m: m.param_id == name, timeout=0.3)
        if pv is not None and abs(pv.param_value - value) < 1e-3:
            return True
    return False


def test_loss_lowers_telemetry_rate_and_commands_survive_with_retries(sitl_factory):
    s = sitl_factory(instances=1, extra=["--api-loss", "20", "--fault-seed", "5"])
    v = Vehicle(s.api_remote)
    r20 = lp_rate(v)
    # Commands: each try succeeds with p = 0.8 * 0.8 (command in, ACK out); resend like MAVSDK.
    tries_used = []
    for _ in range(20):
        for k in range(1, 11):
            ack = v.command(mavlink.MAV_CMD_REQUEST_MESSAGE, 148, timeout=0.3, tries=1)
            if ack is not None:
                break
        assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
        tries_used.append(k)
    assert set_param(v, "SIM_API_LOSS", 0.0)
    r0 = lp_rate(v)
    ratio = r20 / r0
    print(f"LOCAL_POSITION_NED rate: {r0:.1f}/s clean, {r20:.1f}/s at 20 % loss (ratio {ratio:.3f}); "
          f"command tries: mean {statistics.mean(tries_used):.2f}, max {max(tries_used)}")
    assert abs(r0 - 50.0) < 2.5
    # 500 frames at p = 0.8: sigma of the ratio 0.018; 4 sigma.
    assert abs(ratio - 0.8) < 0.072, ratio
    # Expected tries 1 / 0.64 = 1.56; some command needed a resend.
    assert max(tries_used) >= 2


def test_latency_delays_both_directions(sitl_factory):
    s = sitl_factory(instances=1)
    v = Vehicle(s.api_remote)
    assert set_param(v, "SIM_API_LAT_MS", 100.0)
    rtts = []
    for _ in range(8):
        t0 = time.monotonic()
        ack = v.command(mavlink.MAV_CMD_REQUEST_MESSAGE, 148, timeout=2.0, tries=1)
        assert ack is not None
        rtts.append(time.monotonic() - t0)
    med = statistics.median(rtts)
    print(f"COMMAND_ACK round trip with 100 ms latency each way: median {med * 1e3:.0f} ms")
    # 100 ms in + 100 ms out; the vehicle answers within a stepping iteration (a few ms).
    assert 0.2 <= med < 0.3, rtts
    assert math.isfinite(med)
