"""``armik-pin urdf``: write a human arm URDF scaled to a subject (Winter 2009 fractions, lengths in metres)."""

from __future__ import annotations

import sys

from ...io import write_text_file
from ...model.anthropometry import DEFAULT_HEIGHT, ArmParameters, generate_urdf
from ..common import subparser

NAME = "urdf"


def add(sub) -> None:
    """Register the ``urdf`` subcommand and its options."""
    p = subparser(sub, NAME, "write a human arm URDF scaled to a subject")
    p.add_argument("--height", type=float, default=None, help="body height [m] (Winter 2009 fractions); default 1.75")
    p.add_argument("--side", choices=["right", "left"], default="right", help="which arm")
    p.add_argument("--upper-arm", type=float, default=None, help="shoulder to elbow centre [m] (overrides --height; default: from --height)")
    p.add_argument("--forearm", type=float, default=None, help="elbow to wrist centre [m] (overrides --height; default: from --height)")
    p.add_argument("--hand", type=float, default=None, help="wrist centre to fingertip [m] (overrides --height; default: from --height)")
    p.add_argument("-o", "--output", default="-", help="output file ('-' for standard output)")


def run(args) -> int:
    """Write the URDF; returns the exit status."""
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
        write_text_file(args.output, text, "-o")
        print(f"wrote {args.output} ({params.side} arm, upper arm {params.upper_arm:.4f} m, forearm {params.forearm:.4f} m)")
    return 0
