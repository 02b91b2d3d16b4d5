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

from .exceptions import ArmikError


def _load_arm(setup: str | None):
    """The arm model of a setup TOML, or the shipped arm without one."""
    from .model import ArmModel

    return ArmModel.from_setup(setup) if setup else ArmModel.default()


# ----------------------------------------------------------------------- urdf
def _add_urdf(sub) -> None:
    p = sub.add_parser("urdf", help="write a human arm URDF scaled to a subject")
    p.add_argument("--height", type=float, default=None, help="body height [m] (Winter 2009 fractions); default 1.75")
    p.add_argument("--side", choices=["right", "left"], default="right")
    p.add_argument("--upper-arm", type=float, default=None, help="shoulder to elbow centre [m] (overrides --height)")
    p.add_argument("--forearm", type=float, default=None, help="elbow to wrist centre [m] (overrides --height)")
    p.add_argument("--hand", type=float, default=None, help="wrist centre to fingertip [m] (overrides --height)")
    p.add_argument("-o", "--output", default="-", help="output file ('-' for standard output)")


def _cmd_urdf(args) -> int:
    from .anthropometry import DEFAULT_HEIGHT, ArmParameters, generate_urdf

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
        Path(args.output).write_text(text)
        print(f"wrote {args.output} ({params.side} arm, upper arm {params.upper_arm:.4f} m, forearm {params.forearm:.4f} m)")
    return 0


# ------------------------------------------------------------------- estimate
def _add_estimate(sub) -> None:
    from .estimate import available_methods

    p = sub.add_parser("estimate", help="estimate joint angles of a recording (CSV or NPZ)")
    p.add_argument("recording", help="recording file (.csv or .npz)")
    p.add_argument("--method", default="analytic", choices=available_methods())
    p.add_argument("--setup", default=None, help="setup TOML (model and accelerometers); default: the shipped arm")
    p.add_argument("--initial", default=None, help="starting configuration q1,...,q7 [rad]")
    p.add_argument("--with-std", action="store_true", help="add std_<joint> columns [rad] (filters only)")
    p.add_argument("-o", "--output", default="-", help="output CSV ('-' for standard output)")


def _parse_initial(text: str | None):
    import numpy as np

    if text is None:
        return None
    try:
        values = [float(x) for x in text.split(",")]
    except ValueError:
        raise ArmikError(f"--initial {text!r}: expected 7 comma-separated angles in radians") from None
    if len(values) != 7 or not all(np.isfinite(values)):
        raise ArmikError(f"--initial {text!r}: expected 7 finite comma-separated angles in radians, got {len(values)}")
    return np.array(values)


def _cmd_estimate(args) -> int:
    from .estimate import estimate
    from .io import read_recording, validate_recording, write_estimate

    arm = _load_arm(args.setup)
    rec = read_recording(args.recording)
    validate_recording(rec, arm)
    est = estimate(arm, rec, method=args.method, initial=_parse_initial(args.initial))
    write_estimate(est, args.output, with_std=args.with_std)
    counts = est.status_counts()
    if args.output != "-":
        print(f"wrote {args.output}: {len(est)} samples, method {est.method}, status {counts}")
    else:
        print(f"# {len(est)} samples, method {est.method}, status {counts}", file=sys.stderr)
    return 0


# ------------------------------------------------------------------- simulate
def _add_simulate(sub) -> None:
    from .motions import TASKS
    from .noise import ACCELEROMETER_NOISE, POSE_NOISE

    p = sub.add_parser("simulate", help="write a simulated recording of a rehabilitation task (CSV or NPZ)")
    p.add_argument("--task", choices=list(TASKS), default="reach_forward")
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
    from .io import write_recording
    from .noise import ACCELEROMETER_NOISE, POSE_NOISE
    from .simulate import simulate_session

    if args.seed < 0:
        raise ArmikError(f"--seed {args.seed}: must be a non-negative integer")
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
    write_recording(rec, args.output)
    if args.output != "-":
        print(
            f"wrote {args.output}: task {args.task}, {len(rec)} samples at {args.rate:g} Hz "
            f"({rec.t[-1]:.2f} s), accelerometer noise {args.noise}, pose noise {args.pose_noise}, seed {args.seed}"
        )
    return 0


_COMMANDS = [
    ("urdf", _add_urdf, _cmd_urdf),
    ("simulate", _add_simulate, _cmd_simulate),
    ("estimate", _add_estimate, _cmd_estimate),
]


def get_argument_parser() -> argparse.ArgumentParser:
    """The argument parser of ``armik-pin`` with every subcommand."""
    parser = argparse.ArgumentParser(
        prog="armik-pin",
        description="Human arm joint angles from hand pose and two upper-arm accelerometers.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for _, add, _ in _COMMANDS:
        add(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    parser = get_argument_parser()
    args = parser.parse_args(argv)
    handlers = {name: cmd for name, _, cmd in _COMMANDS}
    try:
        return handlers[args.command](args)
    except ArmikError as exc:
        print(f"armik-pin {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"armik-pin {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
