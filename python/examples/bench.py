"""Throughput of the Python package, printed beside `sitl bench` run in the same session.

- Fleet at 10,000 vehicles (the `sitl bench` set-up: hovering, each chasing a setpoint 0.5 m
  away), k steps per call (one `Fleet.step(sp, steps=k)`) and one call per step (crazyflow-style
  `for _ in range(k): fleet.step(sp)`), wall and on-CPU (thread CPU time) steps/s, and the
  per-call overhead those two give; the same at 1 vehicle, where the overhead dominates.
- The same at 10,000 vehicles with the `vision` profile (simulated sensors and the EKF that
  the SMC flies on), beside `sitl bench --profile vision`.
- The 6-agent formation env (tiltswarm.envs.formation_v0): env steps/s with the (19) baseline
  and with random residual actions.

On a shared machine, compare the figures of one run with each other (the ratios), not with
another run's: the cpu columns are what one core gives, the wall ones include waiting.

    python python/examples/bench.py [--steps 1000] [--repeats 3] [--sitl target/release/sitl]
"""

import argparse
import os
import statistics
import subprocess
import time
from pathlib import Path

import numpy as np

import tiltswarm
from tiltswarm.envs import formation_v0

REPO = Path(__file__).resolve().parents[2]


def sitl_bench(binary, vehicles, steps, repeats, profile="ideal"):
    """`sitl bench --profile P` at these sizes: {vehicles: (wall steps/s, cpu steps/s or None)}."""
    out = subprocess.run(
        [str(binary), "bench", "--vehicles", ",".join(map(str, vehicles)), "--steps", str(steps), "--repeats", str(repeats),
         "--profile", profile],
        capture_output=True, text=True, check=True, timeout=1800,
    ).stdout
    lines = out.splitlines()
    col = {name: k for k, name in enumerate(lines[0].split())}
    rows = {}
    for line in lines[1:]:
        f = line.split()
        cpu = f[col["cpu_steps_per_s"]]
        rows[int(f[col["vehicles"]])] = (float(f[col["steps_per_s_median"]]), None if cpu == "n/a" else float(cpu))
    return rows


def bench_fleet(n, steps, repeats, per_call, profile="ideal"):
    """Median (wall, cpu) vehicle-steps/s of a fresh fleet per repeat, set up as sitl bench."""
    i = np.arange(n)
    pos = np.stack([2.0 * (i % 100), 2.0 * (i // 100), np.full(n, -2.0)], axis=1)
    sp = np.concatenate([pos + [0.5, -0.3, -0.2], np.tile([0.0, 0.0, 0.1], (n, 1))], axis=1)
    wall, cpu = [], []
    for _ in range(repeats):
        fleet = tiltswarm.Fleet(n, positions=pos, profile=profile)
        w0, c0 = time.perf_counter(), time.thread_time()
        if per_call:
            for _ in range(steps):
                fleet.step(sp)
        else:
            fleet.step(sp, steps=steps)
        w, c = time.perf_counter() - w0, time.thread_time() - c0
        wall.append(n * steps / w)
        cpu.append(n * steps / c if c > 0 else float("nan"))
    return statistics.median(wall), statistics.median(cpu)


def bench_env(policy, steps, seed=0):
    env = formation_v0.parallel_env(action_mode="residual")
    env.reset(seed=seed)
    for a in env.agents:
        env.action_space(a).seed(seed)
    done = 0
    w0, c0 = time.perf_counter(), time.thread_time()
    while done < steps:
        if not env.agents:
            env.reset()
        env.step(policy(env))
        done += 1
    return steps / (time.perf_counter() - w0), steps / (time.thread_time() - c0), env


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--vehicles", type=int, default=10_000)
    ap.add_argument("--steps", type=int, default=1000, help="steps per vehicle per repeat (sitl bench --steps)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--env-steps", type=int, default=2000)
    default_bin = Path(os.environ.get("TILTSWARM_BIN_DIR", REPO / "target" / "release")) / "sitl"
    ap.add_argument("--sitl", type=Path, default=default_bin)
    a = ap.parse_args()

    n, k = a.vehicles, a.steps
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} (a loaded machine lowers the wall figures; compare within this run)")
    print(f"{'what':<44} {'wall steps/s':>14} {'cpu steps/s':>14}")
    ref = sitl_bench(a.sitl, [n], k, a.repeats)
    # One vehicle-step is ~0.3 us: 100 k steps make the 1-vehicle runs long enough to time.
    k1 = 100 * k
    ref.update(sitl_bench(a.sitl, [1], k1, a.repeats))
    ref_vision = sitl_bench(a.sitl, [n], k, a.repeats, profile="vision")
    rows = [
        (f"sitl bench, {n} vehicles", *ref[n]),
        (f"Fleet, {n} vehicles, {k} steps per call", *bench_fleet(n, k, a.repeats, per_call=False)),
        (f"Fleet, {n} vehicles, 1 step per call", *bench_fleet(n, k, a.repeats, per_call=True)),
        ("sitl bench, 1 vehicle", *ref[1]),
        (f"Fleet, 1 vehicle, {k1} steps per call", *bench_fleet(1, k1, a.repeats, per_call=False)),
        ("Fleet, 1 vehicle, 1 step per call", *bench_fleet(1, k1, a.repeats, per_call=True)),
        (f"sitl bench --profile vision, {n} vehicles", *ref_vision[n]),
        (f"Fleet vision, {n} vehicles, {k} steps/call", *bench_fleet(n, k, a.repeats, per_call=False, profile="vision")),
    ]
    for what, w, c in rows:
        print(f"{what:<44} {w:>14,.0f} {'n/a' if c is None else format(c, ',.0f'):>14}")
    sitl_w, sitl_c = ref[n]
    batched_w, batched_c = rows[1][1], rows[1][2]
    if sitl_c:
        print(f"Fleet ({k} steps per call) / sitl bench at {n} vehicles, cpu: {batched_c / sitl_c:.3f}; wall: {batched_w / sitl_w:.3f}")
    (vis_sitl_w, vis_sitl_c), (vis_w, vis_c) = ref_vision[n], rows[7][1:]
    if vis_sitl_c:
        print(f"vision: Fleet / sitl bench at {n} vehicles, cpu: {vis_c / vis_sitl_c:.3f}; wall: {vis_w / vis_sitl_w:.3f}; "
              f"vision / ideal Fleet cpu: {vis_c / batched_c:.3f}")
    for label, kw, pw, vehicles in [(f"{n} vehicles", rows[1], rows[2], n), ("1 vehicle", rows[4], rows[5], 1)]:
        # One call per step pays the call once per step; k steps per call once per k steps.
        overhead_us = (vehicles / pw[2] - vehicles / kw[2]) * 1e6
        print(f"per-call overhead at {label} (cpu): {overhead_us:.2f} us per Fleet.step call")

    print()
    print(f"{'formation_v0 (6 agents, 50 Hz, 20 physics steps per env step)':<62} {'wall':>10} {'cpu':>10}")
    for label, policy in [
        ("(19) baseline (residual 0)", lambda e: e.baseline_actions()),
        ("random residual actions", lambda e: {ag: e.action_space(ag).sample() for ag in e.agents}),
    ]:
        w, c, env = bench_env(policy, a.env_steps)
        print(f"{'env steps/s, ' + label:<62} {w:>10,.0f} {c:>10,.0f}")


if __name__ == "__main__":
    main()
