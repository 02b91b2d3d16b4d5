"""``armik-pin calibrate``: calibrate a set-up (device base, grasp, shoulder, segment lengths [m],
sensor placements) from a session, and write the calibrated setup TOML."""

from __future__ import annotations

from ...calibrate import CalibrationError, calibrate, write_calibrated_setup
from ...model.setup import load_setup
from ..common import add_noise_options, noise_presets, subparser

NAME = "calibrate"


def add(sub) -> None:
    """Register the ``calibrate`` subcommand and its options."""
    p = subparser(sub, NAME, "calibrate the set-up (device base, grasp, shoulder, lengths, sensors) from a session")
    p.add_argument("recording", help="calibration session (.csv or .npz; hand_* or dev_* columns)")
    p.add_argument("--setup", required=True, help="setup TOML to calibrate")
    p.add_argument("-o", "--output", required=True, help="calibrated setup TOML to write (a scaled URDF beside it when lengths change)")
    p.add_argument(
        "--free", default=None,
        help="comma-separated groups (base, grasp, shoulder, lengths, sensors, sensor_errors) and/or parameter names "
        "(e.g. base_x); default: base, grasp, lengths, sensor_errors (the base heading about the vertical through the "
        "shoulder and the grasp rotation about the wrist centre are kept at their nominal values: no session identifies them)",
    )  # fmt: skip
    add_noise_options(p, "weights")


def run(args) -> int:
    """Calibrate, print the report (also when the calibration fails) and write the setup."""
    setup = load_setup(args.setup)
    try:
        result = calibrate(setup, args.recording, free=args.free, **noise_presets(args))
    except CalibrationError as exc:
        if exc.result is not None:
            print("\n".join(exc.result.report()))
        raise
    print("\n".join(result.report()))
    files = write_calibrated_setup(result, setup, args.output)
    print("wrote " + ", ".join(str(f) for f in files))
    return 0
