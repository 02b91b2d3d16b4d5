"""The closed form when the elbow is known: :func:`angles_from_elbow`, :func:`angles_from_swivel`.

For an elbow point (e.g. from markers) or an elbow direction from the swivel
circle's centre, the seven angles by the kernels of
:mod:`~armik_pin.solvers.closed_form.bend` (vectorised, with the samples
whose choices depend on the previous one redone in order), and the
plain-float twin :func:`solve_swivel_sample` (``robust``'s streaming step).
Base frame, metres, radians.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from ...exceptions import InputError
from ...inputs import as_rotations
from .bend import SINGULAR_TOLERANCE, solve_best_bend, solve_best_bend_vector
from .flags import FLAG_MISSING, FLAG_REACH, FLAG_UNOBSERVABLE, SOLUTION_FLAGS, solution_flags, solution_flags_vector, status_array
from .sample import ClosedFormOptions
from ..backends import SCALAR, VECTOR
from .swivel import SWIVEL_TOLERANCE, Geometry, as_points, circle_at, circle_kernel, geometry, transport_kernel

__all__ = ["angles_from_elbow", "angles_from_swivel", "solve_swivel_sample"]


def angles_from_elbow(
    arm, elbow: npt.ArrayLike, wrist: npt.ArrayLike, hand_rotation: npt.ArrayLike,
    previous: npt.ArrayLike | None = None, singular_tolerance: float = SINGULAR_TOLERANCE,
) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Closed-form joint angles when the elbow position is known (e.g. from markers).

    Only the elbow's swivel direction is used: the elbow is projected onto
    the swivel circle of the wrist (so a marker a little off the joint
    centre, or segment lengths a little off, still give a consistent
    configuration). The hand position enters through ``wrist``.

    Args:
        arm: The arm model.
        elbow: Elbow points in the base frame [m], shape (N, 3).
        wrist: Wrist centres in the base frame [m], shape (N, 3).
        hand_rotation: Hand orientation base ← hand, shape (N, 3, 3).
        previous: Reference configuration [rad] for the free choices
            (elbow bend, Euler branch on a limit tie, free angle at a
            singularity): (7,) for the first sample (then each sample
            refers to the one before), (N, 7) per sample, or ``None`` (the
            limits' centre first).
        singular_tolerance: See :class:`AnalyticEstimator`.

    Returns:
        (q [rad] shape (N, 7), status (N,)): ``missing`` (non-finite input,
        NaN out), ``reach_clamped``, ``swivel_unobservable`` (elbow on the
        shoulder-wrist line: no swivel direction; the circle's lowest point
        is used), ``euler_singular`` or ``ok``.
    """
    e = as_points(elbow, "elbow")
    return _angles_from_direction(arm, e - np.asarray(geometry(arm).s), wrist, hand_rotation, previous,
                                  singular_tolerance, "elbow")  # fmt: skip


def angles_from_swivel(
    arm,
    wrist: npt.ArrayLike,
    direction: npt.ArrayLike,
    hand_rotation: npt.ArrayLike,
    previous: npt.ArrayLike | None = None,
    singular_tolerance: float = SINGULAR_TOLERANCE,
    limit_slack: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form joint angles for a given swivel direction of the elbow.

    The same solution as :func:`angles_from_elbow`, with the elbow given by
    its direction from the swivel circle's centre instead of a point, so it
    stays defined for a straight arm (circle of radius 0), where the
    direction still fixes the upper arm's roll about the shoulder-wrist line.

    Args:
        arm: The arm model.
        wrist: Wrist centres in the base frame [m], shape (N, 3).
        direction: Elbow directions in the base frame, shape (N, 3) (any
            length; the component along the shoulder-wrist line is ignored).
        hand_rotation: Hand orientation base ← hand, shape (N, 3, 3).
        previous: As in :func:`angles_from_elbow`.
        singular_tolerance: See :class:`AnalyticEstimator`.
        limit_slack: Violations of the joint limits by less than this [rad]
            count as none in the discrete choices (so the solution nearest
            ``previous`` wins over one that is inside the limits only because
            the other overshoots a little); each range stays under a full turn.

    Returns:
        (q [rad] shape (N, 7), status (N,)) as in :func:`angles_from_elbow`.
    """
    if not (isinstance(limit_slack, (int, float)) and math.isfinite(limit_slack) and limit_slack >= 0.0):
        raise InputError(f"limit_slack must be a finite non-negative angle [rad], got {limit_slack!r}")
    return _angles_from_direction(arm, as_points(direction, "direction"), wrist, hand_rotation, previous,
                                  singular_tolerance, "direction", float(limit_slack))  # fmt: skip


def _angles_from_direction(arm, d_all, wrist, hand_rotation, previous, singular_tolerance, name, slack=0.0):
    """Common body of :func:`angles_from_elbow` and :func:`angles_from_swivel` (``d_all``: (N, 3))."""
    w = as_points(wrist, "wrist")
    n = d_all.shape[0]
    if w.shape[0] != n:
        raise InputError(f"wrist has {w.shape[0]} samples, {name} has {n}")
    r_all = as_rotations(hand_rotation, n)
    G = geometry(arm, slack)
    ClosedFormOptions(SWIVEL_TOLERANCE, singular_tolerance)  # validates singular_tolerance
    prev = None
    if previous is not None:
        prev = np.asarray(previous, dtype=float)
        if prev.shape not in ((7,), (n, 7)) or not np.all(np.isfinite(prev)):
            raise InputError(f"previous must be finite with shape (7,) or ({n}, 7) [rad], got {prev.shape}")
    valid = np.all(np.isfinite(d_all), axis=1) & np.all(np.isfinite(w), axis=1) & np.all(np.isfinite(r_all), axis=(1, 2))
    q_out = np.full((n, 7), np.nan)
    flags = np.full(n, FLAG_MISSING, dtype=np.int64)
    ci = np.flatnonzero(valid)
    if ci.size:
        _solve_valid(G, d_all[ci].T.copy(), w[ci].T.copy(), r_all[ci], prev, ci, singular_tolerance, q_out, flags)
    return q_out, status_array(flags)


def _solve_valid(G, d, wt, r, prev, ci, singular_tolerance, q_out, flags) -> None:
    """The samples ``ci`` (directions ``d`` and wrists ``wt`` (3, n), rotations ``r`` (n, 3, 3)) into ``q_out``, ``flags``."""
    per_sample = prev is not None and prev.ndim == 2
    rot = r.reshape(-1, 9).T.copy()
    rot = tuple(rot[k] for k in range(9))
    circ = circle_kernel(VECTOR, G, wt[0], wt[1], wt[2])
    nx, ny, nz = circ["n"]
    dn = d[0] * nx + d[1] * ny + d[2] * nz
    px, py, pz = d[0] - dn * nx, d[1] - dn * ny, d[2] - dn * nz
    on_line = np.sqrt(px * px + py * py + pz * pz) <= 1e-9
    m = transport_kernel(VECTOR, circ, d[0], d[1], d[2])
    ref = tuple(np.ascontiguousarray(prev[ci, k]) for k in range(7)) if per_sample else G.centre
    sol = solve_best_bend_vector(G, circ["n"], m, circ["c4"], circ["s4"], rot, ref, singular_tolerance)
    ss, ds = sol.shoulder_singular, sol.distal_singular
    q_out[ci] = np.column_stack(sol.q)
    flags[ci] = (np.where(circ["reach"], FLAG_REACH, 0) | np.where(on_line, FLAG_UNOBSERVABLE, 0)
                 | solution_flags_vector(ss, ds, sol.missed))  # fmt: skip
    redo = ss | ds if per_sample else (ss | ds | sol.tie)
    if any(G.wide):
        redo[:] = True
    first_ref = tuple(float(x) for x in prev) if (prev is not None and not per_sample) else G.centre
    for j in np.flatnonzero(redo):
        i = int(ci[j])
        if per_sample:
            r_ = tuple(float(x) for x in prev[i])
        elif j > 0:
            r_ = tuple(q_out[int(ci[j - 1])].tolist())
        else:
            r_ = first_ref
        s = solve_best_bend(
            G, circle_at(circ, j)["n"], tuple(float(c[j]) for c in m), float(circ["c4"][j]),
            float(circ["s4"][j]), tuple(float(c[j]) for c in rot), r_, singular_tolerance,
        )  # fmt: skip
        q_out[i] = s.q
        flags[i] = (flags[i] & ~SOLUTION_FLAGS) | solution_flags(s)


def solve_swivel_sample(G: Geometry, circ: dict, direction, rot, ref, singular_tolerance: float = SINGULAR_TOLERANCE):
    """Closed-form angles of one sample for a given elbow direction (plain floats, streaming use).

    The scalar twin of :func:`angles_from_swivel` (the same kernels and choices).

    Args:
        G: The arm's constants (:func:`~armik_pin.solvers.closed_form.swivel.geometry`).
        circ: The sample's swivel circle (``circle_kernel(SCALAR, G, *wrist)``, base frame).
        direction: Elbow direction (3 floats, base frame; projected on the circle's plane).
        rot: Hand rotation base ← hand, 9 floats row-major.
        ref: Reference angles [rad] (7 floats) for the free choices (the previous sample's).
        singular_tolerance: See :class:`AnalyticEstimator`.

    Returns:
        (q: 7-tuple [rad], shoulder singular: bool, distal singular: bool).
    """
    m = transport_kernel(SCALAR, circ, *direction)
    sol = solve_best_bend(G, circ["n"], m, circ["c4"], circ["s4"], rot, ref, singular_tolerance)
    return sol.q, bool(sol.shoulder_singular), bool(sol.distal_singular)
