"""The streaming default (``RobustEstimator``) across missing samples: derivative fits at the samples' own times.

Expected values come from a second computation (the even-step Savitzky-Golay
weights, the exact derivative of a cubic) or from the same recording without
its dropouts; no number is taken from a run.
"""

from __future__ import annotations

import numpy as np
import pytest

import armik_pin as ap


@pytest.fixture(scope="module")
def arm():
    return ap.ArmModel.default()


def _fill(est, times, rows):
    """Put samples (oldest first, at ``times`` [s]) into the estimator's ring, as ``_buffer`` does."""
    W = est._window
    for k in range(W):
        est._ptr = (est._ptr + 1) % W
        est._buf[est._ptr] = rows[k]
        est._times[est._ptr] = times[k]
        est._hist[est._ptr] = ("z", "n", float(times[k]), 0)
    est._nbuf = W


@pytest.mark.parametrize("lag", [0.0, 0.25])
def test_uneven_fits_reduce_to_the_even_ones(arm, lag):
    """With even steps the fit at the samples' own times is the precomputed Savitzky-Golay fit."""
    est = ap.RobustEstimator(arm, rate=100.0, lag=lag)
    rows = np.random.default_rng(0).normal(size=(est._window, 18))
    _fill(est, np.arange(est._window) / est.rate, rows)
    even = est._coeffs[est._ptr] @ est._buf
    got = est._uneven_fits()
    assert len(got) == len(est._windows)
    for (z, n, clock, clipped, d2), ref, c in zip(got, even, est._centres):
        assert clock == pytest.approx((est._window - 1 - c) / est.rate, abs=1e-12)
        np.testing.assert_allclose(d2, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())


def test_uneven_fit_is_exact_on_a_cubic(arm):
    """Samples missing inside both windows: the fit at the samples' times gives a cubic's second derivative exactly."""
    est = ap.RobustEstimator(arm, rate=100.0)
    W = est._window
    # W samples of a longer even grid, every fourth of the oldest missing; both windows' centres present
    steps = [k for k in range(W + 4) if not (k < 16 and k % 4 == 2)]
    t = np.array(steps, float) / est.rate
    coef = np.random.default_rng(1).normal(size=(4, 18))
    rows = np.vander(t, 4, increasing=True) @ coef
    _fill(est, t, rows)
    got = est._uneven_fits()
    assert len(got) == len(est._windows)
    for cand, w, c in zip(got, est._windows, est._centres):
        centre = t[-1] - c / est.rate
        assert np.sum(np.abs(t - centre) <= (w // 2 + 0.5) / est.rate) < w  # a sample of this window is missing
        assert cand is not None
        assert cand[2] == pytest.approx(centre, abs=1e-12)
        np.testing.assert_allclose(cand[4], 2.0 * coef[2] + 6.0 * coef[3] * centre, rtol=1e-7, atol=1e-7)


def test_no_fit_across_a_long_gap(arm):
    """A gap longer than a window leaves it too few samples on one side: no measurement, rather than a wrong one."""
    est = ap.RobustEstimator(arm, rate=100.0)
    W = est._window
    t = np.concatenate([np.arange(W - 3), 100 + np.arange(3)]) / est.rate  # the newest 3 after a 1 s gap
    _fill(est, t, np.zeros((W, 18)))
    assert est._uneven_fits() == []


@pytest.mark.parametrize("task, seed", [("circle_drawing", 0), ("random_reaches", 0)])
def test_dropouts_cost_little(arm, task, seed):
    """Short dropouts (1-4 samples every 8-15, a quarter of the samples) barely change the other samples' estimate.

    Before the fits took the samples' own times, the derivative windows spanned the
    gaps as if the samples were evenly spaced: 7.6 and 1.6 times the error without
    dropouts on these two recordings. The bound: a fit on about three quarters of its
    samples has about 1/sqrt(0.75) = 1.15 times the noise, rounded up to 1.25, plus
    0.05° for recordings whose error is that small (0.1° on the circle) and the fits'
    own noise all of it.
    """
    rec = ap.simulate_session(arm, task=task, seed=seed)
    ref = rec.reference_array(arm.joint_names)
    rng = np.random.default_rng(0)
    missing = np.zeros(len(rec), bool)
    i = 100
    while i < len(rec) - 100:
        k = int(rng.integers(1, 5))
        missing[i:i + k] = True
        i += k + int(rng.integers(8, 16))
    err = []
    for drop in (np.zeros(len(rec), bool), missing):
        est = ap.RobustEstimator(arm, rate=rec.rate)
        out = []
        for j in range(len(rec)):
            acc_a = np.full(3, np.nan) if drop[j] else rec.acc_a[j]
            out.append(est.step((rec.hand_position[j], rec.hand_quaternion[j]), acc_a, rec.acc_b[j]))
        q = np.array([q for q, _ in out])
        np.testing.assert_array_equal([s == "missing" for _, s in out], drop)
        err.append(ap.error_report(q[~missing], ref[~missing], arm).mean_rms_deg)
    assert err[1] < 1.25 * err[0] + 0.05
