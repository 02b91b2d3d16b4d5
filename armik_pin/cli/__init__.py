"""Command-line tool ``armik-pin``.

Each subcommand is a pair ``_add_<name>(subparsers)`` / ``_cmd_<name>(args)``
registered in :data:`_COMMANDS`; heavy imports happen inside the command that
needs them. Errors of the project (:class:`ArmikError`) are printed as one
line and exit with status 2.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..exceptions import ArmikError, OutputError


def _load_arm(setup: str | None):
    """The arm model of a setup TOML, or the shipped arm without one."""
    from ..model.arm import ArmModel

    return ArmModel.from_setup(setup) if setup else ArmModel.default()


class _HelpFormatter(argparse.HelpFormatter):
    """Appends ``(default: ...)`` to an option's help unless the text already gives it."""

    def _get_help_string(self, action) -> str:
        text = action.help or ""
        default = action.default
        if (
            "default" not in text
            and default is not None
            and default is not False
            and default is not argparse.SUPPRESS
            and default != []
            and action.option_strings
            and action.nargs != 0
            and not action.required
        ):
            text += f" (default: {default})"
        return text


def _parser(sub, name: str, help: str):
    """A subcommand parser whose page starts with its one-line description."""
    return sub.add_parser(name, help=help, description=help[0].upper() + help[1:] + ".", formatter_class=_HelpFormatter)


def _status_text(counts: dict[str, int]) -> str:
    """Status counts as text: ``ok 598, missing 2``."""
    return ", ".join(f"{k} {v}" for k, v in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])))


def _progress(total: int):
    from ..report import Progress

    return Progress(total)


def _load_inputs(setup: str | None, recording: str):
    """Arm and recording of a command: ``hand_*`` or, with the setup's ``[device]``, ``dev_*`` columns."""
    from ..io import read_recording, validate_recording

    if not setup:
        arm = _load_arm(None)
        rec = read_recording(recording)
        validate_recording(rec, arm)
        return arm, rec
    from ..model.setup import load_setup

    s = load_setup(setup)
    arm = s.build_model()
    return arm, s.read_recording(recording, arm=arm)


# ----------------------------------------------------------------------- urdf
def _add_urdf(sub) -> None:
    p = _parser(sub, "urdf", "write a human arm URDF scaled to a subject")
    p.add_argument("--height", type=float, default=None, help="body height [m] (Winter 2009 fractions); default 1.75")
    p.add_argument("--side", choices=["right", "left"], default="right", help="which arm")
    p.add_argument("--upper-arm", type=float, default=None, help="shoulder to elbow centre [m] (overrides --height; default: from --height)")
    p.add_argument("--forearm", type=float, default=None, help="elbow to wrist centre [m] (overrides --height; default: from --height)")
    p.add_argument("--hand", type=float, default=None, help="wrist centre to fingertip [m] (overrides --height; default: from --height)")
    p.add_argument("-o", "--output", default="-", help="output file ('-' for standard output)")


def _cmd_urdf(args) -> int:
    from ..model.anthropometry import DEFAULT_HEIGHT, ArmParameters, generate_urdf

    params = ArmParameters.from_height(
        args.height if args.height is not None else DEFAULT_HEIGHT,
        side=args.side,
        upper_arm=args.upper_arm,
        forearm=args.forearm,
        hand=args.hand,
    )
    text = generate_urdf(params)
    if args.output == "-":
        sys.stdout.write(text)
    else:
        from ..io import write_text_file

        write_text_file(args.output, text, "-o")
        print(f"wrote {args.output} ({params.side} arm, upper arm {params.upper_arm:.4f} m, forearm {params.forearm:.4f} m)")
    return 0


# ------------------------------------------------------------------- estimate
def _add_estimate(sub) -> None:
    from ..estimate import DEFAULT_METHOD, available_methods

    p = _parser(sub, "estimate", "estimate joint angles of a recording (CSV or NPZ)")
    p.add_argument("recording", help="recording file (.csv or .npz)")
    p.add_argument("--method", default=DEFAULT_METHOD, choices=available_methods(),
                   help=f"estimation method (default: {DEFAULT_METHOD})")  # fmt: skip
    p.add_argument("--setup", default=None, help="setup TOML (model and accelerometers); default: the shipped arm")
    p.add_argument("--initial", default=None, help=_INITIAL_HELP)
    p.add_argument("--option", action="append", default=[], metavar="KEY=VALUE", help=_OPTION_HELP)
    p.add_argument("--with-std", action="store_true", help="add std_<joint> columns [rad] (filters only)")
    from ..model.noise import ACCELEROMETER_NOISE, POSE_NOISE

    p.add_argument(
        "--noise", choices=list(ACCELEROMETER_NOISE), default=None,
        help="accelerometer noise model the filters assume (kalman, smoother, ekf; default adxl202; a prior for robust)",
    )  # fmt: skip
    p.add_argument(
        "--pose-noise", choices=list(POSE_NOISE), default=None,
        help="hand-pose noise model the filters assume (kalman, smoother, ekf; default encoders; a prior for robust)",
    )  # fmt: skip
    p.add_argument(
        "-o", "--output", default="-",
        help="output by extension: .csv ('-' for standard output), .npz (every array of the estimate), "
        ".mot/.sto (OpenSim Storage, degrees), .trc (virtual anatomical markers, m)",
    )  # fmt: skip
    p.add_argument("--angles", choices=["joints", "isb"], default="joints",
                   help="angles written to .csv/.mot/.sto: the model's joints or the ISB angles (Wu 2005); .npz gets both")  # fmt: skip
    p.add_argument("--coordinates", default=None,
                   help="coordinate map TOML (or a shipped name: mobl_arms) naming the OpenSim coordinates of .mot/.sto (default: the joint names)")  # fmt: skip
    _add_anatomy_options(p)
    p.add_argument("--trc-axes", choices=["base", "opensim"], default="base",
                   help=".trc marker axes: the model's base frame, or OpenSim's (x anterior, y up, z right)")  # fmt: skip


def _add_anatomy_options(p) -> None:
    p.add_argument("--thorax", default=None,
                   help="thorax frame of the model (x forward, y left, z up) for ISB angles, markers and planes; "
                   "default: the base frame, made upright")  # fmt: skip
    p.add_argument("--side", choices=["right", "left"], default=None,
                   help="arm side (default: from the shoulder's side of the thorax)")  # fmt: skip


_INITIAL_HELP = (
    "starting configuration q1,...,q7 [rad], comma-separated (negative first value: --initial -0.5,0.3,...); "
    "default: none (the closed form picks the elbow branch)"
)
_OPTION_HELP = (
    "a method option, repeatable: --option gate_probability=none (values: numbers, true/false, none, or text); "
    "see each method's ESTIMATE_OPTIONS (default: the method's own defaults)"
)


def _parse_initial(text: str | None, arm=None):
    """``--initial`` as 7 angles [rad]; warns when outside the arm's limits."""
    import numpy as np

    if text is None:
        return None
    try:
        values = [float(x) for x in text.split(",")]
    except ValueError:
        raise ArmikError(f"--initial {text!r}: expected 7 comma-separated angles in radians") from None
    if len(values) != 7 or not all(np.isfinite(values)):
        raise ArmikError(f"--initial {text!r}: expected 7 finite comma-separated angles in radians, got {len(values)}")
    q = np.array(values)
    if arm is not None:
        out = [
            f"{j} {q[i]:.3g} not in [{arm.lower[i]:.3g}, {arm.upper[i]:.3g}]"
            for i, j in enumerate(arm.joint_names)
            if not arm.lower[i] <= q[i] <= arm.upper[i]
        ]
        if out:
            import warnings

            warnings.warn(f"--initial is outside the joint limits [rad]: {'; '.join(out)}", UserWarning, stacklevel=2)
    return q


def _option_value(text: str):
    low = text.strip().lower()
    if low in ("none", "null"):
        return None
    if low in ("true", "false"):
        return low == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text.strip()


def _parse_options(items: list[str], methods: list[str]) -> dict[str, dict]:
    """``--option KEY=VALUE`` items → per-method option dicts.

    Each option goes to the methods that have it; one that none of
    ``methods`` has is an error listing what they take.
    """
    import importlib

    from ..estimate import METHODS

    valid = {m: set(importlib.import_module(METHODS[m]).ESTIMATE_OPTIONS) for m in methods}
    per_method: dict[str, dict] = {m: {} for m in methods}
    for item in items:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ArmikError(f"--option {item!r}: expected KEY=VALUE (e.g. gate_probability=none)")
        users = [m for m in methods if key in valid[m]]
        if not users:
            listing = "; ".join(f"{m}: {', '.join(sorted(valid[m])) or '(none)'}" for m in methods)
            raise ArmikError(f"--option {key}: no selected method has this option ({listing})")
        for m in users:
            per_method[m][key] = _option_value(value)
    return per_method


#: Sensor-noise options each method takes: ``accel_noise`` (``--noise``) and/or
#: ``pose_noise`` (``--pose-noise``).
NOISE_MODEL_OPTIONS = {
    "ekf": ("accel_noise", "pose_noise"),
    "kalman": ("accel_noise", "pose_noise"),
    "refined": ("accel_noise", "pose_noise"),
    "refined_window": ("accel_noise", "pose_noise"),
    "robust": ("accel_noise", "pose_noise"),
    "smoother": ("accel_noise", "pose_noise"),
}


def _noise_options(method: str, noise: str | None, pose_noise: str | None) -> dict:
    """The ``accel_noise`` / ``pose_noise`` options of ``method`` from preset names.

    Raises:
        ArmikError: A preset was given for a method that does not use it.
    """
    from ..model.noise import ACCELEROMETER_NOISE, POSE_NOISE

    given = {"accel_noise": (noise, "--noise", ACCELEROMETER_NOISE), "pose_noise": (pose_noise, "--pose-noise", POSE_NOISE)}
    takes = NOISE_MODEL_OPTIONS.get(method, ())
    options = {}
    for key, (name, flag, presets) in given.items():
        if name is None:
            continue
        if key not in takes:
            users = sorted(m for m, keys in NOISE_MODEL_OPTIONS.items() if key in keys)
            raise ArmikError(f"{flag}: method {method!r} does not use it; only {', '.join(users)} do")
        options[key] = presets[name]
    return options


def _write_estimate_output(est, arm, args) -> str:
    """Write ``est`` to ``args.output`` in the format of its extension; returns a note for the summary."""
    import numpy as np

    from ..io import ESTIMATE_FORMATS, write_estimate

    out = args.output
    suffix = ".csv" if out == "-" else Path(out).suffix.lower()
    if suffix not in ESTIMATE_FORMATS:
        raise ArmikError(f"-o {out}: unknown estimate format {suffix or '(no extension)'!r}; valid: {list(ESTIMATE_FORMATS)}")
    if args.coordinates is not None and suffix not in (".mot", ".sto"):
        raise ArmikError(f"--coordinates: only for .mot/.sto output, not {suffix}")
    if args.with_std and suffix not in (".csv", ".npz"):
        raise ArmikError(f"--with-std: only for .csv output (.npz always has std), not {suffix}")
    if args.angles == "isb" and suffix == ".trc":
        raise ArmikError("--angles: .trc holds marker positions, not angles")
    if suffix == ".csv":
        if args.angles == "isb":
            from ..io import write_isb_csv
            from ..isb import isb_angles

            isb = isb_angles(arm, est.q, thorax=args.thorax, side=args.side)
            write_isb_csv(est, isb, out)
            return f", ISB angles (gimbal lock on {int(isb.gimbal_lock.sum())} samples)"
        write_estimate(est, out, with_std=args.with_std)
        return ""
    if suffix == ".npz":
        from ..io import write_estimate_npz
        from ..isb import isb_angles

        note = ""
        try:
            isb = isb_angles(arm, est.q, thorax=args.thorax, side=args.side)
            est.extra["isb_angles"] = isb.angles
            est.extra["isb_gimbal_lock"] = isb.gimbal_lock
        except ArmikError as exc:  # e.g. the side of the arm cannot be told: the rest is still written
            note = f"; no ISB angles ({exc})"
        write_estimate_npz(est, out)
        return note + f", arrays {['t', 'q', 'status', 'std'] if est.std is not None else ['t', 'q', 'status']} + extra {sorted(est.extra)}"
    if suffix == ".trc":
        from ..io import write_estimate_trc
        from ..isb import VIRTUAL_MARKERS

        write_estimate_trc(est, out, arm, axes=args.trc_axes, thorax=args.thorax, side=args.side)
        return f", markers {list(VIRTUAL_MARKERS)} ({args.trc_axes} axes, m)"
    from ..coordinates import load_coordinate_map
    from ..io import write_estimate_storage

    cmap = load_coordinate_map(args.coordinates) if args.coordinates is not None else None
    if cmap is not None and cmap.angles == "joints":
        cmap.check_sources(arm.joint_names)
    write_estimate_storage(est, out, arm, angles=args.angles, coordinate_map=cmap, thorax=args.thorax, side=args.side)
    missing = int(np.sum(~np.all(np.isfinite(est.q), axis=1)))
    note = f", OpenSim Storage in degrees, columns {cmap.names if cmap else args.angles}"
    return note + (f"; {missing} samples without an estimate written as nan" if missing else "")


def _cmd_estimate(args) -> int:
    from ..estimate import estimate
    from ..io import check_output_file

    options = _noise_options(args.method, args.noise, args.pose_noise)
    options.update(_parse_options(args.option, [args.method])[args.method])
    if args.output != "-":
        check_output_file(args.output, "-o")
    arm, rec = _load_inputs(args.setup, args.recording)
    est = estimate(arm, rec, method=args.method, initial=_parse_initial(args.initial, arm), **options)
    note = _write_estimate_output(est, arm, args)
    counts = _status_text(est.status_counts())
    if args.output != "-":
        print(f"wrote {args.output}: {len(est)} samples, method {est.method}, status {counts}{note}")
    else:
        print(f"# {len(est)} samples, method {est.method}, status {counts}{note}", file=sys.stderr)
    return 0


# ------------------------------------------------------------------- simulate
def _add_simulate(sub) -> None:
    from ..sim.tasks import TASKS
    from ..model.noise import ACCELEROMETER_NOISE, POSE_NOISE

    p = _parser(sub, "simulate", "write a simulated recording of a rehabilitation task (CSV or NPZ)")
    p.add_argument("--task", choices=list(TASKS), default="reach_forward", help="the simulated task")
    p.add_argument("--duration", type=float, default=None, help="duration [s] (default: the task's nominal length)")
    p.add_argument("--rate", type=float, default=100.0, help="sampling rate [Hz] (default 100)")
    p.add_argument(
        "--noise", choices=list(ACCELEROMETER_NOISE), default="adxl202", help="accelerometer noise model (default adxl202)"
    )
    p.add_argument(
        "--pose-noise", choices=list(POSE_NOISE), default="encoders", help="hand-pose noise model (default encoders)"
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the motion's variation and of the noise (default 0)")
    p.add_argument("--setup", default=None, help="setup TOML (model and accelerometers); default: the shipped arm")
    p.add_argument("-o", "--output", required=True, help="recording to write (.csv or .npz; '-' for CSV on stdout)")


def _cmd_simulate(args) -> int:
    from ..io import write_recording
    from ..model.noise import ACCELEROMETER_NOISE, POSE_NOISE
    from ..sim.simulate import simulate_session

    if args.seed < 0:
        raise ArmikError(f"--seed {args.seed}: must be a non-negative integer")
    if args.output != "-":
        from ..io import check_output_file

        check_output_file(args.output, "-o")
    arm = _load_arm(args.setup)
    rec = simulate_session(
        arm,
        task=args.task,
        duration=args.duration,
        rate=args.rate,
        accel_noise=ACCELEROMETER_NOISE[args.noise],
        pose_noise=POSE_NOISE[args.pose_noise],
        seed=args.seed,
    )
    device_text = ""
    if args.setup:
        from ..model.setup import load_setup
        from ..sim.simulate import device_recording

        device = load_setup(args.setup).build_device()
        if device is not None:
            rec, ik = device_recording(rec, device)
            device_text = (
                f"; device encoders dev_* ({device.n_joints} joints), IK residual max "
                f"{ik.max_position_residual:.2e} m, {ik.max_orientation_residual:.2e} rad"
            )
    write_recording(rec, args.output)
    out = sys.stderr if args.output == "-" else sys.stdout
    if args.output != "-" or device_text:
        print(
            f"wrote {args.output}: task {args.task}, {len(rec)} samples at {args.rate:g} Hz "
            f"({rec.t[-1]:.2f} s), accelerometer noise {args.noise}, pose noise {args.pose_noise}, seed {args.seed}"
            + device_text,
            file=out,
        )
    return 0


# ----------------------------------------------------------------- import-c3d
def _add_import_c3d(sub) -> None:
    p = _parser(
        sub, "import-c3d", "optical motion capture (C3D) -> recording with reference angles and synthesised accelerometers"
    )
    p.add_argument("c3d", help="marker file: C3D (units from POINT:UNITS) or OpenSim TRC (.trc)")
    p.add_argument(
        "--markers", required=True,
        help="marker map TOML, or the name of a shipped map (pyomeca_right_arm, bioptim_exo_right_arm, "
        "plugin_gait_upper_limb, chair_hand_cluster)",
    )
    p.add_argument("--static", default=None, help="static trial (C3D/TRC) calibrating a hand cluster ([hand] cluster; default: none)")
    p.add_argument("--frames", default=None, metavar="A:B", help="cut the trial to frames A:B (0-based, B exclusive; default: every frame)")
    p.add_argument("--side", choices=["right", "left"], default=None, help="override the marker map's side (default: the map's)")
    p.add_argument("-o", "--output", required=True, help="recording to write (.csv or .npz; '-' for CSV on stdout)")
    p.add_argument("--urdf-out", default=None, help="write the subject URDF here (default: not written, or next to --setup-out)")
    p.add_argument(
        "--setup-out", default=None, help="write a setup TOML for the subject here (URDF next to it unless --urdf-out; default: not written)"
    )
    p.add_argument("--fill-gaps", type=int, default=0, metavar="N", help="fill marker gaps <= N samples (cubic spline; reported)")
    p.add_argument("--moving-shoulder", action="store_true", help="add the real trunk motion and shoulder translation to the accelerometers")
    p.add_argument(
        "--noise", choices=["adxl202", "adxl202-white", "none"], default="adxl202",
        help="accelerometer noise model (armik_pin.model.noise presets; default adxl202)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the accelerometer noise (default 0)")
    p.add_argument("--cutoff", type=float, default=None, help="low-pass cut-off of the synthesis [Hz] (default 6)")
    p.add_argument("--report", default=None, help="also write the import report (text) to this file (default: printed only)")


def _cmd_import_c3d(args) -> int:
    from ..io import write_recording
    from ..mocap.importer import CUTOFF_HZ, import_c3d, setup_text

    if args.fill_gaps < 0:
        raise ArmikError(f"--fill-gaps {args.fill_gaps}: must be a non-negative number of samples")
    from ..io import check_output_file, write_text_file
    from ..model.noise import ACCELEROMETER_NOISE

    urdf_out = args.urdf_out
    if args.setup_out and not urdf_out:
        urdf_out = str(Path(args.setup_out).with_suffix(".urdf"))
    for flag, out in (("-o", args.output), ("--urdf-out", urdf_out), ("--setup-out", args.setup_out), ("--report", args.report)):
        if out and out != "-":
            check_output_file(out, flag)

    noise = None if args.noise == "none" else ACCELEROMETER_NOISE[args.noise]
    frames = None
    if args.frames is not None:
        from ..mocap.trc import parse_frames

        frames = parse_frames(args.frames)
    result = import_c3d(
        args.c3d,
        args.markers,
        fill_gap=args.fill_gaps,
        moving_shoulder=args.moving_shoulder,
        noise=noise,
        seed=args.seed,
        cutoff=CUTOFF_HZ if args.cutoff is None else args.cutoff,
        static=args.static,
        frames=frames,
        side=args.side,
    )
    write_recording(result.recording, args.output)
    if urdf_out:
        write_text_file(urdf_out, result.urdf_xml, "--urdf-out")
    if args.setup_out:
        setup_dir = Path(args.setup_out).resolve().parent
        urdf_path = Path(urdf_out).resolve()
        try:
            rel = urdf_path.relative_to(setup_dir).as_posix()
        except ValueError:
            rel = urdf_path.as_posix()
        write_text_file(args.setup_out, setup_text(result, rel), "--setup-out")
    out = sys.stderr if args.output == "-" else sys.stdout
    lines = list(result.report)
    lines.append(f"wrote {args.output}" + (f", {urdf_out}" if urdf_out else "") + (f", {args.setup_out}" if args.setup_out else ""))
    print("\n".join(lines), file=out)
    if args.report:
        write_text_file(args.report, "\n".join(result.report) + "\n", "--report")
    return 0


# ------------------------------------------------------------------- validate
#: Published comparison figures quoted by ``validate`` (one-accelerometer
#: method with an end-effector robot; see issue 7 and the README).
PUBLISHED_ELBOW_RMS_CM = 2.0
PUBLISHED_MEAN_JOINT_RMS_DEG = 3.5


def _noise_users(key: str) -> str:
    return ", ".join(sorted(m for m, keys in NOISE_MODEL_OPTIONS.items() if key in keys))


def _add_validate(sub) -> None:
    p = _parser(
        sub,
        "validate",
        "per-joint RMS [deg], elbow RMS [cm], segment orientation and hand-pose errors of each method against ref_ columns",
    )
    p.add_argument("recording", help="recording with ref_<joint> columns (.csv or .npz)")
    p.add_argument("--methods", default=None, help="comma-separated methods (default: every available method)")
    p.add_argument("--setup", default=None, help="setup TOML (the subject model); default: the shipped arm")
    p.add_argument("--initial", default=None, help=_INITIAL_HELP)
    p.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                   help=_OPTION_HELP + "; each goes to every selected method that has it")  # fmt: skip
    from ..model.noise import ACCELEROMETER_NOISE, POSE_NOISE

    p.add_argument("--noise", choices=list(ACCELEROMETER_NOISE), default=None,
                   help=f"accelerometer noise model assumed by {_noise_users('accel_noise')} "
                   "(default: each method's own, adxl202)")  # fmt: skip
    p.add_argument("--pose-noise", choices=list(POSE_NOISE), default=None,
                   help=f"hand-pose noise model assumed by {_noise_users('pose_noise')} "
                   "(default: each method's own, encoders)")  # fmt: skip


def _check_overlap(rec, q_ref, est) -> None:
    """Refuse when no sample has both an estimate and a reference (names the file and why)."""
    import numpy as np

    from ..exceptions import RecordingError

    ref_ok = np.all(np.isfinite(q_ref), axis=1)
    est_ok = np.all(np.isfinite(est.q), axis=1)
    if np.any(ref_ok & est_ok):
        return
    n = len(rec)
    if not ref_ok.any():
        why = f"the ref_ columns are NaN (or partly NaN) in all {n} samples"
    elif not est_ok.any():
        why = f"method {est.method!r} gives no estimate on any of the {n} samples (status {_status_text(est.status_counts())})"
    else:
        why = f"the {int(ref_ok.sum())} samples with a reference are the ones without an estimate"
    raise RecordingError(f"no sample has both an estimate and a reference: {why}", path=rec.source)


def _cmd_validate(args) -> int:
    import time

    from ..estimate import available_methods, estimate
    from ..exceptions import MethodNotFound, RecordingError
    from ..metrics import error_report

    methods = available_methods() if args.methods is None else [m.strip() for m in args.methods.split(",") if m.strip()]
    for m in methods:
        if m not in available_methods():
            raise MethodNotFound(m, available_methods())
    if not methods:
        raise ArmikError("--methods: no method given")
    extra = _parse_options(args.option, methods)
    arm, rec = _load_inputs(args.setup, args.recording)
    initial = _parse_initial(args.initial, arm)
    q_ref = rec.reference_array(arm.joint_names)
    if q_ref is None:
        raise RecordingError("the recording has no ref_<joint> columns to validate against", path=rec.source)
    reports, times, statuses, ests = {}, {}, {}, {}
    progress = _progress(len(methods))
    for m in methods:
        # Presets go to the methods that use them (the others take none).
        keys = NOISE_MODEL_OPTIONS.get(m, ())
        options = _noise_options(
            m, args.noise if "accel_noise" in keys else None, args.pose_noise if "pose_noise" in keys else None
        )
        options.update(extra[m])
        progress.step(f"estimating with {m}")
        t0 = time.perf_counter()
        est = estimate(arm, rec, method=m, initial=initial, **options)
        times[m] = time.perf_counter() - t0
        _check_overlap(rec, q_ref, est)
        reports[m] = error_report(est.q, q_ref, arm, hand_pose=rec)
        statuses[m] = est.status_counts()
        ests[m] = est
    progress.finish()
    width = max(12, *(len(m) + 2 for m in methods))
    label = max(len("elbow position RMS [cm]"), *(len(j) for j in arm.joint_names)) + 2
    print(f"{rec.source}: {len(rec)} samples; RMS error of each method against the ref_ columns")
    print(f"{'joint RMS [deg]':<{label}}" + "".join(f"{m:>{width}}" for m in methods))
    for i, j in enumerate(arm.joint_names):
        print(f"{j:<{label}}" + "".join(f"{reports[m].rms_deg[i]:>{width}.2f}" for m in methods))
    print(f"{'mean joint RMS [deg]':<{label}}" + "".join(f"{reports[m].mean_rms_deg:>{width}.2f}" for m in methods))
    print(f"{'elbow position RMS [cm]':<{label}}" + "".join(f"{reports[m].elbow_rms_cm:>{width}.2f}" for m in methods))
    print(f"{'samples >20 deg off [%]':<{label}}"
          + "".join(f"{100.0 * reports[m].far_off_fraction:>{width}.2f}" for m in methods))  # fmt: skip
    print("segment orientation error, geodesic (independent of the Euler decomposition)")
    for seg, name in (("upper_arm", "upper arm"), ("forearm", "forearm"), ("hand", "hand")):
        for stat in ("rms", "max"):
            row = f"{name} {stat} [deg]"
            print(f"{row:<{label}}" + "".join(f"{getattr(reports[m].orientation_deg[seg], stat):>{width}.2f}" for m in methods))
    print("hand-pose residual: forward kinematics of the estimate vs the measured hand pose")
    for attr, unit in (("hand_residual_mm", "mm"), ("hand_residual_deg", "deg")):
        for stat in ("rms", "max"):
            row = f"residual {stat} [{unit}]"
            print(f"{row:<{label}}" + "".join(f"{getattr(getattr(reports[m], attr), stat):>{width}.2f}" for m in methods))
    print(f"{'samples used':<{label}}" + "".join(f"{reports[m].n_used:>{width}d}" for m in methods))
    print(f"{'time [s]':<{label}}" + "".join(f"{times[m]:>{width}.2f}" for m in methods))
    for m in methods:
        print(f"status {m}: {_status_text(statuses[m])}")
    _print_bounds(arm, q_ref, ests, args, label, width)
    print(
        f"published (one accelerometer, end-effector robot): about {PUBLISHED_MEAN_JOINT_RMS_DEG} deg mean joint RMS, "
        f"about {PUBLISHED_ELBOW_RMS_CM} cm elbow RMS"
    )
    return 0


def _method_information(method: str) -> str:
    """Information set of :func:`armik_pin.crlb` matching what a method measures."""
    import importlib

    from ..estimate import FILTER_BOUNDS, METHODS

    module = importlib.import_module(METHODS[method])
    info = getattr(module, "BOUND_INFORMATION", FILTER_BOUNDS.get(method))
    if info is None:
        # the closed form and its refinement see the hand pose and the elbow height
        info = "paper" if method in ("analytic", "refined") else "full"
    return info


def _print_bounds(arm, q_ref, ests: dict, args, label: int, width: int) -> None:
    """Per-joint Cramér–Rao bound at the reference angles beside each method's error (``validate``)."""
    import numpy as np

    from ..crlb import crlb_along
    from ..metrics import bound_report
    from ..model.noise import ACCELEROMETER_NOISE, POSE_NOISE
    from ..solvers.filters.kalman import SensorNoise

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
    rms = {m: np.degrees(np.sqrt(np.nanmean(np.square(_wrapped(e.q, q_ref)), axis=0))) for m, e in ests.items()}
    for i, j in enumerate(arm.joint_names):
        print(f"{j:<{label}}" + "".join(f"{rms[m][i]:>{width}.3f}" for m in ests)
              + f"{med['paper'][i]:>{width}.3f}{med['full'][i]:>{width}.3f}")  # fmt: skip
    ratios, infos = [], []
    for m, e in ests.items():
        info = _method_information(m)
        rep = bound_report(e.q, q_ref, bounds[info], arm.joint_names)
        ratios.append(float(np.mean(rep.normalised_rms)))
        infos.append(info)
    print(f"{'error / bound (RMS)':<{label}}" + "".join(f"{r:>{width}.2f}" for r in ratios))
    print(f"{'  against the bound':<{label}}" + "".join(f"{i:>{width}}" for i in infos))
    print("  (RMS over samples and mean over joints of error / per-sample bound; 1 = an efficient per-sample "
          "estimator, below 1 = a motion prior adds information)")  # fmt: skip


def _wrapped(q, q_ref):
    from ..metrics import angle_error

    return angle_error(q, q_ref)


# ----------------------------------------------------------------------- view
def _add_view(sub) -> None:
    p = _parser(sub, "view", "3-D viewer of a recording and its estimate (meshcat, 127.0.0.1 only)")
    p.add_argument("recording", help="recording file (.csv or .npz)")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--estimate", default=None, help="estimate CSV (from 'armik-pin estimate') to show (default: estimate with --method)")
    src.add_argument("--method", default=None, help="estimate with this method (default: robust)")
    p.add_argument("--setup", default=None, help="setup TOML (model and accelerometers); default: the shipped arm")
    p.add_argument("--host", default="127.0.0.1", help="loopback address to bind (only loopback is accepted)")
    p.add_argument("--port", type=int, default=None, help="web port (default: the first free one from 7000)")
    p.add_argument("--open", action="store_true", help="open the page in the default browser")
    p.add_argument("--html", default=None, help="write the scene as one static HTML file instead of serving it (default: serve it)")
    p.add_argument("--fps", type=float, default=30.0, help="largest animation frame rate [1/s] (default 30)")
    from ..viz.scene import CAMERA_PRESETS

    p.add_argument("--camera", choices=list(CAMERA_PRESETS), default="oblique",
                   help="first camera preset: oblique (front, side, above), front, side or top (the page has a button and a key for each); the view frames the whole motion")  # fmt: skip


def _view_inputs(args):
    """Arm, recording and estimate of ``view``."""
    import numpy as np

    from ..estimate import available_methods, estimate
    from ..exceptions import InputError, MethodNotFound

    arm, rec = _load_inputs(args.setup, args.recording)
    if args.estimate is not None:
        from ..io import read_estimate

        est = read_estimate(args.estimate, arm.joint_names)
        if len(est) != len(rec) or not np.allclose(est.t, rec.t, rtol=0.0, atol=1e-9):
            raise InputError(f"{args.estimate}: its times do not match the {len(rec)} samples of {args.recording}")
        return arm, rec, est
    method = args.method or "robust"
    if method not in available_methods():
        raise MethodNotFound(method, available_methods())
    return arm, rec, estimate(arm, rec, method=method)


def _view_device(setup: str | None):
    """The set-up's device (``None`` without a ``[device]``)."""
    if not setup:
        return None
    from ..model.setup import load_setup

    return load_setup(setup).build_device()


def _cmd_view(args) -> int:
    import time
    import webbrowser

    from ..viz.scene import build_scene, legend
    from ..viz.server import ViewerServer, check_loopback

    check_loopback(args.host)
    if args.html is not None:
        from ..io import check_output_file

        check_output_file(args.html, "--html")
    arm, rec, est = _view_inputs(args)
    if args.html is not None:
        from ..viz.static import static_visualizer, write_static_html

        vis = static_visualizer()
        info = build_scene(vis, arm, rec, est, max_fps=args.fps, camera=args.camera, device=_view_device(args.setup))
        # the legend, the readout and the camera buttons are in the page's overlay (build_scene)
        write_static_html(vis, args.html, title=f"armik-pin: {Path(args.recording).name}, {est.method}")
        what = "reference and estimate" if info.has_reference else "estimate only (no ref_ columns)"
        print(f"wrote {args.html}: {what}, {len(info.frames.indices)} frames at {info.frames.fps:.1f} fps over {info.frames.duration:.2f} s")
        return 0
    try:
        with ViewerServer(host=args.host, port=args.port) as server:
            info = build_scene(server.visualizer(), arm, rec, est, max_fps=args.fps, camera=args.camera,
                                   device=_view_device(args.setup))  # fmt: skip
            what = "reference and estimate" if info.has_reference else "estimate only (no ref_ columns)"
            print(f"armik-pin view: {what} ({est.method}), {info.frames.duration:.2f} s; open {server.web_url}")
            print("\n".join("  " + line for line in legend(info, est.method)))
            print("press Ctrl-C to stop", flush=True)
            if args.open:
                webbrowser.open(server.web_url, new=2)
            while server.running:
                time.sleep(0.2)
    except KeyboardInterrupt:
        # Ctrl-C at any moment once the server runs: it is stopped on the way out.
        print("stopped", flush=True)
        return 0
    raise ArmikError("the viewer server stopped unexpectedly")


# ------------------------------------------------------------------ calibrate
def _add_calibrate(sub) -> None:
    from ..model.noise import ACCELEROMETER_NOISE, POSE_NOISE

    p = _parser(sub, "calibrate", "calibrate the set-up (device base, grasp, shoulder, lengths, sensors) from a session")
    p.add_argument("recording", help="calibration session (.csv or .npz; hand_* or dev_* columns)")
    p.add_argument("--setup", required=True, help="setup TOML to calibrate")
    p.add_argument("-o", "--output", required=True, help="calibrated setup TOML to write (a scaled URDF beside it when lengths change)")
    p.add_argument(
        "--free", default=None,
        help="comma-separated groups (base, grasp, shoulder, lengths, sensors, sensor_errors) and/or parameter names "
        "(e.g. base_x); default: base, grasp, lengths, sensor_errors (the base heading about the vertical through the "
        "shoulder and the grasp rotation about the wrist centre are kept at their nominal values: no session identifies them)",
    )  # fmt: skip
    p.add_argument("--noise", choices=list(ACCELEROMETER_NOISE), default="adxl202", help="accelerometer noise model (weights)")
    p.add_argument("--pose-noise", choices=list(POSE_NOISE), default="encoders", help="hand-pose noise model (weights)")


def _cmd_calibrate(args) -> int:
    from ..calibrate import CalibrationError, calibrate, write_calibrated_setup
    from ..model.noise import ACCELEROMETER_NOISE, POSE_NOISE
    from ..model.setup import load_setup

    setup = load_setup(args.setup)
    try:
        result = calibrate(setup, args.recording, free=args.free, accel_noise=ACCELEROMETER_NOISE[args.noise],
                           pose_noise=POSE_NOISE[args.pose_noise])  # fmt: skip
    except CalibrationError as exc:
        if exc.result is not None:
            print("\n".join(exc.result.report()))
        raise
    print("\n".join(result.report()))
    files = write_calibrated_setup(result, setup, args.output)
    print("wrote " + ", ".join(str(f) for f in files))
    return 0


# ----------------------------------------------------------------------- plot
def _add_plot(sub) -> None:
    p = _parser(sub, "plot", "Fig. 3-style angle, error and RMS plots of several methods (PNG, SVG, PDF)")
    p.add_argument("recording", help="recording file (.csv or .npz)")
    p.add_argument("--methods", default=None, help="comma-separated methods (default: every available method)")
    p.add_argument("--setup", default=None, help="setup TOML (model and accelerometers); default: the shipped arm")
    p.add_argument("-o", "--output", required=True, help="figure file (.png, .svg or .pdf)")


def _cmd_plot(args) -> int:
    from ..estimate import available_methods, estimate
    from ..exceptions import MethodNotFound
    from ..viz.plots import FORMATS, save_figure, session_figure

    if Path(args.output).suffix.lower() not in FORMATS:
        raise ArmikError(f"-o {args.output}: the extension must be one of {list(FORMATS)}")
    from ..io import check_output_file

    check_output_file(args.output, "-o")
    methods = available_methods() if args.methods is None else [m.strip() for m in args.methods.split(",") if m.strip()]
    if not methods:
        raise ArmikError("--methods: no method given")
    for m in methods:
        if m not in available_methods():
            raise MethodNotFound(m, available_methods())
    arm, rec = _load_inputs(args.setup, args.recording)
    q_ref = rec.reference_array(arm.joint_names)
    progress = _progress(len(methods) + 1)
    estimates = []
    for m in methods:
        progress.step(f"estimating with {m}")
        estimates.append(estimate(arm, rec, method=m))
        if q_ref is not None:
            _check_overlap(rec, q_ref, estimates[-1])
    progress.step("plotting")
    fig = session_figure(rec.t, estimates, q_ref, arm.joint_names)
    save_figure(fig, args.output)
    progress.finish()
    print(f"wrote {args.output}: {len(fig.axes)} panels, methods {', '.join(methods)}" + ("" if q_ref is not None else " (no reference)"))
    return 0


# -------------------------------------------------------------- observability
def _add_observability(sub) -> None:
    from ..sim.tasks import TASKS
    from ..model.noise import ACCELEROMETER_NOISE, POSE_NOISE

    p = _parser(
        sub, "observability", "will a set-up work? Cramer-Rao bound over the workspace, a task and sensor placements (figures)"
    )
    p.add_argument("--setup", default=None, help="setup TOML (model and accelerometers); default: the shipped arm")
    p.add_argument("--task", choices=list(TASKS), default="reach_forward", help="task of the trajectory and placement maps")
    p.add_argument("--noise", choices=list(ACCELEROMETER_NOISE), default="adxl202", help="accelerometer noise (default adxl202)")
    p.add_argument("--pose-noise", choices=list(POSE_NOISE), default="encoders", help="hand-pose noise (default encoders)")
    _add_anatomy_options(p)
    p.add_argument("--samples", type=int, default=20000, help="random configurations of the workspace map (default 20000)")
    p.add_argument("--fractions", default=None,
                   help="sensor distances of the placement map, fractions of the upper arm (default 0.1,0.2,...,0.9)")  # fmt: skip
    p.add_argument("--offsets", default=None, help="off-axis mounts of the placement map [cm] (default 0,2,4)")
    p.add_argument("--seed", type=int, default=0, help="seed of the configurations and of the task (default 0)")
    p.add_argument("-o", "--output", required=True, help="report folder (created)")


def _float_list(text: str, flag: str) -> list[float]:
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise ArmikError(f"{flag} {text!r}: expected comma-separated numbers") from None


def _cmd_observability(args) -> int:
    import math

    import numpy as np

    from ..model.noise import ACCELEROMETER_NOISE, POSE_NOISE
    from ..observability import placement_map, task_bounds, workspace_map
    from ..solvers.filters.kalman import SensorNoise
    from ..viz.observability import placement_figure, task_figure, workspace_figure
    from ..viz.plots import save_figure

    if args.seed < 0:
        raise ArmikError(f"--seed {args.seed}: must be a non-negative integer")
    if args.samples < 100:
        raise ArmikError(f"--samples {args.samples}: at least 100 configurations")
    arm = _load_arm(args.setup)
    noise = SensorNoise.from_models(ACCELEROMETER_NOISE[args.noise], POSE_NOISE[args.pose_noise])
    out = Path(args.output)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ArmikError(f"-o {args.output}: cannot create the folder ({exc})") from None
    deg = math.degrees
    print(f"noise per axis: accelerometers {noise.accel_std:.4g} m/s^2, hand position {noise.position_std * 1e3:.3g} mm, "
          f"orientation {deg(noise.orientation_std):.3g} deg ({args.noise} / {args.pose_noise})")  # fmt: skip
    ws = workspace_map(arm, noise, n=args.samples, seed=args.seed, thorax=args.thorax)
    save_figure(workspace_figure(ws), out / "workspace.png")
    for info in ("paper", "full"):
        vals = np.concatenate([ws.median_std[info][p].ravel() for p in ws.planes])
        vals = vals[np.isfinite(vals)]
        if vals.size:
            print(f"workspace, {info}: swivel bound median {deg(np.median(vals)):.3f} deg over the bins, "
                  f"90th percentile {deg(np.percentile(vals, 90)):.3f} deg")  # fmt: skip
    tb = task_bounds(arm, noise, args.task, seed=args.seed)
    save_figure(task_figure(tb, arm.joint_names), out / "task.png")
    for info in ("paper", "full"):
        med = np.degrees(np.median(tb.bound[info], axis=0))
        print(f"task {args.task}, {info}: median bound per joint [deg] " + " ".join(f"{x:.3f}" for x in med))
    from ..observability import PLACEMENT_FRACTIONS, PLACEMENT_OFFSETS

    fractions = _float_list(args.fractions, "--fractions") if args.fractions else PLACEMENT_FRACTIONS
    offsets = [x / 100.0 for x in _float_list(args.offsets, "--offsets")] if args.offsets else PLACEMENT_OFFSETS
    pm = placement_map(arm, noise, args.task, seed=args.seed, fractions=fractions, offsets=offsets,
                       thorax=args.thorax, side=args.side)  # fmt: skip
    save_figure(placement_figure(pm), out / "placement.png")
    lu = arm.upper_arm_length
    cur = [a.distance for a in arm.accelerometers]
    for info, label in (("paper", "closed form / kalman / smoother"), ("full", "ekf (all accelerometer axes)")):
        fa, fb, off, err = pm.best[info]
        print(f"recommended placement for {label}: sensor A {fa * lu * 100:.1f} cm and sensor B {fb * lu * 100:.1f} cm "
              f"from the shoulder ({fa:.1f} and {fb:.1f} of the upper arm), {off * 100:.0f} cm off the axis: expected "
              f"error {deg(err):.3f} deg RMS over the task; the current sensors ({cur[0] * 100:.1f} and "
              f"{cur[1] * 100:.1f} cm): {deg(pm.current[info]):.3f} deg")  # fmt: skip
        e = pm.error[info][np.isfinite(pm.error[info])]
        print(f"  over the placements tried the expected error spans {deg(e.min()):.3f}-{deg(e.max()):.3f} deg"
              + (" (the placement barely matters)" if e.max() < 1.05 * e.min() else ""))  # fmt: skip
    print(f"wrote {out / 'workspace.png'}, {out / 'task.png'}, {out / 'placement.png'}")
    return 0


# ----------------------------------------------------------------------- demo
def _add_demo(sub) -> None:
    from ..report import DEFAULT_DEMO_DIR

    p = _parser(sub, "demo", "simulate a session, run every method, write RMS table, plots and a 3-D viewer")
    p.add_argument("--out", default=DEFAULT_DEMO_DIR, help=f"output folder (default {DEFAULT_DEMO_DIR}/)")
    p.add_argument("--seed", type=int, default=0, help="seed of the simulated motion and noise (default 0)")


def _cmd_demo(args) -> int:
    from ..report import run_demo

    if args.seed < 0:
        raise ArmikError(f"--seed {args.seed}: must be a non-negative integer")
    res = run_demo(args.out, seed=args.seed)
    print(f"armik-pin demo: {len(res.reports)} methods in {res.timing['total']:.1f} s; files in {res.out_dir}/")
    for name, path in res.files.items():
        print(f"  {name:<20} {path}")
    print()
    print("RMS errors against the true angles:")
    print(res.table)
    print(f"open {res.files['viewer']} in a browser to see the reference (opaque) and {res.viewer_method} (blue) arms move")
    return 0


_COMMANDS = [
    ("urdf", _add_urdf, _cmd_urdf),
    ("simulate", _add_simulate, _cmd_simulate),
    ("estimate", _add_estimate, _cmd_estimate),
    ("import-c3d", _add_import_c3d, _cmd_import_c3d),
    ("validate", _add_validate, _cmd_validate),
    ("calibrate", _add_calibrate, _cmd_calibrate),
    ("view", _add_view, _cmd_view),
    ("plot", _add_plot, _cmd_plot),
    ("observability", _add_observability, _cmd_observability),
    ("demo", _add_demo, _cmd_demo),
]


def get_argument_parser() -> argparse.ArgumentParser:
    """The argument parser of ``armik-pin`` with every subcommand."""
    from .. import __version__

    parser = argparse.ArgumentParser(
        prog="armik-pin",
        description="Human arm joint angles from hand pose and two upper-arm accelerometers.",
    )
    parser.add_argument("--version", action="version", version=f"armik-pin {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for _, add, _ in _COMMANDS:
        add(sub)
    return parser


#: Options whose value may start with '-' (a negative first angle).
_NEGATIVE_VALUE_OPTIONS = ("--initial",)


def _join_negative_values(argv: list[str]) -> list[str]:
    """``--initial -0.5,0.3`` → ``--initial=-0.5,0.3`` (argparse takes ``-0.5,...`` for an option)."""
    import re

    out, i = [], 0
    while i < len(argv):
        a = argv[i]
        if a in _NEGATIVE_VALUE_OPTIONS and i + 1 < len(argv) and re.match(r"^-[0-9.]", argv[i + 1]):
            out.append(f"{a}={argv[i + 1]}")
            i += 2
            continue
        out.append(a)
        i += 1
    return out


def _one_line_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """``armik-pin: warning: ...`` on one line, without the Python source location."""
    text = " ".join(str(message).split())
    print(f"armik-pin: warning: {text}", file=sys.stderr if file is None else file, flush=True)


class _Terminated(BaseException):
    """SIGTERM or SIGHUP arrived: unwind (closing the viewer server, removing temporary files)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


def _on_terminate(signum, frame) -> None:
    raise _Terminated(signum)


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit status.

    Args:
        argv: The arguments (default ``sys.argv[1:]``). Run as the program
            (``argv`` None), warnings print as one line ``armik-pin: warning: ...``,
            and SIGTERM / SIGHUP (``kill``, closing the terminal) unwind like
            Ctrl-C: the viewer's server process is stopped and temporary
            files are removed; the exit status is 128 + the signal number.
    """
    import signal
    import warnings

    if argv is None:
        previous = {}
        for name in ("SIGTERM", "SIGHUP"):
            sig = getattr(signal, name, None)
            if sig is not None:
                try:
                    previous[sig] = signal.signal(sig, _on_terminate)
                except ValueError:  # not the main thread
                    pass
        try:
            with warnings.catch_warnings():
                warnings.showwarning = _one_line_warning
                return _main(sys.argv[1:])
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
    return _main(list(argv))


def _main(argv: list[str]) -> int:
    parser = get_argument_parser()
    args = parser.parse_args(_join_negative_values(argv))
    handlers = {name: cmd for name, _, cmd in _COMMANDS}
    try:
        return handlers[args.command](args)
    except ArmikError as exc:
        print(f"armik-pin {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"armik-pin {args.command}: interrupted", file=sys.stderr)
        return 130
    except _Terminated as exc:
        import signal

        print(f"armik-pin {args.command}: stopped by {signal.Signals(exc.signum).name}", file=sys.stderr)
        return 128 + exc.signum
    except BrokenPipeError:
        # The reader of standard output went away (e.g. `| head`): not an error.
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    raise SystemExit(main())
