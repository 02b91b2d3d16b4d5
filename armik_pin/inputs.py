"""Parsing and plausibility of the measurements one sample brings (hand pose, specific forces).

Used by every estimator that takes samples one at a time (the closed form,
the filters, the refinement, ``robust``):

- :func:`hand_pose_floats`, :func:`acc_floats`: one sample's inputs as plain
  floats (a ``pinocchio.SE3`` or ``(position, quaternion)``; three specific-force
  components), with the project's errors for malformed input.
- :func:`plausible_sample` (and :func:`plausible_acc`, :func:`plausible_position`):
  whether one sample is finite and physically possible (else it is treated
  as missing); :func:`plausible_rows` and :func:`finite_rows` the same for a
  whole :class:`~armik_pin.io.recording.Recording`.
- :func:`as_rotations`, :func:`check_initial`: array inputs of the batch
  functions (hand rotations, configuration hints).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from .exceptions import InputError
from .io.recording import Recording

__all__ = [
    "MAX_HAND_DISTANCE",
    "MAX_SPECIFIC_FORCE",
    "QUATERNION_NORM",
    "acc_floats",
    "as_rotations",
    "check_initial",
    "finite_rows",
    "hand_pose_floats",
    "plausible_acc",
    "plausible_position",
    "plausible_rows",
    "plausible_sample",
]


def hand_pose_floats(hand_pose):
    """(position 3-tuple [m], rotation 9-tuple row-major) of a hand pose in the base frame.

    Args:
        hand_pose: A ``pinocchio.SE3`` or ``(position (3,) [m], quaternion
            (4,) x, y, z, w)``; a visibly non-unit quaternion is normalised,
            a non-finite one or one whose squared norm is outside
            :data:`QUATERNION_NORM` gives a NaN rotation (a missing sample).

    Raises:
        InputError: Not a pose, wrong lengths, or a zero quaternion.
    """
    if isinstance(hand_pose, pin.SE3):
        r0, r1, r2, _ = hand_pose.homogeneous.tolist()
        return (r0[3], r1[3], r2[3]), (r0[0], r0[1], r0[2], r1[0], r1[1], r1[2], r2[0], r2[1], r2[2])
    try:
        pos, quat = hand_pose
        p = [float(v) for v in pos]
        x, y, z, w = (float(v) for v in quat)
    except (TypeError, ValueError):
        raise InputError(
            "hand_pose must be a pinocchio.SE3 or (position (3,) [m], quaternion (4,) x, y, z, w) in the base frame"
        ) from None
    if len(p) != 3:
        raise InputError(f"hand position must have 3 components [m], got {len(p)}")
    nrm2 = x * x + y * y + z * z + w * w
    if nrm2 != 0.0 and not QUATERNION_NORM[0] <= nrm2 <= QUATERNION_NORM[1]:
        # non-finite, absurd (±1e100: normalising would give an arbitrary axis) or
        # overflowing (±1e300: x/inf = 0 would give the identity): no usable rotation,
        # a missing sample
        return p, (math.nan,) * 9
    if nrm2 == 0.0:
        raise InputError("hand quaternion is zero; it must be a unit quaternion (x, y, z, w)")
    if abs(nrm2 - 1.0) > 1e-9 and nrm2 > 0.0:
        # Normalise only a visibly non-unit quaternion, so a unit one gives
        # exactly Recording.hand_rotation()'s matrix.
        nrm = math.sqrt(nrm2)
        x, y, z, w = x / nrm, y / nrm, z / nrm, w / nrm
    return p, (
        1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
        2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
        2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y),
    )  # fmt: skip


#: Largest plausible magnitude of one specific-force component [m/s²]
#: (1000 g): no accelerometer strapped to a human arm reads more (shock-rated
#: MEMS sensors saturate at a few hundred g); a larger reading is a corrupted
#: sample, treated like a non-finite one (an outlier, never used).
MAX_SPECIFIC_FORCE = 1.0e4

#: Largest plausible distance [m] of the hand from the shoulder centre along
#: any base axis (a kilometre: far beyond any laboratory, small enough that
#: squared distances stay exact in double precision); farther is a corrupted sample.
MAX_HAND_DISTANCE = 1.0e3


#: Range of the squared norm of a hand quaternion that is a rotation (norm
#: 0.5 to 2; within it a non-unit quaternion is normalised): outside, the
#: sample is corrupted (a tracker reports unit quaternions).
QUATERNION_NORM = (0.25, 4.0)


def plausible_sample(p, rot, fa, fb, shoulder) -> bool:
    """Whether one sample's values are finite and physically possible (plain floats).

    Args:
        p: Hand position in the base frame [m] (3 floats).
        rot: Hand rotation, row-major (9 floats).
        fa: Specific force of sensor A [m/s²] (3 floats).
        fb: Specific force of sensor B [m/s²] (3 floats).
        shoulder: Shoulder centre in the base frame [m] (3 floats).

    Returns:
        ``False`` when a value is NaN or infinite, a specific-force
        component exceeds :data:`MAX_SPECIFIC_FORCE` in magnitude, or the
        hand is more than :data:`MAX_HAND_DISTANCE` from the shoulder along
        an axis (a quaternion whose squared norm is outside
        :data:`QUATERNION_NORM` has a NaN rotation, see
        :func:`hand_pose_floats`): the estimators treat such a sample as
        missing (an outlier).
    """
    return math.isfinite(sum(p) + sum(rot) + sum(fa) + sum(fb)) and plausible_acc(fa, fb) and plausible_position(p, shoulder)


def plausible_acc(fa, fb) -> bool:
    """Whether finite specific forces ``fa``, ``fb`` [m/s²] (3 floats each) are within :data:`MAX_SPECIFIC_FORCE`."""
    f = fa + fb
    return max(f) <= MAX_SPECIFIC_FORCE and min(f) >= -MAX_SPECIFIC_FORCE


def plausible_position(p, shoulder) -> bool:
    """Whether a finite hand position ``p`` [m] is within :data:`MAX_HAND_DISTANCE` of ``shoulder`` on every axis."""
    dm = MAX_HAND_DISTANCE
    return abs(p[0] - shoulder[0]) <= dm and abs(p[1] - shoulder[1]) <= dm and abs(p[2] - shoulder[2]) <= dm


def plausible_rows(recording: Recording, shoulder, rows: slice = slice(None)) -> np.ndarray:
    """:func:`plausible_sample` of every row of a recording (or of the rows ``rows``), (N,) bool (vectorised).

    Column by column (a recording's arrays are row-major): the same tests,
    the quaternion's squared norm summed in the order ``x, y, z, w``.
    """
    fm, dm = MAX_SPECIFIC_FORCE, MAX_HAND_DISTANCE
    ok = finite_rows(recording, rows)
    with np.errstate(invalid="ignore", over="ignore"):
        for a in (recording.acc_a[rows], recording.acc_b[rows]):
            for j in range(3):
                ok &= np.abs(a[:, j]) <= fm
        p = recording.hand_position[rows]
        for j in range(3):
            ok &= np.abs(p[:, j] - float(shoulder[j])) <= dm
        q = recording.hand_quaternion[rows]
        n2 = q[:, 0] * q[:, 0] + q[:, 1] * q[:, 1] + q[:, 2] * q[:, 2] + q[:, 3] * q[:, 3]  # see hand_pose_floats
        ok &= (n2 >= QUATERNION_NORM[0]) & (n2 <= QUATERNION_NORM[1])
    return ok


def acc_floats(a, name: str) -> list[float]:
    """The 3 components [m/s²] of specific force ``a`` (sensor frame) as floats; ``name`` for the message."""
    try:
        if isinstance(a, np.ndarray) and a.ndim == 1 and a.dtype.kind == "f":
            v = a.tolist()  # the hot path
        else:
            v = [float(x) for x in np.asarray(a, dtype=object).reshape(-1)]
    except (TypeError, ValueError):
        raise InputError(f"{name} must be 3 specific-force components [m/s²] in the sensor frame") from None
    if len(v) != 3:
        raise InputError(f"{name} must have 3 components [m/s²], got {len(v)}")
    return v


def check_initial(arm, initial, n: int | None = None) -> np.ndarray | None:
    """A configuration hint [rad] checked: ``None``, shape (7,) (inside the model's limits) or, with ``n``, (n, 7).

    Raises:
        InputError: Wrong shape or non-finite values.
    """
    if initial is None:
        return None
    q = np.asarray(initial, dtype=float)
    if q.shape == (7,):
        return arm.check_q(q, "initial")
    if n is not None and q.shape == (n, 7):
        if not np.all(np.isfinite(q)):
            raise InputError("initial (per-sample hints) must be finite")
        return q
    want = "(7,)" if n is None else f"(7,) or ({n}, 7)"
    raise InputError(f"initial must have shape {want} [rad], got {q.shape}")


def finite_rows(recording: Recording, rows: slice = slice(None)) -> np.ndarray:
    """``~recording.missing`` (rows without NaN/inf; of the rows ``rows``), faster: a row with any NaN/inf
    has a non-finite column sum."""
    cols = [recording.hand_position, recording.hand_quaternion, recording.acc_a, recording.acc_b]
    total = cols[0][rows, 0].copy()
    for i, a in enumerate(cols):
        a = a[rows]
        for j in range(1 if i == 0 else 0, a.shape[1]):
            total += a[:, j]
    return np.isfinite(total)


def as_rotations(r: npt.ArrayLike, n: int) -> np.ndarray:
    """Hand rotations base ← hand as an (n, 3, 3) array (one (3, 3) is promoted).

    Raises:
        InputError: Another shape.
    """
    a = np.asarray(r, dtype=float)
    if a.ndim == 2:
        a = a[None]
    if a.shape != (n, 3, 3):
        raise InputError(f"hand_rotation must have shape ({n}, 3, 3) (base <- hand), got {np.shape(r)}")
    return a
