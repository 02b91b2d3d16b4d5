"""Missing samples: every method on the same sessions with and without marker dropouts.

An optical tracker loses the hand's markers now and then: a sample or a few
(a marker hidden for a moment) or a longer occlusion. The recording then has
rows without a hand pose (NaN). This script takes ``bench_robustness.py``'s
sessions (the seven tasks, ``--seeds`` seeds, conditions ``base`` and
``pose-optical``, the methods told the true presets) and removes the hand pose
of some samples:

===========  ================================================================
none         no sample removed (the reference for the ratios)
sporadic     1 to 4 samples every 8 to 15 (a quarter of the samples)
occlusions   a gap of 0.05 to 0.3 s every 0.5 to 2 s
===========  ================================================================

(seeded; the first and last second keep every sample). Per method and pattern
the table gives, on the samples that kept their hand pose: the mean over
sessions of the mean joint RMS [deg], the worst session's (and which), the
largest ratio of a session's error to its error without dropouts, the elbow
position RMS [cm] and the percentage of samples with any joint more than 20°
off (a sample left NaN that had its pose counts as off), then the median CPU
time per sample [µs] and its ratio to one ``pinocchio.framesForwardKinematics``
call measured in the same run. Every method must report the removed samples
``missing`` and no other; a method that does not is flagged.

Run: ``python benchmarks/bench_dropouts.py [--seeds N] [--methods robust,robust-stream,...]``
(default: 2 seeds, 84 sessions, the rows ``analytic``, ``kalman``, ``ekf``,
``robust``, ``robust-stream`` and ``robust-lag``).
"""

from __future__ import annotations

import argparse
import copy
import time
import warnings

import numpy as np

import bench_robustness as B
from armik_pin.estimate import estimate
from armik_pin.metrics import error_report
from timing import fk_us

#: Dropout patterns: name -> (gap length range [s], spacing range [s]); ``None``: no dropout.
PATTERNS = {"none": None, "sporadic": "sporadic", "occlusions": ((0.05, 0.3), (0.5, 2.0))}
#: Rows compared by default.
DEFAULT_METHODS = ("analytic", "kalman", "ekf", "robust", B.STREAMING, B.STREAMING_LAG)
#: Conditions of ``bench_robustness.py`` used.
CONDITION_NAMES = ("base", "pose-optical")


def dropouts(t: np.ndarray, pattern: str, seed: int) -> np.ndarray:
    """Samples without a hand pose, (N,) bool, for a pattern of :data:`PATTERNS` (seeded)."""
    n = t.shape[0]
    out = np.zeros(n, bool)
    spec = PATTERNS[pattern]
    if spec is None:
        return out
    rng = np.random.default_rng(seed)
    rate = 1.0 / float(np.median(np.diff(t)))
    keep = int(round(rate))  # the first and last second keep every sample
    i = keep
    if spec == "sporadic":
        while i < n - keep:
            k = int(rng.integers(1, 5))
            out[i:i + k] = True
            i += k + int(rng.integers(8, 16))
        return out
    (g0, g1), (s0, s1) = spec
    i += int(rng.uniform(s0, s1) * rate)
    while i < n - keep:
        k = max(1, int(round(rng.uniform(g0, g1) * rate)))
        out[i:min(i + k, n - keep)] = True
        i += k + int(round(rng.uniform(s0, s1) * rate))
    return out


def run(bench, method: str, s, pattern: str) -> dict:
    """One session with one dropout pattern: errors on the samples that kept their pose, CPU time, statuses."""
    arm = bench.arm(s.condition.offset)
    rec = copy.deepcopy(bench.recording(s))
    drop = dropouts(rec.t, pattern, 1000 + s.seed)
    rec.hand_position[drop] = np.nan
    opts = B.told_options(method, s.condition)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # (the recording warns about its missing samples)
        t0 = time.process_time()
        if method in B.STREAMS:
            est = B.stream_estimate(arm, rec, s.condition.rate, opts, B.STREAMS[method])
            q = est.q
            status = np.where(np.all(np.isnan(q), axis=1), "missing", "ok")
        else:
            est = estimate(arm, rec, method=method, **opts)
            q, status = est.q, np.asarray(est.status)
        seconds = time.process_time() - t0
    ref = rec.reference_array(arm.joint_names)
    rep = error_report(q[~drop], ref[~drop], arm)
    kept = int((~drop).sum())
    return {
        "mean": rep.mean_rms_deg,
        "elbow": rep.elbow_rms_cm,
        "far": int(round(rep.far_off_fraction * rep.n_used)) + (kept - rep.n_used),
        "kept": kept,
        "us": 1e6 * seconds / len(rec),
        "statuses_right": bool(np.array_equal(status == "missing", drop)),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=2, help="seeds per task and condition (default 2)")
    parser.add_argument("--methods", default=",".join(DEFAULT_METHODS), help="comma-separated rows")
    args = parser.parse_args(argv)
    methods = [m for m in args.methods.split(",") if m]
    bench = B.Bench(6.0, 2.0)
    conds = [c for c in B.CONDITIONS if c.name in CONDITION_NAMES]
    sessions = [B.Session(c.name, c, t, sd) for c in conds for t in B.TASKS for sd in range(args.seeds)]
    fk = fk_us(bench.arm(0.0))
    B.warm_up(bench, methods)
    t_start = time.time()
    res = {(m, p): [] for m in methods for p in PATTERNS}
    for s in sessions:
        for m in methods:
            for p in PATTERNS:
                res[m, p].append((s, run(bench, m, s, p)))
        bench.forget(s)
    print(f"{len(sessions)} sessions per pattern ({', '.join(CONDITION_NAMES)}; {len(B.TASKS)} tasks x "
          f"{args.seeds} seeds); one framesForwardKinematics call: {fk:.2f} us (median)\n")
    head = (f"{'method':14s} {'pattern':11s} {'mean deg':>8s} {'worst deg':>9s}  {'worst session':28s} "
            f"{'worst x none':>12s} {'elbow cm':>8s} {'far %':>6s} {'us/sample':>9s} {'x FK':>6s}  statuses")
    print(head)
    print("-" * len(head))
    for m in methods:
        base = {id(s): r["mean"] for s, r in res[m, "none"]}
        for p in PATTERNS:
            rows = res[m, p]
            means = np.array([r["mean"] for _, r in rows])
            w = int(np.nanargmax(means))
            ratio = max(r["mean"] / base[id(s)] for s, r in rows)
            kept = np.array([r["kept"] for _, r in rows], float)
            elbow = float(np.sqrt(np.sum(kept * np.array([r["elbow"] for _, r in rows]) ** 2) / kept.sum()))
            far = 100.0 * sum(r["far"] for _, r in rows) / kept.sum()
            us = float(np.median([r["us"] for _, r in rows]))
            ok = "ok" if all(r["statuses_right"] for _, r in rows) else "WRONG"
            ws = rows[w][0]
            print(f"{m:14s} {p:11s} {np.mean(means):8.2f} {means[w]:9.2f}  {ws.group + ' ' + ws.label:28s} "
                  f"{ratio:12.2f} {elbow:8.2f} {far:6.2f} {us:9.0f} {us / fk:6.0f}  {ok}")
        print()
    print(f"({time.time() - t_start:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
