"""Figures of estimated joint angles (matplotlib, no display needed).

- :func:`draw_angles`: the paper's Fig. 3 — for each joint, the unfiltered
  closed-form estimate (dotted), the filtered estimates (thick) and the
  reference (thin) over time [deg].
- :func:`draw_errors`: per-joint estimation error over time [deg].
- :func:`draw_rms`: bar chart of the RMS error per joint and method [deg].
- :func:`session_figure`: the three together (what ``armik-pin plot`` writes).

Figures are :class:`matplotlib.figure.Figure` objects built without pyplot
(so nothing opens a window and no global state is touched); save them with
:func:`save_figure` (PNG, SVG or PDF by extension).

Legends sit outside the data: one figure legend above the panels (angles,
errors) or beside the bars (RMS). A method whose angles equal another's
sample for sample is drawn over it and hides it; its label says so (e.g.
``refined (identical to analytic, hides it)``, see :func:`method_labels`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import numpy.typing as npt

from ..result import Estimate
from ..exceptions import InputError, OutputError
from ..io import check_output_file
from ..metrics import ErrorReport, angle_error, error_report

#: Name of the unfiltered (closed-form) method, drawn dotted.
UNFILTERED = "analytic"
#: File types :func:`save_figure` writes.
FORMATS = (".png", ".svg", ".pdf")
#: Resolution of saved raster figures [dots per inch].
DPI = 110
#: Width of one panel column [in] and height of one panel row [in].
_COL_W, _ROW_H = 6.0, 1.55


def _style(method: str) -> dict:
    if method == UNFILTERED:
        return {"linestyle": ":", "linewidth": 1.2}
    return {"linestyle": "-", "linewidth": 2.2}


def _colors(methods: Sequence[str]) -> dict[str, str]:
    return {m: f"C{i}" for i, m in enumerate(methods)}


def method_labels(estimates: Sequence[Estimate]) -> dict[str, str]:
    """Legend label of each method: its name, and ``(identical to <other>, hides it)``
    when its angles equal an earlier method's (drawn before, so under it) at
    every sample (NaN where it is NaN)."""
    labels = {}
    for k, est in enumerate(estimates):
        label = est.method
        for other in estimates[:k]:
            if np.array_equal(np.asarray(est.q), np.asarray(other.q), equal_nan=True):
                label = f"{est.method} (identical to {other.method}, hides it)"
                break
        labels[est.method] = label
    return labels


def _figure_legend(fig, axes, ncol: int) -> None:
    """One legend for the figure, above its panels (never over the data)."""
    handles, labels = axes[0].get_legend_handles_labels()
    if fig.legends:
        return  # the session figure: the angle panels' legend serves both columns
    fig.legend(handles, labels, loc="outside upper center", ncol=ncol, fontsize=7, frameon=False)


def _check_estimates(estimates: Sequence[Estimate], t: np.ndarray) -> None:
    if not estimates:
        raise InputError("no estimate to plot")
    for est in estimates:
        if len(est) != t.shape[0]:
            raise InputError(f"estimate {est.method!r} has {len(est)} samples, the recording {t.shape[0]}")


def draw_angles(
    axes: Sequence,
    t: npt.ArrayLike,
    estimates: Sequence[Estimate],
    q_ref: npt.ArrayLike | None,
    joint_names: Sequence[str],
) -> None:
    """Fig. 3: one panel per joint, angles [deg] over time [s].

    Args:
        axes: Seven matplotlib axes, one per joint.
        t: Sample times [s], shape (N,).
        estimates: Estimates of the same samples ([rad]).
        q_ref: Reference angles [rad], shape (N, 7), or ``None``.
        joint_names: The joint names (panel titles).
    """
    t = np.asarray(t, dtype=float)
    _check_estimates(estimates, t)
    colors = _colors([e.method for e in estimates])
    labels = method_labels(estimates)
    for j, ax in enumerate(axes):
        if q_ref is not None:
            ax.plot(t, np.degrees(np.asarray(q_ref)[:, j]), color="k", linewidth=0.8, label="reference", zorder=3)
        for est in estimates:
            ax.plot(t, np.degrees(est.q[:, j]), color=colors[est.method], label=labels[est.method], **_style(est.method))
        ax.set_ylabel(f"{joint_names[j]}\n[deg]", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    _figure_legend(axes[0].figure, axes, min(4, len(estimates) + 1))
    axes[0].set_title("joint angles (reference thin, unfiltered dotted, filtered thick)", fontsize=9)


def draw_errors(
    axes: Sequence,
    t: npt.ArrayLike,
    estimates: Sequence[Estimate],
    q_ref: npt.ArrayLike,
    joint_names: Sequence[str],
) -> None:
    """Per-joint error (estimate minus reference, wrapped) [deg] over time [s].

    Args:
        axes: Seven matplotlib axes, one per joint.
        t: Sample times [s], shape (N,).
        estimates: Estimates of the same samples ([rad]).
        q_ref: Reference angles [rad], shape (N, 7).
        joint_names: The joint names.
    """
    t = np.asarray(t, dtype=float)
    _check_estimates(estimates, t)
    colors = _colors([e.method for e in estimates])
    labels = method_labels(estimates)
    for j, ax in enumerate(axes):
        ax.axhline(0.0, color="k", linewidth=0.6)
        for est in estimates:
            err = np.degrees(angle_error(est.q[:, j], np.asarray(q_ref)[:, j]))
            style = _style(est.method)
            style["linewidth"] = min(style["linewidth"], 1.4)
            ax.plot(t, err, color=colors[est.method], label=labels[est.method], **style)
        ax.set_ylabel(f"error {joint_names[j]}\n[deg]", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    _figure_legend(axes[0].figure, axes, min(4, len(estimates)))
    axes[0].set_title("estimation error (estimate − reference)", fontsize=9)


def draw_rms(
    ax, reports: Mapping[str, ErrorReport], joint_names: Sequence[str] | None = None, labels: Mapping[str, str] | None = None
) -> None:
    """Grouped bars: RMS error [deg] per joint (and the mean), one bar per method.

    Args:
        ax: A matplotlib axes.
        reports: Method name → its error report.
        joint_names: Bar labels (default: the reports' joint names).
        labels: Legend label per method (default: the names; bars of equal
            height are said to be equal, see :func:`method_labels`).
    """
    if not reports:
        raise InputError("no error report to plot")
    methods = list(reports)
    colors = _colors(methods)
    names = list(joint_names or next(iter(reports.values())).joint_names) + ["mean"]
    x = np.arange(len(names))
    width = 0.8 / len(methods)
    if labels is None:
        labels = {}
        for k, m in enumerate(methods):
            same = next((o for o in methods[:k] if np.array_equal(reports[o].rms_deg, reports[m].rms_deg)), None)
            labels[m] = m if same is None else f"{m} (identical to {same})"
    for i, m in enumerate(methods):
        values = np.append(reports[m].rms_deg, reports[m].mean_rms_deg)
        ax.bar(x + (i - (len(methods) - 1) / 2) * width, values, width, color=colors[m], label=labels.get(m, m))
    ax.set_xticks(x)
    ax.set_xticklabels(names, rotation=20, fontsize=7, ha="right")
    ax.set_ylabel("RMS error [deg]")
    ax.set_title("RMS error per joint and method", fontsize=9)
    # beside the bars, never over them
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, frameon=False)
    ax.grid(True, axis="y", alpha=0.3)


def error_reports(estimates: Sequence[Estimate], q_ref: npt.ArrayLike, arm=None) -> dict[str, ErrorReport]:
    """Method name → :func:`armik_pin.metrics.error_report` of each estimate."""
    return {est.method: error_report(est.q, q_ref, arm) for est in estimates}


def _figure(width: float, height: float):
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height), layout="constrained")


def angles_figure(t, estimates, q_ref, joint_names):
    """Figure of :func:`draw_angles` alone (7 panels)."""
    fig = _figure(_COL_W * 1.3, _ROW_H * 7)
    draw_angles(fig.subplots(7, 1, sharex=True), t, estimates, q_ref, joint_names)
    return fig


def errors_figure(t, estimates, q_ref, joint_names):
    """Figure of :func:`draw_errors` alone (7 panels)."""
    fig = _figure(_COL_W * 1.3, _ROW_H * 7)
    draw_errors(fig.subplots(7, 1, sharex=True), t, estimates, q_ref, joint_names)
    return fig


def rms_figure(reports, joint_names=None):
    """Figure of :func:`draw_rms` alone (1 panel)."""
    fig = _figure(_COL_W * 1.3, 3.2)
    draw_rms(fig.subplots(1, 1), reports, joint_names)
    return fig


def session_figure(
    t: npt.ArrayLike,
    estimates: Sequence[Estimate],
    q_ref: npt.ArrayLike | None,
    joint_names: Sequence[str],
    reports: Mapping[str, ErrorReport] | None = None,
):
    """Angles, errors and RMS bars of a session in one figure.

    With a reference: 7 angle panels (left column), 7 error panels (right
    column) and one RMS bar chart below (15 axes). Without: the 7 angle
    panels only.

    Args:
        t: Sample times [s], shape (N,).
        estimates: Estimates of the same samples ([rad]).
        q_ref: Reference angles [rad], shape (N, 7), or ``None``.
        joint_names: The joint names.
        reports: Error reports per method (computed from ``q_ref`` when
            ``None``).

    Returns:
        The figure.
    """
    if q_ref is None:
        return angles_figure(t, estimates, q_ref, joint_names)
    fig = _figure(_COL_W * 2, _ROW_H * 7 + 3.2)
    grid = fig.add_gridspec(8, 2, height_ratios=[1] * 7 + [2.0])
    left = [fig.add_subplot(grid[0, 0])]
    left += [fig.add_subplot(grid[j, 0], sharex=left[0]) for j in range(1, 7)]
    right = [fig.add_subplot(grid[j, 1], sharex=left[0]) for j in range(7)]
    draw_angles(left, t, estimates, q_ref, joint_names)
    draw_errors(right, t, estimates, q_ref, joint_names)
    draw_rms(fig.add_subplot(grid[7, :]), reports if reports is not None else error_reports(estimates, q_ref), joint_names)
    return fig


def save_figure(fig, path: str | Path, dpi: int = DPI) -> Path:
    """Save a figure; the format follows the extension (PNG, SVG or PDF).

    Raises:
        InputError: Unsupported extension.
    """
    path = Path(path)
    if path.suffix.lower() not in FORMATS:
        raise InputError(f"figure file {str(path)!r}: extension must be one of {list(FORMATS)}")
    check_output_file(path, "figure file")
    try:
        fig.savefig(path, dpi=dpi)
    except OSError as exc:
        raise OutputError(f"cannot write the figure: {exc.strerror or exc}", path=str(path)) from None
    return path
