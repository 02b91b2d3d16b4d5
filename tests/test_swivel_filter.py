"""The streaming swivel filter, its fixed-lag smoother and its bandwidth choice against batch computations of the same model.

The expected values come from a second, independent computation: the joint
Gaussian of every state of the sequence (white-acceleration prior, built from
its definition), conditioned on the measurements by one dense solve. A
Kalman filter gives that posterior's mean of the newest state, and a fixed-lag
smoother the mean of each kept past state given the measurements so far.
The bandwidth choice's scores are the measurements' log marginal likelihood,
computed from the prior's covariance in one dense solve.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from armik_pin.solvers.robust.swivel_filter import ProcessNoiseChoice, SwivelFilter


def _posterior(x0, P0, steps, measured):
    """Posterior means of every state given the measurements of ``measured`` (dense conditioning).

    ``steps``: per step after the first ``(h, psd, z, r)`` (``z`` None: no measurement); the
    first state is measured by ``measured[0]`` when given.
    """
    n = len(steps) + 1
    F = [np.eye(2)]
    Q = [np.asarray(P0, float)]
    for h, q, _, _ in steps:
        F.append(np.array([[1.0, h], [0.0, 1.0]]))
        Q.append(q * np.array([[h**3 / 3, h**2 / 2], [h**2 / 2, h]]))
    # x_k = A_k x_0' + sum_j B_kj w_j with x_0 = x0 + w_0: the map from (w_0..w_n) to the states
    M = np.zeros((2 * n, 2 * n))
    for k in range(n):
        for j in range(k + 1):
            T = np.eye(2)
            for i in range(j + 1, k + 1):
                T = F[i] @ T
            M[2 * k:2 * k + 2, 2 * j:2 * j + 2] = T
    W = np.zeros((2 * n, 2 * n))
    for j in range(n):
        W[2 * j:2 * j + 2, 2 * j:2 * j + 2] = Q[j]
    mean = np.zeros(2 * n)
    for k in range(n):
        T = np.eye(2)
        for i in range(1, k + 1):
            T = F[i] @ T
        mean[2 * k:2 * k + 2] = T @ np.asarray(x0, float)
    cov = M @ W @ M.T
    rows, z, r = [], [], []
    for k, m in enumerate(measured):
        if m is not None:
            rows.append(2 * k)
            z.append(m[0])
            r.append(m[1])
    if not rows:
        return mean.reshape(n, 2)
    H = np.zeros((len(rows), 2 * n))
    H[np.arange(len(rows)), rows] = 1.0
    S = H @ cov @ H.T + np.diag(r)
    post = mean + cov @ H.T @ np.linalg.solve(S, np.array(z) - H @ mean)
    return post.reshape(n, 2)


@pytest.mark.parametrize("depth", [0, 1, 4, 12])
def test_fixed_lag_estimates_are_the_batch_posterior(depth):
    rng = np.random.default_rng(7)
    n = 30
    hs = rng.uniform(0.005, 0.03, n)
    psd = 3.0
    z = np.cumsum(rng.normal(0, 0.05, n + 1))
    r = rng.uniform(1e-4, 4e-3, n + 1)
    skip = rng.random(n + 1) < 0.2  # some times without a measurement
    skip[0] = False
    x0, P0 = (0.3, 0.0), np.diag([0.02, 4.0])
    sf = SwivelFilter(depth)
    sf.start(x0[0], 1.0, P0[0, 0], P0[1, 1])
    sf.update(z[0], r[0])
    times = [1.0]
    steps, measured = [], [(z[0], r[0])]
    for k in range(1, n + 1):
        sf.predict(hs[k - 1], psd)
        if skip[k]:
            sf.skip()
            measured.append(None)
            steps.append((hs[k - 1], psd, None, None))
        else:
            sf.update(z[k], r[k])
            measured.append((z[k], r[k]))
            steps.append((hs[k - 1], psd, z[k], r[k]))
        times.append(times[-1] + hs[k - 1])
        post = _posterior(x0, P0, steps, measured)
        # the newest state: the filter
        np.testing.assert_allclose(sf.x[:2], post[-1], rtol=0, atol=1e-10)
        # the kept states: the smoother, each at its own time
        for j in range(max(0, k - depth + 1), k + 1):
            assert sf.at(times[j]) == pytest.approx(post[j, 0], abs=1e-10)


def test_at_extrapolates_outside_the_kept_times():
    sf = SwivelFilter(3)
    sf.start(0.5, 0.0, 0.01, 1.0)
    sf.update(0.5, 1e-4)
    for k in range(6):
        sf.predict(0.01, 3.0)
        sf.update(0.5 + 0.2 * 0.01 * (k + 1), 1e-4)
    a, b = sf.x[0], sf.x[1]
    # after the newest: the filter's state moved on by its rate
    assert sf.at(sf.time + 0.05) == pytest.approx(a + 0.05 * b, abs=1e-14)
    # before the oldest kept (3 kept: times 0.04..0.06): the oldest moved back by its own rate
    oldest = sf.at(0.04)
    slope = (sf.at(0.04 + 1e-3 / 2) - oldest) / (1e-3 / 2)  # between kept times: the kept estimate's rate
    assert sf.at(0.0) == pytest.approx(oldest - 0.04 * slope, abs=1e-9)


def test_restart_stops_the_correction_of_kept_states():
    sf = SwivelFilter(5)
    sf.start(0.0, 0.0, 0.01, 1.0)
    sf.update(0.0, 1e-4)
    sf.predict(0.01, 3.0)
    sf.update(0.01, 1e-4)
    kept = sf.at(0.0)
    sf.start(2.0, 0.01, 0.01, 1.0)  # a switch to another solution
    sf.predict(0.01, 3.0)
    sf.update(2.5, 1e-4)
    assert sf.at(0.0) == kept


# ------------------------------------------------------------- the online bandwidth choice


def _log_marginal(psi0, var_psi, var_rate, t, z, r, psd):
    """Log density of measurements ``z`` at times ``t`` (from the start) under the white-acceleration prior.

    Built from the model's definition: ``psi(t) = psi0 + rate0 t + int_0^t (t - u) w(u) du`` with
    ``psi0 ~ N(psi0, var_psi)``, ``rate0 ~ N(0, var_rate)``, ``w`` white of density ``psd``, so
    ``Cov(psi(s), psi(t)) = var_psi + s t var_rate + psd m² (3 M - m) / 6`` (``m, M`` the smaller
    and larger time); ``z = psi + v``, ``v ~ N(0, r)``.
    """
    s, u = np.meshgrid(t, t, indexing="ij")
    m, big = np.minimum(s, u), np.maximum(s, u)
    cov = var_psi + s * u * var_rate + psd * m**2 * (3.0 * big - m) / 6.0 + np.diag(r)
    d = z - psi0
    sign, logdet = np.linalg.slogdet(cov)
    assert sign > 0
    return -0.5 * (logdet + d @ np.linalg.solve(cov, d) + len(z) * np.log(2.0 * np.pi))


def test_bandwidth_scores_are_the_marginal_likelihoods():
    """Without forgetting, each candidate's score is the log marginal likelihood of the measurements (+ n/2 log 2 pi)."""
    rng = np.random.default_rng(11)
    n = 40
    t = np.cumsum(rng.uniform(0.005, 0.03, n))
    z = 0.2 + np.cumsum(rng.normal(0.0, 0.02, n))
    r = rng.uniform(1e-4, 2e-3, n)
    psds = (0.3, 3.0, 30.0)
    choice = ProcessNoiseChoice(psds, math.inf, 2.0, start=1)
    choice.restart(0.2, 0.0, 0.01, 4.0)
    for tk, zk, rk in zip(t, z, r):
        choice.update(zk, rk, tk)
    for q, score in zip(psds, choice.scores):
        expect = _log_marginal(0.2, 0.01, 4.0, t, z, r, q) + 0.5 * n * np.log(2.0 * np.pi)
        assert score == pytest.approx(expect, abs=1e-8)
    best = int(np.argmax(choice.scores))
    assert choice.psd == (psds[best] if choice.scores[best] > choice.scores[1] + 2.0 else psds[1])


@pytest.mark.parametrize("true_psd, expect", [(0.3, 0.3), (30.0, 3.0)])
def test_bandwidth_follows_the_motion(true_psd, expect):
    """Simulated from a white-acceleration swivel: a slow one chooses the low density, a fast one the high."""
    rng = np.random.default_rng(5)
    h, n, r = 0.01, 600, 1e-4
    x = np.zeros(2)
    choice = ProcessNoiseChoice((0.3, 3.0), 5.0, 2.0, start=1)
    choice.restart(0.0, 0.0, 1e-4, 1e-2)
    cov = true_psd * np.array([[h**3 / 3, h**2 / 2], [h**2 / 2, h]])
    for k in range(1, n + 1):
        x = np.array([x[0] + h * x[1], x[1]]) + rng.multivariate_normal(np.zeros(2), cov)
        choice.update(x[0] + rng.normal(0.0, math.sqrt(r)), r, k * h)
    assert choice.psd == expect
