"""``armik-pin import-c3d``: optical motion capture (C3D or TRC markers) → a recording with reference
angles [rad] and synthesised accelerometers [m/s²], and optionally the subject's URDF and setup TOML."""

from __future__ import annotations

import sys
from pathlib import Path

from ...exceptions import ArmikError
from ...io import check_output_file, write_recording, write_text_file
from ...mocap.importer import CUTOFF_HZ, import_c3d, setup_text
from ...mocap.trc import parse_frames
from ...model.noise import ACCELEROMETER_NOISE
from ..common import add_noise_options, subparser

NAME = "import-c3d"


def add(sub) -> None:
    """Register the ``import-c3d`` subcommand and its options."""
    p = subparser(
        sub, NAME, "optical motion capture (C3D) -> recording with reference angles and synthesised accelerometers"
    )
    p.add_argument("c3d", help="marker file: C3D (units from POINT:UNITS) or OpenSim TRC (.trc)")
    p.add_argument(
        "--markers", required=True,
        help="marker map TOML, or the name of a shipped map (pyomeca_right_arm, bioptim_exo_right_arm, "
        "plugin_gait_upper_limb, chair_hand_cluster)",
    )  # fmt: skip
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
    add_noise_options(p, "synthesis")
    p.add_argument("--seed", type=int, default=0, help="seed of the accelerometer noise (default 0)")
    p.add_argument("--cutoff", type=float, default=None, help="low-pass cut-off of the synthesis [Hz] (default 6)")
    p.add_argument("--report", default=None, help="also write the import report (text) to this file (default: printed only)")


def run(args) -> int:
    """Import the trial and write the recording, the URDF, the setup and the report asked for."""
    if args.fill_gaps < 0:
        raise ArmikError(f"--fill-gaps {args.fill_gaps}: must be a non-negative number of samples")
    urdf_out = args.urdf_out
    if args.setup_out and not urdf_out:
        urdf_out = str(Path(args.setup_out).with_suffix(".urdf"))
    for flag, out in (("-o", args.output), ("--urdf-out", urdf_out), ("--setup-out", args.setup_out), ("--report", args.report)):
        if out and out != "-":
            check_output_file(out, flag)
    result = import_c3d(
        args.c3d,
        args.markers,
        fill_gap=args.fill_gaps,
        moving_shoulder=args.moving_shoulder,
        noise=None if args.noise == "none" else ACCELEROMETER_NOISE[args.noise],  # "none": no noise drawn at all
        seed=args.seed,
        cutoff=CUTOFF_HZ if args.cutoff is None else args.cutoff,
        static=args.static,
        frames=None if args.frames is None else parse_frames(args.frames),
        side=args.side,
    )
    write_recording(result.recording, args.output)
    if urdf_out:
        write_text_file(urdf_out, result.urdf_xml, "--urdf-out")
    if args.setup_out:
        write_text_file(args.setup_out, setup_text(result, _relative_to(Path(urdf_out), Path(args.setup_out))), "--setup-out")
    out = sys.stderr if args.output == "-" else sys.stdout
    lines = list(result.report)
    lines.append(f"wrote {args.output}" + (f", {urdf_out}" if urdf_out else "") + (f", {args.setup_out}" if args.setup_out else ""))
    print("\n".join(lines), file=out)
    if args.report:
        write_text_file(args.report, "\n".join(result.report) + "\n", "--report")
    return 0


def _relative_to(urdf: Path, setup: Path) -> str:
    """The URDF's path as the setup TOML names it: relative to the setup's folder where it can be."""
    urdf_path = urdf.resolve()
    try:
        return urdf_path.relative_to(setup.resolve().parent).as_posix()
    except ValueError:
        return urdf_path.as_posix()
