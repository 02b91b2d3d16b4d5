"""The streaming closed form's state as one vector of floats, and its history rules (written once, on the vector).

:class:`~armik_pin.solvers.closed_form.streaming.AnalyticEstimator` keeps
what the next sample's choices need in a flat float64 vector, so the
compiled kernels (:mod:`~armik_pin.solvers.closed_form.hinted`) read it and
write the next one without Python in between; the Python kernels
(:func:`~armik_pin.solvers.closed_form.streaming.solve_step`) read and write
the same vector (as a list of floats), with the same rules; the batch runs
the same vector through its compiled loop. Layout (:data:`LAYOUT`, name →
(start, length)):

- ``k``: index of the next sample (every call counts, a missing sample too);
- ``nh``, ``h0t``/``h0`` … ``h2t``/``h2``: the chosen elbows [m] of the last
  (up to three) observable samples with their indices, newest first (what
  :func:`~armik_pin.solvers.closed_form.branch.elbow_prediction`
  extrapolates; the entries older than :data:`HISTORY_SPAN` samples are
  not read, :func:`history_valid`);
- ``has_e``, ``e``, ``m``: whether a sample was solved yet, its elbow [m]
  (base frame) and its unit direction from its circle's centre;
- ``nq``, ``q0t``/``q0`` … ``q2t``/``q2``: the last (up to three) estimates
  [rad] with their indices, newest first (what
  :func:`~armik_pin.solvers.closed_form.branch.reference_history` extrapolates).

The rules (:func:`history_valid`, :func:`advanced`, :func:`missed` here; the
choices' :func:`~armik_pin.solvers.closed_form.branch.elbow_prediction` and
:func:`~armik_pin.solvers.closed_form.branch.reference_history`) are written
on the vector's slots against a backend ``xp`` (:mod:`armik_pin.solvers.backends`):
the compiled kernels evaluate them with CasADi, the Python kernels with
plain floats. With CasADi a choice is a ``where`` over both operands (the
denominators of an operand that does not apply guarded, so every operand is
finite); plain floats evaluate the operand that applies, by the same helper
formulas. :func:`unpack` and :func:`pack` give the history as lists
(``(index, value)``, oldest first; exactly: indices are small integers,
stored exactly as floats), :func:`history_state` the vector of such lists.
"""

from __future__ import annotations

import numpy as np

__all__ = ["ELBOW_SLOTS", "ESTIMATE_SLOTS", "HISTORY_SPAN", "LAYOUT", "NS", "advanced", "history_state", "history_valid",
           "missed", "pack", "unpack"]  # fmt: skip

#: Chosen elbows at most this many samples old are extrapolated (across missing samples).
HISTORY_SPAN = 10

#: Layout of the state vector: name → (start, length).
LAYOUT = {
    "k": (0, 1), "nh": (1, 1),
    "h0t": (2, 1), "h0": (3, 3), "h1t": (6, 1), "h1": (7, 3), "h2t": (10, 1), "h2": (11, 3),
    "has_e": (14, 1), "e": (15, 3), "m": (18, 3),
    "nq": (21, 1), "q0t": (22, 1), "q0": (23, 7), "q1t": (30, 1), "q1": (31, 7), "q2t": (38, 1), "q2": (39, 7),
}  # fmt: skip
#: Length of the state vector.
NS = 46

_K, _NH, _HAS_E, _NQ, _E, _M = (LAYOUT[name][0] for name in ("k", "nh", "has_e", "nq", "e", "m"))
#: (index slot, elbow start) of the elbow history, newest first.
ELBOW_SLOTS = tuple((LAYOUT[f"h{i}t"][0], LAYOUT[f"h{i}"][0]) for i in range(3))
#: (index slot, angles start) of the estimates' history, newest first.
ESTIMATE_SLOTS = tuple((LAYOUT[f"q{i}t"][0], LAYOUT[f"q{i}"][0]) for i in range(3))
_H, _Q = ELBOW_SLOTS, ESTIMATE_SLOTS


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


def history_state(k: int, hist=(), prev_e=None, prev_m=None, q_hist=()) -> list:
    """The state vector (a list of :data:`NS` floats) of the Python kernels' lists (as :func:`unpack` gives them).

    Args:
        k: Index of the next sample.
        hist: ``(index, elbow [m])`` of the last (up to three) chosen elbows, oldest first.
        prev_e: The previous elbow [m] (``None``: no sample solved yet).
        prev_m: Its unit direction from its circle's centre (``None``: zeros).
        q_hist: ``(index, q [rad])`` of the last (up to three) estimates, oldest first.
    """
    v = [0.0] * NS
    v[_K] = float(k)
    v[_NH] = float(len(hist))
    for (t, e), (ts, es) in zip(reversed(hist), _H):
        v[ts] = float(t)
        v[es : es + 3] = e
    if prev_e is not None:
        v[_HAS_E] = 1.0
        v[_E : _E + 3] = prev_e
        if prev_m is not None:
            v[_M : _M + 3] = prev_m
    v[_NQ] = float(len(q_hist))
    for (t, q), (ts, qs) in zip(reversed(q_hist), _Q):
        v[ts] = float(t)
        v[qs : qs + 7] = q
    return v


def pack(out: np.ndarray, k: int, hist, prev_e, prev_m, q_hist) -> None:
    """Write the Python kernels' lists (as :func:`unpack` gives them) into the vector ``out`` (in place)."""
    out[:] = history_state(k, hist, prev_e, prev_m, q_hist)


def history_valid(xp, s):
    """Which elbow-history entries of ``s`` are within :data:`HISTORY_SPAN` samples: ``(v0, v1, v2)``, newest first.

    A prefix (the indices decrease from the newest entry), so ``v2`` implies
    ``v1`` implies ``v0`` (bools, arrays or expressions of backend ``xp``).
    """
    k, nh = s[_K], s[_NH]
    v0 = xp.logic_and(nh >= 1, k - s[_H[0][0]] <= HISTORY_SPAN)
    v1 = xp.logic_and(v0, xp.logic_and(nh >= 2, k - s[_H[1][0]] <= HISTORY_SPAN))
    v2 = xp.logic_and(v1, xp.logic_and(nh >= 3, k - s[_H[2][0]] <= HISTORY_SPAN))
    return v0, v1, v2


def advanced(xp, s, q, e, m, held: bool = False) -> list:
    """The state after an observable sample with angles ``q`` [rad], elbow ``e`` [m] and direction ``m``.

    The elbow history keeps its entries within :data:`HISTORY_SPAN`
    (:func:`history_valid`) and this sample's elbow; after a held swivel
    (``held``, a Python bool: the compiled kernels leave such a sample to
    the Python ones) it starts again, empty. The estimates' history keeps
    the last three estimates.
    """
    k = s[_K]
    nq = s[_NQ]
    out = list(s)
    out[_K] = k + 1.0
    if held:
        out[_NH] = 0.0
    else:
        v0, v1, v2 = history_valid(xp, s)
        n = xp.where(v2, 3.0, xp.where(v1, 2.0, xp.where(v0, 1.0, 0.0)))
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
