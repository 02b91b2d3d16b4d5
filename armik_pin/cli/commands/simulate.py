"""``armik-pin simulate``: write a simulated recording of a rehabilitation task (CSV or NPZ)."""

from __future__ import annotations

import sys

from ...exceptions import ArmikError
from ...io import check_output_file, write_recording
from ...sim.tasks import TASKS
from ...sim.simulate import device_recording, simulate_session
from ..common import add_noise_options, load_arm, load_device, noise_presets, subparser

NAME = "simulate"


def add(sub) -> None:
    """Register the ``simulate`` subcommand and its options."""
    p = subparser(sub, NAME, "write a simulated recording of a rehabilitation task (CSV or NPZ)")
    p.add_argument("--task", choices=list(TASKS), default="reach_forward", help="the simulated task")
    p.add_argument("--duration", type=float, default=None, help="duration [s] (default: the task's nominal length)")
    p.add_argument("--rate", type=float, default=100.0, help="sampling rate [Hz] (default 100)")
    add_noise_options(p, "simulate")
    p.add_argument("--seed", type=int, default=0, help="seed of the motion's variation and of the noise (default 0)")
    p.add_argument("--setup", default=None, help="setup TOML (model and accelerometers); default: the shipped arm")
    p.add_argument("-o", "--output", required=True, help="recording to write (.csv or .npz; '-' for CSV on stdout)")


def run(args) -> int:
    """Simulate and write the recording (with the device's encoders when the setup has a ``[device]``)."""
    if args.seed < 0:
        raise ArmikError(f"--seed {args.seed}: must be a non-negative integer")
    if args.output != "-":
        check_output_file(args.output, "-o")
    arm = load_arm(args.setup)
    rec = simulate_session(arm, task=args.task, duration=args.duration, rate=args.rate, seed=args.seed, **noise_presets(args))
    device_text = ""
    device = load_device(args.setup)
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
