"""The lag guard of the joint Kalman filter (:mod:`armik_pin.solvers.filters.lag_guard`).

Expected values come from a second computation of the same definitions: the
exponential averages written as explicit weighted sums over the whole history
(not the recursion), and closed forms for a constant innovation. The seeded
sequences are random; the tolerances are rounding (1e-12 on quantities of order 1).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from armik_pin.angles import wrap
from armik_pin.exceptions import InputError
from armik_pin.model.arm import ArmModel
from armik_pin.sim.motions import sample_times
from armik_pin.sim.simulate import simulate_motion
from armik_pin.sim.tasks import task_motion
from armik_pin.solvers.filters.kalman import KalmanEstimator
from armik_pin.solvers.filters.lag_guard import LAG_GUARD_INNOVATION, LagGuard

OPEN = (np.full(7, -np.inf), np.full(7, np.inf), np.zeros(7))


def _expected_weights(nu: np.ndarray, beta: float) -> np.ndarray:
    """``w_k = clip(c_k / e_k, 0, 1)`` (0 where ``|ν_k|`` exceeds the cap), with ``c`` and ``e``
    the exponential averages of ``ν_i ν_i-1`` (start 0) and ``ν_i²`` (start 1) written as sums."""
    n = nu.shape[0]
    w = np.zeros_like(nu)
    for k in range(n):
        i = np.arange(1, k + 1)  # the samples that updated the averages (the first only sets ν_prev)
        decay = beta * (1.0 - beta) ** (k - i)
        c = (decay[:, None] * nu[i] * nu[i - 1]).sum(axis=0)
        e = (1.0 - beta) ** k + (decay[:, None] * nu[i] ** 2).sum(axis=0)
        rho = c / e
        w[k] = np.where((rho > 0.0) & (np.abs(nu[k]) <= LAG_GUARD_INNOVATION), np.minimum(rho, 1.0), 0.0)
    return w


def test_weights_and_output_follow_their_definitions():
    """Random innovations (some persistent, some beyond the cap), variances and time steps."""
    rng = np.random.default_rng(11)
    n, tau, dt = 80, 0.1, 0.01
    beta = dt / tau
    guard = LagGuard(tau, *OPEN)
    pv = rng.uniform(1e-5, 1e-3, (n, 7))
    rv = rng.uniform(1e-5, 1e-3, (n, 7))
    drift = np.cumsum(rng.normal(0.0, 0.3, (n, 7)), axis=0) / np.sqrt(np.arange(1, n + 1))[:, None]
    nu = drift + 0.5 * rng.standard_normal((n, 7))
    predicted = rng.uniform(-2.0, 2.0, (n, 7))
    z = predicted + nu * np.sqrt(pv + rv)
    filtered = predicted + 0.3 * (z - predicted)
    out, weights = [], []
    for k in range(n):
        out.append(guard.blend(filtered[k].tolist(), z[k].tolist(), predicted[k].tolist(), pv[k].tolist(),
                               rv[k].tolist(), dt))  # fmt: skip
        weights.append(guard.weight)
    w = _expected_weights(nu, beta)
    np.testing.assert_allclose(np.array(weights), w, rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(np.array(out), filtered + w * (z - filtered), rtol=0.0, atol=1e-12)
    assert 0.05 < np.mean(w > 0.0) < 0.95  # both branches of the definition were exercised


def test_a_constant_innovation_gives_the_closed_form_weight():
    """``ν_k = a`` throughout: ``c_k = a² (1 - (1-β)^k)``, ``e_k = (1-β)^k + a² (1 - (1-β)^k)``,
    so ``w_k = c_k / e_k`` rises to 1 (a filter lagging a steady motion reports the measurement)."""
    a, tau, dt = 0.6, 0.1, 0.01
    beta = dt / tau
    guard = LagGuard(tau, *OPEN)
    for k in range(200):
        guard.blend([0.0] * 7, [a] * 7, [0.0] * 7, [0.5] * 7, [0.5] * 7, dt)  # s = 1: ν = a
        d = (1.0 - beta) ** k
        expected = a * a * (1.0 - d) / (d + a * a * (1.0 - d))
        assert guard.weight == pytest.approx([expected] * 7, abs=1e-12)
    assert guard.weight[0] > 0.999


def test_alternating_innovations_and_large_ones_are_not_followed():
    """An innovation that alternates in sign (a filter following noise) has negative lag-one
    correlation: weight 0. A persistent innovation beyond the cap is left to the filter."""
    guard = LagGuard(0.1, *OPEN)
    for k in range(50):
        sign = 1.0 if k % 2 else -1.0
        out = guard.blend([0.1] * 7, [0.1 + 0.5 * sign] * 7, [0.1] * 7, [0.125] * 7, [0.125] * 7, 0.01)
        assert guard.weight == [0.0] * 7 and out == [0.1] * 7
    big = LAG_GUARD_INNOVATION * 1.5
    for _ in range(50):
        out = guard.blend([0.0] * 7, [big] * 7, [0.0] * 7, [0.5] * 7, [0.5] * 7, 0.01)
    assert guard.weight == [0.0] * 7 and out == [0.0] * 7


def test_the_blend_stays_in_the_limits_and_wraps_on_a_circle():
    """A bounded joint is clipped to its limits, a joint of a full turn is wrapped about its centre;
    the difference ``z - x̂`` is taken the short way round."""
    lower = np.array([-1.0] * 6 + [-math.pi])
    upper = np.array([1.0] * 6 + [math.pi])
    guard = LagGuard(0.01, lower, upper, np.zeros(7))  # β = 1: the weight is the last ν product / ν²
    filtered = [0.99] * 6 + [3.1]
    z = [1.2] * 6 + [-3.1]  # joint 7: 2π - 6.2 = 0.083 rad ahead, across ±π
    pv = [0.5] * 7
    for _ in range(3):
        out = guard.blend(filtered, z, filtered, pv, pv, 0.01)
    assert guard.weight[0] == pytest.approx(1.0, abs=1e-12)
    assert out[:6] == [1.0] * 6
    assert out[6] == pytest.approx(wrap(-3.1), abs=1e-12)


@pytest.mark.parametrize("bad", [0.0, -0.1, float("nan"), float("inf"), "0.1", True])
def test_bad_time_constant_is_refused(bad):
    with pytest.raises(InputError, match="lag_guard"):
        LagGuard(bad, *OPEN)
    with pytest.raises(InputError, match="lag_guard"):
        KalmanEstimator(ArmModel.default(), lag_guard=bad)


def test_the_filter_state_is_untouched_and_the_weight_is_reported():
    """With and without the guard the filter's state and std are the same to the bit at every
    sample (the guard only chooses what is reported); the reported angle is the filter's plus
    ``lag_weight`` times the wrapped difference to the closed form."""
    arm = ArmModel.default()
    rec = simulate_motion(arm, task_motion(arm, "reach_forward", 3.0, 1), sample_times(3.0, 100.0), seed=1)
    guarded, plain = KalmanEstimator(arm, rate=rec.rate), KalmanEstimator(arm, rate=rec.rate, lag_guard=None)
    moved = 0
    for k in range(len(rec)):
        sample = ((rec.hand_position[k], rec.hand_quaternion[k]), rec.acc_a[k], rec.acc_b[k])
        q, _ = guarded.step(*sample)
        p, _ = plain.step(*sample)
        np.testing.assert_array_equal(guarded.filter.mean, plain.filter.mean)
        np.testing.assert_array_equal(guarded.std, plain.std)
        w = np.array(guarded.lag_weight)
        np.testing.assert_allclose(q, p + w * wrap(guarded.closed_form - p), rtol=0.0, atol=1e-12)
        assert plain.lag_weight == [0.0] * 7
        moved += int(w.max() > 0.0)
    assert 0 < moved < len(rec)
