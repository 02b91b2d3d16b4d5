"""``kalman`` and ``smoother`` are never worse than ``analytic``, their own measurement (issue 11).

The paper's filters smooth the closed-form angles. Where the motion is faster
than the motion prior (a 1 Hz push, the acceleration phase of a reach) a
filter with a fixed process noise lags its measurement, and where the
closed form's swivel error depends on the sample's own noise (near the top
or bottom of the swivel circle, the arm nearly straight) a per-sample weight
taken at the sample biases the average. Both made ``kalman`` worse than the
closed form it filters on some sessions of ``benchmarks/bench_robustness.py``
(up to 6 %). The process noise now adapts to the innovations' whiteness
(:func:`armik_pin.solvers.filters.joint_kf._adapt_joint`) and the
closed-form variance is taken at the prediction. With sensors 2 cm off the
axis the closed form's error varies slowly and then fast, and three sessions
stayed up to 0.39 % above ``analytic``; the lag guard
(:mod:`armik_pin.solvers.filters.lag_guard`) reports the closed form's
angle in proportion to the innovations' correlation.

The expected values are the closed form's own errors on the same data (an
independent computation) and, for the synthetic filter test, the measurement
noise itself. Sessions are built as the benchmark builds them (task motion,
seeded simulation); each case below was worse than ``analytic`` before the
change (the ratio in its comment).
"""

from __future__ import annotations

import numpy as np
import pytest

from armik_pin.estimate import estimate
from armik_pin.model.arm import ArmModel, angle_wrap
from armik_pin.sim.motions import sample_times
from armik_pin.sim.tasks import task_motion
from armik_pin.model.noise import ADXL202, ADXL202_WHITE, NOISY_TRACKER, ROBOT_ENCODERS
from armik_pin.sim.simulate import off_axis_placements, simulate_motion
from armik_pin.solvers.filters.joint_kf import JointKalmanFilter
from armik_pin.solvers.filters.motion import motion_psd

DURATION = 6.0


def _mean_rms_deg(q, ref) -> float:
    """Mean over joints of the RMS angle error [deg]."""
    return float(np.mean(np.degrees(np.sqrt(np.mean(angle_wrap(q - ref) ** 2, axis=0)))))


def _ratios(arm, task, seed, rate, accel, pose, **options) -> dict[str, float]:
    """kalman/analytic and smoother/analytic mean joint RMS on one seeded session (presets told)."""
    rec = simulate_motion(arm, task_motion(arm, task, DURATION, seed), sample_times(DURATION, rate), accel, pose, seed=seed)
    ref = rec.reference_array(arm.joint_names)
    base = _mean_rms_deg(estimate(arm, rec, method="analytic").q, ref)
    out = {}
    for m in ("kalman", "smoother"):
        out[m] = _mean_rms_deg(estimate(arm, rec, method=m, accel_noise=accel, pose_noise=pose, **options).q, ref) / base
    return out


# (task, seed, sensor offset [m], rate [Hz], accelerometer, hand pose): kalman/analytic before -> now
SESSIONS = {
    "push-1cm": ("wheelchair_push", 3, 0.01, 100.0, ADXL202, ROBOT_ENCODERS),  # 1.023 -> 0.988
    "push-50Hz": ("wheelchair_push", 0, 0.0, 50.0, ADXL202, ROBOT_ENCODERS),  # 1.022 -> 0.986
    "straight-arm": ("reach_forward", 2, 0.0, 100.0, ADXL202, NOISY_TRACKER),  # 1.012 (smoother 1.003) -> 0.993
    "near-merge": ("random_reaches", 0, 0.0, 100.0, ADXL202_WHITE, ROBOT_ENCODERS),  # 1.038 -> 0.951
    "throw": ("overhead_throw", 0, 0.0, 100.0, ADXL202, NOISY_TRACKER),  # 0.22 -> 0.19
}


@pytest.mark.parametrize("name", list(SESSIONS))
def test_filters_are_not_worse_than_the_closed_form_on_the_shipped_arm(name):
    """Fast push (1 Hz, off-axis sensors, 50 Hz), a held straight arm, candidates meeting, a throw."""
    task, seed, offset, rate, accel, pose = SESSIONS[name]
    base = ArmModel.default()
    arm = base if offset == 0.0 else ArmModel.default(accelerometers=off_axis_placements(base, offset=offset))
    ratios = _ratios(arm, task, seed, rate, accel, pose)
    assert ratios["kalman"] <= 1.0, ratios
    assert ratios["smoother"] <= 1.0, ratios


# (task, seed) with sensors 2 cm off the axis (the benchmark's off-2cm sessions): kalman/analytic
# without the lag guard -> with it
OFF_AXIS = {
    "reaches-2cm": ("random_reaches", 0),  # 1.0039 -> 0.9988
    "push-2cm-s3": ("wheelchair_push", 3),  # 1.0011 -> 0.9982
    "push-2cm-s0": ("wheelchair_push", 0),  # 1.0009 -> 0.9985
}


@pytest.mark.parametrize("name", list(OFF_AXIS))
def test_lag_guard_keeps_kalman_at_or_below_the_closed_form_with_off_axis_sensors(name):
    """The benchmark's three sessions where the filter alone stayed above ``analytic``: it still
    does without the guard (the premise), and does not with it; the smoother (which the guard
    does not touch) is below either way."""
    task, seed = OFF_AXIS[name]
    base = ArmModel.default()
    arm = ArmModel.default(accelerometers=off_axis_placements(base, offset=0.02))
    plain = _ratios(arm, task, seed, 100.0, ADXL202, ROBOT_ENCODERS, lag_guard=None)
    guarded = _ratios(arm, task, seed, 100.0, ADXL202, ROBOT_ENCODERS)
    assert plain["kalman"] > 1.0, plain
    assert guarded["kalman"] <= 1.0, guarded
    assert guarded["smoother"] == plain["smoother"] <= 1.0


# (seed, side, up, singular) of tests/srs_arms.py, sensor offset [m]: kalman, smoother / analytic before -> now
GENERAL = {
    "100-right-z-none": ((100, "right", "z", "none"), 0.02),  # 1.067, 0.901 -> 0.998, 0.961
    "104-right-z-shoulder": ((104, "right", "z", "shoulder"), 0.01),  # 1.008, 1.026 -> 0.995, 0.994
}


@pytest.mark.parametrize("name", list(GENERAL))
def test_filters_are_not_worse_than_the_closed_form_on_a_general_arm(name, tmp_path):
    """The 1 Hz push on general S-R-S arms (oblique axes, offsets) with off-axis sensors."""
    from srs_arms import random_srs_arm

    (seed, side, up, singular), offset = GENERAL[name]
    design = random_srs_arm(tmp_path, seed, side, up, singular)
    base = ArmModel.from_urdf(design.path, **design.kwargs)
    arm = base.with_accelerometers(off_axis_placements(base, offset=offset))
    ratios = _ratios(arm, "wheelchair_push", 0, 100.0, ADXL202, ROBOT_ENCODERS)
    assert ratios["kalman"] <= 1.0, ratios
    assert ratios["smoother"] <= 1.0, ratios


def _filter(z, dt, r, adapt_time):
    f = JointKalmanFilter(np.full(7, r), np.full(7, motion_psd()), 3, adapt_time=adapt_time)
    f.initialise(z[0], np.full(7, r))
    out = [f.angles]
    for k in range(1, len(z)):
        f.predict(dt)
        f.update(z[k], np.full(7, r))
        out.append(f.angles)
    return np.array(out), f


@pytest.mark.parametrize("rate", [50.0, 100.0, 1000.0])
def test_adaptive_joint_filter_is_never_worse_than_its_measurements(rate):
    """Sines from rest to 3 Hz (0.5 rad) in white noise of σ = 0.02 rad: the measurements' error
    is σ; the filter with the minimum-jerk prior alone lags the fast ones by several σ, the
    adaptive one stays below σ on every joint, at every rate (after a one-second start)."""
    rng = np.random.default_rng(7)
    dt, sigma = 1.0 / rate, 0.02
    t = np.arange(0.0, 6.0, dt)
    freqs = np.array([0.0, 0.25, 0.5, 1.0, 1.5, 2.0, 3.0])
    signal = 0.5 * np.sin(2.0 * np.pi * np.outer(t, freqs))
    z = signal + sigma * rng.standard_normal(signal.shape)
    settled = slice(int(rate), None)
    fixed, _ = _filter(z, dt, sigma**2, None)
    adaptive, f = _filter(z, dt, sigma**2, 0.1)
    rms_fixed = np.sqrt(np.mean((fixed - signal)[settled] ** 2, axis=0))
    rms_adaptive = np.sqrt(np.mean((adaptive - signal)[settled] ** 2, axis=0))
    assert rms_fixed[-1] > 2.0 * sigma, rms_fixed / sigma  # the premise: the fixed prior lags
    assert np.all(rms_adaptive < sigma), rms_adaptive / sigma
    assert np.all(f.scale >= 1.0)  # never below the prior
    np.testing.assert_array_equal(_filter(z, dt, sigma**2, None)[1].scale, np.ones(7))


def test_adapt_time_is_checked():
    from armik_pin.exceptions import InputError

    for bad in (0.0, -1.0, float("nan"), "0.1"):
        with pytest.raises(InputError, match="adapt_time"):
            JointKalmanFilter(np.ones(7), np.ones(7), adapt_time=bad)


def test_rts_over_the_adaptive_filter_is_the_exact_smoother_of_its_model():
    """With the process noise adapted per step, RTS over the forward pass = the MAP of the
    linear-Gaussian model with those per-step process covariances (recovered from the
    recorded covariances, ``Q_k = P_k|k-1 - F P_k-1|k-1 Fᵀ``), solved by normal equations."""
    from armik_pin.solvers.filters.kalman import FilterRun, FilterSettings
    from armik_pin.solvers.filters.motion import white_jerk_matrices
    from armik_pin.solvers.filters.noise_model import SensorNoise
    from armik_pin.solvers.filters.smoother import smooth

    rng = np.random.default_rng(4)
    n, dt, r = 60, 0.01, 1e-4
    t = dt * np.arange(n)
    z = 0.4 * np.sin(2.0 * np.pi * 2.5 * t)[:, None] * np.ones(7) + rng.normal(scale=0.01, size=(n, 7))
    kf = JointKalmanFilter(np.full(7, r), np.full(7, motion_psd()), order=3, adapt_time=0.05)
    mp, cp, mf, cf = (np.empty((n, 7, 3)), np.empty((n, 7, 3, 3)), np.empty((n, 7, 3)), np.empty((n, 7, 3, 3)))
    kf.initialise(z[0])
    m0, p0 = kf.mean.copy(), kf.cov.copy()
    for k in range(n):
        if k:
            kf.predict(dt)
        mp[k], cp[k] = kf.mean, kf.cov
        if k:
            kf.update(z[k])
        mf[k], cf[k] = kf.mean, kf.cov
    assert kf.scale.max() > 10.0  # the premise: the process noise did adapt
    settings = FilterSettings(np.full(7, r), np.full(7, motion_psd()), 3, 1 / dt, SensorNoise(1.0, 1.0, 1.0), False)
    run = FilterRun(mf[:, :, 0], np.sqrt(cf[:, :, 0, 0]), np.full(n, "ok"), z, mp, cp, mf, cf, np.full(n, dt), 0, settings, 0.0)
    ms, cs = smooth(run)
    f = white_jerk_matrices(dt, 3)[0]
    for j in range(7):
        hess = np.zeros((3 * n, 3 * n))
        grad = np.zeros(3 * n)
        p0inv = np.linalg.inv(p0[j])
        hess[:3, :3] += p0inv
        grad[:3] += p0inv @ m0[j]
        for k in range(n - 1):
            qk = cp[k + 1, j] - f @ cf[k, j] @ f.T
            a = np.zeros((3, 3 * n))
            a[:, 3 * k : 3 * k + 3] = -f
            a[:, 3 * k + 3 : 3 * k + 6] = np.eye(3)
            hess += a.T @ np.linalg.inv(qk) @ a
        for k in range(1, n):
            hess[3 * k, 3 * k] += 1.0 / r
            grad[3 * k] += z[k, j] / r
        x = np.linalg.solve(hess, grad).reshape(n, 3)
        # As in test_filters' constant-noise version the dense normal equations are badly
        # conditioned (accurate to ~1e-7 relative), and here each Q_k is recovered as a
        # difference of covariances (its own rounding, relative ~1e-9 of P on ~1e-5 of Q):
        # 1e-6.
        scale = np.abs(x).max(axis=0)
        np.testing.assert_allclose(ms[:, j] / scale, x / scale, rtol=0, atol=1e-6)
