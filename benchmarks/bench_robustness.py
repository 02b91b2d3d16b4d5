"""Robustness of every method on simulated sessions: noise, sensor placement, rate, mis-tuned presets.

Sessions (shipped right arm, :func:`armik_pin.sim.simulate.simulate_motion`):
the seven tasks of :data:`armik_pin.sim.tasks.TASKS` (five rehabilitation
tasks, the overhead throw and wheelchair propulsion), seeds 0-3, each motion
``--duration`` seconds long (default 6 s; the task's timing is scaled to it,
the throw keeps its 9 m/s wrist peak, the push its 1 Hz).

Conditions (one factor changed at a time from ``base``):

============  ==============================================================
base          hand pose ``encoders``, accelerometers ``adxl202``, sensors on
              the upper-arm axis, 100 Hz, the methods told the true presets
pose-optical  hand pose ``optical`` (0.2 mm, 0.3° per axis), preset optical
pose-1mm      hand pose ``noisy-tracker`` (1 mm, 0.5° per axis), preset the same
acc-white     accelerometers ``adxl202-white`` (white noise only), preset the same
off-1cm       both sensors 1 cm off the axis, the placement in the model the
              methods use (:func:`armik_pin.sim.simulate.off_axis_placements`)
off-2cm       the same, 2 cm
rate-50       50 Hz
rate-1000     1000 Hz, the first ``--duration-1k`` seconds (default 2 s) of
              the same motions (the 1 kHz sessions are the expensive ones)
mismatched    the pose-optical data, the methods told ``encoders`` (a preset
              50 times too confident: optical-like data, encoders assumed)
random        ``--random`` sessions (default 40) with every factor drawn
              (seeded): task, seed, hand-pose noise, accelerometer noise,
              sensor offset 0/1/2 cm, rate 50/100/1000 Hz, matched or
              default presets
============  ==============================================================

A preset is passed only to the methods that take it (``accel_noise`` /
``pose_noise`` in the method's ``ESTIMATE_OPTIONS``). The ADXL202's ±2 g
range clips the throw's upper-arm accelerations (up to ~7 g at the elbow
sensor): that is part of the test.

Per method and condition the first table gives: mean over sessions of the
mean joint RMS [deg], the worst session's mean joint RMS [deg] (and which),
the elbow position RMS [cm], the geodesic orientation RMS of the upper arm,
forearm and hand [deg] (independent of the Euler decomposition), the hand
pose residual against the measured pose (RMS, mm and deg), the percentage
of samples with any joint more than 20° off (a sample the method left NaN
counts as off), the median time per sample [µs] (CPU time of the
process in :func:`armik_pin.estimate.estimate`, set-up included, over the
samples, after a warm-up run; the machines are shared, so wall time would
count other jobs) and its ratio to one ``pinocchio.framesForwardKinematics`` call measured in
the same run, the method's own per-sample figure
(``Estimate.timing["per_sample"]``), and the sessions where the method raised or warned. RMS
values are pooled over the samples of all sessions of the condition. The
second table checks the ratios and targets of issue 11 per session.

The row ``robust-stream`` is the default method's streaming form,
:class:`armik_pin.RobustEstimator`, fed the same recording sample by sample
(told the presets ``robust`` is told): what a control loop runs. The row
``robust-lag`` is the same with a fixed lag of :data:`LAG` seconds.

Run: ``python benchmarks/bench_robustness.py [--quick] [--methods analytic,kalman,...]``
(the full default run of the seven rows ``analytic``, ``kalman``, ``smoother``,
``ekf``, ``robust``, ``robust-stream`` and ``robust-lag``: 292 sessions, 226 000
samples per method, 552–608 s of CPU time and 568–630 s of wall time on a 2-core
machine whose one FK call took 1.8–2.0 µs that day (the six rows before ``robust-lag``:
403 s of CPU on an idle day, FK 1.2 µs); on two cores shared with several other jobs the first four alone
took 27 minutes of wall time.
``--quick``: one seed of four tasks and 4 random sessions, 40 sessions and
33 000 samples per method, 42 s of CPU).
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
import warnings
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np

from armik_pin.estimate import METHODS, estimate
from armik_pin.solvers.robust.streaming import RobustEstimator
from armik_pin.exceptions import ArmikError
from armik_pin.metrics import error_report
from armik_pin.model.arm import ArmModel
from armik_pin.sim.motions import sample_times
from armik_pin.sim.tasks import TASKS, task_motion
from armik_pin.model.noise import ADXL202, ADXL202_WHITE, NOISY_TRACKER, OPTICAL_TRACKER, ROBOT_ENCODERS
from armik_pin.sim.simulate import off_axis_placements, simulate_motion
from timing import fk_us

#: The default method's streaming form, run sample by sample (:class:`armik_pin.RobustEstimator`, told the
#: same presets as ``robust``): a row of its own, since a control loop runs it and not the offline estimate.
STREAMING = "robust-stream"
#: The same with a fixed lag of :data:`LAG` seconds (``RobustEstimator(..., lag=LAG)``): what a display or a
#: recording that can wait a quarter of a second runs.
STREAMING_LAG = "robust-lag"
#: Its lag [s].
LAG = 0.25
#: The streaming rows and their lags [s].
STREAMS = {STREAMING: 0.0, STREAMING_LAG: LAG}

#: Methods compared by default (those not registered are skipped with a note).
DEFAULT_METHODS = ("analytic", "kalman", "smoother", "ekf", "robust", STREAMING, STREAMING_LAG)

#: Tasks of ``--quick``.
QUICK_TASKS = ("reach_forward", "random_reaches", "overhead_throw", "wheelchair_push")

POSES = {"encoders": ROBOT_ENCODERS, "optical": OPTICAL_TRACKER, "noisy-tracker": NOISY_TRACKER}
ACCELS = {"adxl202": ADXL202, "adxl202-white": ADXL202_WHITE}


@dataclass(frozen=True)
class Condition:
    """One simulation condition and the presets the methods are told.

    Attributes:
        name: Label.
        pose: Hand-pose noise preset name of the data (:data:`POSES`).
        accel: Accelerometer preset name of the data (:data:`ACCELS`).
        offset: Both sensors' distance from the upper-arm axis [m].
        rate: Sampling rate [Hz].
        assumed_pose: Hand-pose preset the methods are told.
        assumed_accel: Accelerometer preset the methods are told.
    """

    name: str
    pose: str = "encoders"
    accel: str = "adxl202"
    offset: float = 0.0
    rate: float = 100.0
    assumed_pose: str | None = None
    assumed_accel: str | None = None

    @property
    def told_pose(self) -> str:
        return self.pose if self.assumed_pose is None else self.assumed_pose

    @property
    def told_accel(self) -> str:
        return self.accel if self.assumed_accel is None else self.assumed_accel


CONDITIONS = (
    Condition("base"),
    Condition("pose-optical", pose="optical"),
    Condition("pose-1mm", pose="noisy-tracker"),
    Condition("acc-white", accel="adxl202-white"),
    Condition("off-1cm", offset=0.01),
    Condition("off-2cm", offset=0.02),
    Condition("rate-50", rate=50.0),
    Condition("rate-1000", rate=1000.0),
    Condition("mismatched", pose="optical", assumed_pose="encoders"),
)


@dataclass(frozen=True)
class Session:
    """A condition applied to one task and seed (``group`` is the table row label)."""

    group: str
    condition: Condition
    task: str
    seed: int

    @property
    def label(self) -> str:
        c = self.condition
        extra = ""
        if self.group == "random":
            extra = f" {c.pose}/{c.accel}/{c.offset * 100:g}cm/{c.rate:g}Hz/told {c.told_pose}"
        return f"{self.task} s{self.seed}{extra}"


def random_sessions(n: int, tasks: tuple[str, ...], seed: int = 2026) -> list[Session]:
    """``n`` sessions with every factor drawn from a seeded generator."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        pose = str(rng.choice(list(POSES)))
        accel = str(rng.choice(list(ACCELS)))
        matched = bool(rng.integers(2))
        cond = Condition(
            "random",
            pose=pose,
            accel=accel,
            offset=float(rng.choice([0.0, 0.01, 0.02])),
            rate=float(rng.choice([50.0, 100.0, 1000.0])),
            assumed_pose=None if matched else "encoders",
            assumed_accel=None if matched else "adxl202",
        )
        out.append(Session("random", cond, str(rng.choice(list(tasks))), 100 + i))
    return out


@dataclass
class Result:
    """Errors of one method on one session (``error`` set when it raised)."""

    session: Session
    n: int
    mean_deg: float = float("nan")
    elbow_cm: float = float("nan")
    orient_deg: tuple[float, float, float] = (float("nan"),) * 3
    residual: tuple[float, float] = (float("nan"), float("nan"))
    far: int = 0
    seconds: float = float("nan")
    own: float = float("nan")
    warned: bool = False
    error: str | None = None


@dataclass
class Bench:
    """Arms by sensor offset and the simulated recordings (shared by the methods)."""

    duration: float
    duration_1k: float
    arms: dict[float, ArmModel] = field(default_factory=dict)
    cache: dict = field(default_factory=dict)

    def arm(self, offset: float) -> ArmModel:
        if offset not in self.arms:
            base = ArmModel.default()
            self.arms[offset] = base if offset == 0.0 else ArmModel.default(
                accelerometers=off_axis_placements(base, offset=offset)
            )
        return self.arms[offset]

    def recording(self, s: Session):
        c = s.condition
        key = (c.pose, c.accel, c.offset, c.rate, s.task, s.seed)
        if key not in self.cache:
            arm = self.arm(c.offset)
            motion = task_motion(arm, s.task, self.duration, s.seed)
            t = sample_times(self.duration_1k if c.rate >= 1000.0 else self.duration, c.rate)
            self.cache[key] = simulate_motion(arm, motion, t, ACCELS[c.accel], POSES[c.pose], seed=s.seed)
        return self.cache[key]

    def forget(self, s: Session) -> None:
        c = s.condition
        self.cache.pop((c.pose, c.accel, c.offset, c.rate, s.task, s.seed), None)


def told_options(method: str, c: Condition) -> dict:
    """The presets of condition ``c`` that ``method`` takes (``pose_noise``, ``accel_noise``), as keyword arguments."""
    takes = importlib.import_module(METHODS["robust" if method in STREAMS else method]).ESTIMATE_OPTIONS
    opts = {}
    if "pose_noise" in takes:
        opts["pose_noise"] = POSES[c.told_pose]
    if "accel_noise" in takes:
        opts["accel_noise"] = ACCELS[c.told_accel]
    return opts


def stream_estimate(arm, rec, rate: float, options: dict, lag: float):
    """The recording fed to :class:`armik_pin.RobustEstimator` sample by sample, as an estimate (q and timing).

    With a lag [s], the first ``lag`` outputs are ``pending`` and the last ones come from ``flush``.
    """
    t0 = time.perf_counter()
    est = RobustEstimator(arm, rate=rate, lag=lag, **options)
    out = [est.step((p, x), a, b)[0] for p, x, a, b in
           zip(rec.hand_position, rec.hand_quaternion, rec.acc_a, rec.acc_b)]  # fmt: skip
    q = np.array(out[est.lag:] + [q for q, _ in est.flush()])
    total = time.perf_counter() - t0
    return SimpleNamespace(q=q, timing={"per_sample": total / max(len(rec), 1)})


def run_session(bench: Bench, method: str, s: Session) -> Result:
    """Estimate one session with one method and measure its errors."""
    arm = bench.arm(s.condition.offset)
    rec = bench.recording(s)
    n = len(rec)
    res = Result(s, n)
    q_ref = rec.reference_array(arm.joint_names)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        t0 = time.process_time()
        try:
            if method in STREAMS:
                est = stream_estimate(arm, rec, s.condition.rate, told_options(method, s.condition), STREAMS[method])
            else:
                est = estimate(arm, rec, method=method, **told_options(method, s.condition))
        except Exception as exc:  # noqa: BLE001 - a failure is a result of the benchmark, reported
            kind = "" if isinstance(exc, ArmikError) else " (not an ArmikError)"
            res.error = f"{type(exc).__name__}{kind}: {exc}"
            return res
        res.seconds = time.process_time() - t0
        res.own = float(est.timing.get("per_sample", float("nan")))
    res.warned = bool(caught)
    rep = error_report(est.q, q_ref, arm, hand_pose=rec)
    res.mean_deg = rep.mean_rms_deg
    res.elbow_cm = rep.elbow_rms_cm
    res.orient_deg = tuple(rep.orientation_deg[k].rms for k in ("upper_arm", "forearm", "hand"))
    res.residual = (rep.hand_residual_mm.rms, rep.hand_residual_deg.rms)
    # A sample left NaN by the method counts as far off.
    res.far = int(round(rep.far_off_fraction * rep.n_used)) + (n - rep.n_used)
    return res


def warm_up(bench: Bench, methods: list[str]) -> None:
    """One short session per method and arm: JIT compilation and caches out of the timing."""
    for offset in sorted({0.0, 0.01, 0.02}):
        s = Session("warm-up", Condition("warm-up", offset=offset), "reach_forward", 0)
        for m in methods:
            run_session(bench, m, s)
        bench.forget(s)


def _pooled(results: list[Result], get) -> float:
    ok = [r for r in results if r.error is None]
    if not ok:
        return float("nan")
    w = np.array([r.n for r in ok], dtype=float)
    v = np.array([get(r) for r in ok], dtype=float)
    return float(np.sqrt(np.sum(w * v**2) / np.sum(w)))


@dataclass
class Row:
    """Aggregate of one method over a group of sessions."""

    sessions: int
    mean: float
    worst: float
    worst_label: str
    elbow: float
    orient: tuple[float, float, float]
    residual: tuple[float, float]
    far_pct: float
    us: float
    own_us: float
    failed: int
    warned: int


def aggregate(results: list[Result]) -> Row:
    ok = [r for r in results if r.error is None]
    if ok:
        worst = max(ok, key=lambda r: r.mean_deg)
        mean, worst_v, label = float(np.mean([r.mean_deg for r in ok])), worst.mean_deg, worst.session.label
    else:
        mean, worst_v, label = float("nan"), float("nan"), "-"
    n_all = sum(r.n for r in results)
    far = sum(r.far if r.error is None else r.n for r in results)
    return Row(
        sessions=len(results),
        mean=mean,
        worst=worst_v,
        worst_label=label,
        elbow=_pooled(results, lambda r: r.elbow_cm),
        orient=tuple(_pooled(results, lambda r, i=i: r.orient_deg[i]) for i in range(3)),
        residual=tuple(_pooled(results, lambda r, i=i: r.residual[i]) for i in range(2)),
        far_pct=100.0 * far / max(n_all, 1),
        us=float(np.median([1e6 * r.seconds / r.n for r in ok])) if ok else float("nan"),
        own_us=float(np.median([1e6 * r.own for r in ok])) if ok else float("nan"),
        failed=sum(r.error is not None for r in results),
        warned=sum(r.warned for r in results),
    )


HEADER = (
    f"{'condition':<13}{'method':<14}{'n':>4}{'mean':>7}{'worst':>7}{'elbow':>7}{'u-arm':>7}{'f-arm':>7}"
    f"{'hand':>7}{'res':>7}{'res':>7}{'>20°':>7}{'µs/':>8}{'x FK':>7}{'own':>7}{'fail':>5}{'warn':>5}  worst session"
)
UNITS = (
    f"{'':<13}{'':<14}{'':>4}{'[deg]':>7}{'[deg]':>7}{'[cm]':>7}{'[deg]':>7}{'[deg]':>7}"
    f"{'[deg]':>7}{'[mm]':>7}{'[deg]':>7}{'[%]':>7}{'sample':>8}{'':>7}{'[µs]':>7}{'':>5}{'':>5}"
)


def format_row(group: str, method: str, row: Row, fk: float) -> str:
    return (
        f"{group:<13}{method:<14}{row.sessions:>4}{row.mean:7.2f}{row.worst:7.2f}{row.elbow:7.2f}"
        f"{row.orient[0]:7.2f}{row.orient[1]:7.2f}{row.orient[2]:7.2f}{row.residual[0]:7.2f}{row.residual[1]:7.2f}"
        f"{row.far_pct:7.2f}{row.us:8.1f}{row.us / fk:7.0f}{row.own_us:7.1f}{row.failed:>5}{row.warned:>5}  {row.worst_label}"
    )


def _per_session_ratio(num: list[Result], den: list[Result]) -> tuple[float, int, str]:
    """Largest ratio of mean joint RMS over paired sessions, how many exceed 1, and the worst."""
    best, count, label = float("nan"), 0, "-"
    for a, b in zip(num, den):
        if a.error is not None or b.error is not None:
            continue
        r = a.mean_deg / max(b.mean_deg, 1e-12)
        count += r > 1.0
        if not (r <= best):
            best, label = r, a.session.label
    return best, count, label


def print_checks(methods: list[str], results: dict[str, dict[str, list[Result]]], groups: list[str]) -> None:
    every = {m: [r for g in groups for r in results[m][g]] for m in methods}
    print("\nratios and targets of issue 11 (per session: the same data for both sides)")
    for m in ("kalman", "smoother"):
        if m in methods and "analytic" in methods:
            v, c, lab = _per_session_ratio(every[m], every["analytic"])
            verdict = "pass" if v <= 1.0 else "FAIL"
            print(f"  {m}/analytic, max over {len(every[m])} sessions: {v:8.4f}  (target <= 1; {c} sessions above 1; "
                  f"worst {lab})  {verdict}")  # fmt: skip
    if "ekf" in methods and "mismatched" in groups and "pose-optical" in groups:
        v, c, lab = _per_session_ratio(results["ekf"]["mismatched"], results["ekf"]["pose-optical"])
        verdict = "pass" if v <= 3.0 else "FAIL"
        print(f"  ekf mismatched / matched preset (pose-optical), max: {v:8.2f}  (target <= 3; worst {lab})  {verdict}")
    target = [m for m in methods if m == "robust"]
    if "robust" not in METHODS:
        print("  'robust' is not registered in armik_pin.estimate.METHODS: its targets are not evaluated")
    shown = target or []
    for m in methods:
        if m not in shown:
            shown.append(m)
    print("  targets of the default method over every session (shown for each method; the target is 'robust'):")
    print(f"  {'':<46}" + "".join(f"{m:>16}" for m in shown))
    rows = {m: aggregate(every[m]) for m in shown}
    lines = [
        ("mean joint RMS <= 1.0 deg", lambda r: (r.mean, r.mean <= 1.0), "{:.2f}"),
        ("no session above 3 deg (worst)", lambda r: (r.worst, r.worst <= 3.0), "{:.2f}"),
        ("elbow RMS <= 1 cm", lambda r: (r.elbow, r.elbow <= 1.0), "{:.2f}"),
        ("<= 0.1 % samples > 20 deg off", lambda r: (r.far_pct, r.far_pct <= 0.1), "{:.3f}"),
        ("no session failed", lambda r: (r.failed, r.failed == 0), "{:d}"),
    ]
    for text, fn, fmt in lines:
        cells = []
        for m in shown:
            value, ok = fn(rows[m])
            cells.append(f"{fmt.format(value)} {'pass' if ok else 'FAIL'}")
        print(f"  {text:<46}" + "".join(f"{c:>16}" for c in cells))
    if "mismatched" in groups and "pose-optical" in groups:
        cells = []
        for m in shown:
            mis, mat = aggregate(results[m]["mismatched"]).mean, aggregate(results[m]["pose-optical"]).mean
            ratio = mis / max(mat, 1e-12)
            cells.append(f"{ratio:.2f} {'pass' if ratio <= 1.5 else 'FAIL'}")
        print(f"  {'mismatched <= 1.5 x matched (mean joint RMS)':<46}" + "".join(f"{c:>16}" for c in cells))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help=f"one seed of {', '.join(QUICK_TASKS)}, 4 random sessions")
    parser.add_argument("--methods", default=",".join(DEFAULT_METHODS), help="comma-separated methods")
    parser.add_argument("--seeds", type=int, default=None, help="seeds per task (default 4; 1 with --quick)")
    parser.add_argument("--tasks", default=None, help="comma-separated tasks (default all; 4 with --quick)")
    parser.add_argument("--random", type=int, default=None, help="random-factor sessions (default 40; 4 with --quick)")
    parser.add_argument("--duration", type=float, default=6.0, help="session length [s] (default 6)")
    parser.add_argument("--duration-1k", type=float, default=2.0, help="length of the 1000 Hz sessions [s] (default 2)")
    args = parser.parse_args(argv)

    methods = []
    for m in (x.strip() for x in args.methods.split(",") if x.strip()):
        if m in METHODS or m in STREAMS:
            methods.append(m)
        else:
            print(f"note: method {m!r} is not registered in armik_pin.estimate.METHODS yet: skipped")
    if not methods:
        print("no method to run", file=sys.stderr)
        return 2
    tasks = tuple(args.tasks.split(",")) if args.tasks else (QUICK_TASKS if args.quick else TASKS)
    seeds = args.seeds if args.seeds is not None else (1 if args.quick else 4)
    n_random = args.random if args.random is not None else (4 if args.quick else 40)

    sessions = [Session(c.name, c, t, s) for c in CONDITIONS for t in tasks for s in range(seeds)]
    sessions += random_sessions(n_random, tasks)
    groups = [c.name for c in CONDITIONS] + (["random"] if n_random else [])
    bench = Bench(args.duration, args.duration_1k)
    fk_start = fk_us(bench.arm(0.0))
    t_start, cpu_start = time.perf_counter(), time.process_time()
    warm_up(bench, methods)
    samples = sum(
        len(sample_times(args.duration_1k if s.condition.rate >= 1000 else args.duration, s.condition.rate))
        for s in sessions
    )
    print(f"methods {methods}; tasks {list(tasks)}; seeds 0..{seeds - 1}; {len(sessions)} sessions, "
          f"{samples} samples each method; {args.duration:g} s per session ({args.duration_1k:g} s at 1000 Hz)")  # fmt: skip

    results: dict[str, dict[str, list[Result]]] = {m: {g: [] for g in groups} for m in methods}
    t_sim = 0.0
    saturated: dict[str, int] = {}
    for i, s in enumerate(sessions):
        t0 = time.perf_counter()
        rec = bench.recording(s)
        t_sim += time.perf_counter() - t0
        clipped = np.abs(np.hstack([rec.acc_a, rec.acc_b])) >= ACCELS[s.condition.accel].saturation * (1 - 1e-12)
        saturated[s.task] = saturated.get(s.task, 0) + int(np.any(clipped, axis=1).sum())
        for m in methods:
            r = run_session(bench, m, s)
            if r.error is not None:
                print(f"  {m} raised on {s.group} {s.label}: {r.error[:200]}")
            results[m][s.group].append(r)
        # The mismatched condition reuses the pose-optical recordings (the same data).
        if s.group != "pose-optical":
            bench.forget(s)
        if (i + 1) % 25 == 0:
            print(f"  ... {i + 1}/{len(sessions)} sessions, {time.perf_counter() - t_start:.0f} s", file=sys.stderr)
    fk_end = fk_us(bench.arm(0.0))
    fk = 0.5 * (fk_start + fk_end)
    elapsed = time.perf_counter() - t_start

    clipped = {t: k for t, k in saturated.items() if k}
    print(f"\nsamples with an accelerometer axis at the ±2 g range: {sum(clipped.values())} of {samples} "
          f"({100.0 * sum(clipped.values()) / samples:.2f} %): {clipped or 'none'}")  # fmt: skip
    print(f"one framesForwardKinematics call: {fk:.2f} µs (median; {fk_start:.2f} at the start, {fk_end:.2f} at the end)")
    print("n: sessions; mean/worst: mean joint RMS over sessions / of the worst session; elbow, u-arm (upper arm),")
    print("f-arm (forearm), hand: RMS over all samples (orientations geodesic); res: hand-pose residual vs the measured")
    print("pose (RMS); >20°: samples with any joint more than 20° off (NaN counts); µs/sample: median over sessions")
    print("of the CPU time of estimate() (set-up included) over the samples, x FK its ratio to one")
    print("framesForwardKinematics call; own: the method's own per-sample figure (its wall time,")
    print("Estimate.timing['per_sample'])")
    print(HEADER)
    print(UNITS)
    for g in groups:
        for m in methods:
            print(format_row(g, m, aggregate(results[m][g]), fk))
    for m in methods:
        every = [r for g in groups for r in results[m][g]]
        print(format_row("ALL", m, aggregate(every), fk))
    print_checks(methods, results, groups)
    cpu = time.process_time() - cpu_start
    print(f"\n(total {elapsed:.0f} s wall, {cpu:.0f} s CPU of this process; simulation {t_sim:.0f} s wall)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
