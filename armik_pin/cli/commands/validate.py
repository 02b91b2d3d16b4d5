"""``armik-pin validate``: each method's errors against the recording's ``ref_`` columns — per-joint RMS
[deg], elbow RMS [cm], segment orientation and hand-pose residuals, and the Cramér–Rao bound beside them."""

from __future__ import annotations

import importlib
import time

import numpy as np

from ...crlb import crlb_along
from ...estimate import FILTER_BOUNDS, METHODS, estimate
from ...exceptions import RecordingError
from ...metrics import angle_error, bound_report, error_report
from ...model.noise import ACCELEROMETER_NOISE, POSE_NOISE
from ...report import Progress
from ...solvers.filters.noise_model import SensorNoise
from ..common import (
    INITIAL_HELP,
    OPTION_HELP,
    add_noise_options,
    check_overlap,
    load_inputs,
    method_options,
    parse_initial,
    parse_methods,
    status_text,
    subparser,
)

NAME = "validate"

#: Published comparison figures quoted by ``validate`` (one-accelerometer
#: method with an end-effector robot; see issue 7 and the README).
PUBLISHED_ELBOW_RMS_CM = 2.0
PUBLISHED_MEAN_JOINT_RMS_DEG = 3.5


def add(sub) -> None:
    """Register the ``validate`` subcommand and its options."""
    p = subparser(
        sub,
        NAME,
        "per-joint RMS [deg], elbow RMS [cm], segment orientation and hand-pose errors of each method against ref_ columns",
    )
    p.add_argument("recording", help="recording with ref_<joint> columns (.csv or .npz)")
    p.add_argument("--methods", default=None, help="comma-separated methods (default: every available method)")
    p.add_argument("--setup", default=None, help="setup TOML (the subject model); default: the shipped arm")
    p.add_argument("--initial", default=None, help=INITIAL_HELP)
    p.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                   help=OPTION_HELP + "; each goes to every selected method that has it")  # fmt: skip
    add_noise_options(p, "validate")


def run(args) -> int:
    """Run every selected method and print the tables."""
    methods = parse_methods(args.methods)
    options = method_options(args, methods)
    arm, rec = load_inputs(args.setup, args.recording)
    initial = parse_initial(args.initial, arm)
    q_ref = rec.reference_array(arm.joint_names)
    if q_ref is None:
        raise RecordingError("the recording has no ref_<joint> columns to validate against", path=rec.source)
    ests, times, reports = {}, {}, {}
    progress = Progress(len(methods))
    for m in methods:
        progress.step(f"estimating with {m}")
        t0 = time.perf_counter()
        ests[m] = estimate(arm, rec, method=m, initial=initial, **options[m])
        times[m] = time.perf_counter() - t0
        check_overlap(rec, q_ref, ests[m])
        reports[m] = error_report(ests[m].q, q_ref, arm, hand_pose=rec)
    progress.finish()
    width = max(12, *(len(m) + 2 for m in methods))
    label = max(len("elbow position RMS [cm]"), *(len(j) for j in arm.joint_names)) + 2
    print(f"{rec.source}: {len(rec)} samples; RMS error of each method against the ref_ columns")
    _print_errors(arm, reports, times, label, width)
    for m in methods:
        print(f"status {m}: {status_text(ests[m].status_counts())}")
    _print_bounds(arm, q_ref, ests, args, label, width)
    print(
        f"published (one accelerometer, end-effector robot): about {PUBLISHED_MEAN_JOINT_RMS_DEG} deg mean joint RMS, "
        f"about {PUBLISHED_ELBOW_RMS_CM} cm elbow RMS"
    )
    return 0


def _print_errors(arm, reports: dict, times: dict, label: int, width: int) -> None:
    """The error table: one column per method, rows of joint RMS, segment orientation and hand-pose residual."""
    methods = list(reports)

    def row(name: str, values, fmt: str = ".2f") -> None:
        print(f"{name:<{label}}" + "".join(f"{v:>{width}{fmt}}" for v in values))

    print(f"{'joint RMS [deg]':<{label}}" + "".join(f"{m:>{width}}" for m in methods))
    for i, j in enumerate(arm.joint_names):
        row(j, [reports[m].rms_deg[i] for m in methods])
    row("mean joint RMS [deg]", [reports[m].mean_rms_deg for m in methods])
    row("elbow position RMS [cm]", [reports[m].elbow_rms_cm for m in methods])
    row("samples >20 deg off [%]", [100.0 * reports[m].far_off_fraction for m in methods])
    print("segment orientation error, geodesic (independent of the Euler decomposition)")
    for seg, name in (("upper_arm", "upper arm"), ("forearm", "forearm"), ("hand", "hand")):
        for stat in ("rms", "max"):
            row(f"{name} {stat} [deg]", [getattr(reports[m].orientation_deg[seg], stat) for m in methods])
    print("hand-pose residual: forward kinematics of the estimate vs the measured hand pose")
    for attr, unit in (("hand_residual_mm", "mm"), ("hand_residual_deg", "deg")):
        for stat in ("rms", "max"):
            row(f"residual {stat} [{unit}]", [getattr(getattr(reports[m], attr), stat) for m in methods])
    row("samples used", [reports[m].n_used for m in methods], "d")
    row("time [s]", [times[m] for m in methods])


def method_information(method: str) -> str:
    """Information set of :func:`armik_pin.crlb` matching what a method measures (``paper`` or ``full``)."""
    module = importlib.import_module(METHODS[method])
    info = getattr(module, "BOUND_INFORMATION", FILTER_BOUNDS.get(method))
    if info is None:
        # the closed form and its refinement see the hand pose and the elbow height
        info = "paper" if method in ("analytic", "refined") else "full"
    return info


def _print_bounds(arm, q_ref, ests: dict, args, label: int, width: int) -> None:
    """Per-joint Cramér–Rao bound at the reference angles beside each method's error."""
    noise = SensorNoise.from_models(
        ACCELEROMETER_NOISE[args.noise] if args.noise else None, POSE_NOISE[args.pose_noise] if args.pose_noise else None
    )
    bounds = {info: crlb_along(arm, q_ref, noise, info) for info in ("paper", "full")}
    print(
        f"Cramer-Rao bound at the reference angles (per sample; noise {args.noise or 'adxl202'} / "
        f"{args.pose_noise or 'encoders'}): median [deg]; paper = hand pose + elbow height, full = + all accelerometer axes"
    )
    print(f"{'joint':<{label}}" + "".join(f"{m:>{width}}" for m in ests) + f"{'bound paper':>{width}}{'bound full':>{width}}")
    med = {k: np.degrees(np.nanmedian(b, axis=0)) for k, b in bounds.items()}
    rms = {m: np.degrees(np.sqrt(np.nanmean(np.square(angle_error(e.q, q_ref)), axis=0))) for m, e in ests.items()}
    for i, j in enumerate(arm.joint_names):
        print(f"{j:<{label}}" + "".join(f"{rms[m][i]:>{width}.3f}" for m in ests)
              + f"{med['paper'][i]:>{width}.3f}{med['full'][i]:>{width}.3f}")  # fmt: skip
    ratios, infos = [], []
    for m, e in ests.items():
        info = method_information(m)
        rep = bound_report(e.q, q_ref, bounds[info], arm.joint_names)
        ratios.append(float(np.mean(rep.normalised_rms)))
        infos.append(info)
    print(f"{'error / bound (RMS)':<{label}}" + "".join(f"{r:>{width}.2f}" for r in ratios))
    print(f"{'  against the bound':<{label}}" + "".join(f"{i:>{width}}" for i in infos))
    print("  (RMS over samples and mean over joints of error / per-sample bound; 1 = an efficient per-sample "
          "estimator, below 1 = a motion prior adds information)")  # fmt: skip
