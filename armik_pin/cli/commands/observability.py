"""``armik-pin observability``: will a set-up work? The Cramér–Rao bound [deg] over the workspace, along
a task and over sensor placements, as three figures and a printed summary (distances in cm)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ...exceptions import ArmikError
from ...observability import PLACEMENT_FRACTIONS, PLACEMENT_OFFSETS, placement_map, task_bounds, workspace_map
from ...sim.tasks import TASKS
from ...solvers.filters.noise_model import SensorNoise
from ...viz import plots
from ..common import add_anatomy_options, add_noise_options, float_list, load_arm, noise_presets, subparser

NAME = "observability"
deg = math.degrees


def add(sub) -> None:
    """Register the ``observability`` subcommand and its options."""
    p = subparser(
        sub, NAME, "will a set-up work? Cramer-Rao bound over the workspace, a task and sensor placements (figures)"
    )
    p.add_argument("--setup", default=None, help="setup TOML (model and accelerometers); default: the shipped arm")
    p.add_argument("--task", choices=list(TASKS), default="reach_forward", help="task of the trajectory and placement maps")
    add_noise_options(p, "bounds")
    add_anatomy_options(p)
    p.add_argument("--samples", type=int, default=20000, help="random configurations of the workspace map (default 20000)")
    p.add_argument("--fractions", default=None,
                   help="sensor distances of the placement map, fractions of the upper arm (default 0.1,0.2,...,0.9)")  # fmt: skip
    p.add_argument("--offsets", default=None, help="off-axis mounts of the placement map [cm] (default 0,2,4)")
    p.add_argument("--seed", type=int, default=0, help="seed of the configurations and of the task (default 0)")
    p.add_argument("-o", "--output", required=True, help="report folder (created)")


def run(args) -> int:
    """Compute the three maps, write their figures and print the summary and the recommended placement."""
    # matplotlib: only this command needs it
    from ...viz.observability import placement_figure, task_figure, workspace_figure

    if args.seed < 0:
        raise ArmikError(f"--seed {args.seed}: must be a non-negative integer")
    if args.samples < 100:
        raise ArmikError(f"--samples {args.samples}: at least 100 configurations")
    arm = load_arm(args.setup)
    presets = noise_presets(args)
    noise = SensorNoise.from_models(presets["accel_noise"], presets["pose_noise"])
    out = Path(args.output)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ArmikError(f"-o {args.output}: cannot create the folder ({exc})") from None
    print(f"noise per axis: accelerometers {noise.accel_std:.4g} m/s^2, hand position {noise.position_std * 1e3:.3g} mm, "
          f"orientation {deg(noise.orientation_std):.3g} deg ({args.noise} / {args.pose_noise})")  # fmt: skip
    ws = workspace_map(arm, noise, n=args.samples, seed=args.seed, thorax=args.thorax)
    plots.save_figure(workspace_figure(ws), out / "workspace.png")
    for info in ("paper", "full"):
        vals = np.concatenate([ws.median_std[info][p].ravel() for p in ws.planes])
        vals = vals[np.isfinite(vals)]
        if vals.size:
            print(f"workspace, {info}: swivel bound median {deg(np.median(vals)):.3f} deg over the bins, "
                  f"90th percentile {deg(np.percentile(vals, 90)):.3f} deg")  # fmt: skip
    tb = task_bounds(arm, noise, args.task, seed=args.seed)
    plots.save_figure(task_figure(tb, arm.joint_names), out / "task.png")
    for info in ("paper", "full"):
        med = np.degrees(np.median(tb.bound[info], axis=0))
        print(f"task {args.task}, {info}: median bound per joint [deg] " + " ".join(f"{x:.3f}" for x in med))
    fractions = float_list(args.fractions, "--fractions") if args.fractions else PLACEMENT_FRACTIONS
    offsets = [x / 100.0 for x in float_list(args.offsets, "--offsets")] if args.offsets else PLACEMENT_OFFSETS
    pm = placement_map(arm, noise, args.task, seed=args.seed, fractions=fractions, offsets=offsets,
                       thorax=args.thorax, side=args.side)  # fmt: skip
    plots.save_figure(placement_figure(pm), out / "placement.png")
    _print_placement(arm, pm)
    print(f"wrote {out / 'workspace.png'}, {out / 'task.png'}, {out / 'placement.png'}")
    return 0


def _print_placement(arm, pm) -> None:
    """The recommended sensor placement of each information set, against the current one."""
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
