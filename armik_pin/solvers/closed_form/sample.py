"""One sample of the closed form on plain floats: circle, candidate choice, angles (shared by streaming and batch).

- :func:`sample_circle` (backend-generic): wrist centre, swivel circle and the
  two elbow candidates at the measured height.
- :func:`solve_from_state` / :func:`finish_sample`: the whole sample — the
  candidate continuing the previous elbows of the streaming state
  (:func:`~armik_pin.solvers.closed_form.branch.continuing_candidate`),
  or for a first or hinted sample the one whose full solution wins
  (:func:`~armik_pin.solvers.closed_form.branch.prefer_second`), or a held
  swivel — and its angles; the result is a :class:`Sample`.
  :func:`solve_sample`: the same with the history as lists.
- :class:`ClosedFormOptions`: the two tolerances, validated.

Base frame, metres and radians.
"""

from __future__ import annotations

import math

import numpy as np

from ...exceptions import InputError
from .bend import SINGULAR_TOLERANCE, solve_best_bend
from .branch import continuing_candidate, prefer_second
from .flags import FLAG_HEIGHT, FLAG_REACH, FLAG_UNOBSERVABLE, STATUS_OF_FLAGS, solution_flags
from .height import height_from_readings
from ..backends import SCALAR
from .state import LAYOUT, history_state
from .swivel import SWIVEL_TOLERANCE, candidates_kernel, circle_kernel, transport_kernel, wrist_kernel

__all__ = ["ClosedFormOptions", "Sample", "finish_sample", "reference_elbow", "sample_circle", "solve_from_state",
           "solve_sample"]  # fmt: skip

_HAS_E, _M = LAYOUT["has_e"][0], LAYOUT["m"][0]


class ClosedFormOptions:
    """The closed form's tolerances (see :class:`~armik_pin.solvers.closed_form.streaming.AnalyticEstimator`).

    Raises:
        InputError: A tolerance is not a finite non-negative number.
    """

    def __init__(self, swivel_tolerance: float = SWIVEL_TOLERANCE, singular_tolerance: float = SINGULAR_TOLERANCE):
        for name, val in (("swivel_tolerance", swivel_tolerance), ("singular_tolerance", singular_tolerance)):
            if not (isinstance(val, (int, float)) and math.isfinite(val) and val >= 0.0):
                raise InputError(f"{name} must be a finite non-negative number, got {val!r}")
        self.swivel_tolerance = float(swivel_tolerance)
        self.singular_tolerance = float(singular_tolerance)


def reference_elbow(arm, q) -> tuple[float, float, float]:
    """Elbow point of configuration ``q`` minus the shoulder centre (base frame) [m]."""
    e = arm.elbow_position(q) - np.asarray(arm.shoulder_position, dtype=float)
    return (float(e[0]), float(e[1]), float(e[2]))


class Sample:
    """Everything one sample computes (plain floats, base frame).

    Attributes:
        q: The angles [rad] (7-tuple).
        status: Status string; flags: its bits (:mod:`~armik_pin.solvers.closed_form.flags`).
        elbow: Chosen elbow point [m]; m: its unit direction from the circle's centre.
        cands: The two elbow candidates [m].
        branch: Index of the chosen candidate (-1: swivel held).
        swivel: Swivel angle [rad] (0: elbow lowest on the circle).
        height: Measured elbow height above the shoulder [m].
        wrist: Wrist centre [m].
        circ: The swivel circle (``circle_kernel``'s dict).
        acc: The two readings [m/s²] (set by the streaming estimator).
    """

    __slots__ = ("q", "status", "flags", "elbow", "m", "cands", "branch", "swivel", "height", "wrist", "circ", "acc")


def sample_circle(xp, G, p, rot, h):
    """Wrist centre, swivel circle and both elbow candidates of one sample (backend ``xp``).

    ``p`` and ``rot`` (row-major) are the hand pose in the base frame, ``h``
    the elbow height [m].

    Returns:
        (wrist (3), circle, cos psi, sin psi, m0, m1, height clamped, psi)
        (see :func:`armik_pin.solvers.closed_form.swivel.candidates_kernel`).
    """
    wx, wy, wz = wrist_kernel(G, p, rot)
    circ = circle_kernel(xp, G, wx, wy, wz)
    cp, sp, m0, m1, hclamp = candidates_kernel(xp, circ, h)
    return (wx, wy, wz), circ, cp, sp, m0, m1, hclamp, xp.atan2(sp, cp)


def solve_sample(G, opts, ca, cb, p, rot, fa, fb, prev_e, hist, k, prev_m, ref, ref_elbow, ref_point=None,
                 hold=None):  # fmt: skip
    """:func:`solve_from_state` with the history as lists.

    ``prev_e``/``hist``/``k``/``prev_m``: the previous elbow [m], the chosen
    elbows ``(index, elbow)`` of the last samples (oldest first), this
    sample's index and the previous elbow's direction
    (:func:`~armik_pin.solvers.closed_form.state.history_state`); ``prev_e``
    ``None``: a first or hinted sample.
    """
    s = None if prev_e is None else history_state(k, hist, prev_e, prev_m)
    return solve_from_state(G, opts, ca, cb, p, rot, fa, fb, s, ref, ref_elbow, ref_point, hold)


def solve_from_state(G, opts, ca, cb, p, rot, fa, fb, s, ref, ref_elbow, ref_point=None, hold=None) -> Sample:
    """One sample of the estimator (plain floats); see :class:`~armik_pin.solvers.closed_form.streaming.AnalyticEstimator`.

    ``s``: the state vector before the sample (:mod:`~armik_pin.solvers.closed_form.state`,
    a sequence of floats), whose elbows the sample continues; ``None`` (or
    no sample solved yet) for a first or hinted sample. ``ref``: the
    reference angles [rad] of the discrete choices (the previous estimate,
    or its prediction :func:`~armik_pin.solvers.closed_form.branch.reference_history`);
    ``hold``: those the free angle of a singular group keeps (default ``ref``).
    """
    h = height_from_readings(ca, cb, fa, fb)
    wrist, circ, _, _, m0, m1, hclamp, psi0 = sample_circle(SCALAR, G, p, rot, h)
    return finish_sample(G, opts, circ, psi0, m0, m1, hclamp, rot, s, ref, ref_elbow, h, wrist, ref_point, hold)


def finish_sample(G, opts, circ, psi0, m0, m1, hclamp, rot, s, ref, ref_elbow, h, wrist, ref_point=None,
                  hold=None) -> Sample:  # fmt: skip
    """:func:`solve_from_state` from the sample's circle and candidates (:func:`sample_circle`'s outputs) on.

    ``s``: the state vector (continuity and the direction a held swivel
    carries over; ``None`` for a first or hinted sample);
    ``ref_elbow``: the direction a held swivel takes without a previous
    sample (may be a callable giving it); ``ref_point``: see
    :func:`_first_sample_choice`.

    Returns:
        The :class:`Sample` (``acc`` not set).
    """
    continuing = s is not None and s[_HAS_E] > 0.5
    cx, cy, cz = circ["c"]
    rho = circ["rho"]
    n = circ["n"]
    c4, s4m = circ["c4"], circ["s4"]
    tol = opts.singular_tolerance
    flags = FLAG_REACH if circ["reach"] else 0
    if hclamp:
        flags |= FLAG_HEIGHT
    e0 = (cx + rho * m0[0], cy + rho * m0[1], cz + rho * m0[2])
    e1 = (cx + rho * m1[0], cy + rho * m1[1], cz + rho * m1[2])
    if circ["hr"] < opts.swivel_tolerance:
        flags |= FLAG_UNOBSERVABLE
        src = tuple(s[_M : _M + 3]) if continuing else (ref_elbow() if callable(ref_elbow) else ref_elbow)
        m = transport_kernel(SCALAR, circ, *src)
        branch = -1
        sol = solve_best_bend(G, n, m, c4, s4m, rot, ref, tol, False, hold)
    elif continuing:
        branch = continuing_candidate(e0, e1, s)
        m = m0 if branch == 0 else m1
        sol = solve_best_bend(G, n, m, c4, s4m, rot, ref, tol, False, hold)
    else:
        branch, sol = _first_sample_choice(G, circ, e0, e1, m0, m1, rot, ref, tol, ref_point)
        m = m1 if branch else m0
    flags |= solution_flags(sol)
    out = Sample()
    out.q = sol.q
    out.flags = flags
    out.status = STATUS_OF_FLAGS[flags]
    out.m = m
    out.elbow = (cx + rho * m[0], cy + rho * m[1], cz + rho * m[2])
    out.cands = (e0, e1)
    out.branch = branch
    xu, yu = circ["xu"], circ["yu"]
    if branch < 0:
        out.swivel = math.atan2(m[0] * yu[0] + m[1] * yu[1] + m[2] * yu[2], m[0] * xu[0] + m[1] * xu[1] + m[2] * xu[2])
    else:
        out.swivel = -psi0 if branch else psi0
    out.height = h
    out.wrist = wrist
    out.circ = circ
    return out


def _first_sample_choice(G, circ, e0, e1, m0, m1, rot, ref, tol, ref_point):
    """The candidate (0 or 1) of a first or hinted sample and its :class:`~.bend.BendSolution`.

    The candidate whose full solution has the smaller limit violation, then
    is nearer ``ref`` [rad]. With ``ref_point`` (the reference's elbow point
    [m]), the candidate nearer it is solved first; the other one cannot win
    when this one is inside the limits and nearer ``ref`` than any
    configuration with the other elbow can be: the elbow moves at most
    ``l_u |δ|`` per shoulder angle change ``δ``, so a configuration with elbow
    ``e`` is at squared angle distance ``>= |e - e_ref|² / (3 l_u²)`` from
    ``ref`` (the same choice as solving both, at the cost of one).
    """
    n, c4, s4m = circ["n"], circ["c4"], circ["s4"]
    if ref_point is not None:
        px, py, pz = ref_point
        dx, dy, dz = e0[0] - px, e0[1] - py, e0[2] - pz
        d0 = dx * dx + dy * dy + dz * dz  # sq_distance, written out
        dx, dy, dz = e1[0] - px, e1[1] - py, e1[2] - pz
        d1 = dx * dx + dy * dy + dz * dz
        first = 0 if d0 <= d1 else 1
        sf = solve_best_bend(G, n, m1 if first else m0, c4, s4m, rot, ref, tol)
        bound = (d0 if first else d1) / (3.0 * G.l_u * G.l_u)
        if sf.violation <= 0.0 and sf.distance < bound:
            return first, sf
        if first:
            sa, sb = solve_best_bend(G, n, m0, c4, s4m, rot, ref, tol), sf
        else:
            sa, sb = sf, solve_best_bend(G, n, m1, c4, s4m, rot, ref, tol)
    else:
        sa = solve_best_bend(G, n, m0, c4, s4m, rot, ref, tol)
        sb = solve_best_bend(G, n, m1, c4, s4m, rot, ref, tol)
    take_b, _ = prefer_second(SCALAR, sa.violation, sa.distance, sb.violation, sb.distance)
    return (1, sb) if take_b else (0, sa)
