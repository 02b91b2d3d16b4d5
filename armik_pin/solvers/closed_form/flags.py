"""The closed form's per-sample flag bits and the one table from flags to status strings.

``Estimate.extra["flags"]`` of method ``analytic`` holds these bits; the
status of a sample is the first that applies (:func:`status_of_flags`):
``missing``, ``reach_clamped`` (wrist out of reach, or a hand rotation a
non-orthogonal three-axis group cannot reach), ``swivel_unobservable``,
``height_clamped``, ``euler_singular``, else ``ok`` (see
:data:`armik_pin.result.STATUSES`).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "FLAG_DISTAL_SINGULAR",
    "FLAG_HEIGHT",
    "FLAG_MISSING",
    "FLAG_REACH",
    "FLAG_ROTATION",
    "FLAG_SHOULDER_SINGULAR",
    "FLAG_UNOBSERVABLE",
    "SOLUTION_FLAGS",
    "STATUS_ARRAY",
    "STATUS_OF_FLAGS",
    "circle_flags",
    "solution_flags",
    "solution_flags_vector",
    "status_array",
    "status_of_flags",
]

#: Wrist out of the elbow's reach (clamped along the shoulder-wrist line).
FLAG_REACH = 1
#: Swivel circle's half vertical range below the swivel tolerance (swivel held).
FLAG_UNOBSERVABLE = 2
#: Measured height outside the circle's vertical range (nearest point used).
FLAG_HEIGHT = 4
#: Shoulder three-axis group singular.
FLAG_SHOULDER_SINGULAR = 8
#: Distal (wrist) three-axis group singular.
FLAG_DISTAL_SINGULAR = 16
#: Non-finite or implausible input (NaN out).
FLAG_MISSING = 32
#: Hand rotation out of the reach of a non-orthogonal three-axis group.
FLAG_ROTATION = 64

#: The flags a sample's solution (not its circle) sets.
SOLUTION_FLAGS = FLAG_SHOULDER_SINGULAR | FLAG_DISTAL_SINGULAR | FLAG_ROTATION


def status_of_flags(flags: int) -> str:
    """The status string of a combination of flag bits (first that applies, see the module)."""
    if flags & FLAG_MISSING:
        return "missing"
    if flags & (FLAG_REACH | FLAG_ROTATION):
        return "reach_clamped"
    if flags & FLAG_UNOBSERVABLE:
        return "swivel_unobservable"
    if flags & FLAG_HEIGHT:
        return "height_clamped"
    if flags & (FLAG_SHOULDER_SINGULAR | FLAG_DISTAL_SINGULAR):
        return "euler_singular"
    return "ok"


#: :func:`status_of_flags` of every combination of the flag bits (the streaming step's lookup).
STATUS_OF_FLAGS = tuple(status_of_flags(f) for f in range(128))

#: :data:`STATUS_OF_FLAGS` as an array (the batch's lookup: :func:`status_array`).
STATUS_ARRAY = np.array(STATUS_OF_FLAGS)


def status_array(flags: np.ndarray) -> np.ndarray:
    """``STATUS_ARRAY[flags]``: the status strings of an array of flag bits (``np.take``: 2-3x faster
    than indexing for a string array)."""
    return np.take(STATUS_ARRAY, flags)


def solution_flags(sol) -> int:
    """The flags one scalar solution carries (:class:`~armik_pin.solvers.closed_form.bend.BendSolution`):
    singular groups, a missed rotation."""
    return ((FLAG_SHOULDER_SINGULAR if sol.shoulder_singular else 0) | (FLAG_DISTAL_SINGULAR if sol.distal_singular else 0)
            | (FLAG_ROTATION if sol.missed > 0.0 else 0))  # fmt: skip


def solution_flags_vector(shoulder_singular, distal_singular, missed) -> np.ndarray:
    """:func:`solution_flags` of vectorised solutions ((N,) arrays; missed rotation [rad])."""
    return (np.where(shoulder_singular, FLAG_SHOULDER_SINGULAR, 0) | np.where(distal_singular, FLAG_DISTAL_SINGULAR, 0)
            | np.where(missed > 0.0, FLAG_ROTATION, 0))  # fmt: skip


def circle_flags(circ: dict, height_clamped, unobservable) -> np.ndarray:
    """The flags a sample's swivel circle sets (vectorised): reach, height clamped, swivel unobservable."""
    return (
        np.where(circ["reach"], FLAG_REACH, 0)
        | np.where(height_clamped, FLAG_HEIGHT, 0)
        | np.where(unobservable, FLAG_UNOBSERVABLE, 0)
    )
