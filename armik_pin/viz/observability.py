"""Figures of ``armik-pin observability`` (data from :mod:`armik_pin.observability`), in degrees."""

from __future__ import annotations

import math

import numpy as np
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure

from ..observability import PlacementMap, TaskBounds, WorkspaceMap

_INFO_LABEL = {"paper": "paper information (hand pose + elbow height)", "full": "full information (+ all accelerometer axes)"}


def workspace_figure(ws: WorkspaceMap) -> Figure:
    """Median swivel bound per bin [deg], 2 information sets × 2 planes (log colour scale)."""
    fig = Figure(figsize=(10.0, 8.5))
    axs = fig.subplots(2, 2)
    fig.subplots_adjust(left=0.08, right=0.86, top=0.92, bottom=0.07, hspace=0.3, wspace=0.25)
    vals = np.concatenate([np.degrees(m[p]).ravel() for m in ws.median_std.values() for p in ws.planes])
    vals = vals[np.isfinite(vals) & (vals > 0)]
    lo, hi = (np.percentile(vals, 2), np.percentile(vals, 98)) if vals.size else (0.01, 10.0)
    norm = LogNorm(vmin=max(lo, 1e-3), vmax=max(hi, lo * 10))
    mesh = None
    for r, info in enumerate(("paper", "full")):
        for c, plane in enumerate(ws.planes):
            ax = axs[r, c]
            he, ve = ws.edges[plane]
            data = np.degrees(ws.median_std[info][plane])
            data = np.where(np.isinf(data), norm.vmax, data)
            mesh = ax.pcolormesh(he, ve, np.ma.masked_invalid(data), norm=norm, cmap="viridis")
            ax.plot([0.0], [0.0], "r+", ms=10)
            ax.set_aspect("equal")
            ax.set_xlabel(ws.axes[plane][0] + " (wrist centre - shoulder)")
            ax.set_ylabel(ws.axes[plane][1])
            ax.set_title(f"{plane} plane, {info}", fontsize=9)
    if mesh is not None:
        fig.colorbar(mesh, cax=fig.add_axes((0.89, 0.1, 0.02, 0.8)), label="median swivel bound [deg] (per sample)")
    fig.suptitle(f"Swivel-angle Cramér–Rao bound over the workspace ({ws.n_samples} random configurations)", fontsize=10)
    return fig


def task_figure(tb: TaskBounds, joint_names) -> Figure:
    """Per-joint bound and swivel bound along the task [deg] (log scale)."""
    fig = Figure(figsize=(10.0, 9.0))
    axs = fig.subplots(4, 2, sharex=True).ravel()
    fig.subplots_adjust(left=0.08, right=0.98, top=0.93, bottom=0.06, hspace=0.35, wspace=0.2)
    styles = {"paper": dict(color="tab:orange", lw=1.0), "full": dict(color="tab:blue", lw=1.0)}
    series = [(joint_names[j], {info: b[:, j] for info, b in tb.bound.items()}) for j in range(7)]
    series.append(("swivel", tb.swivel))
    for ax, (name, curves) in zip(axs, series):
        for info, y in curves.items():
            ax.semilogy(tb.t, np.degrees(np.clip(y, 1e-6, math.pi)), label=_INFO_LABEL[info], **styles[info])
        ax.set_title(name, fontsize=8)
        ax.tick_params(labelsize=7)
    axs[-1].legend(fontsize=6)
    for ax in axs[-2:]:
        ax.set_xlabel("time [s]", fontsize=8)
    fig.suptitle(f"Per-sample Cramér–Rao bound [deg] along task {tb.task!r} (capped at 180)", fontsize=10)
    return fig


def placement_figure(pm: PlacementMap) -> Figure:
    """Expected error [deg] against sensor A and B distances, one panel per off-axis mount and information set."""
    n_off = len(pm.offsets)
    fig = Figure(figsize=(3.6 * n_off + 1.5, 7.0))
    axs = np.atleast_2d(fig.subplots(2, n_off, squeeze=False))
    fig.subplots_adjust(left=0.1, right=0.85, top=0.9, bottom=0.08, hspace=0.35, wspace=0.35)
    frac = pm.fractions
    step = np.diff(frac).mean() if frac.size > 1 else 0.1
    edges = np.concatenate([frac - step / 2, [frac[-1] + step / 2]]) * pm.upper_arm_length * 100.0
    for r, info in enumerate(("paper", "full")):
        e = np.degrees(pm.error[info])
        finite = e[np.isfinite(e)]
        norm = LogNorm(vmin=max(finite.min(), 1e-3), vmax=max(finite.max(), finite.min() * 1.01)) if finite.size else None
        best = pm.best[info]
        for o, d in enumerate(pm.offsets):
            ax = axs[r, o]
            mesh = ax.pcolormesh(edges, edges, np.ma.masked_invalid(e[o].T), norm=norm, cmap="magma_r")
            if abs(best[2] - d) < 1e-12:
                ax.plot(best[0] * pm.upper_arm_length * 100, best[1] * pm.upper_arm_length * 100, "c*", ms=14)
            ax.set_xlabel("sensor A from the shoulder [cm]")
            ax.set_ylabel("sensor B from the shoulder [cm]")
            ax.set_title(f"{info}, off-axis {d * 100:.0f} cm", fontsize=9)
        fig.colorbar(mesh, cax=fig.add_axes((0.88, 0.55 - 0.47 * r, 0.02, 0.35)), label=f"expected RMS error [deg] ({info})")
    fig.suptitle("Expected error over the task vs sensor placement (star: recommended)", fontsize=10)
    return fig
