"""A recording: time, measured hand poses, two accelerometers, optional reference.

The CSV/NPZ formats are described in the README. Missing samples (any NaN in
the hand pose or the accelerometers, as when markers are occluded) are kept
and flagged in :attr:`Recording.missing`, never dropped or interpolated.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from ..checks import as_float_array
from ..exceptions import InputError, MissingSamplesWarning, RecordingError

#: Largest allowed deviation of a hand quaternion's norm from 1.
QUATERNION_TOLERANCE = 1e-6


class RecordingFormat(NamedTuple):
    """How one recording file format is read and written.

    Attributes:
        read: ``read(path, device=None) -> Recording``.
        write: ``write(recording, path) -> None``.
    """

    read: Callable[..., Recording]
    write: Callable[[Recording, str | Path], None]


#: Recording file formats by lower-case extension (``".csv"``, ``".npz"``),
#: registered by :mod:`armik_pin.io.formats` (which :mod:`armik_pin.io`
#: loads, and so does every import of this module): :meth:`Recording.from_csv`
#: and its siblings go through this table, so that the data class does not
#: import its readers (io → recording, never back).
FORMATS: dict[str, RecordingFormat] = {}


@dataclass
class Recording:
    """Measurements of one session.

    Attributes:
        t: Sample times [s], shape (N,), strictly increasing.
        hand_position: Hand-frame origin in the base frame [m], shape (N, 3).
        hand_quaternion: Unit quaternion base←hand, (x, y, z, w) order, shape (N, 4).
        acc_a: Specific force of accelerometer A in its own frame [m/s²], shape (N, 3).
        acc_b: Specific force of accelerometer B in its own frame [m/s²], shape (N, 3).
        reference: Optional reference joint angles [rad], by joint name, each shape (N,).
        source: File the recording came from (for messages), if any.
        device: Encoder readings of the device holding the hand [rad or m],
            by device joint name, each shape (N,) (``dev_<joint>`` columns;
            empty for a hand-pose recording). The hand pose fields are then
            the device's forward kinematics and the grasp.
    """

    t: np.ndarray
    hand_position: np.ndarray
    hand_quaternion: np.ndarray
    acc_a: np.ndarray
    acc_b: np.ndarray
    reference: dict[str, np.ndarray] = field(default_factory=dict)
    source: str | None = None
    device: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        def error(message: str) -> RecordingError:
            return RecordingError(message, path=self.source)

        self.t = as_float_array(self.t, "t", error).reshape(-1)
        n = self.t.shape[0]
        for name, width in (("hand_position", 3), ("hand_quaternion", 4), ("acc_a", 3), ("acc_b", 3)):
            arr = as_float_array(getattr(self, name), name, error)
            if arr.shape != (n, width):
                raise RecordingError(f"{name} must have shape ({n}, {width}), got {arr.shape}", path=self.source)
            setattr(self, name, arr)
        ref = {}
        if not isinstance(self.reference, dict):
            raise RecordingError(
                f"reference must be a dict joint name -> angles [rad], got {type(self.reference).__name__}",
                path=self.source,
            )
        for k, v in dict(self.reference).items():
            if not isinstance(k, str):
                raise RecordingError(f"reference keys must be joint names (str), got {k!r}", path=self.source)
            v = as_float_array(v, f"reference {k!r}", error).reshape(-1)
            if v.shape != (n,):
                raise RecordingError(f"reference {k!r} must have shape ({n},), got {v.shape}", path=self.source)
            ref[k] = v
        self.reference = ref
        dev = {}
        for k, v in dict(self.device).items():
            v = np.asarray(v, dtype=float).reshape(-1)
            if v.shape != (n,):
                raise RecordingError(f"device joint {k!r} must have shape ({n},), got {v.shape}", path=self.source)
            dev[k] = v
        self.device = dev
        if n == 0:
            raise RecordingError("the recording has no samples", path=self.source)
        if not np.all(np.isfinite(self.t)):
            row = int(np.flatnonzero(~np.isfinite(self.t))[0])
            raise RecordingError("time is not finite", path=self.source, row=row, column="t")
        dt = np.diff(self.t)
        if np.any(dt <= 0):
            row = int(np.flatnonzero(dt <= 0)[0]) + 1
            raise RecordingError(
                f"time does not increase ({self.t[row - 1]!r} then {self.t[row]!r})",
                path=self.source,
                row=row,
                column="t",
            )
        # Every method needs unit quaternions: a zero, scaled or absurd one (a
        # recording built in code, a corrupted reading) is checked here, once
        # for every method: such a sample is missing (NaN), reported with a
        # MissingSamplesWarning naming the samples (the file readers refuse it).
        quat = self.hand_quaternion
        known = np.all(np.isfinite(quat), axis=1)
        norm = np.linalg.norm(np.where(known[:, None], quat, 0.0), axis=1)
        off = known & (np.abs(norm - 1.0) > QUATERNION_TOLERANCE)
        if off.any():
            k = int(np.flatnonzero(off)[0])
            rows = [int(r) + 1 for r in np.flatnonzero(off)[:10]]
            where = f"{self.source}: " if self.source else ""
            message = (
                f"{where}the hand quaternion of {int(off.sum())} of {n} samples is not a unit quaternion (sample "
                f"{k + 1}, index {k}: {quat[k].tolist()}, norm {norm[k]:.6g}; samples {rows}"
                f"{', ...' if off.sum() > 10 else ''}): they are treated as missing (NaN) by every method"
            )
            quat = quat.copy()
            quat[off] = np.nan
            self.hand_quaternion = quat
            warnings.warn(MissingSamplesWarning(message, path=self.source, count=int(off.sum()), rows=rows), stacklevel=3)

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def missing(self) -> np.ndarray:
        """Samples with any non-finite measurement, shape (N,) bool."""
        return ~(
            np.all(np.isfinite(self.hand_position), axis=1)
            & np.all(np.isfinite(self.hand_quaternion), axis=1)
            & np.all(np.isfinite(self.acc_a), axis=1)
            & np.all(np.isfinite(self.acc_b), axis=1)
        )

    @property
    def rate(self) -> float:
        """Median sampling rate [Hz]."""
        if len(self) < 2:
            return float("nan")
        return float(1.0 / np.median(np.diff(self.t)))

    def hand_rotation(self) -> np.ndarray:
        """Hand orientations base←hand as rotation matrices, shape (N, 3, 3) (NaN where missing)."""
        return rotation_from_quaternion(self.hand_quaternion)

    def reference_array(self, joint_names: tuple[str, ...] | list[str]) -> np.ndarray | None:
        """Reference angles [rad] in the order of ``joint_names``, shape (N, 7).

        Returns:
            ``None`` when the recording has no reference columns.

        Raises:
            RecordingError: Some but not all joints have a reference, or the
                names do not match the model (lists what exists).
        """
        if not self.reference:
            return None
        return self._stack(self.reference, "ref_", "reference", joint_names)

    @classmethod
    def from_csv(cls, path: str | Path) -> Recording:
        """Read a recording CSV (see :func:`armik_pin.io.read_csv`)."""
        return FORMATS[".csv"].read(path)

    def to_csv(self, path: str | Path) -> None:
        """Write the recording as CSV, bit-exact (see :func:`armik_pin.io.write_csv`)."""
        FORMATS[".csv"].write(self, path)

    @classmethod
    def from_npz(cls, path: str | Path) -> Recording:
        """Read a recording NPZ (see :func:`armik_pin.io.read_npz`)."""
        return FORMATS[".npz"].read(path)

    def to_npz(self, path: str | Path) -> None:
        """Write the recording as NPZ (see :func:`armik_pin.io.write_npz`)."""
        FORMATS[".npz"].write(self, path)

    def slice(self, start: int, stop: int) -> Recording:
        """Samples ``start:stop`` as a new recording."""
        return Recording(
            t=self.t[start:stop],
            hand_position=self.hand_position[start:stop],
            hand_quaternion=self.hand_quaternion[start:stop],
            acc_a=self.acc_a[start:stop],
            acc_b=self.acc_b[start:stop],
            reference={k: v[start:stop] for k, v in self.reference.items()},
            source=self.source,
            device={k: v[start:stop] for k, v in self.device.items()},
        )

    def device_array(self, joint_names: tuple[str, ...] | list[str]) -> np.ndarray:
        """Encoder readings [rad or m] in the order of ``joint_names``, shape (N, n).

        Raises:
            RecordingError: The recording has no readings of some joint.
        """
        return self._stack(self.device, "dev_", "device", joint_names)

    def _stack(self, table: dict[str, np.ndarray], prefix: str, what: str, names) -> np.ndarray:
        missing = [j for j in names if j not in table]
        if missing:
            raise RecordingError(
                f"{what} columns {[prefix + j for j in missing]} missing; the recording has "
                f"{sorted(prefix + k for k in table)}",
                path=self.source,
            )
        return np.column_stack([table[j] for j in names])


def rotation_components(x, y, z, w):
    """The nine entries (row-major) of the rotation base←hand of unit quaternion(s) ``(x, y, z, w)``
    (floats or arrays of samples; NaN stays NaN)."""
    return (
        1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
        2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
        2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y),
    )  # fmt: skip


def rotation_from_quaternion(quat: npt.ArrayLike) -> np.ndarray:
    """Rotation matrices from unit quaternions (x, y, z, w), shape (N, 4) → (N, 3, 3) (NaN rows stay NaN)."""
    q = np.asarray(quat, dtype=float)
    if q.ndim != 2 or q.shape[1] != 4:
        raise InputError(f"quaternions must have shape (N, 4) (x, y, z, w), got {q.shape}")
    r = np.empty((q.shape[0], 3, 3))
    for k, c in enumerate(rotation_components(*(q[:, i] for i in range(4)))):
        r[:, k // 3, k % 3] = c
    return r


def quaternion_from_rotation(rot: npt.ArrayLike) -> np.ndarray:
    """Unit quaternions (x, y, z, w) from rotation matrices, shape (N, 3, 3) → (N, 4).

    Uses Shepperd's method (stable for every rotation); the sign is chosen
    with w >= 0.
    """
    r = np.asarray(rot, dtype=float)
    if r.ndim == 2:
        r = r[None]
    if r.shape[1:] != (3, 3):
        raise InputError(f"rotations must have shape (N, 3, 3), got {r.shape}")
    n = r.shape[0]
    q = np.empty((n, 4))
    tr = np.trace(r, axis1=1, axis2=2)
    diag = np.stack([r[:, 0, 0], r[:, 1, 1], r[:, 2, 2], tr], axis=1)
    k = np.argmax(diag, axis=1)
    for case in range(4):
        m = k == case
        if not np.any(m):
            continue
        rm = r[m]
        if case == 3:
            s = np.sqrt(1.0 + tr[m]) * 2.0
            q[m, 3] = 0.25 * s
            q[m, 0] = (rm[:, 2, 1] - rm[:, 1, 2]) / s
            q[m, 1] = (rm[:, 0, 2] - rm[:, 2, 0]) / s
            q[m, 2] = (rm[:, 1, 0] - rm[:, 0, 1]) / s
        else:
            i, j, kk = case, (case + 1) % 3, (case + 2) % 3
            s = np.sqrt(1.0 + rm[:, i, i] - rm[:, j, j] - rm[:, kk, kk]) * 2.0
            q[m, i] = 0.25 * s
            q[m, 3] = (rm[:, kk, j] - rm[:, j, kk]) / s
            q[m, j] = (rm[:, j, i] + rm[:, i, j]) / s
            q[m, kk] = (rm[:, kk, i] + rm[:, i, kk]) / s
    q *= np.where(q[:, 3:4] < 0, -1.0, 1.0)
    return q
