"""Reading optical motion-capture markers from C3D files (with ``ezc3d``).

:func:`read_c3d` returns a :class:`MarkerData`: every 3D point of the file
in metres (the file's ``POINT:UNITS`` — ``mm``, ``cm`` or ``m`` — is
applied), in the file's own (laboratory) axes, one row per video frame.
Occluded samples are NaN: a point whose residual is negative (the C3D
convention for "invalid") or whose coordinates are all exactly zero (what
some exporters write for a gap) is a gap. Gaps are never interpolated here;
:func:`fill_gaps` fills short ones on request and says which samples it
filled.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from .exceptions import InputError, RecordingError

#: Metres per unit for the ``POINT:UNITS`` values understood.
UNIT_SCALE = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}

#: Byte 2 of every C3D file (the parameter-section key, ``0x50``).
_C3D_KEY = 0x50


@dataclass
class MarkerData:
    """3D marker trajectories of one C3D file.

    Attributes:
        labels: Point labels as stored in the file (prefix included).
        positions: Marker positions in the laboratory frame of the file [m],
            shape (N, M, 3), NaN where the marker was not seen.
        rate: Point sampling rate [Hz].
        t: Sample times [s] from the first frame of the file, shape (N,).
        units: The file's ``POINT:UNITS`` value.
        first_frame: Number of the first video frame in the file.
        source: The file the data came from.
    """

    labels: tuple[str, ...]
    positions: np.ndarray
    rate: float
    t: np.ndarray
    units: str
    first_frame: int = 0
    source: str | None = None

    def __len__(self) -> int:
        return int(self.positions.shape[0])

    def index(self, label: str) -> int:
        """Column of a marker label.

        Raises:
            RecordingError: The label does not exist (the message lists the labels of the file).
        """
        try:
            return self.labels.index(label)
        except ValueError:
            raise RecordingError(
                f"marker {label!r} not in the file; its labels are {list(self.labels)}", path=self.source
            ) from None

    def marker(self, label: str) -> np.ndarray:
        """Trajectory of one marker in the laboratory frame [m], shape (N, 3), NaN in gaps."""
        return self.positions[:, self.index(label), :].copy()

    def missing(self, label: str) -> np.ndarray:
        """Samples where a marker is not seen, shape (N,) bool."""
        return ~np.all(np.isfinite(self.positions[:, self.index(label), :]), axis=1)


def _text(param: dict, default: str = "") -> str:
    value = param.get("value", [default]) if isinstance(param, dict) else [default]
    if isinstance(value, (list, tuple)):
        value = value[0] if len(value) else default
    return str(value).strip()


def _declared_frames(path: Path, head: bytes) -> int | None:
    """Frame count the raw file header declares (``None`` when unknown).

    ``ezc3d`` rewrites its header copy to the frames it could read, so the
    512-byte header is decoded here: words 4 and 5 are the first and last
    frame (16-bit, byte order from the processor type stored in byte 4 of
    the parameter section: 84 Intel, 85 DEC little-endian, 86 MIPS big-endian).
    A last frame of 65535 means the count overflowed the header (long
    trials); then it is unknown here.
    """
    block = head[0]
    if block < 1:
        return None
    with path.open("rb") as fh:
        fh.seek(512 * (block - 1))
        params = fh.read(4)
    if len(params) < 4 or params[3] not in (84, 85, 86):
        return None
    order = "big" if params[3] == 86 else "little"
    first = int.from_bytes(head[6:8], order)
    last = int.from_bytes(head[8:10], order)
    if last >= 65535 or last < first:
        return None
    return last - first + 1


def read_c3d(path: str | Path) -> MarkerData:
    """Read every 3D point of a C3D file.

    Args:
        path: The C3D file.

    Returns:
        The markers in metres, laboratory axes of the file, NaN in gaps.

    Raises:
        RecordingError: The file does not exist, is not a C3D file, cannot be
            parsed, is truncated, has no 3D points, or has units other than
            mm, cm or m.
    """
    path = Path(path)
    src = str(path)
    if not path.is_file():
        raise RecordingError("file does not exist", path=src)
    with path.open("rb") as fh:
        head = fh.read(512)
    if len(head) < 512 or head[1] != _C3D_KEY:
        raise RecordingError(
            "not a C3D file (a C3D file starts with a 512-byte header whose second byte is 0x50)", path=src
        )
    import ezc3d

    try:
        c3d = ezc3d.c3d(src)
    except (RuntimeError, ValueError, OSError, IndexError) as exc:
        raise RecordingError(f"cannot parse the C3D file: {exc}", path=src) from None
    params = c3d["parameters"]
    point = params.get("POINT", {})
    labels = tuple(str(x) for x in point.get("LABELS", {}).get("value", []))
    data = np.asarray(c3d["data"]["points"], dtype=float)
    if data.ndim != 3 or data.shape[1] == 0 or data.shape[2] == 0 or not labels:
        raise RecordingError("the C3D file has no 3D points (POINT:USED is 0 or no frames)", path=src)
    if len(labels) < data.shape[1]:
        # Labels beyond 255 points live in LABELS2, LABELS3, ... (C3D convention).
        extra = []
        k = 2
        while f"LABELS{k}" in point and len(labels) + len(extra) < data.shape[1]:
            extra.extend(str(x) for x in point[f"LABELS{k}"]["value"])
            k += 1
        labels = labels + tuple(extra)
    if len(labels) < data.shape[1]:
        raise RecordingError(
            f"the C3D file has {data.shape[1]} points but only {len(labels)} labels", path=src
        )
    labels = labels[: data.shape[1]]
    units = _text(point.get("UNITS", {}), "")
    if units not in UNIT_SCALE:
        raise RecordingError(
            f"POINT:UNITS is {units!r}; expected one of {sorted(UNIT_SCALE)}", path=src, column="POINT:UNITS"
        )
    rate = float(c3d["header"]["points"]["frame_rate"])
    if not (np.isfinite(rate) and rate > 0):
        raise RecordingError(f"point rate {rate!r} Hz is not positive", path=src, column="POINT:RATE")
    declared = _declared_frames(path, head)
    if declared is not None and data.shape[2] < declared:
        raise RecordingError(
            f"the file is truncated: its header declares {declared} frames, it holds {data.shape[2]}", path=src
        )
    xyz = data[:3].transpose(2, 1, 0) * UNIT_SCALE[units]  # (N, M, 3)
    gap = ~np.all(np.isfinite(xyz), axis=2) | np.all(xyz == 0.0, axis=2)
    residuals = c3d["data"].get("meta_points", {}).get("residuals")
    if residuals is not None:
        res = np.asarray(residuals, dtype=float)
        if res.ndim == 3 and res.shape[1:] == data.shape[1:]:
            gap |= (res[0] < 0).T
    xyz[gap] = np.nan
    n = xyz.shape[0]
    first = int(c3d["header"]["points"].get("first_frame", 0))
    return MarkerData(
        labels=labels,
        positions=xyz,
        rate=rate,
        t=np.arange(n) / rate,
        units=units,
        first_frame=first,
        source=src,
    )


def gap_runs(missing: npt.ArrayLike) -> list[tuple[int, int]]:
    """Runs of consecutive missing samples as (start, stop) index pairs (stop exclusive)."""
    m = np.asarray(missing, dtype=bool).reshape(-1)
    if m.size == 0:
        return []
    edges = np.diff(np.concatenate([[0], m.astype(np.int8), [0]]))
    starts = np.flatnonzero(edges == 1)
    stops = np.flatnonzero(edges == -1)
    return list(zip(starts.tolist(), stops.tolist()))


def fill_gaps(
    t: npt.ArrayLike, x: npt.ArrayLike, max_gap: int, name: str = "marker"
) -> tuple[np.ndarray, np.ndarray]:
    """Fill interior gaps of at most ``max_gap`` samples with a cubic spline.

    The spline (``scipy.interpolate.CubicSpline``, not-a-knot) runs through
    every valid sample of the trajectory. Gaps longer than ``max_gap``, and
    gaps touching the first or last sample (which a spline would
    extrapolate), stay NaN.

    Args:
        t: Sample times [s], shape (N,).
        x: Trajectory, shape (N, 3) (any unit), NaN in gaps.
        max_gap: Longest gap to fill [samples]; 0 fills nothing.
        name: Name for error messages.

    Returns:
        (filled trajectory, mask of the samples that were filled, shape (N,)).
    """
    from scipy.interpolate import CubicSpline

    t = np.asarray(t, dtype=float).reshape(-1)
    x = np.array(x, dtype=float)
    if x.ndim != 2 or x.shape[0] != t.shape[0]:
        raise InputError(f"{name}: trajectory must have shape ({t.shape[0]}, k), got {x.shape}")
    if int(max_gap) != max_gap or max_gap < 0:
        raise InputError(f"max_gap must be a non-negative number of samples, got {max_gap!r}")
    filled = np.zeros(t.shape[0], dtype=bool)
    missing = ~np.all(np.isfinite(x), axis=1)
    if max_gap == 0 or not missing.any():
        return x, filled
    valid = ~missing
    if valid.sum() < 4:
        return x, filled
    spline = CubicSpline(t[valid], x[valid], axis=0)
    n = t.shape[0]
    for start, stop in gap_runs(missing):
        if stop - start > max_gap or start == 0 or stop == n:
            continue
        x[start:stop] = spline(t[start:stop])
        filled[start:stop] = True
    return x, filled
