"""The closed form's discrete choices: which solution, which elbow candidate (each rule once).

- **Between two solutions** (elbow bends, the two triples of a three-axis
  group, the two elbow candidates of a hinted sample): the smaller limit
  violation wins; on a tie (within :data:`TIE_TOLERANCE`) the one nearer the
  reference (:func:`prefer_second`, :func:`pick_solution`).
- **Between the two elbow candidates of a continuing sequence**: the one
  nearest the elbow extrapolated from the last chosen elbows
  (:func:`nearest_candidate`; vectorised over a block: :func:`continuing_samples`).
- **The reference of the discrete choices** in a sequence: the previous
  estimates extrapolated to this sample (:func:`sequence_reference`).

Elbow points in metres (base frame), angles in radians.
"""

from __future__ import annotations

import math

import numpy as np

from ..backends import SCALAR, VECTOR, sdot

__all__ = [
    "HISTORY_SPAN",
    "TIE_TOLERANCE",
    "continuing_samples",
    "continuity_choice",
    "history_samples",
    "history_table",
    "min_step",
    "nearest_candidate",
    "pick_solution",
    "predicted_elbow",
    "prefer_second",
    "reference_extrapolation",
    "sequence_history",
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


#: Chosen elbows at most this many samples old are extrapolated (across missing samples).
HISTORY_SPAN = 10


def min_step(hist) -> float:
    """The elbow's motion per sample [m]: the smaller of the last two steps of ``hist`` (two or three entries)."""
    (ta, a), (tb, b) = hist[-2], hist[-1]
    step = sq_distance(*a, *b) ** 0.5 / (tb - ta)
    if len(hist) < 3:
        return step
    t0, z = hist[-3]
    return min(sq_distance(*z, *a) ** 0.5 / (ta - t0), step)


def nearest_candidate(e0, e1, prev_e, hist, k) -> int:
    """Index of the candidate that continues the motion at sample index ``k`` (plain floats).

    The elbow is predicted by polynomial extrapolation (Lagrange, in sample
    index) of the chosen elbows of the last observable samples in ``hist``
    (``(index, elbow)``, oldest first; quadratic with three, linear with
    two), else taken as the previous elbow (:func:`predicted_elbow`); the
    candidate nearest the prediction wins (:func:`continuity_choice`). So a
    pass through the top or bottom of the circle, where the two candidates
    meet, is followed, also across missing samples.
    """
    pred, threshold = predicted_elbow(prev_e, hist, k)
    return 1 if continuity_choice(SCALAR, e0, e1, pred, prev_e, threshold) else 0


def predicted_elbow(prev_e, hist, k: int):
    """The elbow predicted at sample ``k`` [m] and the threshold of :func:`continuity_choice` [m].

    ``hist``: ``(index, elbow)`` of the last (up to three) chosen elbows of
    observable samples, oldest first; ``prev_e``: the previous elbow. The
    threshold is twice the elbow's motion per sample (the smaller of the last
    two steps, :func:`min_step`), -1 without two elbows in ``hist``.

    Returns:
        (prediction (3 floats), threshold).
    """
    n = len(hist)
    if n < 2:
        return prev_e, -1.0
    if n == 3:
        (t1, a), (t2, b), (t3, c) = hist
        if t3 == k - 1 and t1 == k - 3:
            w1, w2, w3 = 1.0, -3.0, 3.0  # consecutive samples (what the formula gives exactly)
        else:
            t = float(k)
            w1 = (t - t2) * (t - t3) / ((t1 - t2) * (t1 - t3))
            w2 = (t - t1) * (t - t3) / ((t2 - t1) * (t2 - t3))
            w3 = (t - t1) * (t - t2) / ((t3 - t1) * (t3 - t2))
        pred = (w1 * a[0] + w2 * b[0] + w3 * c[0], w1 * a[1] + w2 * b[1] + w3 * c[1], w1 * a[2] + w2 * b[2] + w3 * c[2])
    else:
        t = float(k)
        (t1, a), (t2, b) = hist
        w1 = (t - t2) / (t1 - t2)
        w2 = (t - t1) / (t2 - t1)
        pred = (w1 * a[0] + w2 * b[0], w1 * a[1] + w2 * b[1], w1 * a[2] + w2 * b[2])
    return pred, 2.0 * min_step(hist)


def continuity_choice(xp, e0, e1, pred, prev, threshold):
    """Whether candidate 1 (not 0) continues the motion: the rule of :func:`nearest_candidate` (backend ``xp``).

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


def sequence_reference(hist, k: int, first):
    """The references of sample ``k``'s discrete choices in a sequence: ``(ref, hold)`` [rad] (7 floats each).

    ``hist``: ``(sample index, q)`` of the last (up to three) estimates,
    oldest first; ``first``: the hint of a first sample. ``hold`` (what the
    free angle of a singular group keeps) is the previous estimate; ``ref``
    (what the choices between solutions are nearest to) is its extrapolation
    to sample ``k`` (:func:`sequence_history`, :func:`reference_extrapolation`).
    Where the two solutions of a non-orthogonal three-axis group meet
    (``q2`` crossing ``gamma``, :func:`~armik_pin.solvers.closed_form.euler.euler_solutions`)
    they are equally near the previous estimate; the motion's continuation
    tells which one the arm moves on to (as the elbow's extrapolation does
    for the two candidates).
    """
    a, b, c, order = sequence_history(hist, k, first)
    return reference_extrapolation(SCALAR, a, b, c, order), a


def sequence_history(hist, k: int, first):
    """The estimates the reference of sample ``k`` extrapolates: ``(a, b, c, order)``.

    ``a, b, c``: the last three estimates [rad] (newest first; 7 floats each,
    ``first`` where missing); ``order``: 2 (three consecutive estimates), 1
    (two), else 0 (``a``: the previous estimate, or ``first`` without one).
    """
    if not hist:
        return first, first, first, 0
    ka, a = hist[-1]
    if ka != k - 1 or len(hist) < 2 or hist[-2][0] != k - 2:
        return a, a, a, 0
    b = hist[-2][1]
    if len(hist) < 3 or hist[-3][0] != k - 3:
        return a, b, b, 1
    return a, b, hist[-3][1], 2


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
    pred = tuple(sdot((1.0, -3.0, 3.0), (a, b, c)) for a, b, c in zip(h3, h2, h1))  # w = (1, -3, 3): consecutive
    step = np.minimum(np.sqrt(sq_distance(*h1, *h2)), np.sqrt(sq_distance(*h2, *h3)))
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
