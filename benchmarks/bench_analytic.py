"""Speed and accuracy of the closed-form estimator (``method="analytic"``).

Speed (medians, one process; the baseline is one
``pinocchio.framesForwardKinematics`` call on the same arm, measured in the
same run just before each batch row, and for the streaming rows in the same
loop as the steps, a block of FK calls after every 50 steps: a shared machine's
speed drifts by up to 2× over seconds, which a baseline timed elsewhere does
not see):

* batch :func:`armik_pin.solvers.closed_form.analytic.estimate` on long
  recordings: the smooth rehabilitation tasks of :data:`armik_pin.sim.tasks.TASKS`
  (concatenated and repeated) and a fast full-range multi-sine; samples per
  second and the cost of one sample as a multiple of one FK call;
  with the numpy kernels (``jit=False``, the default, one thread; and with
  ``threads=2``, checked to give the same numbers) and through the compiled
  loop over samples (``jit=True``, its compile time on its own row);
* streaming :meth:`AnalyticEstimator.step` (the compiled step kernel, the
  lean kernel of continuing samples after ``compile_hinted(loop=True)``, and
  the Python kernels with ``jit=False``) and the hinted step a filter runs
  (``step_floats(..., hint, hold)``): median µs per call and the same ratio;
* agreement of the streaming estimator (every kernel) and of the compiled
  batch with the numpy batch [rad];
* the targets of issue 17 with their verdict.

Accuracy with both sensors 1 cm off the upper-arm axis
(:func:`armik_pin.sim.simulate.off_axis_placements`), noise-free otherwise:
per-joint RMS and maximum angle error [deg] and elbow position error [cm]
for every task of :data:`armik_pin.sim.tasks.TASKS` (100 Hz) and a fast
multi-sine motion; on-axis sensors give 0 (to 1e-8 rad) on the same motions.

Run: ``python benchmarks/bench_analytic.py [--samples 200000] [--runs 5] [--no-accuracy]``
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pinocchio as pin

from armik_pin.model.arm import ArmModel, angle_wrap
from armik_pin.sim.tasks import FAST_TASKS, TASKS, task_trajectory
from armik_pin.io.recording import Recording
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


def _tile(rec: Recording, q: np.ndarray, n: int) -> tuple[Recording, np.ndarray]:
    """``rec`` repeated to ``n`` samples at 100 Hz (and its true angles ``q``)."""
    reps = -(-n // len(rec))
    tile = lambda x: np.concatenate([x] * reps)[:n]  # noqa: E731
    big = Recording(
        t=np.arange(n) * 0.01,
        hand_position=tile(rec.hand_position),
        hand_quaternion=tile(rec.hand_quaternion),
        acc_a=tile(rec.acc_a),
        acc_b=tile(rec.acc_b),
    )
    return big, tile(q)


def _fast_recording(arm: ArmModel, n: int, base: int = 20000) -> tuple[Recording, np.ndarray]:
    """``n`` samples at 100 Hz: a fast full-range multi-sine of ``base`` samples, repeated."""
    t = np.arange(base) * 0.01
    q, v, a = _multisine(arm, t)
    return _tile(recording_from_trajectory(arm, t, q, v, a, with_reference=False), q, n)


def _smooth_recording(arm: ArmModel, n: int) -> tuple[Recording, np.ndarray]:
    """``n`` samples at 100 Hz: the smooth rehabilitation tasks (seed 0) one after another, repeated."""
    parts = [task_trajectory(arm, task, rate=100.0, seed=0) for task in TASKS if task not in FAST_TASKS]
    q = np.concatenate([p.q for p in parts])
    recs = [recording_from_trajectory(arm, p.t, p.q, p.v, p.a, with_reference=False) for p in parts]
    one = Recording(
        t=np.arange(len(q)) * 0.01,
        hand_position=np.concatenate([r.hand_position for r in recs]),
        hand_quaternion=np.concatenate([r.hand_quaternion for r in recs]),
        acc_a=np.concatenate([r.acc_a for r in recs]),
        acc_b=np.concatenate([r.acc_b for r in recs]),
    )
    return _tile(one, q, n)


def _batch_row(arm, name, rec, q, runs, jit, threads=1) -> tuple[tuple[str, str, str], object, float]:
    estimate(arm, rec.slice(0, 1000), initial=q[0], jit=jit)  # warm up (jit=True: compiles the loop)
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        est = estimate(arm, rec, initial=q[0], jit=jit, threads=threads)
        times.append(time.perf_counter() - t0)
    batch = float(np.median(times))
    fk = _fk_seconds(arm, q[:20000], runs)
    n = len(rec)
    label = "compiled loop, jit=True" if jit else "numpy kernels" + (f", threads={threads}" if threads > 1 else ", jit=False")
    return (
        f"batch, {name}, {label} ({n} samples)",
        f"{n / batch / 1e6:.2f} M samples/s ({batch / n * 1e6:.3f} µs/sample)",
        f"{batch / n / fk:.2f}",
    ), est, n / batch


#: Steps between two blocks of as many FK calls in :func:`_stream`.
FK_BLOCK = 50


def _fk_block(fk_pass, model, data, qf, k, tf) -> None:
    """Time one FK call at each of the configurations of the block ending at sample ``k`` into ``tf``."""
    for j in range(k - FK_BLOCK + 1, k + 1):
        t0 = time.perf_counter()
        fk_pass(model, data, qf[j])
        tf[j] = time.perf_counter() - t0


def _stream(arm, rec, q0, m, jit, runs, loop=False, hinted=None, q_fk=None) -> tuple[float, np.ndarray, float]:
    """Median µs per step over ``m`` samples (median of runs), the angles of the last run, and
    the median µs of one ``framesForwardKinematics`` call (at ``q_fk[k]``, default ``q0``)
    timed in the same loop: after every block of :data:`FK_BLOCK` steps, the same number of
    FK calls back to back (warm, as the baseline elsewhere). The machine's speed drifts over
    seconds on a shared host, so the ratio of the two is steadier than a step against an FK
    timed at another moment.

    ``hinted``: the hints (m, 7) of a filter's step (``step_floats(..., hint, hold)``), else continuing steps.
    """
    rot = rec.hand_rotation()[:m]
    poses = [pin.SE3(rot[k], rec.hand_position[k]) for k in range(m)]
    fa, fb = rec.acc_a[:m], rec.acc_b[:m]
    hints = None if hinted is None else [tuple(h) for h in hinted[:m]]
    model, data = arm.model, arm.model.createData()
    qf = [np.asarray(q0, dtype=float)] * m if q_fk is None else list(q_fk[:m])
    fk_pass = pin.framesForwardKinematics
    step_us, fk_us = [], []
    for _ in range(runs):
        s = AnalyticEstimator(arm, initial=q0, jit=jit)
        s.compile_hinted(loop=loop)
        ts = np.empty(m)
        tf = np.empty(m)
        out = np.empty((m, 7))
        if hints is None:
            for k in range(m):
                t0 = time.perf_counter()
                out[k] = s.step(poses[k], fa[k], fb[k])[0]
                ts[k] = time.perf_counter() - t0
                if k % FK_BLOCK == FK_BLOCK - 1:
                    _fk_block(fk_pass, model, data, qf, k, tf)
        else:
            for k in range(m):
                h = hints[k]
                t0 = time.perf_counter()
                out[k] = s.step_floats(poses[k], fa[k], fb[k], h, h)[0]
                ts[k] = time.perf_counter() - t0
                if k % FK_BLOCK == FK_BLOCK - 1:
                    _fk_block(fk_pass, model, data, qf, k, tf)
        step_us.append(np.median(ts) * 1e6)
        fk_us.append(np.median(tf[: m - m % FK_BLOCK]) * 1e6)
    return float(np.median(step_us)), out, float(np.median(fk_us))


#: Targets of issue 17: streaming step [µs] and its ratio to one FK call; batch [samples/s].
TARGETS = {"stream_us": 15.0, "stream_fk": 10.0, "batch_smooth": 2.0e6, "batch_fast": 1.0e6}


def speed(arm: ArmModel, samples: int, runs: int) -> tuple[list[tuple[str, str, str]], list[tuple[str, str, str]]]:
    rows = []
    fk_us = _fk_seconds(arm, _fast_recording(arm, 2000)[1], runs) * 1e6
    rows.append(("framesForwardKinematics (baseline)", f"{fk_us:.2f} µs/call", "1.0"))
    smooth, q_s = _smooth_recording(arm, samples)
    fast, q_f = _fast_recording(arm, samples)
    m = 5000
    agree = []
    stream = {}
    rate = {}
    ests = {}

    def stream_rows(jit, loop, label):
        step, q_str, fk = _stream(arm, smooth, q_s[0], m, jit, runs, loop, q_fk=q_s)
        rows.append((f"streaming step, {label}", f"{step:.1f} µs/step", f"{step / fk:.1f}"))
        stream[label] = (step, step / fk)
        _, q_fast, _ = _stream(arm, fast, q_f[0], m, jit, 1, loop)
        agree.append((label, q_str, q_fast))

    # the streaming step's kernels before the batch's loop is compiled (then every
    # estimator of the arm runs continuing samples with the lean kernel)
    stream_rows(None, False, "compiled step kernel (default)")
    stream_rows(False, False, "Python kernels, jit=False")
    for jit, label in ((None, "compiled"), (False, "Python kernels, jit=False")):
        step, _, fk = _stream(arm, smooth, q_s[0], m, jit, runs, hinted=q_s, q_fk=q_s)
        rows.append((f"hinted step (a filter's), {label}", f"{step:.1f} µs/step", f"{step / fk:.1f}"))
    for jit, threads in ((False, 1), (False, 2), (True, 1)):
        for key, name, rec, q in (("smooth", "smooth tasks", smooth, q_s), ("fast", "fast full-range multi-sine", fast, q_f)):
            if jit:
                t0 = time.perf_counter()
                estimate(arm, rec.slice(0, 10), initial=q[0], jit=True)  # compiles the loop (once per arm and process)
                if key == "smooth":
                    rows.append(("compiling the batch's loop (once per arm and process)", f"{time.perf_counter() - t0:.2f} s", ""))
            row, est, r = _batch_row(arm, name, rec, q, runs, jit, threads)
            rows.append(row)
            rate[key, jit if threads == 1 else threads] = r
            if threads == 1:
                ests[key, jit] = est
            elif not np.array_equal(est.q, ests[key, False].q, equal_nan=True):
                rows.append((f"batch {key}: threads={threads} differs from threads=1", "ERROR", ""))
    stream_rows(None, True, "compiled lean kernel, compile_hinted(loop=True)")
    agree = [(label, max(np.nanmax(np.abs(a - ests["smooth", False].q[:m])), np.nanmax(np.abs(b - ests["fast", False].q[:m]))))
             for label, a, b in agree]  # fmt: skip
    for label, d in agree:
        rows.append((f"max |streaming ({label.split(',')[0]}) - batch (numpy)|", f"{d:.1e} rad", ""))
    for key in ("smooth", "fast"):
        d = np.nanmax(np.abs(ests[key, True].q - ests[key, False].q))
        rows.append((f"max |batch compiled loop - batch numpy|, {key}", f"{d:.1e} rad", ""))
    err = np.abs(angle_wrap(ests["fast", False].q - q_f))[ests["fast", False].status == "ok"].max()
    rows.append(("batch max error vs truth (on-axis, fast)", f"{err:.1e} rad", ""))
    verdict = lambda ok: "met" if ok else "NOT met"  # noqa: E731
    targets = []
    for label, short in (("compiled step kernel (default)", "default"), ("compiled lean kernel, compile_hinted(loop=True)", "lean")):
        us, fk = stream[label]
        targets.append((f"streaming step <= 15 µs ({short})", f"{us:.1f} µs", verdict(us <= TARGETS["stream_us"])))
        targets.append((f"streaming step <= 10x FK ({short})", f"{fk:.1f}x", verdict(fk <= TARGETS["stream_fk"])))
    for key, label, target in (("smooth", "batch >= 2 M samples/s, smooth", "batch_smooth"),
                               ("fast", "batch >= 1 M samples/s, fast", "batch_fast")):  # fmt: skip
        best = max((r, path) for (k, path), r in rate.items() if k == key)
        path = {False: "numpy", True: "compiled loop", 2: "numpy, threads=2"}[best[1]]
        default = rate[key, False]
        targets.append((f"{label} (default: numpy, 1 thread)", f"{default / 1e6:.2f} M/s", verdict(default >= TARGETS[target])))
        targets.append((f"{label} (best path: {path})", f"{best[0] / 1e6:.2f} M/s", verdict(best[0] >= TARGETS[target])))
    return rows, targets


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
    p.add_argument("--no-accuracy", action="store_true", help="the speed table only")
    args = p.parse_args()
    arm = ArmModel.default()
    print("Speed (shipped arm, one core; ratio = cost / one framesForwardKinematics call)")
    rows, targets = speed(arm, args.samples, args.runs)
    w = max(len(r[0]) for r in rows + targets)
    print(f"{'':{w}}  {'median':<48} ratio")
    for r in rows:
        print(f"{r[0]:{w}}  {r[1]:<48} {r[2]}")
    print(f"{'target (issue 17)':{w}}  {'measured':<48} verdict")
    for r in targets:
        print(f"{r[0]:{w}}  {r[1]:<48} {r[2]}")
    if args.no_accuracy:
        return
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
