"""Return (AUTO.RTL) end to end, like a user's pymavlink script against PX4 SITL: from 20 m away
MAV_CMD_NAV_RETURN_TO_LAUNCH (and DO_SET_MODE 4/5, QGC's and MAVSDK's way) climbs to
RTL_RETURN_ALT before flying home, lands within 0.5 m of home and disarms; with NAV_DLL_ACT = 2
a lost ground station makes the vehicle return the same way."""
import math

import pytest

from helpers import Vehicle, mavlink
from test_failsafe_gcs import Script, custom_mode, fly_offboard, set_param

RTL = (4 << 16) | (5 << 24)  # PX4 AUTO.RTL custom_mode


def watch_return(v, script, start_r, timeout):
    """Until disarmed: (highest altitude, lowest altitude once the vehicle had left its spot)."""
    state = {"max_up": 0.0, "up_leaving": None}

    def every(v):
        script(v)
        p = v.pos()
        up, r = -p[2], math.hypot(p[0], p[1])
        state["max_up"] = max(state["max_up"], up)
        if r < start_r - 0.5 and state["up_leaving"] is None:
            state["up_leaving"] = up

    assert v.pump_until(lambda v: not v.armed(), timeout=timeout, every=every), (v.mode(), v.pos(), v.statustexts[-4:])
    return state["max_up"], state["up_leaving"]


@pytest.mark.parametrize("how", ["NAV_RETURN_TO_LAUNCH", "DO_SET_MODE"])
def test_return_from_20_m_climbs_flies_home_lands_and_disarms(sitl_factory, how):
    s = sitl_factory(instances=1, speedup=3.0)
    v = Vehicle(s.api_remote)
    try:
        script = Script(v)
        assert set_param(v, "RTL_RETURN_ALT", 8.0)
        fly_offboard(v, script, (20.0, 0.0, -3.0, 0.0), timeout=60)
        script.target = None  # the offboard script stops; the mode command alone does the rest
        if how == "NAV_RETURN_TO_LAUNCH":
            ack = v.command(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)
        else:
            ack = v.set_mode_px4(4, 5)
        assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, ack
        assert v.pump_until(lambda v: custom_mode(v) == RTL, timeout=5, every=script)
        assert v.mode() == "RTL"
        max_up, up_leaving = watch_return(v, script, 20.0, timeout=60)
        print(f"Return ({how}): highest {max_up:.2f} m, {up_leaving:.2f} m up when it left; landed at {v.pos()}")
        assert 7.8 <= max_up <= 8.5, max_up
        assert up_leaving >= 7.5, f"flew home before climbing: {up_leaving}"
        p = v.pos()
        assert math.hypot(p[0], p[1]) < 0.5 and abs(p[2]) < 0.1, p
        assert "Return: landing" in v.statustexts, v.statustexts
    finally:
        v.close()


def test_nav_dll_act_2_returns_when_the_gcs_is_lost(sitl_factory):
    s = sitl_factory(instances=1, speedup=2.0)
    v = Vehicle(s.api_remote)
    g = Vehicle(s.gcs_port)
    try:
        assert set_param(v, "NAV_DLL_ACT", 2, int32=True)
        assert set_param(v, "COM_DL_LOSS_T", 5, int32=True)
        assert set_param(v, "RTL_RETURN_ALT", 5.0)
        script = Script(v, gcs=g)
        fly_offboard(v, script, (6.0, 0.0, -3.0, 0.0))
        script.gcs_alive = False
        assert v.pump_until(lambda v: custom_mode(v) == RTL, timeout=20, every=script), v.mode()
        assert v.pump_until(lambda v: "Failsafe: GCS lost, activating return" in v.statustexts, timeout=3, every=script)
        max_up, up_leaving = watch_return(v, script, 6.0, timeout=60)
        assert 4.8 <= max_up <= 5.5 and up_leaving >= 4.5, (max_up, up_leaving)
        p = v.pos()
        assert math.hypot(p[0], p[1]) < 0.5 and abs(p[2]) < 0.1, p
    finally:
        v.close()
        g.close()
