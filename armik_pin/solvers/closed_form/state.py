"""The streaming closed form's state as one vector of floats (what the compiled kernels carry from sample to sample).

:class:`~armik_pin.solvers.closed_form.streaming.AnalyticEstimator` keeps
what the next sample's choices need in a flat float64 vector, so the
compiled kernels (:mod:`~armik_pin.solvers.closed_form.hinted`) read it and
write the next one without Python in between; the batch runs the same
vector through its compiled loop. Layout (:data:`LAYOUT`, name → (start,
length)):

- ``k``: index of the next sample (every call counts, a missing sample too);
- ``nh``, ``h0t``/``h0`` … ``h2t``/``h2``: the chosen elbows [m] of the last
  (up to three) observable samples with their indices, newest first
  (:func:`~armik_pin.solvers.closed_form.branch.predicted_elbow`'s history);
- ``has_e``, ``e``, ``m``: whether a sample was solved yet, its elbow [m]
  (base frame) and its unit direction from its circle's centre;
- ``nq``, ``q0t``/``q0`` … ``q2t``/``q2``: the last (up to three) estimates
  [rad] with their indices, newest first
  (:func:`~armik_pin.solvers.closed_form.branch.sequence_history`'s history).

The Python kernels use the same history as lists: :func:`unpack` and
:func:`pack` convert (exactly: indices are small integers, stored exactly
as floats). The rules on the vector (:func:`reference_history`,
:func:`elbow_prediction`, :func:`advanced`) are those of
:mod:`~armik_pin.solvers.closed_form.branch` written on its slots for a
backend whose choices are expressions (``vector = True``: the CasADi
backend); the tests hold the compiled and Python steps equal to 1e-12 rad.
"""

from __future__ import annotations

import numpy as np

from .branch import HISTORY_SPAN, sq_distance

__all__ = ["LAYOUT", "NS", "advanced", "elbow_prediction", "missed", "pack", "reference_history", "unpack"]

#: Layout of the state vector: name → (start, length).
LAYOUT = {
    "k": (0, 1), "nh": (1, 1),
    "h0t": (2, 1), "h0": (3, 3), "h1t": (6, 1), "h1": (7, 3), "h2t": (10, 1), "h2": (11, 3),
    "has_e": (14, 1), "e": (15, 3), "m": (18, 3),
    "nq": (21, 1), "q0t": (22, 1), "q0": (23, 7), "q1t": (30, 1), "q1": (31, 7), "q2t": (38, 1), "q2": (39, 7),
}  # fmt: skip
#: Length of the state vector.
NS = 46

_K, _NH, _HAS_E, _NQ = 0, 1, 14, 21
_E, _M = 15, 18
_H = ((2, 3), (6, 7), (10, 11))  # (index slot, elbow start) newest first
_Q = ((22, 23), (30, 31), (38, 39))  # (index slot, angles start) newest first


def unpack(s) -> tuple[int, list, tuple | None, tuple | None, list]:
    """The state as the Python kernels keep it: ``(k, hist, prev_e, prev_m, q_hist)``.

    ``hist``: ``(index, elbow)`` oldest first; ``q_hist``: ``(index, q)``
    oldest first; ``prev_e``/``prev_m``: ``None`` before the first solved sample.
    """
    v = s.tolist() if isinstance(s, np.ndarray) else list(s)
    hist = [(int(v[t]), (v[e], v[e + 1], v[e + 2])) for t, e in reversed(_H[: int(v[_NH])])]
    q_hist = [(int(v[t]), tuple(v[q : q + 7])) for t, q in reversed(_Q[: int(v[_NQ])])]
    if v[_HAS_E]:
        prev_e, prev_m = tuple(v[_E : _E + 3]), tuple(v[_M : _M + 3])
    else:
        prev_e = prev_m = None
    return int(v[_K]), hist, prev_e, prev_m, q_hist


def pack(out: np.ndarray, k: int, hist, prev_e, prev_m, q_hist) -> None:
    """Write the Python kernels' state (as :func:`unpack` gives it) into the vector ``out`` (in place)."""
    v = [0.0] * NS
    v[_K] = float(k)
    v[_NH] = float(len(hist))
    for (t, e), (ts, es) in zip(reversed(hist), _H):
        v[ts] = float(t)
        v[es : es + 3] = e
    if prev_e is not None:
        v[_HAS_E] = 1.0
        v[_E : _E + 3] = prev_e
        v[_M : _M + 3] = prev_m
    v[_NQ] = float(len(q_hist))
    for (t, q), (ts, qs) in zip(reversed(q_hist), _Q):
        v[ts] = float(t)
        v[qs : qs + 7] = q
    out[:] = v


def reference_history(xp, s, first):
    """:func:`~armik_pin.solvers.closed_form.branch.sequence_history` of the state ``s`` (sequence of scalars).

    Returns:
        ``(a, b, c, order)`` for
        :func:`~armik_pin.solvers.closed_form.branch.reference_extrapolation`
        (``first``: the estimator's hint, used before any estimate).
    """
    k, nq = s[_K], s[_NQ]
    (t0, a0), (t1, b0), (t2, c0) = _Q
    lin = xp.logic_and(xp.logic_and(nq >= 2, s[t0] == k - 1.0), s[t1] == k - 2.0)
    quad = xp.logic_and(lin, xp.logic_and(nq >= 3, s[t2] == k - 3.0))
    order = xp.where(quad, 2.0, xp.where(lin, 1.0, 0.0))
    a = tuple(xp.where(nq >= 1, s[a0 + j], first[j]) for j in range(7))
    return a, tuple(s[b0 : b0 + 7]), tuple(s[c0 : c0 + 7]), order


def _hist_valid(xp, s):
    """The history entries still within :data:`~armik_pin.solvers.closed_form.branch.HISTORY_SPAN` (a prefix, newest first)."""
    k, nh = s[_K], s[_NH]
    v0 = xp.logic_and(nh >= 1, k - s[_H[0][0]] <= HISTORY_SPAN)
    v1 = xp.logic_and(v0, xp.logic_and(nh >= 2, k - s[_H[1][0]] <= HISTORY_SPAN))
    v2 = xp.logic_and(v1, xp.logic_and(nh >= 3, k - s[_H[2][0]] <= HISTORY_SPAN))
    return v0, v1, v2


def elbow_prediction(xp, s):
    """:func:`~armik_pin.solvers.closed_form.branch.predicted_elbow` of the state ``s``: ``(prediction, previous, threshold)``.

    The history is cut to :data:`~armik_pin.solvers.closed_form.branch.HISTORY_SPAN`
    first, as the streaming step does.
    """
    k = s[_K]
    _, v1, v2 = _hist_valid(xp, s)
    (t3, c3), (t2, c2), (t1, c1) = _H  # newest first: t3 newest
    ta, tb, tc = s[t1], s[t2], s[t3]
    a, b, c = tuple(s[c1 : c1 + 3]), tuple(s[c2 : c2 + 3]), tuple(s[c3 : c3 + 3])
    prev = tuple(s[_E : _E + 3])
    # three entries (oldest a at ta, then b, newest c): quadratic
    consecutive = xp.logic_and(tc == k - 1.0, ta == k - 3.0)
    w1 = xp.where(consecutive, 1.0, (k - tb) * (k - tc) / ((ta - tb) * (ta - tc)))
    w2 = xp.where(consecutive, -3.0, (k - ta) * (k - tc) / ((tb - ta) * (tb - tc)))
    w3 = xp.where(consecutive, 3.0, (k - ta) * (k - tb) / ((tc - ta) * (tc - tb)))
    p3 = tuple(w1 * a[j] + w2 * b[j] + w3 * c[j] for j in range(3))
    # two entries (b, then c): linear
    u1 = (k - tc) / (tb - tc)
    u2 = (k - tb) / (tc - tb)
    p2 = tuple(u1 * b[j] + u2 * c[j] for j in range(3))
    step = xp.sqrt(sq_distance(*b, *c)) / (tc - tb)
    step3 = xp.minimum(xp.sqrt(sq_distance(*a, *b)) / (tb - ta), step)
    pred = tuple(xp.where(v2, p3[j], xp.where(v1, p2[j], prev[j])) for j in range(3))
    threshold = xp.where(v2, 2.0 * step3, xp.where(v1, 2.0 * step, -1.0))
    return pred, prev, threshold


def advanced(xp, s, q, e, m) -> list:
    """The state after an observable sample with angles ``q`` [rad], elbow ``e`` [m] and direction ``m``."""
    k = s[_K]
    v0, v1, v2 = _hist_valid(xp, s)
    n = xp.where(v2, 3.0, xp.where(v1, 2.0, xp.where(v0, 1.0, 0.0)))
    nq = s[_NQ]
    out = list(s)
    out[_K] = k + 1.0
    out[_NH] = xp.minimum(n + 1.0, 3.0)
    (t0, e0), (t1, e1), (t2, e2) = _H
    out[t2 : t2 + 4] = s[t1 : t1 + 4]
    out[t1 : t1 + 4] = s[t0 : t0 + 4]
    out[t0] = k
    out[e0 : e0 + 3] = e
    out[_HAS_E] = 1.0
    out[_E : _E + 3] = e
    out[_M : _M + 3] = m
    out[_NQ] = xp.minimum(nq + 1.0, 3.0)
    (u0, _), (u1, _), (u2, _) = _Q
    out[u2 : u2 + 8] = s[u1 : u1 + 8]
    out[u1 : u1 + 8] = s[u0 : u0 + 8]
    out[u0] = k
    out[u0 + 1 : u0 + 8] = q
    return out


def missed(s) -> list:
    """The state after a missing sample: only the sample index moves on."""
    out = list(s)
    out[_K] = s[_K] + 1.0
    return out
