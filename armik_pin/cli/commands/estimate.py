"""``armik-pin estimate``: joint angles [rad] of a recording, written as CSV, NPZ, OpenSim Storage or TRC markers."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from ...coordinates import load_coordinate_map
from ...estimate import DEFAULT_METHOD, available_methods, estimate
from ...exceptions import ArmikError
from ...io import ESTIMATE_FORMATS, check_output_file, write_estimate, write_estimate_npz, write_isb_csv
from ...io.anatomical import write_estimate_storage, write_estimate_trc
from ...isb import VIRTUAL_MARKERS, isb_angles
from ..common import (
    INITIAL_HELP,
    OPTION_HELP,
    add_anatomy_options,
    add_noise_options,
    load_inputs,
    method_options,
    parse_initial,
    status_text,
    subparser,
)

NAME = "estimate"


def add(sub) -> None:
    """Register the ``estimate`` subcommand and its options."""
    p = subparser(sub, NAME, "estimate joint angles of a recording (CSV or NPZ)")
    p.add_argument("recording", help="recording file (.csv or .npz)")
    p.add_argument("--method", default=DEFAULT_METHOD, choices=available_methods(),
                   help=f"estimation method (default: {DEFAULT_METHOD})")  # fmt: skip
    p.add_argument("--setup", default=None, help="setup TOML (model and accelerometers); default: the shipped arm")
    p.add_argument("--initial", default=None, help=INITIAL_HELP)
    p.add_argument("--option", action="append", default=[], metavar="KEY=VALUE", help=OPTION_HELP)
    p.add_argument("--with-std", action="store_true", help="add std_<joint> columns [rad] (filters only)")
    add_noise_options(p, "estimate")
    p.add_argument(
        "-o", "--output", default="-",
        help="output by extension: .csv ('-' for standard output), .npz (every array of the estimate), "
        ".mot/.sto (OpenSim Storage, degrees), .trc (virtual anatomical markers, m)",
    )  # fmt: skip
    p.add_argument("--angles", choices=["joints", "isb"], default="joints",
                   help="angles written to .csv/.mot/.sto: the model's joints or the ISB angles (Wu 2005); .npz gets both")  # fmt: skip
    p.add_argument("--coordinates", default=None,
                   help="coordinate map TOML (or a shipped name: mobl_arms) naming the OpenSim coordinates of .mot/.sto (default: the joint names)")  # fmt: skip
    add_anatomy_options(p)
    p.add_argument("--trc-axes", choices=["base", "opensim"], default="base",
                   help=".trc marker axes: the model's base frame, or OpenSim's (x anterior, y up, z right)")  # fmt: skip


def run(args) -> int:
    """Estimate and write; the summary goes to standard output (standard error when the estimate does)."""
    options = method_options(args, [args.method])[args.method]
    if args.output != "-":
        check_output_file(args.output, "-o")
    arm, rec = load_inputs(args.setup, args.recording)
    est = estimate(arm, rec, method=args.method, initial=parse_initial(args.initial, arm), **options)
    note = write_output(est, arm, args)
    counts = status_text(est.status_counts())
    if args.output != "-":
        print(f"wrote {args.output}: {len(est)} samples, method {est.method}, status {counts}{note}")
    else:
        print(f"# {len(est)} samples, method {est.method}, status {counts}{note}", file=sys.stderr)
    return 0


def _output_format(args) -> str:
    """The extension of ``-o`` (``.csv`` for standard output), checked against the options that depend on it."""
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
    return suffix


def write_output(est, arm, args) -> str:
    """Write ``est`` to ``args.output`` in the format of its extension; returns a note for the summary."""
    writer = {".csv": _write_csv, ".npz": _write_npz, ".trc": _write_trc}.get(_output_format(args), _write_storage)
    return writer(est, arm, args)


def _write_csv(est, arm, args) -> str:
    if args.angles == "isb":
        isb = isb_angles(arm, est.q, thorax=args.thorax, side=args.side)
        write_isb_csv(est, isb, args.output)
        return f", ISB angles (gimbal lock on {int(isb.gimbal_lock.sum())} samples)"
    write_estimate(est, args.output, with_std=args.with_std)
    return ""


def _write_npz(est, arm, args) -> str:
    note = ""
    try:
        isb = isb_angles(arm, est.q, thorax=args.thorax, side=args.side)
        est.extra["isb_angles"] = isb.angles
        est.extra["isb_gimbal_lock"] = isb.gimbal_lock
    except ArmikError as exc:  # e.g. the side of the arm cannot be told: the rest is still written
        note = f"; no ISB angles ({exc})"
    write_estimate_npz(est, args.output)
    arrays = ["t", "q", "status", "std"] if est.std is not None else ["t", "q", "status"]
    return note + f", arrays {arrays} + extra {sorted(est.extra)}"


def _write_trc(est, arm, args) -> str:
    write_estimate_trc(est, args.output, arm, axes=args.trc_axes, thorax=args.thorax, side=args.side)
    return f", markers {list(VIRTUAL_MARKERS)} ({args.trc_axes} axes, m)"


def _write_storage(est, arm, args) -> str:
    cmap = load_coordinate_map(args.coordinates) if args.coordinates is not None else None
    if cmap is not None and cmap.angles == "joints":
        cmap.check_sources(arm.joint_names)
    write_estimate_storage(est, args.output, arm, angles=args.angles, coordinate_map=cmap, thorax=args.thorax, side=args.side)
    missing = int(np.sum(~np.all(np.isfinite(est.q), axis=1)))
    note = f", OpenSim Storage in degrees, columns {cmap.names if cmap else args.angles}"
    return note + (f"; {missing} samples without an estimate written as nan" if missing else "")
