"""What :func:`armik_pin.mocap.importer.import_c3d` reports: the lines of the import report and its warnings.

Each check that warns (:class:`~armik_pin.exceptions.MocapWarning`) also
adds a ``warning: ...`` line to the report: a segment length that varies
more than :data:`SEGMENT_SD_WARNING`, a trunk tilted more than
:data:`TRUNK_TILT_WARNING_DEG` (thorax markers that are not on a thorax), a
shoulder that moves more than :data:`SHOULDER_MOTION_WARNING` RMS relative
to the thorax, and joint limits widened to the observed motion.
"""

from __future__ import annotations

import warnings

import numpy as np

from ..exceptions import MocapWarning
from ..model.noise import ACCELEROMETER_NOISE
from .joint_ranges import LIMIT_MARGIN_DEG
from .landmarks import Landmarks, describe_gaps
from .markers import MarkerMap
from .synthesis import FILTER_ORDER

#: A median trunk tilt above this [deg] warns that the ISB thorax markers
#: may not be on a thorax (e.g. chair markers named IJ/PX/C7/T8).
TRUNK_TILT_WARNING_DEG = 45.0
#: A segment length whose sd over the trial exceeds this warns [m]
#: (skin-marker spread: rigid segments keep their length within millimetres).
SEGMENT_SD_WARNING = 0.01
#: A shoulder that moves more than this RMS relative to the thorax warns [m].
SHOULDER_MOTION_WARNING = 0.02


def report_warning(report: list[str], message: str, stacklevel: int, **fields) -> None:
    """Add ``message`` (``"<file>: <text>"``) to the report as ``warning: <text>`` and warn it as a MocapWarning.

    Args:
        report: The report lines (appended to).
        message: The warning text, starting with the file name and ``": "``.
        stacklevel: As for :func:`warnings.warn`, counted from the caller of this function.
        **fields: ``topic``, ``name``, ``value`` of the :class:`~armik_pin.exceptions.MocapWarning`.
    """
    report.append("warning: " + message.split(": ", 1)[1])
    warnings.warn(MocapWarning(message, **fields), stacklevel=stacklevel + 1)


def noise_name(noise) -> str:
    """The name of an accelerometer noise model for the report (a preset's name, ``"none"`` or custom)."""
    if noise is None:
        return "none"
    return next((k for k, v in ACCELEROMETER_NOISE.items() if v == noise), "custom AccelerometerNoise")


def report_segments(report: list[str], mmap: MarkerMap, scaling, arm, src, stacklevel: int) -> None:
    """Segment lengths and their spread (a spread above :data:`SEGMENT_SD_WARNING` warns), the hand length."""
    segs = [("upper arm", "shoulder centre - elbow centre", scaling.upper_arm),
            ("forearm", "elbow centre - wrist centre", scaling.forearm),
            ("hand", f"wrist centre - {mmap.hand_marker}" if mmap.hand_marker else
             "wrist centre - metacarpal midpoint" + (" carried by the cluster" if mmap.hand_cluster else ""),
             scaling.metacarpals)]  # fmt: skip
    for seg, what, spread in segs:
        report.append(f"{seg} ({what}): {spread}")
        if spread is not None and spread.std > SEGMENT_SD_WARNING:
            msg = (f"{src}: the {seg} length ({what}) varies with sd {spread.std * 100:.2f} cm over the trial (more "
                   f"than {SEGMENT_SD_WARNING * 100:g} cm): skin-marker spread or a misplaced marker; the reference "
                   f"angles of this segment are less certain")  # fmt: skip
            report_warning(report, msg, stacklevel + 1, topic="segment", name=seg, value=spread.std)
    report.append(
        f"hand length {scaling.hand * 100:.2f} cm ({scaling.hand_source}); model hand frame "
        f"{(np.round(-arm.wrist_in_hand * 100, 2) + 0.0).tolist()} cm from the wrist centre, in hand axes"
    )


def report_limits(report: list[str], choice, changes: dict, src, stacklevel: int) -> None:
    """The reference decompositions chosen with continuity, and the joint limits widened (warned)."""
    for key, k in choice.switched.items():
        flips = choice.input_flips.get(key, 0)
        if k or flips:
            report.append(
                f"reference decomposition of {key}: chosen with continuity ({k} samples take the other "
                f"decomposition than the closed form's limit-based pick, which switched {flips} times)"
            )
    for name, ch in changes.items():
        if ch.new == ch.old and not ch.capped:
            continue
        text = (f"joint limits of {name} widened from {ch.old[0]:g}..{ch.old[1]:g} deg to {ch.new[0]:g}..{ch.new[1]:g} "
                f"deg (observed reference range + {LIMIT_MARGIN_DEG:g} deg: {ch.wanted[0]:g}..{ch.wanted[1]:g} deg)")
        if ch.capped:
            text += f"; {ch.capped}: {ch.outside} reference samples stay outside the limits"
        report.append(text)
        warnings.warn(MocapWarning(f"{src}: {text}", topic="limits", name=name,
                                   value=(ch.old[0] - ch.new[0]) + (ch.new[1] - ch.old[1])),
                      stacklevel=stacklevel + 1)  # fmt: skip


def report_trunk(report: list[str], lm: Landmarks, mmap: MarkerMap, shoulder_fixed, scaling, src,
                 stacklevel: int) -> None:  # fmt: skip
    """The shoulder centre and width, the trunk tilt (above :data:`TRUNK_TILT_WARNING_DEG` it warns)."""
    frame_name = "thorax frame" if mmap.thorax_frame == "isb" else "base frame (before the mid-sagittal shift)"
    report.append(
        f"shoulder centre in the {frame_name} {np.round(shoulder_fixed * 100, 2).tolist()} cm; "
        f"shoulder width {scaling.shoulder_width * 100:.2f} cm"
    )
    tilt = np.degrees(lm.trunk_tilt[np.isfinite(lm.trunk_tilt)])
    if tilt.size:
        report.append(f"trunk tilt from the vertical: median {np.median(tilt):.1f} deg, max {tilt.max():.1f} deg")
        if np.median(tilt) > TRUNK_TILT_WARNING_DEG:
            msg = (f"{src}: the ISB thorax markers give a trunk tilted {np.median(tilt):.1f} deg from the vertical "
                   f"(median): are they on the thorax? Markers on a chair, table or robot base belong in "
                   f"[thorax] frame = \"markers\", markers = [...]")  # fmt: skip
            report_warning(report, msg, stacklevel + 1, topic="thorax", name="trunk tilt", value=float(np.median(tilt)))


def report_shoulder_motion(report: list[str], mmap: MarkerMap, acromion, moving_source, disp_t, moving_shoulder: bool,
                           src, stacklevel: int) -> tuple[float, float] | None:  # fmt: skip
    """The shoulder displacement relative to the thorax (above :data:`SHOULDER_MOTION_WARNING` RMS it warns).

    From the acromion marker, else from the per-frame shoulder centre.

    Returns:
        (RMS, max) displacement [m], or ``None`` when unknown.
    """
    disp_src, disp = None, None
    if acromion is not None:
        disp_src, disp = f"acromion marker {mmap.shoulder_marker}", acromion - np.nanmedian(acromion, axis=0)
    elif moving_source is not None:
        disp_src, disp = moving_source, disp_t
    if disp is None:
        report.append("shoulder displacement: unknown (no acromion marker: [shoulder] marker = ...)")
        return None
    d = np.linalg.norm(disp, axis=1)
    d = d[np.isfinite(d)]
    if not d.size:
        return None
    rms = float(np.sqrt(np.mean(d**2)))
    rel = "the thorax" if mmap.thorax_frame == "isb" else "the base frame"
    report.append(
        f"shoulder displacement relative to {rel} ({disp_src}): RMS {rms * 100:.2f} cm, max {d.max() * 100:.2f} cm "
        f"({'added' if moving_shoulder else 'not added: fixed shoulder'})"
    )
    if rms > SHOULDER_MOTION_WARNING:
        msg = (f"{src}: the shoulder moves relative to {rel} by {rms * 100:.2f} cm RMS (max {d.max() * 100:.2f} "
               f"cm, from the {disp_src}), more than {SHOULDER_MOTION_WARNING * 100:g} cm: the estimators "
               f"assume a fixed shoulder (try --moving-shoulder to test against it)")  # fmt: skip
        report_warning(report, msg, stacklevel + 1, topic="shoulder", name="shoulder", value=rms)
    return rms, float(d.max())


def report_samples(report: list[str], lm: Landmarks, accelerometers: str, rate: float, fill_gap: int, status,
                   counts: dict) -> None:  # fmt: skip
    """Assumptions, the accelerometer synthesis, filled and kept gaps, reference statuses and the sample counts.

    Args:
        report: The report lines (appended to).
        lm: The landmarks (assumptions, gaps).
        accelerometers: The synthesis line (:func:`accelerometer_line`).
        rate: Sampling rate [Hz].
        fill_gap: Longest gap filled [samples].
        status: Reference status per sample.
        counts: ``samples``, ``missing`` (recording), ``no_reference``, ``no_accelerometer``.
    """
    for text in lm.assumptions:
        report.append(f"assumption: {text}")
    report.append(accelerometers)
    if lm.filled_runs:
        report.append(f"filled by spline (gaps <= {fill_gap} samples), {int(lm.filled.sum())} samples:")
        report.extend("  " + line for line in describe_gaps(lm.filled_runs, rate))
    if lm.gaps:
        report.append("gaps kept as NaN:")
        report.extend("  " + line for line in describe_gaps(lm.gaps, rate))
    names, n_status = np.unique(status, return_counts=True)
    report.append(
        "reference (closed form with the elbow known): "
        + ", ".join(f"{k} {int(c)}" for k, c in zip(names.tolist(), n_status.tolist()))
        + (" (reach_clamped: the wrist is beyond the fixed-shoulder model's reach)" if "reach_clamped" in names else "")
    )
    report.append(
        f"samples: {counts['samples']}, missing {counts['missing']}, no reference {counts['no_reference']}, "
        f"no accelerometer reading {counts['no_accelerometer']}"
    )


def accelerometer_line(cutoff: float, noise, seed) -> str:
    """The report line of the accelerometer synthesis (filter, noise model, seed)."""
    return (
        f"accelerometers: Butterworth order {FILTER_ORDER} low-pass at {cutoff:g} Hz, forward-backward; "
        f"noise {noise_name(noise)}"
        + (f" (seed {seed})" if noise is not None else "")
    )
