"""Speed and accuracy of the closed-form estimator (``method="analytic"``).

Speed (median of runs, one process; the baseline is one
``pinocchio.framesForwardKinematics`` call on the same arm, measured in the
same run):

* batch :func:`armik_pin.solvers.closed_form.analytic.estimate` on a long recording:
  samples per second and the cost of one sample as a multiple of one
  forward-kinematics call;
* streaming :meth:`AnalyticEstimator.step`: median µs per call and the same ratio.

Accuracy with both sensors 1 cm off the upper-arm axis
(:func:`armik_pin.sim.simulate.off_axis_placements`), noise-free otherwise:
per-joint RMS and maximum angle error [deg] and elbow position error [cm]
for every task of :data:`armik_pin.sim.tasks.TASKS` (100 Hz) and a fast
multi-sine motion; on-axis sensors give 0 (to 1e-8 rad) on the same motions.

Run: ``python benchmarks/bench_analytic.py [--samples 200000] [--runs 5]``
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pinocchio as pin

from armik_pin.model.arm import ArmModel, angle_wrap
from armik_pin.sim.tasks import TASKS, task_trajectory
from armik_pin.io.recording import Recording, quaternion_from_rotation
from armik_pin.sim.simulate import off_axis_placements, recording_from_trajectory
from armik_pin.solvers.closed_form.analytic import AnalyticEstimator, estimate


def _multisine(arm: ArmModel, t: np.ndarray, speed: float = 1.0):
    c = 0.5 * (arm.lower + arm.upper)
    amp = 0.4 * (arm.upper - arm.lower)
    w = speed * np.array([0.7, 1.1, 1.3, 0.9, 1.7, 2.1, 1.5]) * 2.0
    arg = np.outer(t, w) + np.arange(7) * 0.5
    return c + amp * np.sin(arg), amp * w * np.cos(arg), -amp * w**2 * np.sin(arg)


def _fk_seconds(arm: ArmModel, q: np.ndarray, runs: int) -> float:
    """Median over runs of the mean time of one framesForwardKinematics call [s]."""
    model, data = arm.model, arm.data
    out = []
    for _ in range(runs):
        t0 = time.perf_counter()
        for x in q:
            pin.framesForwardKinematics(model, data, x)
        out.append((time.perf_counter() - t0) / len(q))
    return float(np.median(out))


def _long_recording(arm: ArmModel, n: int, base: int = 20000) -> tuple[Recording, np.ndarray]:
    """``n`` samples at 100 Hz: a simulated multi-sine of ``base`` samples, repeated."""
    t = np.arange(base) * 0.01
    q, v, a = _multisine(arm, t)
    rec = recording_from_trajectory(arm, t, q, v, a, with_reference=False)
    reps = -(-n // base)
    tile = lambda x: np.concatenate([x] * reps)[:n]  # noqa: E731
    big = Recording(
        t=np.arange(n) * 0.01,
        hand_position=tile(rec.hand_position),
        hand_quaternion=tile(rec.hand_quaternion),
        acc_a=tile(rec.acc_a),
        acc_b=tile(rec.acc_b),
    )
    return big, tile(q)


def speed(arm: ArmModel, samples: int, runs: int) -> list[tuple[str, str, str]]:
    rec, q = _long_recording(arm, samples)
    estimate(arm, rec.slice(0, 1000), initial=q[0])  # warm up
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        est = estimate(arm, rec, initial=q[0])
        times.append(time.perf_counter() - t0)
    batch = float(np.median(times))
    err = np.abs(angle_wrap(est.q - q))[est.status == "ok"].max()
    fk = _fk_seconds(arm, q[:20000], runs)
    # streaming: one step per sample, inputs prepared beforehand
    m = 5000
    rot = rec.hand_rotation()[:m]
    poses = [pin.SE3(rot[k], rec.hand_position[k]) for k in range(m)]
    fa, fb = rec.acc_a[:m], rec.acc_b[:m]
    step_us = []
    for _ in range(runs):
        s = AnalyticEstimator(arm, initial=q[0])
        ts = np.empty(m)
        for k in range(m):
            t0 = time.perf_counter()
            s.step(poses[k], fa[k], fb[k])
            ts[k] = time.perf_counter() - t0
        step_us.append(np.median(ts) * 1e6)
    step = float(np.median(step_us))
    # the (position, quaternion) input form, for completeness
    quat = quaternion_from_rotation(rot)
    s = AnalyticEstimator(arm, initial=q[0])
    ts = np.empty(m)
    for k in range(m):
        t0 = time.perf_counter()
        s.step((rec.hand_position[k], quat[k]), fa[k], fb[k])
        ts[k] = time.perf_counter() - t0
    step_q = float(np.median(ts) * 1e6)
    fk_us = fk * 1e6
    return [
        ("framesForwardKinematics (baseline)", f"{fk_us:.2f} µs/call", "1.0"),
        (
            f"batch estimate, {samples} samples",
            f"{samples / batch / 1e6:.2f} M samples/s ({batch / samples * 1e6:.3f} µs/sample)",
            f"{batch / samples / fk:.2f}",
        ),
        ("streaming step (SE3 input)", f"{step:.1f} µs/step", f"{step / fk_us:.1f}"),
        ("streaming step (position, quaternion)", f"{step_q:.1f} µs/step", f"{step_q / fk_us:.1f}"),
        ("batch max error vs truth (on-axis)", f"{err:.1e} rad", ""),
    ]


def accuracy_off_axis(arm: ArmModel, offset: float) -> list[tuple]:
    off = ArmModel.default(accelerometers=off_axis_placements(arm, offset))
    rows = []
    cases = [(task, task_trajectory(off, task, rate=100.0, seed=0)) for task in TASKS]
    t = np.arange(0.0, 10.0, 0.01)
    q, v, a = _multisine(off, t)
    cases.append(("multisine (fast)", type("T", (), {"t": t, "q": q, "v": v, "a": a})))
    for name, tr in cases:
        rec = recording_from_trajectory(off, tr.t, tr.q, tr.v, tr.a)
        est = estimate(off, rec, initial=tr.q[0])
        err = np.degrees(np.abs(angle_wrap(est.q - tr.q)))
        e_true = np.array([off.elbow_position(x) for x in tr.q])
        ee = 100.0 * np.linalg.norm(est.extra["elbow"] - e_true, axis=1)
        h_true = (e_true - off.shoulder_position) @ off.up
        dh = 1000.0 * np.abs(est.elbow_height - h_true)
        rows.append(
            (
                name,
                np.sqrt(np.mean(err**2, axis=0)),
                float(err.max()),
                float(np.sqrt(np.mean(ee**2))),
                float(ee.max()),
                float(dh.max()),
                float(np.abs(tr.v).max()),
                est.status_counts(),
            )
        )
    return rows


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--samples", type=int, default=200_000)
    p.add_argument("--runs", type=int, default=5)
    p.add_argument("--offset", type=float, default=0.01, help="sensor offset from the upper-arm axis [m]")
    args = p.parse_args()
    arm = ArmModel.default()
    print("Speed (shipped arm, one core; ratio = cost / one framesForwardKinematics call)")
    rows = speed(arm, args.samples, args.runs)
    w = max(len(r[0]) for r in rows)
    print(f"{'':{w}}  {'median':<48} ratio")
    for r in rows:
        print(f"{r[0]:{w}}  {r[1]:<48} {r[2]}")
    print()
    print(f"Accuracy with both sensors {args.offset * 100:.1f} cm off the upper-arm axis (noise-free, 100 Hz)")
    names = ["flex", "abd", "rot", "elbow", "pron", "wflex", "wdev"]
    head = "motion              " + " ".join(f"{n:>6}" for n in names) + "   max°  elbow rms/max cm  |Δh| max mm  |v|max rad/s  status"
    print("RMS angle error [deg] per joint")
    print(head)
    for name, rms, mx, erms, emax, dh, vmax, st in accuracy_off_axis(arm, args.offset):
        cells = " ".join(f"{x:6.2f}" for x in rms)
        print(f"{name:<20}{cells}  {mx:6.2f}  {erms:6.2f}/{emax:6.2f}     {dh:8.2f}     {vmax:8.1f}     {st}")


if __name__ == "__main__":
    main()
