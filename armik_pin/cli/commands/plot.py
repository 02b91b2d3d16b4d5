"""``armik-pin plot``: Fig. 3-style angle, error and RMS plots of several methods (PNG, SVG or PDF)."""

from __future__ import annotations

from pathlib import Path

from ...estimate import estimate
from ...exceptions import ArmikError
from ...io import check_output_file
from ...report import Progress
from ...viz import plots
from ..common import check_overlap, load_inputs, parse_methods, subparser

NAME = "plot"


def add(sub) -> None:
    """Register the ``plot`` subcommand and its options."""
    p = subparser(sub, NAME, "Fig. 3-style angle, error and RMS plots of several methods (PNG, SVG, PDF)")
    p.add_argument("recording", help="recording file (.csv or .npz)")
    p.add_argument("--methods", default=None, help="comma-separated methods (default: every available method)")
    p.add_argument("--setup", default=None, help="setup TOML (model and accelerometers); default: the shipped arm")
    p.add_argument("-o", "--output", required=True, help="figure file (.png, .svg or .pdf)")


def run(args) -> int:
    """Estimate with each method and write the figure."""
    if Path(args.output).suffix.lower() not in plots.FORMATS:
        raise ArmikError(f"-o {args.output}: the extension must be one of {list(plots.FORMATS)}")
    check_output_file(args.output, "-o")
    methods = parse_methods(args.methods)
    arm, rec = load_inputs(args.setup, args.recording)
    q_ref = rec.reference_array(arm.joint_names)
    progress = Progress(len(methods) + 1)
    estimates = []
    for m in methods:
        progress.step(f"estimating with {m}")
        estimates.append(estimate(arm, rec, method=m))
        if q_ref is not None:
            check_overlap(rec, q_ref, estimates[-1])
    progress.step("plotting")
    fig = plots.session_figure(rec.t, estimates, q_ref, arm.joint_names)
    plots.save_figure(fig, args.output)
    progress.finish()
    print(f"wrote {args.output}: {len(fig.axes)} panels, methods {', '.join(methods)}" + ("" if q_ref is not None else " (no reference)"))
    return 0
