"""The default method across missing samples (marker dropouts), offline and streaming.

Offline, short holes are bridged (:mod:`armik_pin.solvers.robust.holes`);
streaming, the derivative fits take the samples' own times
(``RobustEstimator._uneven_fits``). Expected values come from a second
computation (the even-step Savitzky-Golay weights, the exact derivative or
value of a polynomial, the masks built here) or from the same recording without
its dropouts; no number is taken from a run.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

import armik_pin as ap
from armik_pin.io.recording import Recording
from armik_pin.solvers.robust.holes import filled_pose, on_even_steps, short_holes
from armik_pin.solvers.robust.options import HOLE_TIME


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


def _dropouts(n: int, seed: int = 0) -> np.ndarray:
    """1 to 4 samples missing every 8 to 15 (a quarter of the samples), away from the ends, (n,) bool."""
    rng = np.random.default_rng(seed)
    missing = np.zeros(n, bool)
    i = 100
    while i < n - 100:
        k = int(rng.integers(1, 5))
        missing[i:i + k] = True
        i += k + int(rng.integers(8, 16))
    return missing


def _streamed(arm, rec, drop):
    est = ap.RobustEstimator(arm, rate=rec.rate)
    out = []
    for j in range(len(rec)):
        acc_a = np.full(3, np.nan) if drop[j] else rec.acc_a[j]
        out.append(est.step((rec.hand_position[j], rec.hand_quaternion[j]), acc_a, rec.acc_b[j]))
    return np.array([q for q, _ in out]), np.array([s for _, s in out])


def _offline(arm, rec, drop):
    r = copy.deepcopy(rec)
    r.hand_position[drop] = np.nan  # a marker dropout: no hand pose
    est = ap.estimate(arm, r)
    return est.q, est.status


@pytest.mark.parametrize("form", [_offline, _streamed], ids=["offline", "streaming"])
@pytest.mark.parametrize("task, seed", [("circle_drawing", 0), ("random_reaches", 0)])
def test_dropouts_cost_little(arm, form, task, seed):
    """Short dropouts (1-4 samples every 8-15, a quarter of the samples) barely change the other samples' estimate.

    Before, the offline track broke into runs at every hole (each run with its own
    off-centre derivative fits and its own smoothing: 1.9 and 6.3 times the error
    without dropouts on these two recordings), and the streaming derivative windows
    spanned the gaps as if the samples were evenly spaced (7.6 and 1.6 times). The
    bound: a fit on about three quarters of its samples has about 1/sqrt(0.75) = 1.15
    times the noise, rounded up to 1.25, plus 0.05° for recordings whose error is that
    small (0.1° on the circle) and the fits' own noise all of it.
    """
    rec = ap.simulate_session(arm, task=task, seed=seed)
    ref = rec.reference_array(arm.joint_names)
    missing = _dropouts(len(rec))
    err = []
    for drop in (np.zeros(len(rec), bool), missing):
        q, status = form(arm, rec, drop)
        np.testing.assert_array_equal(status == "missing", drop)  # no sample dropped or made up
        assert np.all(np.isnan(q[drop])) and np.all(np.isfinite(q[~drop]))
        err.append(ap.error_report(q[~missing], ref[~missing], arm).mean_rms_deg)
    assert err[1] < 1.25 * err[0] + 0.05


def test_short_holes_are_the_bridgeable_ones():
    """Holes with valid samples on both sides, short enough and at even steps; not the ends, nor long ones."""
    t = np.arange(40) * 0.01
    missing = np.zeros(40, bool)
    missing[[0, 1]] = True  # at the start: no valid sample before
    missing[5:8] = True  # 3 samples: 0.04 s from valid to valid
    n_long = int(round(HOLE_TIME / 0.01))  # valid to valid n_long + 1 steps: longer than HOLE_TIME
    missing[12:12 + n_long] = True
    missing[-1] = True  # at the end
    expect = np.zeros(40, bool)
    expect[5:8] = True
    np.testing.assert_array_equal(short_holes(missing, t, HOLE_TIME), expect)
    # a long time step inside a hole (the recording paused) breaks the track instead
    t2 = t.copy()
    t2[7:] += 1.0
    expect[5:8] = False
    np.testing.assert_array_equal(short_holes(missing, t2, HOLE_TIME), expect)


def test_filled_pose_reproduces_smooth_motion():
    """A cubic position is interpolated exactly; a rotation at constant rate to the fit's Taylor remainder."""
    t = np.arange(30) * 0.01
    rng = np.random.default_rng(2)
    coef = rng.normal(size=(4, 3))
    position = np.vander(t, 4, increasing=True) @ coef
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    omega = 2.0  # [rad/s]
    half = 0.5 * omega * t
    quaternion = np.column_stack([np.sin(half)[:, None] * axis, np.cos(half)])
    quaternion[::2] *= -1.0  # either sign of a unit quaternion is the same rotation
    missing = np.zeros(30, bool)
    missing[10:14] = True
    holes = short_holes(missing, t, HOLE_TIME)
    assert holes[10:14].all()
    pos_in, quat_in = position.copy(), quaternion.copy()
    pos_in[missing] = np.nan
    quat_in[12] = np.nan  # one sample without its orientation, the others without their position only
    pos, quat = filled_pose(pos_in, quat_in, t, missing, holes)
    np.testing.assert_allclose(pos, position, atol=1e-12)
    # the fit spans 0.12 s of quaternion components: remainder ~ (omega/2 * 0.12)^4 / 24 ~ 1e-6
    dot = np.abs(np.sum(quat * quaternion, axis=1))
    assert np.all(np.degrees(2.0 * np.arccos(np.clip(dot, -1.0, 1.0))) < 1e-4)
    np.testing.assert_array_equal(quat[missing & (np.arange(30) != 12)], quaternion[missing & (np.arange(30) != 12)])


def test_rows_left_out_are_bridged_like_missing_ones(arm):
    """A recording that leaves the lost samples out (time steps of 2-5 periods) gets the estimate of NaN rows.

    The rows put back are the NaN rows of the same samples (their times to rounding,
    2e-15 s), so the estimates agree to rounding too.
    """
    rec = ap.simulate_session(arm, task="random_reaches", seed=0)
    drop = _dropouts(len(rec))
    keep = ~drop
    nan_rows = copy.deepcopy(rec)
    for a in (nan_rows.hand_position, nan_rows.hand_quaternion, nan_rows.acc_a, nan_rows.acc_b):
        a[drop] = np.nan  # nothing measured at a lost sample
    ref = ap.estimate(arm, nan_rows)
    q_nan, with_nan = ref.q[keep], np.asarray(ref.status)
    left_out = Recording(rec.t[keep], rec.hand_position[keep], rec.hand_quaternion[keep], rec.acc_a[keep],
                         rec.acc_b[keep], {k: v[keep] for k, v in rec.reference.items()})  # fmt: skip
    est = ap.estimate(arm, left_out)
    np.testing.assert_array_equal(est.t, left_out.t)
    assert list(est.status) == list(with_nan[keep])
    np.testing.assert_allclose(est.q, q_nan, rtol=0, atol=1e-9)


def test_on_even_steps_puts_back_the_left_out_samples():
    """Steps of 2 and 3 periods get 1 and 2 NaN rows at even times; a jittered or a long step is left alone."""
    dt = 0.01
    t = np.array([0, 1, 2, 4, 5, 8, 9, 10, 11.2, 12.2, 40, 41], float) * dt  # 2, 3 periods; 1.2 (jitter); 27.8 (long)
    n = t.size
    rng = np.random.default_rng(3)
    rec = Recording(t, rng.normal(size=(n, 3)), np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)), rng.normal(size=(n, 3)),
                    rng.normal(size=(n, 3)))  # fmt: skip
    full, rows = on_even_steps(rec, HOLE_TIME)
    np.testing.assert_array_equal(rows, [0, 1, 2, 4, 5, 8, 9, 10, 11, 12, 13, 14])
    np.testing.assert_allclose(full.t[[3, 6, 7]], np.array([3, 6, 7]) * dt, atol=1e-15)
    np.testing.assert_array_equal(full.hand_position[rows], rec.hand_position)
    assert np.all(np.isnan(full.hand_position[[3, 6, 7]])) and np.all(np.isnan(full.acc_a[[3, 6, 7]]))
    assert on_even_steps(Recording(t[:3], *(a[:3] for a in (rec.hand_position, rec.hand_quaternion, rec.acc_a,
                                                             rec.acc_b))), HOLE_TIME) is None  # fmt: skip
