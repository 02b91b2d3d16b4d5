"""OpenSim file formats: Storage (``.sto``/``.mot``) and marker trajectories (``.trc``), written.

:func:`write_storage` and :func:`write_trc` write plain tables (times and
columns); what an estimate puts in them (joint or ISB angles, virtual
markers) is in :mod:`armik_pin.io.anatomical`. TRC files are read by
:mod:`armik_pin.mocap.trc`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..exceptions import InputError
from .outputs import open_output


def _storage_float(x: float) -> str:
    return "nan" if math.isnan(x) else repr(float(x))


def write_storage(
    path: str | Path, t, names: Sequence[str], values, name: str = "armik-pin", in_degrees: bool = True,
) -> None:  # fmt: skip
    """Write an OpenSim Storage file (``.sto`` / ``.mot``, version 1).

    Layout (OpenSim's Storage format): a first line with the name, then
    ``version=1``, ``nRows=<N>``, ``nColumns=<columns including time>``,
    ``inDegrees=yes|no``, ``endheader``; then one tab-separated line of
    column labels starting with ``time`` and ``N`` tab-separated rows.

    Args:
        path: Output file.
        t: Times [s], shape (N,).
        names: Column labels (no white space), one per column of ``values``.
        values: Values, shape (N, len(names)) (degrees for angles when ``in_degrees``).
        name: The first header line.
        in_degrees: The ``inDegrees`` flag.
    """
    t = np.asarray(t, dtype=float)
    v = np.asarray(values, dtype=float)
    if v.shape != (t.shape[0], len(names)):
        raise InputError(f"values must have shape ({t.shape[0]}, {len(names)}), got {v.shape}")
    for label in names:
        if not label or any(ch.isspace() for ch in label):
            raise InputError(f"column label {label!r} is empty or contains white space")
    lines = [name.replace("\n", " "), "version=1", f"nRows={t.shape[0]}", f"nColumns={len(names) + 1}",
             f"inDegrees={'yes' if in_degrees else 'no'}", "endheader", "\t".join(["time", *names])]  # fmt: skip
    for ti, row in zip(t.tolist(), v.tolist()):
        lines.append("\t".join([repr(float(ti))] + [_storage_float(x) for x in row]))
    with open_output(path) as out:
        out.write("\n".join(lines) + "\n")


def write_trc(path: str | Path, t, markers: dict, rate: float | None = None, units: str = "m") -> None:
    """Write marker trajectories as a TRC file (Motion Analysis / OpenSim, ``PathFileType 4``).

    Layout: ``PathFileType	4	(X/Y/Z)	<file>``; the line ``DataRate CameraRate
    NumFrames NumMarkers Units OrigDataRate OrigDataStartFrame
    OrigNumFrames`` and its values; ``Frame#	Time	<marker>			...``;
    ``		X1	Y1	Z1	X2...``; a blank line; then one row per frame
    (frame number from 1, time [s], x y z per marker; a missing marker is
    left empty). Tab-separated.

    Args:
        path: Output file.
        t: Times [s], shape (N,).
        markers: Marker name → positions, each (N, 3) in ``units``.
        rate: Data rate [Hz] (default: from the median time step).
        units: ``"m"`` or ``"mm"``.
    """
    t = np.asarray(t, dtype=float)
    n = t.shape[0]
    if units not in ("m", "mm"):
        raise InputError(f"units must be 'm' or 'mm', got {units!r}")
    names = list(markers)
    pos = [np.asarray(markers[m], dtype=float) for m in names]
    for m, p in zip(names, pos):
        if p.shape != (n, 3):
            raise InputError(f"marker {m!r} must have shape ({n}, 3), got {p.shape}")
        if not m or any(ch.isspace() for ch in m):
            raise InputError(f"marker name {m!r} is empty or contains white space")
    if rate is None:
        rate = float(1.0 / np.median(np.diff(t))) if n > 1 else 100.0
    fname = Path(str(path)).name
    lines = [
        f"PathFileType\t4\t(X/Y/Z)\t{fname}",
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames",
        f"{rate:.6f}\t{rate:.6f}\t{n}\t{len(names)}\t{units}\t{rate:.6f}\t1\t{n}",
        "\t".join(["Frame#", "Time"] + [f"{m}\t\t" for m in names]).rstrip("\t"),
        "\t".join(["", ""] + [f"{a}{k + 1}" for k in range(len(names)) for a in "XYZ"]),
        "",
    ]
    block = np.hstack(pos) if pos else np.zeros((n, 0))
    for i in range(n):
        cells = [str(i + 1), repr(float(t[i]))]
        for k in range(len(names)):
            xyz = block[i, 3 * k : 3 * k + 3]
            cells += ["", "", ""] if not np.all(np.isfinite(xyz)) else [repr(float(x)) for x in xyz]
        lines.append("\t".join(cells))
    with open_output(path) as out:
        out.write("\n".join(lines) + "\n")
