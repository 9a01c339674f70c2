"""Identify, analyse, fly -- in Python, on the Rust core.

1. Identify: a hovering tricopter of the pure core (tiltswarm.Fleet) gets the excitation of
   `offboard identify` on each channel (square waves of periods 4 s and 13 s, amplitude 0.5 m /
   0.1 rad, then a 7 s validation wave), sampled at 50 Hz; tiltswarm.identify_channel fits each
   channel under the NI lemma.
2. Analyse: the case-study scenario with the identified model inlined, through tiltswarm.analyze
   (the object `offboard analyze --json` prints): channel verdicts and beta*.
3. Fly: the 6-agent formation env (tiltswarm.envs.formation_v0) with that scenario, once with
   the (19) baseline and once with a random residual policy, with the throughput printed.

Run from the repository root:  python python/examples/identify_analyze_fly.py
"""

import time
import tomllib
from pathlib import Path

import numpy as np

import tiltswarm
from tiltswarm.envs import formation_v0

REPO = Path(__file__).resolve().parents[2]
CHANNELS = ["x", "y", "z", "roll", "pitch", "yaw"]
TS = 0.02  # sample time (s), as `offboard identify --ts`
AMPLITUDE = [0.5, 0.5, 0.5, 0.1, 0.1, 0.1]  # m, m, m, rad, rad, rad
PERIODS = [4.0, 13.0]  # estimation square waves (s)
VALIDATION_PERIOD = 7.0  # s
HOVER = np.array([0.0, 0.0, -3.0])


def square(t, period):
    return np.where(np.mod(t, period) < period / 2.0, 1.0, -1.0)


def excitation(c):
    """Setpoint offsets of channel c at 50 Hz: estimation (two cycles of the longest period,
    mean of the square waves) then validation (two cycles, half amplitude)."""
    est_t = np.arange(0.0, 2 * max(PERIODS), TS)
    val_t = np.arange(0.0, 2 * VALIDATION_PERIOD, TS)
    est = AMPLITUDE[c] * np.mean([square(est_t, p) for p in PERIODS], axis=0)
    val = AMPLITUDE[c] / 2 * square(val_t, VALIDATION_PERIOD)
    return est, val


def fly_channel(c, offsets):
    """Hold each offset for one sample period on a fresh hovering vehicle; sample the output."""
    fleet = tiltswarm.Fleet(1, positions=HOVER.reshape(1, 3))
    hover_out = fleet.outputs[0].copy()
    steps = round(TS / fleet.dt)
    y = np.empty(len(offsets))
    for k, off in enumerate(offsets):
        sp = hover_out.copy()
        sp[c] += off
        y[k] = fleet.outputs[0, c] - hover_out[c]  # sampled at the start of the hold (ZOH data)
        fleet.step(sp.reshape(1, 6), steps=steps)
    return y


def identify():
    model = {}
    print("1. identification (NI-constrained, order 2, Ts = 0.02 s)")
    for c, name in enumerate(CHANNELS):
        est, val = excitation(c)
        fit = tiltswarm.identify_channel(est, fly_channel(c, est), TS, val, fly_channel(c, val), name=name)
        model[name] = {"num": fit["num"], "den": fit["den"]}
        props = fit["properties"]
        print(
            f"   {name:<6} num {np.array2string(np.array(fit['num']), precision=4)}"
            f"  den {np.array2string(np.array(fit['den']), precision=4)}"
            f"  fit {fit['fit_estimation']:.1f} % / validation {fit['fit_validation']:.1f} %"
            f"  NI {props['ni']['verdict']}"
        )
    return model


def scenario_with(model):
    d = tomllib.loads((REPO / "scenarios" / "paper-case-study.toml").read_text())
    del d["plant"]["model"]
    d["plant"].update(model)
    return d


def analyse(scn):
    rep = tiltswarm.analyze(scn)
    print("2. analysis (tiltswarm.analyze = offboard analyze --json)")
    props = ["ni", "sni", "passive", "strictly_passive"]
    print(f"   {'':<6} {'plant: ' + ' '.join(f'{p:>7.7}' for p in props):<40} controller: " + " ".join(f"{p:>7.7}" for p in props))
    for ch in rep["channels"]:
        plant = " ".join(f"{str(ch['plant'][p]['verdict']):>7}" for p in props)
        ctrl = " ".join(f"{str(ch['controller'][p]['verdict']):>7}" for p in props)
        print(f"   {ch['name']:<6} {'       ' + plant:<40}             {ctrl}")
    print(f"   beta* = {rep['beta_star']:.3f} (critical channel {rep['critical_channel']}), stable at beta = {rep['beta']}: {rep['stable_at_beta']}")
    return rep


def rollout(env, policy, seed):
    obs, _ = env.reset(seed=seed)
    for a in env.agents:
        env.action_space(a).seed(seed)
    steps, t0, last = 0, time.perf_counter(), None
    while env.agents:
        obs, rew, term, trunc, info = env.step(policy(env))
        steps += 1
        last = (info, term)
    wall = time.perf_counter() - t0
    info, term = last
    err = max(i["error_m"] for i in info.values())
    return steps, wall, err, any(term.values()), info


def fly(scn):
    print("3. flight in tiltswarm.envs.formation_v0 (6 agents, 50 Hz control, 1 kHz physics)")
    env = formation_v0.parallel_env(scenario=scn, action_mode="residual")
    for label, policy in [
        ("(19) baseline", lambda e: e.baseline_actions()),
        ("random residual", lambda e: {a: e.action_space(a).sample() for a in e.agents}),
    ]:
        steps, wall, err, failed, info = rollout(env, policy, seed=0)
        print(
            f"   {label:<16} {steps} steps in {wall:.2f} s = {steps / wall:,.0f} env steps/s"
            f" ({steps * env.n * env.substeps / wall:,.0f} vehicle steps/s);"
            f" final max error {err:.3g} m{', terminated (formation failed)' if failed else ''}"
        )


def main():
    model = identify()
    scn = scenario_with(model)
    analyse(scn)
    fly(scn)


if __name__ == "__main__":
    main()
