"""The measurements' own white-noise level (fourth differences) and the EKF with a wrong preset."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from scipy.stats import chi2

from armik_pin.estimate import estimate
from armik_pin.model.arm import ArmModel
from armik_pin.model.noise import ADXL202, ADXL202_WHITE, OPTICAL_TRACKER, ROBOT_ENCODERS, PoseNoise
from armik_pin.sim.simulate import simulate_session
from armik_pin.solvers.filters import noise_level as nl


@pytest.fixture(scope="module")
def arm() -> ArmModel:
    return ArmModel.default()


def _relative_sd(axes: int, n: int) -> float:
    """Relative standard deviation of the level: the median of ``n`` values of ``χ²_m / m`` (about
    ``n / CORRELATION_FACTOR`` independent ones) has variance ``1 / (4 n_eff f(κ)²)``."""
    kappa = chi2.median(axes) / axes
    density = axes * chi2.pdf(axes * kappa, axes)  # density of χ²_m / m at its median
    return 1.0 / (2.0 * kappa * density * math.sqrt(n / nl.CORRELATION_FACTOR))


def test_the_noise_level_of_a_moving_hand_is_the_simulated_noise(arm):
    """Reach forward at 100 Hz, optical-tracker hand pose (0.2 mm, 0.3° per axis) and white
    accelerometer noise (the motion's fourth difference is ~1e-7 m, far below the noise). From
    the first full window on (4 + window samples) every group's level is within -3 / +4 of its
    relative standard deviations of the simulated variance at every sample (the median of
    χ² values is skewed to the right; the asymptotic sd over-states a Monte Carlo's by ~20 %), and
    its median over the session (about one independent window per window length) within 3 of
    that sd divided by the square root of the number of windows. With the true levels as presets
    nothing is rejected at any sample (a false rejection needs half a window above 4× the
    variance)."""
    rec = simulate_session(arm, "reach_forward", duration=6.0, accel_noise=ADXL202_WHITE, pose_noise=OPTICAL_TRACKER,
                           seed=3)  # fmt: skip
    truth = np.array([OPTICAL_TRACKER.position_std, OPTICAL_TRACKER.orientation_std, ADXL202_WHITE.white_std]) ** 2
    level = nl.NoiseLevel(rec.rate)
    rot = rec.hand_rotation()
    ratio, rejected = [], False
    for k in range(len(rec)):
        level.update(rec.hand_position[k], rot[k], np.concatenate([rec.acc_a[k], rec.acc_b[k]]))
        rejected |= bool(level.rejects(truth).any())
        if k >= 4 + level.size - 1:
            ratio.append(level.variance / truth)
        elif k < 4 + nl.NOISE_MIN_SAMPLES - 1:
            assert np.all(np.isnan(level.variance))
    ratio = np.array(ratio)
    rel = np.array([_relative_sd(m, level.size) for m in (3, 3, 6)])
    assert np.all((ratio > 1.0 - 3.0 * rel) & (ratio < 1.0 + 4.0 * rel)), (ratio.min(axis=0), ratio.max(axis=0), rel)
    windows = len(ratio) / level.size
    assert np.all(np.abs(np.median(ratio, axis=0) - 1.0) < 3.0 * rel / math.sqrt(windows)), np.median(ratio, axis=0)
    assert not rejected


def test_a_gap_restarts_the_differences_and_keeps_the_window(arm):
    """After a missing sample the next differences need five new samples (none spans the gap);
    the window's values are kept."""
    rng = np.random.default_rng(5)
    level = nl.NoiseLevel(100.0)
    for _ in range(30):
        level.update(1e-3 * rng.standard_normal(3), np.eye(3), rng.standard_normal(6))
    count, before = level.count, level.variance.copy()
    level.interrupt()
    for _ in range(4):
        level.update(np.full(3, 5.0), np.eye(3), np.zeros(6))  # a jump across the gap: no difference
    assert level.count == count
    np.testing.assert_array_equal(level.variance, before)


def _mean_rms(est, ref) -> float:
    return float(np.degrees(np.mean(np.sqrt(np.mean((est.q - ref) ** 2, axis=0)))))


def test_ekf_with_the_encoder_preset_on_optical_data_takes_the_data_level(arm):
    """The robustness benchmark's ``mismatched`` session reach_forward seed 0 (optical-tracker data,
    the encoder preset assumed, 50× too confident): the hand-pose level rejects the preset after
    ``4 + NOISE_MIN_SAMPLES`` samples, the filter's noise is the data's from then on, and the
    estimate is within the issue's 3× of the matched preset's (it was 3.9×: the filter chased
    the hand-pose noise, the accelerometers looked noisy and were de-weighted)."""
    rec = simulate_session(arm, "reach_forward", duration=6.0, accel_noise=ADXL202, pose_noise=OPTICAL_TRACKER, seed=0)
    ref = rec.reference_array(arm.joint_names)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mis = estimate(arm, rec, method="ekf", pose_noise=ROBOT_ENCODERS)
    matched = estimate(arm, rec, method="ekf", pose_noise=OPTICAL_TRACKER)
    assert _mean_rms(mis, ref) <= 3.0 * _mean_rms(matched, ref)
    # The first sample starts the filter (closed form); the level sees samples 1, 2, ...: its
    # first value is at sample 4 + NOISE_MIN_SAMPLES.
    k0 = 4 + nl.NOISE_MIN_SAMPLES
    std = mis.extra["noise_std"][:, :2]
    preset = np.array([ROBOT_ENCODERS.position_std, ROBOT_ENCODERS.orientation_std])
    truth = np.array([OPTICAL_TRACKER.position_std, OPTICAL_TRACKER.orientation_std])
    full = 5 + int(round(nl.NOISE_WINDOW * rec.rate))  # the first full window
    # a lower bound of the noise (the innovation matching may add to it): the level's 3-sd band
    low = np.sqrt(1.0 - 3.0 * _relative_sd(3, full - 5))
    assert np.all(std[full:] >= low * truth), (std[full:].min(axis=0) / truth, low)
    assert np.all(std[k0:] > 2.0 * preset)  # rejected from the first level on (NOISE_REJECT_RATIO 4 in variance)


def test_ekf_with_a_mismatched_preset_stays_on_human_urdf():
    """example-robot-data's human.urdf (y up), random reaches, hand pose 0.5 mm / 0.3°, white
    accelerometer noise, sensors 1 cm off the axis, the default (encoder) preset: within 3× the
    matched preset's mean joint RMS, never a joint 20° off, and never lost (no re-initialisation
    needed). (Before the data's noise level this seed was 13.9× the matched result: the
    adaptive noise raised the accelerometers' level instead of the hand pose's, the filter
    followed a wrong solution for seconds and re-initialised three times.)"""
    from test_outliers import _human_arm

    arm = _human_arm()
    pose_noise = PoseNoise(position_std=0.5e-3, orientation_std=math.radians(0.3))
    rec = simulate_session(arm, "random_reaches", seed=4, accel_noise=ADXL202_WHITE, pose_noise=pose_noise)
    ref = rec.reference_array(arm.joint_names)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        est = estimate(arm, rec, method="ekf")
        matched = estimate(arm, rec, method="ekf", pose_noise=pose_noise)
    assert _mean_rms(est, ref) <= 3.0 * _mean_rms(matched, ref)
    assert np.degrees(np.abs(est.q - ref)).max() < 20.0
    assert est.extra["reinit"].sum() == 0
