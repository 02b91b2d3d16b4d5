"""Reading OpenSim's TRC marker files (tab-separated text), and choosing a marker reader.

Layout (OpenSim "PathFileType 4"): line 1 ``PathFileType 4 (X/Y/Z) name``;
line 2 the header keys ``DataRate CameraRate NumFrames NumMarkers Units
OrigDataRate OrigDataStartFrame OrigNumFrames``; line 3 their values; line 4
``Frame# Time`` and each marker's name in the first of its three columns;
line 5 ``X1 Y1 Z1 X2 ...``; then one line per frame. Empty cells (or ``NaN``)
are gaps. :func:`read_trc` returns the same :class:`armik_pin.mocap.c3d.MarkerData`
as :func:`armik_pin.mocap.c3d.read_c3d`: metres (``Units`` ``mm``, ``cm`` or ``m``),
the file's axes, NaN in gaps; :func:`read_markers` reads either format by
the file's suffix. TRC files are written by :func:`armik_pin.io.write_trc`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .c3d import UNIT_SCALE, MarkerData, read_c3d
from ..exceptions import InputError, RecordingError

#: File suffixes :func:`read_markers` understands.
MARKER_FORMATS = (".c3d", ".trc")


def read_trc(path: str | Path) -> MarkerData:
    """Read a TRC marker file.

    Args:
        path: The ``.trc`` file.

    Returns:
        The markers in metres, the file's axes, NaN in gaps.

    Raises:
        RecordingError: Missing file, malformed header, a row with a wrong
            number of cells or a non-number (the message names the line and
            column), a frame count that disagrees with the header, or units
            other than mm, cm or m.
    """
    path = Path(path)
    src = str(path)
    if not path.is_file():
        raise RecordingError("file does not exist", path=src)
    try:
        lines = path.read_text().splitlines()
    except UnicodeDecodeError:
        raise RecordingError("not a TRC file (not text)", path=src) from None
    if len(lines) < 5 or not lines[0].startswith("PathFileType"):
        raise RecordingError("not a TRC file (the first line must start with 'PathFileType')", path=src, row=1)
    rate, n_frames, units, labels = _trc_header(lines, src)
    data, first = _trc_rows(lines, labels, src)
    if data.shape[0] != n_frames:
        raise RecordingError(f"the header declares NumFrames = {n_frames}, the file holds {data.shape[0]} frames",
                             path=src)  # fmt: skip
    t = data[:, 1] - data[0, 1]
    if np.any(np.diff(t) <= 0):
        k = int(np.flatnonzero(np.diff(t) <= 0)[0]) + 1
        raise RecordingError("Time does not increase", path=src, row=first + k + 1, column="Time")
    xyz = data[:, 2:].reshape(-1, len(labels), 3) * UNIT_SCALE[units]
    xyz[~np.all(np.isfinite(xyz), axis=2)] = np.nan
    return MarkerData(
        labels=tuple(labels),
        positions=xyz,
        rate=rate,
        t=t,
        units=units,
        first_frame=int(data[0, 0]) if np.isfinite(data[0, 0]) else 1,
        source=src,
    )


def _trc_header(lines: list[str], src: str) -> tuple[float, int, str, list[str]]:
    """The header of a TRC file (lines 2 to 4): (DataRate [Hz], NumFrames, Units, marker labels)."""
    keys = lines[1].split("\t")
    values = lines[2].split("\t")
    head = {k.strip(): v.strip() for k, v in zip(keys, values)}
    for k in ("DataRate", "NumFrames", "NumMarkers", "Units"):
        if k not in head:
            raise RecordingError(f"header key {k!r} missing (line 2 has {[k.strip() for k in keys]})", path=src, row=2)
    try:
        rate = float(head["DataRate"])
        n_frames = int(float(head["NumFrames"]))
        n_markers = int(float(head["NumMarkers"]))
    except ValueError:
        raise RecordingError(f"DataRate, NumFrames and NumMarkers must be numbers, got {head}", path=src, row=3) from None
    if not (np.isfinite(rate) and rate > 0):
        raise RecordingError(f"DataRate {rate!r} Hz is not positive", path=src, row=3, column="DataRate")
    units = head["Units"]
    if units not in UNIT_SCALE:
        raise RecordingError(f"Units is {units!r}; expected one of {sorted(UNIT_SCALE)}", path=src, row=3, column="Units")
    names = lines[3].split("\t")
    if len(names) < 2 or names[0].strip() != "Frame#":
        raise RecordingError("line 4 must start with 'Frame#' and 'Time'", path=src, row=4)
    labels = [c.strip() for c in names[2::3] if c.strip()]
    if len(labels) != n_markers:
        raise RecordingError(f"line 4 names {len(labels)} markers, the header says NumMarkers = {n_markers}",
                             path=src, row=4)  # fmt: skip
    if len(set(labels)) != len(labels):
        dup = sorted({x for x in labels if labels.count(x) > 1})
        raise RecordingError(f"marker names {dup} appear twice", path=src, row=4)
    return rate, n_frames, units, labels


def _trc_rows(lines: list[str], labels: list[str], src: str) -> tuple[np.ndarray, int]:
    """The frames of a TRC file: values (frames, 2 + 3 markers) with NaN in gaps, and the index of the first data line."""
    ncol = 2 + 3 * len(labels)
    rows = []
    first = 5
    while first < len(lines) and not lines[first].strip():
        first += 1  # OpenSim writes an empty line after the X1 Y1 Z1 line
    for i in range(first, len(lines)):
        line = lines[i]
        if not line.strip():
            continue
        cells = line.split("\t")
        if len(cells) > ncol and all(not c.strip() for c in cells[ncol:]):
            cells = cells[:ncol]
        if len(cells) < ncol:
            cells = cells + [""] * (ncol - len(cells))  # trailing gaps may be cut
        if len(cells) != ncol:
            raise RecordingError(f"{len(cells)} cells, expected {ncol} (Frame#, Time, 3 per marker)", path=src, row=i + 1)
        row = np.empty(ncol)
        for j, c in enumerate(cells):
            c = c.strip()
            if not c:
                row[j] = np.nan
                continue
            try:
                row[j] = float(c)
            except ValueError:
                col = "Frame#" if j == 0 else "Time" if j == 1 else f"{labels[(j - 2) // 3]}.{'XYZ'[(j - 2) % 3]}"
                raise RecordingError(f"{c!r} is not a number", path=src, row=i + 1, column=col) from None
        if not np.isfinite(row[1]):
            raise RecordingError("Time is empty or not finite", path=src, row=i + 1, column="Time")
        rows.append(row)
    if not rows:
        raise RecordingError("no frames", path=src)
    return np.array(rows), first


def read_markers(path: str | Path) -> MarkerData:
    """Read a marker file: TRC (suffix ``.trc``, or text starting with ``PathFileType``) or C3D (anything else).

    Raises:
        RecordingError: The reader's own errors (a file that is neither
            format is reported as "not a C3D file").
    """
    p = Path(path)
    if p.suffix.lower() == ".trc":
        return read_trc(p)
    if p.is_file():
        with p.open("rb") as fh:
            if fh.read(12) == b"PathFileType":
                return read_trc(p)
    return read_c3d(p)


def select_frames(markers: MarkerData, start: int | None, stop: int | None) -> MarkerData:
    """The frames ``start:stop`` of a trial (0-based sample indices, stop exclusive, Python slice rules).

    Times restart at 0; ``first_frame`` moves with ``start``.

    Raises:
        InputError: The slice is empty (the message gives the trial's length).
    """
    n = len(markers)
    a, b, _ = slice(start, stop).indices(n)
    if b - a < 2:
        raise InputError(f"frames {start}:{stop} select {max(b - a, 0)} of the {n} frames (0-based, stop exclusive); "
                         f"at least 2 are needed")  # fmt: skip
    return MarkerData(
        labels=markers.labels,
        positions=markers.positions[a:b].copy(),
        rate=markers.rate,
        t=markers.t[a:b] - markers.t[a],
        units=markers.units,
        first_frame=markers.first_frame + a,
        source=markers.source,
    )


def parse_frames(text: str) -> tuple[int | None, int | None]:
    """Parse ``"A:B"`` (either side may be empty, negative counts from the end) into a slice's bounds.

    Raises:
        InputError: Not of the form ``A:B`` with integers.
    """
    parts = str(text).split(":")
    if len(parts) != 2:
        raise InputError(f"--frames {text!r}: expected A:B (0-based frame indices, B exclusive, e.g. 100:400 or 100:)")
    try:
        return tuple(int(p) if p.strip() else None for p in parts)  # type: ignore[return-value]
    except ValueError:
        raise InputError(f"--frames {text!r}: A and B must be integers (or empty)") from None


__all__ = ["MARKER_FORMATS", "parse_frames", "read_markers", "read_trc", "select_frames"]
