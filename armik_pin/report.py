"""The demo report: simulate a session, run every estimation method, compare.

:func:`run_demo` writes into one folder (default ``armik-pin-demo/``):

- ``recording.csv``: the simulated session (hand pose, both accelerometers,
  true angles as ``ref_`` columns), in the format of :mod:`armik_pin.io`;
- ``estimate_<method>.csv``: the estimate of every available method;
- ``rms.md``: per-joint RMS error [deg], mean, elbow position RMS [cm] and
  run time of each method, as a Markdown table;
- ``angles.png`` (the paper's Fig. 3), ``errors.png``, ``rms.png`` and
  ``summary.png`` (all three in one figure);
- ``viewer.html``: the meshcat scene (reference arm, the most accurate
  estimate, measured hand frame and accelerometers, swivel circle), a single
  file that opens in a browser without a server.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .constants import STANDARD_GRAVITY
from .estimate import DEFAULT_METHOD, available_methods, estimate
from .exceptions import InputError, MethodNotFound
from .io import make_output_folder, write_estimate, write_recording
from .io.recording import Recording
from .metrics import ErrorReport, error_report
from .model.arm import ArmModel
from .model.noise import ADXL202, ROBOT_ENCODERS
from .sim.simulate import simulate_session
from .solvers.filters.noise_model import SensorNoise
from .viz import plots
from .viz.scene import build_scene
from .viz.static import static_visualizer, write_static_html

#: Folder written when none is given.
DEFAULT_DEMO_DIR = "armik-pin-demo"
#: The demo session: a hand-to-mouth task (large elbow flexion and swivel
#: motion, fast enough for the dynamic accelerations to matter), 100 Hz,
#: the paper's ADXL202 accelerometers and a robot's encoders as hand-pose
#: source, seed 0.
DEMO_TASK = "hand_to_mouth"
#: Duration of the demo session [s].
DEMO_DURATION = 12.0
#: Sampling rate of the demo session [Hz].
DEMO_RATE = 100.0


@dataclass
class DemoResult:
    """What :func:`run_demo` produced.

    Attributes:
        out_dir: The folder.
        files: Concept → path of every file written.
        reports: Method → error report against the true angles.
        timing: Method → estimation wall time [s], plus ``"total"``.
        table: The Markdown RMS table.
        viewer_method: The method shown in the viewer (the default method, else the lowest mean RMS).
    """

    out_dir: Path
    files: dict[str, Path]
    reports: dict[str, ErrorReport]
    timing: dict[str, float]
    table: str
    viewer_method: str
    statuses: dict[str, dict[str, int]] = field(default_factory=dict)


class Progress:
    """A plain-text progress bar on a stream (stderr by default)."""

    def __init__(self, total: int, stream=None, width: int = 24) -> None:
        self.total = max(int(total), 1)
        self.done = 0
        self.stream = sys.stderr if stream is None else stream
        self.width = width
        self._t0 = time.perf_counter()

    def step(self, label: str) -> None:
        """Announce the step about to run."""
        filled = int(round(self.width * self.done / self.total))
        bar = "#" * filled + "-" * (self.width - filled)
        elapsed = time.perf_counter() - self._t0
        print(f"[{bar}] {self.done}/{self.total} {elapsed:5.1f} s  {label}", file=self.stream, flush=True)
        self.done += 1

    def finish(self) -> None:
        """Print the full bar."""
        elapsed = time.perf_counter() - self._t0
        print(f"[{'#' * self.width}] {self.total}/{self.total} {elapsed:5.1f} s  done", file=self.stream, flush=True)


def calibration_note(noise) -> str:
    """Why the errors of a simulated session have a constant part (Markdown paragraph).

    The accelerometer model draws per-run calibration errors (bias, scale,
    misalignment, placement) that no estimator knows: they shift the measured
    elbow height by an amount constant over a run, hence a constant offset of
    the swivel angle and of the joints it moves (shoulder abduction and
    rotation, pronation, wrist), which filtering cannot remove.
    """
    parts = [
        f"bias {noise.bias_std * 1000:.0f} mm/s² ({noise.bias_std / STANDARD_GRAVITY * 1000:.0f} mg)",
        f"scale {noise.scale_error_std * 100:.1f} %",
        f"misalignment {np.degrees(noise.misalignment_std):.1f} deg",
        f"placement {noise.placement_std * 1000:.0f} mm",
    ]
    total = SensorNoise.from_models(noise).accel_std
    return (
        "Constant offsets: the simulated accelerometers carry per-run calibration errors the estimators do not "
        f"know (standard deviations per axis: {', '.join(parts)}; with the white noise "
        f"{noise.white_std:.3f} m/s², {total:.3f} m/s² per axis in all). They shift the measured elbow height by "
        "an amount that is constant over the run, hence a constant offset of the swivel angle and of the joints it "
        "moves (shoulder abduction and rotation, forearm pronation, the wrist) that no filter removes; elbow "
        "flexion, fixed by the hand pose, stays exact. Simulated with `--noise adxl202-white` (white noise only) "
        "the offset disappears.\n"
    )


def rms_table(reports: dict[str, ErrorReport], timing: dict[str, float] | None = None) -> str:
    """Markdown table: one row per method, per-joint RMS [deg], mean [deg], elbow [cm], time [s]."""
    if not reports:
        raise InputError("no error report to tabulate")
    names = list(next(iter(reports.values())).joint_names)
    header = ["method"] + [f"{n} [deg]" for n in names] + ["mean [deg]", "elbow [cm]"]
    if timing is not None:
        header.append("time [s]")
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(["---"] + ["---:"] * (len(header) - 1)) + "|"]
    for method, rep in reports.items():
        cells = [method] + [f"{x:.2f}" for x in rep.rms_deg] + [f"{rep.mean_rms_deg:.2f}", f"{rep.elbow_rms_cm:.2f}"]
        if timing is not None:
            cells.append(f"{timing.get(method, float('nan')):.2f}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def run_demo(
    out_dir: str | Path = DEFAULT_DEMO_DIR,
    task: str = DEMO_TASK,
    duration: float = DEMO_DURATION,
    rate: float = DEMO_RATE,
    seed: int = 0,
    methods: list[str] | None = None,
    stream=None,
) -> DemoResult:
    """Simulate a session, estimate it with every method and write the report.

    Args:
        out_dir: Folder to write (created if needed).
        task: Simulated task (:data:`armik_pin.sim.tasks.TASKS`).
        duration: Session length [s].
        rate: Sampling rate [Hz].
        seed: Seed of the motion and the noise.
        methods: Methods to compare; ``None`` for every available one.
        stream: Where the progress bar goes (stderr by default).

    Returns:
        What was written, with the error reports.

    Raises:
        MethodNotFound: A named method does not exist.
        InputError: No method is available.
    """
    all_methods = available_methods()
    methods = all_methods if methods is None else list(methods)
    for m in methods:
        if m not in all_methods:
            raise MethodNotFound(m, all_methods)
    if not methods:
        raise InputError("no estimation method is available")
    out = make_output_folder(out_dir, "--out folder")
    progress = Progress(len(methods) + 3, stream)
    t_start = time.perf_counter()
    files: dict[str, Path] = {}

    progress.step(f"simulating {task} ({duration:g} s at {rate:g} Hz, ADXL202 accelerometers, encoder hand pose)")
    arm = ArmModel.default()
    rec = simulate_session(
        arm, task=task, duration=duration, rate=rate, accel_noise=ADXL202, pose_noise=ROBOT_ENCODERS, seed=seed
    )
    files["recording"] = out / "recording.csv"
    write_recording(rec, files["recording"])
    q_ref = rec.reference_array(arm.joint_names)
    estimates, reports, timing, statuses = _estimate_all(arm, rec, q_ref, methods, out, files, progress)

    table = rms_table(reports, timing)
    files["table"] = out / "rms.md"
    files["table"].write_text(
        f"# armik-pin demo: RMS errors against the true angles\n\n"
        f"Task `{task}`, {duration:g} s at {rate:g} Hz ({len(rec)} samples), seed {seed}; shipped right arm; "
        f"ADXL202 accelerometer noise, robot-encoder hand-pose noise.\n\n" + table + "\n" + calibration_note(ADXL202)
    )
    progress.step("plotting")
    _write_figures(rec.t, estimates, q_ref, arm.joint_names, reports, out, files)

    # the default method when it ran (what a newcomer's own data will get), else the most accurate
    viewer_method = DEFAULT_METHOD if DEFAULT_METHOD in reports else min(reports, key=lambda m: reports[m].mean_rms_deg)
    progress.step(f"writing the 3-D viewer (reference and {viewer_method})")
    vis = static_visualizer()
    build_scene(vis, arm, rec, estimates[methods.index(viewer_method)])  # the legend is in the page's overlay
    files["viewer"] = write_static_html(vis, out / "viewer.html", title=f"armik-pin demo: {task}, {viewer_method}")
    timing["total"] = time.perf_counter() - t_start
    progress.finish()
    return DemoResult(out, files, reports, timing, table, viewer_method, statuses)


def _estimate_all(arm: ArmModel, rec: Recording, q_ref: np.ndarray, methods: list[str], out: Path,
                  files: dict[str, Path], progress: Progress):  # fmt: skip
    """Estimate with each method, write each estimate, and compare it with the true angles ``q_ref`` [rad] (N, 7).

    Returns:
        (estimates, method → error report, method → wall time [s], method → status counts).
    """
    estimates, reports, timing, statuses = [], {}, {}, {}
    for m in methods:
        progress.step(f"estimating with {m}")
        t0 = time.perf_counter()
        est = estimate(arm, rec, method=m)
        timing[m] = time.perf_counter() - t0
        estimates.append(est)
        reports[m] = error_report(est.q, q_ref, arm)
        statuses[m] = est.status_counts()
        files[f"estimate_{m}"] = out / f"estimate_{m}.csv"
        write_estimate(est, files[f"estimate_{m}"], with_std=est.std is not None)
    return estimates, reports, timing, statuses


def _write_figures(t: np.ndarray, estimates: list, q_ref: np.ndarray, joint_names, reports: dict[str, ErrorReport],
                   out: Path, files: dict[str, Path]) -> None:  # fmt: skip
    """The angles, errors, RMS and summary figures (PNG) of the demo, added to ``files``."""
    figures = {
        "angles": plots.angles_figure(t, estimates, q_ref, joint_names),
        "errors": plots.errors_figure(t, estimates, q_ref, joint_names),
        "rms": plots.rms_figure(reports, joint_names),
        "summary": plots.session_figure(t, estimates, q_ref, joint_names, reports),
    }
    for name, fig in figures.items():
        files[name] = plots.save_figure(fig, out / f"{name}.png")
