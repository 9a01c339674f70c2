"""tiltswarm.identify_channel on data from the core itself: the x channel of a hovering vehicle
under the `offboard identify` excitation is fitted as an NI second-order model whose DC gain is
1 (the SMC holds the setpoint exactly: no steady-state error), with the validation fit high; and
bad data raises."""
import numpy as np
import pytest

import tiltswarm

TS = 0.02


def square(t, period):
    return np.where(np.mod(t, period) < period / 2.0, 1.0, -1.0)


def response(u):
    fleet = tiltswarm.Fleet(1, positions=np.array([[0.0, 0.0, -3.0]]))
    y0 = fleet.outputs[0].copy()
    y = np.empty(len(u))
    for k, off in enumerate(u):
        y[k] = fleet.outputs[0, 0] - y0[0]
        sp = y0.copy()
        sp[0] += off
        fleet.step(sp.reshape(1, 6), steps=round(TS / fleet.dt))
    return y


def test_identified_x_channel_is_ni_with_unit_dc_gain():
    t = np.arange(0.0, 26.0, TS)
    u = 0.5 * (square(t, 4.0) + square(t, 13.0)) / 2
    tv = np.arange(0.0, 14.0, TS)
    uv = 0.25 * square(tv, 7.0)
    fit = tiltswarm.identify_channel(u, response(u), TS, uv, response(uv), name="x")
    num, den = fit["num"], fit["den"]
    assert len(den) == 3 and den[0] == 1.0
    assert num[-1] / den[-1] == pytest.approx(1.0, abs=0.05)  # DC gain
    assert fit["properties"]["ni"]["verdict"] is True
    assert fit["fit_validation"] > 85.0


def test_identify_bad_input():
    u = np.zeros(100)
    with pytest.raises(ValueError, match="u_val"):
        tiltswarm.identify_channel(u, u, TS, u_val=u)
    with pytest.raises(ValueError, match=r"y\[3\] = NaN"):
        y = np.zeros(100)
        y[3] = np.nan
        tiltswarm.identify_channel(u, y, TS)
    with pytest.raises(ValueError, match="ts = -1"):
        tiltswarm.identify_channel(u, u, -1.0)
    with pytest.raises(ValueError, match="samples"):
        tiltswarm.identify_channel(u, np.zeros(99), TS)
    with pytest.raises(ValueError, match="identifying channel x"):
        tiltswarm.identify_channel(u, u, TS)  # no excitation: nothing to identify
