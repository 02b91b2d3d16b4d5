"""Speed of the default method ``robust``: offline per sample and the streaming step.

Prints one table: for each session (shipped arm, default presets; 100 Hz and
the rates the issue names), the offline time per sample (median over
repeats of the whole estimate divided by its samples) and the median
streaming step, each in µs and as a ratio to one
``pinocchio.framesForwardKinematics`` call measured in the same run, beside
the targets (offline ≤ 50 µs, streaming ≤ 100 µs median). The last columns
time the streaming step with a fixed lag of :data:`LAG` seconds
(``RobustEstimator(..., lag=LAG)``: the fixed-lag smoother and a second
derivative window).

    python benchmarks/bench_robust.py [--quick]
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

import armik_pin as ap
from timing import fk_us, median_us

SESSIONS = (
    ("reach_forward", 100.0),
    ("random_reaches", 100.0),
    ("circle_drawing", 100.0),
    ("random_reaches", 50.0),
    ("random_reaches", 1000.0),
)

#: Fixed lag [s] of the last columns.
LAG = 0.25


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="two sessions, fewer repeats")
    p.add_argument("--repeats", type=int, default=5, help="offline repeats per session (median)")
    args = p.parse_args(argv)
    warnings.simplefilter("ignore")
    arm = ap.ArmModel.default()
    sessions = SESSIONS[:2] if args.quick else SESSIONS
    repeats = 2 if args.quick else args.repeats
    print("FK: one framesForwardKinematics call, measured just before each session (the ratios use it);")
    print("offline: median over repeats of the whole estimate per sample, wall and CPU (process) time;")
    print("stream: median step (wall). Compilation and caches are warmed up before the timing.")
    print(f"{'session':<24}{'samples':>8}{'FK µs':>7}{'offline µs':>12}{'x FK':>7}{'CPU µs':>8}{'stream µs':>11}{'x FK':>7}{'lag µs':>9}{'x FK':>7}")
    off_all, st_all, cpu_all, fk_all, lag_all = [], [], [], [], []
    for task, rate in sessions:
        duration = 3.0 if rate >= 1000 else None
        rec = ap.simulate_session(arm, task=task, seed=0, rate=rate, duration=duration)
        ap.estimate(arm, rec)  # warm-up (caches, imports, the compiled kernels)
        fk = fk_us(arm, n=5000)
        per, cpu = [], []
        for _ in range(repeats):
            t0, c0 = time.perf_counter(), time.process_time()
            ap.estimate(arm, rec)
            per.append((time.perf_counter() - t0) / len(rec) * 1e6)
            cpu.append((time.process_time() - c0) / len(rec) * 1e6)
        off, off_cpu = float(np.median(per)), float(np.median(cpu))
        est = ap.RobustEstimator(arm, rate=rate)
        poses = list(zip(rec.hand_position, rec.hand_quaternion))
        step = median_us(lambda i: est.step(poses[i], rec.acc_a[i], rec.acc_b[i]), len(rec))
        lagged = ap.RobustEstimator(arm, rate=rate, lag=LAG)
        lag_step = median_us(lambda i: lagged.step(poses[i], rec.acc_a[i], rec.acc_b[i]), len(rec))
        lag_all.append(lag_step)
        off_all.append(off)
        cpu_all.append(off_cpu)
        st_all.append(step)
        fk_all.append(fk)
        name = f"{task} {rate:g} Hz"
        print(f"{name:<24}{len(rec):>8}{fk:>7.2f}{off:>12.1f}{off / fk:>7.1f}{off_cpu:>8.1f}{step:>11.1f}{step / fk:>7.1f}{lag_step:>9.1f}{lag_step / fk:>7.1f}")
    off_m, st_m, cpu_m, fk_m, lag_m = (float(np.median(v)) for v in (off_all, st_all, cpu_all, fk_all, lag_all))
    ratio_off = float(np.median(np.array(off_all) / np.array(fk_all)))
    ratio_st = float(np.median(np.array(st_all) / np.array(fk_all)))
    ratio_lag = float(np.median(np.array(lag_all) / np.array(fk_all)))
    print(f"{'median':<24}{'':>8}{fk_m:>7.2f}{off_m:>12.1f}{ratio_off:>7.1f}{cpu_m:>8.1f}{st_m:>11.1f}{ratio_st:>7.1f}"
          f"{lag_m:>9.1f}{ratio_lag:>7.1f}")  # fmt: skip
    print(f"target offline <= 50 µs/sample: {'met' if off_m <= 50 else 'NOT met'}; "
          f"streaming <= 100 µs median: {'met' if st_m <= 100 else 'NOT met'} "
          f"(with a {LAG:g} s lag: {'met' if lag_m <= 100 else 'NOT met'})")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
