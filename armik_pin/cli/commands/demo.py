"""``armik-pin demo``: simulate a session, run every method, write the RMS table, plots and a 3-D viewer."""

from __future__ import annotations

from ...exceptions import ArmikError
from ...report import DEFAULT_DEMO_DIR, run_demo
from ..common import subparser

NAME = "demo"


def add(sub) -> None:
    """Register the ``demo`` subcommand and its options."""
    p = subparser(sub, NAME, "simulate a session, run every method, write RMS table, plots and a 3-D viewer")
    p.add_argument("--out", default=DEFAULT_DEMO_DIR, help=f"output folder (default {DEFAULT_DEMO_DIR}/)")
    p.add_argument("--seed", type=int, default=0, help="seed of the simulated motion and noise (default 0)")


def run(args) -> int:
    """Run the demo and print where its files are and its RMS table."""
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
