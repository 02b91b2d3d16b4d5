"""Speed of the viewer, the figures and the demo.

Prints the median wall time of: one ``pinocchio.framesForwardKinematics``
call (the baseline), one ``LiveView.update`` call (must not block: it only
hands the configuration to the drawing thread), building the meshcat scene
of the demo session (reference and estimated arm, measurements, swivel
circle, animation), writing its static HTML, drawing and saving the summary
figure, and one whole ``armik-pin demo`` (target: under a minute); each with
its ratio to the baseline measured in the same run.

Run: ``python benchmarks/bench_viz.py [--repeats 3]``
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

from armik_pin.estimate import estimate
from armik_pin.model.arm import ArmModel
from armik_pin.report import DEMO_DURATION, DEMO_RATE, DEMO_TASK, run_demo
from armik_pin.sim.simulate import simulate_session
from armik_pin.viz import plots
from armik_pin.viz.live import LiveView
from armik_pin.viz.scene import build_scene
from armik_pin.viz.static import static_visualizer, write_static_html
from timing import median_seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()

    arm = ArmModel.default()
    rng = np.random.default_rng(0)
    qs = arm.random_configurations(2000, rng)
    base = median_seconds(lambda i: pin.framesForwardKinematics(arm.model, arm.data, qs[i]), len(qs))

    import meshcat

    from armik_pin.viz.static import StaticWindow

    with LiveView(arm, vis=meshcat.Visualizer(window=StaticWindow()), max_rate=30.0) as view:
        update = median_seconds(lambda i: view.update(qs[i]), len(qs))

    rec = simulate_session(arm, task=DEMO_TASK, duration=DEMO_DURATION, rate=DEMO_RATE, seed=0)
    est = estimate(arm, rec, method="analytic")
    q_ref = rec.reference_array(arm.joint_names)
    scenes = []

    def scene(_):
        vis = static_visualizer()
        build_scene(vis, arm, rec, est)
        scenes.append(vis)

    t_scene = median_seconds(scene, args.repeats)
    with tempfile.TemporaryDirectory() as tmp:
        t_html = median_seconds(lambda i: write_static_html(scenes[0], Path(tmp) / f"v{i}.html"), args.repeats)
        size = (Path(tmp) / "v0.html").stat().st_size
        t_fig = median_seconds(
            lambda i: plots.save_figure(
                plots.session_figure(rec.t, [est], q_ref, arm.joint_names), Path(tmp) / f"f{i}.png"
            ),
            args.repeats,
        )
        import io

        t0 = time.perf_counter()
        run_demo(Path(tmp) / "demo", stream=io.StringIO())
        t_demo = time.perf_counter() - t0

    rows = [
        ("pinocchio.framesForwardKinematics (baseline)", base),
        ("LiveView.update (one call)", update),
        (f"build_scene, {len(rec)} samples ({DEMO_DURATION:g} s at {DEMO_RATE:g} Hz)", t_scene),
        (f"write_static_html ({size / 1e6:.1f} MB)", t_html),
        ("session_figure + save PNG (1 method)", t_fig),
        ("armik-pin demo (every method, all files)", t_demo),
    ]
    print(f"{'operation':<62}{'median':>14}{'ratio to FK':>14}")
    for name, t in rows:
        shown = f"{t * 1e6:.1f} us" if t < 1e-3 else f"{t:.3f} s"
        print(f"{name:<62}{shown:>14}{t / base:>14.3g}")
    print(f"demo under one minute: {'yes' if t_demo < 60.0 else 'NO'} ({t_demo:.1f} s)")


if __name__ == "__main__":
    main()
