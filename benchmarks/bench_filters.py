"""Accuracy and speed of the filters: ``analytic``, ``kalman``, ``smoother``, ``ekf``.

Simulated rehabilitation sessions (every task of :data:`armik_pin.sim.tasks.TASKS`,
100 Hz, ADXL202 accelerometers, robot-encoder hand pose, both sensors 1 cm
off the upper-arm axis via :func:`armik_pin.sim.simulate.off_axis_placements`),
several seeds each. Prints per-joint RMS angle error [deg] per task (mean
over seeds) and overall, the ratios issue 4 asks for, and the median time of
one streaming ``step`` of ``kalman`` and ``ekf`` with its ratio to one
``pinocchio.framesForwardKinematics`` call measured in the same run.

Run: ``python benchmarks/bench_filters.py [--seeds 5] [--tasks reach_forward,...]``
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pinocchio as pin

from armik_pin.estimate import estimate
from armik_pin.metrics import error_report
from armik_pin.model.arm import ArmModel
from armik_pin.sim.tasks import TASKS
from armik_pin.model.noise import ADXL202, ROBOT_ENCODERS
from armik_pin.sim.simulate import off_axis_placements, simulate_session
from armik_pin.solvers.filters.ekf import EKFEstimator
from armik_pin.solvers.filters.kalman import KalmanEstimator
from timing import median_us

METHODS = ("analytic", "kalman", "smoother", "ekf")


def _poses(rec) -> list[pin.SE3]:
    rot = rec.hand_rotation()
    return [pin.SE3(rot[k], rec.hand_position[k]) for k in range(len(rec))]


def accuracy(arm: ArmModel, tasks: list[str], seeds: int) -> dict[str, dict[str, np.ndarray]]:
    """RMS error [deg] per task, method and seed: ``{task: {method: (seeds, 7)}}``."""
    out: dict[str, dict[str, np.ndarray]] = {}
    for task in tasks:
        per = {m: [] for m in METHODS}
        for seed in range(seeds):
            rec = simulate_session(arm, task, rate=100.0, accel_noise=ADXL202, pose_noise=ROBOT_ENCODERS, seed=seed)
            ref = rec.reference_array(arm.joint_names)
            for m in METHODS:
                est = estimate(arm, rec, method=m)
                per[m].append(error_report(est.q, ref).rms_deg)
        out[task] = {m: np.array(v) for m, v in per.items()}
    return out


def _table(title: str, names: tuple[str, ...], rows: dict[str, np.ndarray]) -> None:
    short = [
        n.replace("shoulder_", "sh_").replace("forearm_", "fa_").replace("wrist_", "wr_").replace("elbow_", "el_")
        for n in names
    ]
    print(f"\n{title}")
    print(f"{'method':<10}" + "".join(f"{s:>14}" for s in short) + f"{'mean':>9}")
    for m, r in rows.items():
        print(f"{m:<10}" + "".join(f"{v:14.3f}" for v in r) + f"{r.mean():9.3f}")


def speed(arm: ArmModel) -> tuple[int, dict[str, float]]:
    """Median time [µs] of a streaming step and of one framesForwardKinematics call
    (over the samples of one ``random_reaches`` session)."""
    rec = simulate_session(arm, "random_reaches", rate=100.0, seed=0)
    n = len(rec)
    poses = _poses(rec)
    kf = KalmanEstimator(arm, rate=rec.rate)
    ekf = EKFEstimator(arm, rate=rec.rate)
    from armik_pin.solvers.closed_form.analytic import AnalyticEstimator

    an = AnalyticEstimator(arm)
    closed = [an.step(poses[k], rec.acc_a[k], rec.acc_b[k]) for k in range(n)]
    an.reset()
    kf_only = KalmanEstimator(arm, rate=rec.rate, settings=kf.settings)
    kf_const = KalmanEstimator(arm, rate=rec.rate, measurement_std=np.sqrt(kf.settings.variance))
    # The hinted closed form as the filter calls it (its predictions recorded in one run).
    hints: list = []
    probe = KalmanEstimator(arm, rate=rec.rate, settings=kf.settings)
    step_fn = probe.analytic.step_floats

    def _record(hp, a, b, hint, hold=None):
        if hint is not None:
            hints.append((hint, hold))
        return step_fn(hp, a, b, hint, hold)

    probe.analytic.step_floats = _record
    for k in range(n):
        probe.step(poses[k], rec.acc_a[k], rec.acc_b[k])
    hinted = AnalyticEstimator(arm)
    hinted_py = AnalyticEstimator(arm, jit=False)
    kf_py = KalmanEstimator(arm, rate=rec.rate, settings=kf.settings, jit=False)
    qs = arm.random_configurations(n, np.random.default_rng(0))
    model, data = arm.model, arm.model.createData()
    res = {
        "framesForwardKinematics": median_us(lambda i: pin.framesForwardKinematics(model, data, qs[i]), n),
        "analytic step": median_us(lambda i: an.step(poses[i], rec.acc_a[i], rec.acc_b[i]), n),
        "analytic step hinted by the prediction": median_us(
            lambda i: hinted.step_floats(poses[i + 1], rec.acc_a[i + 1], rec.acc_b[i + 1], *hints[i]), n - 1
        ),
        "  hinted, Python kernels (jit=False)": median_us(
            lambda i: hinted_py.step_floats(poses[i + 1], rec.acc_a[i + 1], rec.acc_b[i + 1], *hints[i]), n - 1
        ),
        "kalman step (closed form + filter)": median_us(lambda i: kf.step(poses[i], rec.acc_a[i], rec.acc_b[i]), n),
        "  kalman step, Python kernels (jit=False)": median_us(lambda i: kf_py.step(poses[i], rec.acc_a[i], rec.acc_b[i]), n),
        "kalman update(), per-sample variance": median_us(lambda i: kf_only.update(closed[i][0], closed[i][1]), n),
        "kalman update(), constant variance": median_us(lambda i: kf_const.update(closed[i][0], closed[i][1]), n),
        "ekf step": median_us(lambda i: ekf.step(poses[i], rec.acc_a[i], rec.acc_b[i]), n),
    }
    return n, res


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--tasks", default=",".join(TASKS))
    args = parser.parse_args()
    tasks = [t for t in args.tasks.split(",") if t]
    base = ArmModel.default()
    arm = ArmModel.default(accelerometers=off_axis_placements(base, offset=0.01))
    print(f"arm: shipped, sensors 1 cm off axis ({[a.name for a in arm.accelerometers]}); 100 Hz; ADXL202; ROBOT_ENCODERS")
    print(f"tasks: {tasks}; seeds 0..{args.seeds - 1}")
    t0 = time.perf_counter()
    acc = accuracy(arm, tasks, args.seeds)
    names = arm.joint_names
    for task in tasks:
        _table(f"RMS error [deg], task {task}, mean over {args.seeds} seeds", names,
               {m: acc[task][m].mean(axis=0) for m in METHODS})
    overall = {m: np.mean([acc[t][m].mean(axis=0) for t in tasks], axis=0) for m in METHODS}
    _table(f"RMS error [deg], mean over {len(tasks)} tasks x {args.seeds} seeds", names, overall)
    a, k, s, e = (overall[m] for m in METHODS)
    print("\nratios (issue 4)                                   value   target   pass")
    checks = [
        ("kalman mean / analytic mean", k.mean() / a.mean(), 0.5, k.mean() <= 0.5 * a.mean()),
        ("ekf mean / kalman mean", e.mean() / k.mean(), 0.5, e.mean() <= 0.5 * k.mean()),
        ("worst joint ekf / kalman", float(np.max(e / k)), 1.0, bool(np.all(e <= k))),
        ("worst joint smoother / kalman", float(np.max(s / k)), 1.0, bool(np.all(s <= k))),
    ]
    for label, value, target, ok in checks:
        print(f"{label:<48}{value:8.3f}{target:8.2f}   {'yes' if ok else 'NO'}")
    print(f"(accuracy part took {time.perf_counter() - t0:.1f} s)")
    n_calls, sp = speed(arm)
    fk = sp["framesForwardKinematics"]
    print(f"\nspeed (median of {n_calls} calls, one core)      median [µs]   x framesForwardKinematics   target [µs]   pass")
    # the targets of issue 4 (the other rows show where the time goes)
    targets = {"kalman step (closed form + filter)": 30.0, "ekf step": 300.0}
    for label, us in sp.items():
        tgt = targets.get(label)
        verdict = "" if tgt is None else f"{tgt:16.0f}   {'yes' if us <= tgt else 'NO'}"
        print(f"{label:<44}{us:11.2f}{us / fk:24.1f}{verdict}")


if __name__ == "__main__":
    main()
