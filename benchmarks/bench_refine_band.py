"""Method ``refined`` with the elbow-height band against ``analytic`` and the exact equality.

Sessions: every task of :data:`armik_pin.sim.tasks.TASKS` with the default
presets (ADXL202 accelerometers with calibration errors, robot-encoder hand
pose), a few seeds. For each method: per-joint RMS error [deg] of the worst
session, the share of samples more than 5 deg off on some joint, the largest
per-joint excess of its RMS over analytic's (refined must not be worse than
the closed form on consistent data), samples that needed a solve, and the
median time per session with its ratio to one
``pinocchio.framesForwardKinematics`` call measured in the same run.

Run: ``python benchmarks/bench_refine_band.py [--seeds 2] [--duration 4]``.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from timing import fk_us  # noqa: E402

import armik_pin as ap  # noqa: E402
from armik_pin.metrics import angle_error  # noqa: E402
from armik_pin.sim.tasks import TASKS  # noqa: E402

METHODS = {
    "analytic": dict(method="analytic"),
    "refined (band 3 sigma_h)": dict(method="refined"),
    "refined (equality)": dict(method="refined", height_band=0.0),
}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--duration", type=float, default=4.0)
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore")
    arm = ap.ArmModel.default()
    for kw in METHODS.values():  # build and compile once, outside the timings
        ap.estimate(arm, ap.simulate_session(arm, duration=0.5), **kw)
    fk = fk_us(arm)
    rms = {m: [] for m in METHODS}
    far = {m: [] for m in METHODS}
    times = {m: [] for m in METHODS}
    solved = {m: 0 for m in METHODS}
    total = 0
    for task in TASKS:
        for seed in range(args.seeds):
            rec = ap.simulate_session(arm, task=task, duration=args.duration, seed=seed)
            q_ref = rec.reference_array(arm.joint_names)
            total += len(rec)
            for name, kw in METHODS.items():
                t0 = time.perf_counter()
                est = ap.estimate(arm, rec, **kw)
                times[name].append(time.perf_counter() - t0)
                err = np.degrees(np.abs(angle_error(est.q, q_ref)))
                ok = np.all(np.isfinite(err), axis=1)
                rms[name].append(np.sqrt(np.mean(err[ok] ** 2, axis=0)))
                far[name].append(np.mean(np.any(err[ok] > 5.0, axis=1)))
                solved[name] += int(np.sum(est.extra.get("refined", np.zeros(len(rec), dtype=bool))))
    base = np.array(rms["analytic"])
    print(f"{len(TASKS)} tasks x {args.seeds} seeds, {args.duration:g} s each ({total} samples); "
          f"one framesForwardKinematics: {fk:.2f} us")  # fmt: skip
    header = f"{'method':<26}{'worst RMS per joint [deg]':<50}{'>5 deg':>8}{'max excess':>12}{'solved':>9}{'median [s]':>12}{'ratio to FK':>13}"
    print(header)
    for name in METHODS:
        r = np.array(rms[name])
        worst = r.max(axis=0)
        excess = float((r - base).max())
        med = float(np.median(times[name]))
        cells = " ".join(f"{x:5.2f}" for x in worst)
        print(f"{name:<26}{cells:<50}{100 * max(far[name]):7.1f}%{excess:12.3f}{solved[name]:9d}{med:12.3f}{med * 1e6 / fk:13.0f}")
    print("max excess: largest per-joint RMS above analytic's in any session [deg] (<= 0: never worse)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
