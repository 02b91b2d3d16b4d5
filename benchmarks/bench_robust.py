"""Speed of the default method ``robust``: offline per sample and the streaming step.

Prints one table: for each session (shipped arm, default presets; 100 Hz and
the rates the issue names), the offline time per sample (median over
repeats of the whole estimate divided by its samples) and the median
streaming step, each in µs and as a ratio to one
``pinocchio.framesForwardKinematics`` call measured in the same run, beside
the targets (offline ≤ 50 µs, streaming ≤ 100 µs median).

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


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="two sessions, fewer repeats")
    p.add_argument("--repeats", type=int, default=5, help="offline repeats per session (median)")
    args = p.parse_args(argv)
    warnings.simplefilter("ignore")
    arm = ap.ArmModel.default()
    sessions = SESSIONS[:2] if args.quick else SESSIONS
    repeats = 2 if args.quick else args.repeats
    fk = fk_us(arm)
    print(f"one framesForwardKinematics call: {fk:.2f} µs (median)")
    print(f"{'session':<26}{'samples':>8}{'offline µs/sample':>19}{'x FK':>8}{'stream µs/step':>16}{'x FK':>8}")
    off_all, st_all = [], []
    for task, rate in sessions:
        duration = 3.0 if rate >= 1000 else None
        rec = ap.simulate_session(arm, task=task, seed=0, rate=rate, duration=duration)
        ap.estimate(arm, rec)  # warm-up (caches, imports)
        per = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            ap.estimate(arm, rec)
            per.append((time.perf_counter() - t0) / len(rec) * 1e6)
        off = float(np.median(per))
        est = ap.RobustEstimator(arm, rate=rate)
        poses = list(zip(rec.hand_position, rec.hand_quaternion))
        step = median_us(lambda i: est.step(poses[i], rec.acc_a[i], rec.acc_b[i]), len(rec))
        off_all.append(off)
        st_all.append(step)
        name = f"{task} {rate:g} Hz"
        print(f"{name:<26}{len(rec):>8}{off:>19.1f}{off / fk:>8.1f}{step:>16.1f}{step / fk:>8.1f}")
    off_m, st_m = float(np.median(off_all)), float(np.median(st_all))
    print(f"{'median':<26}{'':>8}{off_m:>19.1f}{off_m / fk:>8.1f}{st_m:>16.1f}{st_m / fk:>8.1f}")
    print(f"target offline <= 50 µs/sample: {'met' if off_m <= 50 else 'NOT met'}; "
          f"streaming <= 100 µs median: {'met' if st_m <= 100 else 'NOT met'}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
