"""The streaming default (``RobustEstimator``) with a fixed lag, its censoring of clipped readings, its bandwidth.

Expected values come from the recording itself (which samples are missing,
which readings sit at the sensor's range, from the simulator's clipping) and
from the reference motion; no number is taken from a run.
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

import armik_pin as ap
from armik_pin.exceptions import InputError
from armik_pin.model.noise import ADXL202
from armik_pin.solvers.robust.streaming import RESTART_GAP


@pytest.fixture(scope="module")
def arm():
    return ap.ArmModel.default()


def _run(est, rec, dt=None):
    out = []
    for i in range(len(rec)):
        out.append(est.step((rec.hand_position[i], rec.hand_quaternion[i]), rec.acc_a[i], rec.acc_b[i],
                            None if dt is None else dt[i]))  # fmt: skip
    return out


def test_lag_returns_every_sample_once_in_order(arm):
    rec = ap.simulate_session(arm, task="reach_forward", seed=1)
    ref = rec.reference_array(arm.joint_names)
    missing = np.zeros(len(rec), bool)
    missing[[100, 101]] = True
    gap = int(math.ceil(RESTART_GAP * rec.rate)) + 10  # long enough to restart the track
    missing[300:300 + gap] = True
    rec.acc_a[missing, 0] = np.nan
    est = ap.RobustEstimator(arm, rate=rec.rate, lag=0.2)
    assert est.lag == round(0.2 * rec.rate)
    out = _run(est, rec)
    assert [s for _, s in out[:est.lag]] == ["pending"] * est.lag
    assert all(np.all(np.isnan(q)) for q, _ in out[:est.lag])
    out = out[est.lag:] + est.flush()
    assert est.flush() == []
    assert len(out) == len(rec)
    status = np.array([s for _, s in out])
    q = np.array([q for q, _ in out])
    np.testing.assert_array_equal(status == "missing", missing)
    assert np.all(np.isfinite(q[~missing]))
    # the samples just before the restart were tracked by the filter before it, and are as good as the rest
    before = slice(300 - est.lag, 300)
    assert ap.error_report(q[before], ref[before], arm).mean_rms_deg < 1.0
    assert ap.error_report(q[~missing], ref[~missing], arm).mean_rms_deg < 1.0


def test_without_a_lag_flush_is_empty(arm):
    rec = ap.simulate_session(arm, task="reach_forward", seed=0, duration=0.3)
    est = ap.RobustEstimator(arm, rate=rec.rate)
    assert est.lag == 0
    out = _run(est, rec)
    assert "pending" not in [s for _, s in out]
    assert est.flush() == []


@pytest.mark.parametrize("lag", [-0.1, float("nan"), float("inf"), True, "0.2"])
def test_lag_is_checked(arm, lag):
    with pytest.raises(InputError, match="lag must be"):
        ap.RobustEstimator(arm, rate=100.0, lag=lag)


@pytest.fixture(scope="module")
def throw(arm):
    """An overhead throw measured by ADXL202s, which clip at their range (2 g) during the throw."""
    rec = ap.simulate_session(arm, task="overhead_throw", seed=0)
    acc = np.stack([rec.acc_a, rec.acc_b], axis=1)  # (N, 2, 3)
    at_range = np.abs(acc) >= ADXL202.saturation
    if not at_range.any():
        pytest.fail("the throw no longer drives the ADXL202 to its range: pick a faster motion")
    return rec, acc, at_range


def test_readings_at_the_range_are_censored(arm, throw):
    rec, acc, at_range = throw
    clipped = at_range.any(axis=(1, 2))
    # told the range: every sample with an axis at it
    est = ap.RobustEstimator(arm, rate=rec.rate, accel_noise=ADXL202)
    _run(est, rec)
    assert est.censored == int(clipped.sum())
    # not told: an axis beyond 1.5 g repeating its value exactly (the first sample of a clipped run is missed)
    repeat = np.zeros(len(rec), bool)
    repeat[1:] = ((np.abs(acc[1:]) > 1.5 * np.linalg.norm(arm.gravity)) & (acc[1:] == acc[:-1])).any(axis=(1, 2))
    est = ap.RobustEstimator(arm, rate=rec.rate)
    _run(est, rec)
    assert est.censored == int(repeat.sum())
    runs = int(np.sum(clipped[1:] & ~clipped[:-1]) + clipped[0])
    assert clipped.sum() - runs <= est.censored <= clipped.sum()


def test_a_lag_bridges_the_clipped_stretch(arm, throw):
    """With a lag the clipped stretch is smoothed from both sides: much closer to the truth than causal."""
    rec, _, _ = throw
    ref = rec.reference_array(arm.joint_names)
    err = {}
    for lag in (0.0, 0.25):
        est = ap.RobustEstimator(arm, rate=rec.rate, lag=lag)
        out = _run(est, rec)
        out = out[est.lag:] + est.flush()
        err[lag] = ap.error_report(np.array([q for q, _ in out]), ref, arm).mean_rms_deg
    assert err[0.25] < 0.6 * err[0.0]
    assert err[0.25] < 3.0  # the bound on any session


def test_causal_keeps_the_sensor_that_is_not_clipped(arm, throw):
    """Without a lag, a sample with one sensor at its range is still measured by the other's three axes.

    The same throw with the live sensor's reading also put at the range on those samples
    carries strictly less information: causal, it must be clearly worse (the live reading
    used); with a lag, where both readings of such a sample are dropped, identical.
    """
    rec, acc, at_range = throw
    clipped = at_range.any(axis=2)  # (N, 2): which sensor is at its range
    one = clipped.any(axis=1) & ~clipped.all(axis=1)
    if not one.any():
        pytest.fail("no sample of the throw has exactly one sensor at its range: pick another seed")
    hidden = copy.deepcopy(rec)
    for i in np.flatnonzero(one):
        live = hidden.acc_a if clipped[i, 1] else hidden.acc_b
        live[i, 0] = ADXL202.saturation
    ref = rec.reference_array(arm.joint_names)
    q = {}
    for lag in (0.0, 0.25):
        for name, r in (("live", rec), ("hidden", hidden)):
            est = ap.RobustEstimator(arm, rate=r.rate, accel_noise=ADXL202, lag=lag)
            out = _run(est, r)
            assert est.censored == int(clipped.any(axis=1).sum())
            q[lag, name] = np.array([q for q, _ in out[est.lag:] + est.flush()])
    err = {k: ap.error_report(v, ref, arm).mean_rms_deg for k, v in q.items()}
    assert err[0.0, "live"] < 0.95 * err[0.0, "hidden"]
    np.testing.assert_array_equal(q[0.25, "live"], q[0.25, "hidden"])


def _causal_error(arm, rec, monkeypatch, windows):
    import armik_pin.solvers.robust.streaming as streaming

    monkeypatch.setattr(streaming, "STREAM_WINDOWS", windows)
    est = ap.RobustEstimator(arm, rate=rec.rate)
    q = np.array([q for q, _ in _run(est, rec)])
    return ap.error_report(q, rec.reference_array(arm.joint_names), arm).mean_rms_deg


def test_the_window_follows_the_data(arm, throw, monkeypatch):
    """Causal: a noisy hand pose takes the long derivative window, a fast throw keeps the short one.

    The long window's fit averages the hand pose's noise down (at 100 Hz, 15 samples
    against 7: its second-derivative noise gain is 7 times smaller) and delays the
    measurement; so
    the choice must beat the short window alone where the pose is noisy, and lose
    nothing on a throw measured by encoders.
    """
    from armik_pin.model.noise import NOISY_TRACKER
    from armik_pin.solvers.robust.streaming import STREAM_WINDOWS

    noisy = ap.simulate_session(arm, task="lateral_raise", seed=0, pose_noise=NOISY_TRACKER)
    short = STREAM_WINDOWS[:1]
    assert _causal_error(arm, noisy, monkeypatch, STREAM_WINDOWS) < 0.8 * _causal_error(arm, noisy, monkeypatch, short)
    rec, _, _ = throw
    assert _causal_error(arm, rec, monkeypatch, STREAM_WINDOWS) < 1.05 * _causal_error(arm, rec, monkeypatch, short)


def test_the_bandwidth_follows_the_motion(arm, monkeypatch):
    """A slow reach with a 1 mm hand pose: the online bandwidth choice settles on the low density, and it pays.

    The constant density (the choice's ceiling) follows the hand pose's noise more;
    the low one averages it out where the swivel moves slowly.
    """
    import armik_pin.solvers.robust.streaming as streaming
    from armik_pin.model.noise import NOISY_TRACKER

    rec = ap.simulate_session(arm, task="reach_forward", seed=0, pose_noise=NOISY_TRACKER)
    ref = rec.reference_array(arm.joint_names)
    err, chosen = {}, {}
    for psds in (streaming.STREAM_PSDS, (streaming.STREAM_PSD,)):
        monkeypatch.setattr(streaming, "STREAM_PSDS", psds)
        est = ap.RobustEstimator(arm, rate=rec.rate)
        q = np.array([q for q, _ in _run(est, rec)])
        err[psds], chosen[psds] = ap.error_report(q, ref, arm).mean_rms_deg, est.process_noise
    chosen_online, constant = chosen
    assert chosen[chosen_online] == min(chosen_online)
    assert chosen[constant] == streaming.STREAM_PSD
    assert err[chosen_online] < 0.85 * err[constant]


def test_a_clipped_reading_chooses_the_fast_bandwidth(arm, throw, monkeypatch):
    """A throw after a slow wind-up: the first reading at the range chooses the largest density, losing nothing.

    The wind-up's slow motion chooses the low density; the throw itself would take
    seconds of evidence to undo that, so the clipped readings (the arm accelerating
    beyond the range) choose the fastest density at once.
    """
    import armik_pin.solvers.robust.streaming as streaming

    rec, _, at_range = throw
    first = int(np.flatnonzero(at_range.any(axis=(1, 2)))[0])
    ref = rec.reference_array(arm.joint_names)
    est = ap.RobustEstimator(arm, rate=rec.rate, accel_noise=ADXL202)
    chosen = []
    for i in range(len(rec)):
        est.step((rec.hand_position[i], rec.hand_quaternion[i]), rec.acc_a[i], rec.acc_b[i])
        chosen.append(est.process_noise)
    assert min(chosen[:first]) == min(streaming.STREAM_PSDS)  # the wind-up chose the slow one
    assert chosen[first] == max(streaming.STREAM_PSDS)
    online, constant = streaming.STREAM_PSDS, (streaming.STREAM_PSD,)
    err = {}
    for psds in (online, constant):
        monkeypatch.setattr(streaming, "STREAM_PSDS", psds)
        q = np.array([q for q, _ in _run(ap.RobustEstimator(arm, rate=rec.rate, accel_noise=ADXL202), rec)])
        err[psds] = ap.error_report(q, ref, arm).mean_rms_deg
    assert err[online] <= 1.02 * err[constant]
