"""The streaming closed form's history rules, written once on the state vector, on every backend.

:func:`~armik_pin.solvers.closed_form.branch.elbow_prediction`,
:func:`~armik_pin.solvers.closed_form.branch.reference_history` and
:func:`~armik_pin.solvers.closed_form.state.advanced` are evaluated by the
compiled kernels (CasADi) and by the Python kernels (plain floats): the
two give the same numbers to the bit, on histories with gaps, entries out
of the span and empty slots (whose denominators the rules guard), and the
prediction is the Lagrange extrapolation numpy's polynomial fit gives.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from armik_pin.solvers.backends import CASADI, SCALAR
from armik_pin.solvers.closed_form.branch import (
    continuing_candidate,
    elbow_prediction,
    nearest_candidate,
    reference_extrapolation,
    reference_history,
    sequence_reference,
)
from armik_pin.solvers.closed_form.state import HISTORY_SPAN, NS, advanced, history_state, unpack


def _histories(rng, n):
    """``n`` random ``(k, hist, prev_e, prev_m, q_hist)``: up to three entries, with gaps and old entries."""
    out = []
    for _ in range(n):
        k = int(rng.integers(3, 40))
        nh = int(rng.integers(0, 4))
        nq = int(rng.integers(0, 4))
        # indices before k, newest first; small gaps mostly, sometimes beyond the span
        def indices(count):
            t, idx = k, []
            for _ in range(count):
                t -= 1 if rng.random() < 0.6 else int(rng.integers(2, HISTORY_SPAN // 2 + 2))
                idx.append(t)
            return idx[::-1]

        hist = [(t, tuple(rng.normal(size=3) * 0.3)) for t in indices(nh) if t >= 0]
        q_hist = [(t, tuple(rng.normal(size=7))) for t in indices(nq) if t >= 0]
        prev_e = hist[-1][1] if hist else (tuple(rng.normal(size=3)) if rng.random() < 0.5 else None)
        prev_m = None if prev_e is None else tuple(rng.normal(size=3))
        out.append((k, hist, prev_e, prev_m, q_hist))
    return out


@pytest.fixture(scope="module")
def compiled_rules():
    """The rules as CasADi functions of the state (the expressions the compiled kernels are built of)."""
    s = ca.SX.sym("s", NS)
    first = tuple(0.1 * (j + 1) for j in range(7))
    ss = [s[i] for i in range(NS)]
    pred, prev, threshold = elbow_prediction(CASADI, ss)
    a, b, c, order = reference_history(CASADI, ss, first)
    ref = reference_extrapolation(CASADI, a, b, c, order)
    e = ca.SX.sym("e", 3)
    nxt = advanced(CASADI, ss, [0.5] * 7, [e[0], e[1], e[2]], [0.0, 0.0, 1.0])
    f = ca.Function("f", [s], [ca.vertcat(*pred, threshold), ca.vertcat(*ref, *a)])
    g = ca.Function("g", [s, e], [ca.vertcat(*nxt)])
    return f, g, first


def test_history_rules_scalar_equal_compiled_bitwise(compiled_rules):
    """Prediction, threshold and the reference's extrapolation: the scalar backend equals the CasADi one to the bit."""
    f, g, first = compiled_rules
    rng = np.random.default_rng(7)
    for k, hist, prev_e, prev_m, q_hist in _histories(rng, 400):
        v = history_state(k, hist, prev_e, prev_m, q_hist)
        pred, _, threshold = elbow_prediction(SCALAR, v)
        a, b, c, order = reference_history(SCALAR, v, first)
        ref = reference_extrapolation(SCALAR, a, b, c, order)
        want_p, want_r = (np.asarray(x).ravel() for x in f(np.array(v)))
        assert np.array_equal(np.array([*pred, threshold]), want_p)
        assert np.array_equal(np.array([*ref, *a]), want_r)
        e = tuple(rng.normal(size=3))
        nxt = advanced(SCALAR, v, [0.5] * 7, e, (0.0, 0.0, 1.0))
        assert np.array_equal(np.array(nxt, dtype=float), np.asarray(g(np.array(v), np.array(e))).ravel())


def test_elbow_prediction_is_lagrange_extrapolation():
    """The prediction is the polynomial through the entries within the span (numpy's fit), the threshold twice the smaller step."""
    rng = np.random.default_rng(3)
    for k, hist, prev_e, prev_m, q_hist in _histories(rng, 300):
        if prev_e is None:
            continue
        v = history_state(k, hist, prev_e, prev_m, q_hist)
        pred, prev, threshold = elbow_prediction(SCALAR, v)
        kept = [(t, e) for t, e in hist if k - t <= HISTORY_SPAN]
        assert prev == tuple(prev_e)
        if len(kept) < 2:
            assert pred == tuple(prev_e) and threshold == -1.0
            continue
        t = np.array([h[0] for h in kept], dtype=float)
        pts = np.array([h[1] for h in kept])
        want = [np.polyval(np.polyfit(t, pts[:, j], len(kept) - 1), k) for j in range(3)]
        np.testing.assert_allclose(pred, want, atol=1e-9)
        steps = np.linalg.norm(np.diff(pts, axis=0), axis=1) / np.diff(t)
        assert threshold == pytest.approx(2.0 * steps.min(), rel=1e-12)


def test_list_views_are_the_state_rules():
    """nearest_candidate / sequence_reference (the lists) are continuing_candidate / reference_history (the vector)."""
    rng = np.random.default_rng(11)
    first = tuple(rng.normal(size=7))
    for k, hist, prev_e, prev_m, q_hist in _histories(rng, 300):
        if prev_e is None:
            continue
        v = history_state(k, hist, prev_e, prev_m, q_hist)
        for _ in range(3):
            e0, e1 = (tuple(np.asarray(prev_e) + rng.normal(size=3) * 0.05) for _ in range(2))
            assert nearest_candidate(e0, e1, prev_e, hist, k) == continuing_candidate(e0, e1, v)
        a, b, c, order = reference_history(SCALAR, v, first)
        assert sequence_reference(q_hist, k, first) == (reference_extrapolation(SCALAR, a, b, c, order), a)


def test_advanced_keeps_the_lists_rule():
    """The next state: elbows within the span plus this one (none after a held swivel), the last three estimates."""
    rng = np.random.default_rng(5)
    for k, hist, prev_e, prev_m, q_hist in _histories(rng, 200):
        v = history_state(k, hist, prev_e, prev_m, q_hist)
        q, e, m = tuple(rng.normal(size=7)), tuple(rng.normal(size=3)), tuple(rng.normal(size=3))
        kept = [h for h in hist if k - h[0] <= HISTORY_SPAN]
        q_next = (q_hist + [(k, q)])[-3:]
        assert unpack(advanced(SCALAR, v, q, e, m)) == (k + 1, (kept + [(k, e)])[-3:], e, m, q_next)
        assert unpack(advanced(SCALAR, v, q, e, m, held=True)) == (k + 1, [], e, m, q_next)
