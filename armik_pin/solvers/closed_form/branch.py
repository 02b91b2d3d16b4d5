"""The closed form's discrete choices: which solution, which elbow candidate (each rule once).

- **Between two solutions** (elbow bends, the two triples of a three-axis
  group, the two elbow candidates of a hinted sample): the smaller limit
  violation wins; on a tie (within :data:`TIE_TOLERANCE`) the one nearer the
  reference (:func:`prefer_second`, :func:`pick_solution`).
- **Between the two elbow candidates of a continuing sequence**: the one
  nearest the elbow extrapolated from the last chosen elbows
  (:func:`elbow_prediction`, :func:`continuity_choice`,
  :func:`continuing_candidate`; vectorised over a block: :func:`continuing_samples`).
- **The reference of the discrete choices** in a sequence: the previous
  estimates extrapolated to this sample (:func:`reference_history`,
  :func:`reference_extrapolation`).

The histories are read from the streaming state vector
(:mod:`~armik_pin.solvers.closed_form.state`), one copy of each rule for
every backend (the compiled kernels and the Python ones);
:func:`nearest_candidate` and :func:`sequence_reference` are the same rules
on the histories as lists (the batch's sequential samples). Elbow points in
metres (base frame), angles in radians.
"""

from __future__ import annotations

import math

import numpy as np

from ..backends import SCALAR, VECTOR
from .state import ELBOW_SLOTS, ESTIMATE_SLOTS, HISTORY_SPAN, LAYOUT, history_state, history_valid

__all__ = [
    "HISTORY_SPAN",
    "TIE_TOLERANCE",
    "continuing_candidate",
    "continuing_samples",
    "continuity_choice",
    "elbow_prediction",
    "history_samples",
    "history_table",
    "nearest_candidate",
    "pick_solution",
    "prefer_second",
    "reference_extrapolation",
    "reference_history",
    "sequence_reference",
    "sq_distance",
]

_TWO_PI = 2.0 * math.pi
_PI = math.pi

#: Limit violations [rad] closer than this count as equal (a tie).
TIE_TOLERANCE = 1e-9


def prefer_second(xp, va, da, vb, db):
    """Whether solution b wins over a: smaller violation ``v`` [rad], on a tie smaller distance ``d`` [rad²].

    Returns:
        (take b, tie) (bools, arrays or expressions of backend ``xp``).
    """
    tie = xp.abs(va - vb) <= TIE_TOLERANCE
    return xp.where(tie, db < da, vb < va), tie


def pick_solution(xp, qa, va, da, qb, vb, db):
    """The better of two solutions ``(q, violation, distance)`` by :func:`prefer_second`.

    Returns:
        (q, violation, distance, tie) of the winner.
    """
    take_b, tie = prefer_second(xp, va, da, vb, db)
    if not xp.vector:
        return (qb, vb, db, tie) if take_b else (qa, va, da, tie)
    q = tuple(xp.where(take_b, b, a) for a, b in zip(qa, qb))
    return q, xp.where(take_b, vb, va), xp.where(take_b, db, da), tie


_K, _NQ, _E = LAYOUT["k"][0], LAYOUT["nq"][0], LAYOUT["e"][0]


def elbow_prediction(xp, s):
    """The elbow predicted at the next sample of state ``s`` [m], the previous elbow [m] and the threshold [m].

    Polynomial extrapolation (Lagrange, in sample index) of the chosen elbows
    of the last observable samples (the history of ``s``,
    :mod:`~armik_pin.solvers.closed_form.state`, cut to
    :data:`~armik_pin.solvers.closed_form.state.HISTORY_SPAN`): quadratic
    with three (weights 1, -3, 3 for consecutive samples, exactly), linear
    with two, else the previous elbow. The threshold of
    :func:`continuity_choice` is twice the elbow's motion per sample (the
    smaller of the last two steps), -1 without two elbows.

    Args:
        xp: Backend (any: with a vector backend, both extrapolations are
            evaluated and the denominators of an unused one guarded; plain
            floats evaluate only the one that applies).
        s: The state vector (a sequence of :data:`~armik_pin.solvers.closed_form.state.NS` scalars).

    Returns:
        (prediction (3), previous elbow (3), threshold).
    """
    k = s[_K]
    _, v1, v2 = history_valid(xp, s)
    (tc_, c_), (tb_, b_), (ta_, a_) = ELBOW_SLOTS  # newest first: c newest
    ta, tb, tc = s[ta_], s[tb_], s[tc_]
    a, b, c = s[a_ : a_ + 3], s[b_ : b_ + 3], s[c_ : c_ + 3]
    prev = tuple(s[_E : _E + 3])
    if xp.vector:
        step = _step(xp, v1, tb, tc, b, c)
        step3 = xp.minimum(_step(xp, v2, ta, tb, a, b), step)
        linear = xp.where3(v1, _linear(xp, v1, k, tb, tc, b, c), prev)
        pred = xp.where3(v2, _quadratic(xp, v2, k, ta, tb, tc, a, b, c), linear)
        return pred, prev, xp.where(v2, 2.0 * step3, xp.where(v1, 2.0 * step, -1.0))
    # plain floats: only the extrapolation that applies (the same formulas, no guard needed)
    if v2:
        step3 = xp.minimum(_step(xp, None, ta, tb, a, b), _step(xp, None, tb, tc, b, c))
        return _quadratic(xp, None, k, ta, tb, tc, a, b, c), prev, 2.0 * step3
    if v1:
        return _linear(xp, None, k, tb, tc, b, c), prev, 2.0 * _step(xp, None, tb, tc, b, c)
    return prev, prev, -1.0


def _quadratic(xp, ok, k, ta, tb, tc, a, b, c):
    """The quadratic through ``a``, ``b``, ``c`` [m] at indices ``ta < tb < tc``, at ``k`` (Lagrange).

    ``ok``: where the indices are those of valid entries (elsewhere the
    denominators are replaced by 1, so every operand of a ``where`` is
    finite); ``None``: valid everywhere, no guard.
    """
    d1, d2, d3 = (ta - tb) * (ta - tc), (tb - ta) * (tb - tc), (tc - ta) * (tc - tb)
    if ok is not None:
        d1, d2, d3 = xp.where(ok, d1, 1.0), xp.where(ok, d2, 1.0), xp.where(ok, d3, 1.0)
    w1, w2, w3 = (k - tb) * (k - tc) / d1, (k - ta) * (k - tc) / d2, (k - ta) * (k - tb) / d3
    return (w1 * a[0] + w2 * b[0] + w3 * c[0], w1 * a[1] + w2 * b[1] + w3 * c[1], w1 * a[2] + w2 * b[2] + w3 * c[2])


def _linear(xp, ok, k, tb, tc, b, c):
    """The line through ``b``, ``c`` [m] at indices ``tb < tc``, at ``k`` (``ok`` as :func:`_quadratic`)."""
    dt = tb - tc if ok is None else xp.where(ok, tb - tc, 1.0)
    u1 = (k - tc) / dt
    u2 = (k - tb) / -dt
    return (u1 * b[0] + u2 * c[0], u1 * b[1] + u2 * c[1], u1 * b[2] + u2 * c[2])


def _step(xp, ok, t0, t1, p0, p1):
    """The motion per sample [m] from ``p0`` at index ``t0`` to ``p1`` at ``t1`` (``ok`` as :func:`_quadratic`)."""
    return xp.sqrt(sq_distance(*p0, *p1)) / (t1 - t0 if ok is None else xp.where(ok, t1 - t0, 1.0))


def continuing_candidate(e0, e1, s) -> int:
    """Index of the candidate that continues the motion of state ``s`` (plain floats, the scalar backend).

    The candidate nearest the elbow :func:`elbow_prediction` predicts, by the
    rule of :func:`continuity_choice`. So a pass through the top or bottom of
    the circle, where the two candidates meet, is followed, also across
    missing samples.

    Args:
        e0, e1: The two candidates [m] (3 floats each).
        s: The state vector (:mod:`~armik_pin.solvers.closed_form.state`) before the sample.
    """
    pred, prev, threshold = elbow_prediction(SCALAR, s)
    return 1 if continuity_choice(SCALAR, e0, e1, pred, prev, threshold) else 0


def nearest_candidate(e0, e1, prev_e, hist, k) -> int:
    """:func:`continuing_candidate` at sample index ``k`` of the history as lists (plain floats).

    ``prev_e``: the previous elbow [m]; ``hist``: ``(index, elbow)`` of the
    last (up to three) chosen elbows of observable samples, oldest first.
    """
    return continuing_candidate(e0, e1, history_state(k, hist, prev_e))


def continuity_choice(xp, e0, e1, pred, prev, threshold):
    """Whether candidate 1 (not 0) continues the motion: the rule of :func:`continuing_candidate` (backend ``xp``).

    The candidate nearest the prediction ``pred`` [m] wins, except where the
    two candidates' distances to the previous elbow ``prev`` [m] differ by
    more than ``threshold`` [m] (twice the elbow's motion per sample): then
    the candidate nearest ``prev``. The elbow cannot jump to the far side of
    the circle between two samples, and an extrapolation through one wrong
    choice (which would swing the prediction across the circle and make the
    choice oscillate) is not trusted; for a smooth history both rules pick
    the same candidate. A negative ``threshold`` (no motion history: ``pred``
    is ``prev``) leaves the prediction alone.

    Args:
        xp: Backend.
        e0, e1: The candidates (3 components each) [m].
        pred: Predicted elbow [m].
        prev: Previous elbow [m].
        threshold: [m], or negative.

    Returns:
        bool (array or expression of the backend).
    """
    lab = sq_distance(*e0, *pred) > sq_distance(*e1, *pred)
    s0 = sq_distance(*e0, *prev)
    s1 = sq_distance(*e1, *prev)
    if not xp.vector:
        near = s0 > s1
        if near == lab or threshold < 0.0:  # both rules agree (the common case): no need for the motion scale
            return lab
        return near if abs(math.sqrt(s0) - math.sqrt(s1)) > threshold else lab
    far = xp.logic_and(threshold >= 0.0, xp.abs(xp.sqrt(s0) - xp.sqrt(s1)) > threshold)
    return xp.where(far, s0 > s1, lab)


def reference_history(xp, s, first):
    """The estimates the reference of the next sample of state ``s`` extrapolates: ``(a, b, c, order)``.

    ``a, b, c``: the last three estimates [rad] (newest first; 7 each;
    ``a`` is ``first``, the hint of a first sample, before any estimate);
    ``order``: 2 (three consecutive estimates before this sample), 1 (two),
    else 0 (``a`` alone: the previous estimate). What
    :func:`reference_extrapolation` takes; ``b`` and ``c`` are read only by
    the orders that use them.

    Args:
        xp: Backend.
        s: The state vector (a sequence of :data:`~armik_pin.solvers.closed_form.state.NS` scalars).
        first: 7 angles [rad].
    """
    k, nq = s[_K], s[_NQ]
    (t0, a0), (t1, b0), (t2, c0) = ESTIMATE_SLOTS
    lin = xp.logic_and(xp.logic_and(nq >= 2, s[t0] == k - 1.0), s[t1] == k - 2.0)
    quad = xp.logic_and(lin, xp.logic_and(nq >= 3, s[t2] == k - 3.0))
    order = xp.where(quad, 2.0, xp.where(lin, 1.0, 0.0))
    a = xp.where3(nq >= 1, tuple(s[a0 : a0 + 7]), tuple(first))
    return a, tuple(s[b0 : b0 + 7]), tuple(s[c0 : c0 + 7]), order


def sequence_reference(hist, k: int, first):
    """The references of sample ``k``'s discrete choices in a sequence: ``(ref, hold)`` [rad] (7 floats each).

    ``hist``: ``(sample index, q)`` of the last (up to three) estimates,
    oldest first; ``first``: the hint of a first sample. ``hold`` (what the
    free angle of a singular group keeps) is the previous estimate; ``ref``
    (what the choices between solutions are nearest to) is its extrapolation
    to sample ``k`` (:func:`reference_history`, :func:`reference_extrapolation`).
    Where the two solutions of a non-orthogonal three-axis group meet
    (``q2`` crossing ``gamma``, :func:`~armik_pin.solvers.closed_form.euler.euler_solutions`)
    they are equally near the previous estimate; the motion's continuation
    tells which one the arm moves on to (as the elbow's extrapolation does
    for the two candidates).
    """
    a, b, c, order = reference_history(SCALAR, history_state(k, q_hist=hist), first)
    return reference_extrapolation(SCALAR, a, b, c, order), a


def reference_extrapolation(xp, a, b, c, order):
    """Estimates ``a, b, c`` [rad] (newest first) extrapolated one sample on, in sample index (backend ``xp``).

    ``order`` 2: quadratic, ``3a - 3b + c``; 1: linear, ``2a - b``; 0: ``a``
    (differences wrapped to [-π, π)). With the scalar backend ``order`` is an
    int; else a number or expression chosen per sample.

    Returns:
        7 angles [rad].
    """
    pi, tp, mod = _PI, _TWO_PI, xp.mod
    if not xp.vector:
        if order == 0:
            return a
        if order == 1:
            return tuple(x + (mod(x - y + pi, tp) - pi) for x, y in zip(a, b))
        return tuple(x + 2.0 * (mod(x - y + pi, tp) - pi) - (mod(y - z + pi, tp) - pi) for x, y, z in zip(a, b, c))
    out = []
    for x, y, z in zip(a, b, c):
        d1 = mod(x - y + pi, tp) - pi
        quad = x + 2.0 * d1 - (mod(y - z + pi, tp) - pi)
        out.append(xp.where(order == 2, quad, xp.where(order == 1, x + d1, x)))
    return tuple(out)


def sq_distance(ax, ay, az, bx, by, bz):
    """Squared distance [m²] of two points given by components (floats or arrays)."""
    dx, dy, dz = ax - bx, ay - by, az - bz
    return dx * dx + dy * dy + dz * dz


def history_samples(gap, unobservable) -> np.ndarray:
    """Samples of a block whose last three predecessors in the block are observable and consecutive with it.

    For those, the history of :func:`nearest_candidate` is exactly the three
    previous samples' chosen elbows (vectorised rule: :func:`continuing_samples`,
    :func:`history_table`).

    Args:
        gap: (N,) bool, a sample missing before this one.
        unobservable: (N,) bool, swivel held.

    Returns:
        (N,) bool (the first three samples are never marked).
    """
    nc = unobservable.shape[0]
    out = np.zeros(nc, dtype=bool)
    if nc > 3:
        out[3:] = (~gap[3:] & ~gap[2:-1] & ~gap[1:-2] & ~unobservable[3:] & ~unobservable[2:-1] & ~unobservable[1:-2]
                   & ~unobservable[:-3])  # fmt: skip
    return out


def _history_choice(h3, h2, h1, c0, c1):
    """The rule of :func:`nearest_candidate` with the chosen elbows ``h3, h2, h1`` of the three consecutive
    previous samples (oldest first) and the candidates ``c0, c1`` (components, arrays): whether 1 wins."""
    # elbow_prediction's extrapolation of three consecutive samples (indices 0, 1, 2 to 3: weights 1, -3, 3)
    pred = _quadratic(VECTOR, None, 3.0, 0.0, 1.0, 2.0, h3, h2, h1)
    step = np.minimum(_step(VECTOR, None, 0.0, 1.0, h3, h2), _step(VECTOR, None, 1.0, 2.0, h2, h1))
    return continuity_choice(VECTOR, c0, c1, pred, h1, 2.0 * step)


def continuing_samples(e0, e1, gap, unobservable) -> np.ndarray:
    """Samples of a block whose candidate :func:`nearest_candidate` keeps, whatever the history's branch (vectorised).

    A sample qualifies when it and the three before it are observable and
    consecutive (no gap, :func:`history_samples`) and, with the history on
    either branch (the same one for the three previous samples), the rule of
    :func:`nearest_candidate` picks the candidate of that branch: then the
    branch carries on from the previous samples and the sample needs no
    sequential work.

    Args:
        e0, e1: The two candidates' components [m] (3 arrays (N,) each).
        gap: (N,) bool, a sample missing before this one.
        unobservable: (N,) bool, swivel held.

    Returns:
        (N,) bool (the first three samples are never marked).
    """
    out = history_samples(gap, unobservable)
    if out.shape[0] <= 3:
        return out
    ok = out[3:]
    c0 = tuple(c[3:] for c in e0)
    c1 = tuple(c[3:] for c in e1)
    for lab, eb in ((0, e0), (1, e1)):
        h3, h2, h1 = (tuple(c[sl] for c in eb) for sl in (slice(None, -3), slice(1, -2), slice(2, -1)))
        pick1 = _history_choice(h3, h2, h1, c0, c1)
        ok &= pick1 if lab else ~pick1
    return out


def history_table(e0, e1, rows) -> np.ndarray:
    """The choice of :func:`nearest_candidate` at samples ``rows`` of a block for each of the eight histories.

    Args:
        e0, e1: The two candidates' components [m] (3 arrays (N,) each).
        rows: (M,) indices of samples marked by :func:`history_samples`.

    Returns:
        (M,) int: bit ``4 l3 + 2 l2 + l1`` is the candidate chosen (0 or 1)
        when the samples ``k - 3``, ``k - 2``, ``k - 1`` chose ``l3, l2, l1``.
    """
    if not rows.size:
        return np.zeros(0, dtype=np.int64)
    code = np.arange(8)[:, None]  # the eight histories at once: arrays (8, M)

    def chosen(back: int, shift: int):
        lab = (code[:, 0] >> shift) & 1
        return tuple(np.stack((e0[d][rows - back], e1[d][rows - back]))[lab] for d in range(3))

    h3, h2, h1 = chosen(3, 2), chosen(2, 1), chosen(1, 0)
    c0, c1 = (tuple(c[rows] for c in e) for e in (e0, e1))
    return (_history_choice(h3, h2, h1, c0, c1).astype(np.int64) << code).sum(axis=0)
