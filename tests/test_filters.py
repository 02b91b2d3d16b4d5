"""Tests of the filters: ``kalman``, ``smoother`` (RTS) and ``ekf``.

One short seeded session (task ``reach_forward``, 100 Hz, ADXL202, robot
encoders, sensors 1 cm off the upper-arm axis) is simulated once per module
and shared. Expected values come from the simulator's true angles (the
reference), from Pinocchio (the exact sensor model of
:func:`armik_pin.sim.simulate.measure`), from finite differences, or from Monte
Carlo runs of the closed form; none is pasted from a run of the filters.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pinocchio as pin
import pytest

from armik_pin.estimate import estimate
from armik_pin.exceptions import NoiseModelWarning
from armik_pin.metrics import error_report
from armik_pin.model.arm import AccelerometerPlacement, ArmModel
from armik_pin.model.noise import ADXL202, ADXL202_WHITE, OPTICAL_TRACKER, ROBOT_ENCODERS, PoseNoise
from armik_pin.io.recording import Recording
from armik_pin.sim.simulate import measure, off_axis_placements, simulate_session
from armik_pin.solvers.filters import ekf as ekf_mod
from armik_pin.solvers.filters import kalman as kalman_mod
from armik_pin.solvers.filters.ekf import EKFEstimator
from armik_pin.solvers.filters.ekf_model import measurement_residual, predict_measurements
from armik_pin.solvers.filters.kalman import KalmanEstimator
from armik_pin.solvers.filters.noise_model import SensorNoise, closed_form_covariance, height_std


@pytest.fixture(scope="module")
def arm() -> ArmModel:
    return ArmModel.default(accelerometers=off_axis_placements(ArmModel.default(), offset=0.01))


@pytest.fixture(scope="module")
def session(arm):
    rec = simulate_session(arm, "reach_forward", rate=100.0, accel_noise=ADXL202, pose_noise=ROBOT_ENCODERS, seed=3)
    return rec, rec.reference_array(arm.joint_names)


@pytest.fixture(scope="module")
def results(arm, session):
    rec, _ = session
    return {m: estimate(arm, rec, method=m) for m in ("analytic", "kalman", "smoother", "ekf")}


def _pose(rec: Recording, k: int) -> tuple[np.ndarray, np.ndarray]:
    return rec.hand_position[k], rec.hand_quaternion[k]


def _rotated_sensor_arm() -> ArmModel:
    # Off-axis AND rotated sensors: every term of the Jacobian matters.
    return ArmModel.default(
        accelerometers=[
            AccelerometerPlacement("sa", "upper_arm", (0.012, 0.006, -0.08), (0.3, 0.1, -0.2)),
            AccelerometerPlacement("sb", "upper_arm", (-0.01, 0.011, -0.26), (0.0, 0.2, 1.0)),
        ]
    )


# ---------------------------------------------------------------- EKF model
def test_predicted_measurements_equal_the_simulator():
    """The EKF's measurement model is the simulator's exact sensor model."""
    arm = _rotated_sensor_arm()
    rng = np.random.default_rng(11)
    q = arm.random_configurations(5, rng)
    v = rng.normal(scale=2.0, size=(5, 7))
    a = rng.normal(scale=10.0, size=(5, 7))
    exact = measure(arm, q, v, a)
    for k in range(5):
        pred = predict_measurements(arm, np.concatenate([q[k], v[k], a[k]]))
        np.testing.assert_allclose(pred.hand.translation, exact.hand_position[k], atol=1e-12)
        np.testing.assert_allclose(pred.hand.rotation, exact.hand_rotation[k], atol=1e-12)
        np.testing.assert_allclose(pred.acc, np.concatenate([exact.acc_a[k], exact.acc_b[k]]), atol=1e-10)


def test_measurement_jacobian_matches_finite_differences():
    """H = -dr/dx (hand pose log-map and six accelerometer axes) against central differences."""
    arm = _rotated_sensor_arm()
    rng = np.random.default_rng(5)
    eps = 1e-6
    for _ in range(4):
        x = np.concatenate([arm.random_configurations(1, rng)[0], rng.normal(size=7), rng.normal(scale=3.0, size=7)])
        meas = arm.hand_pose(x[:7] + rng.normal(scale=0.05, size=7))  # residual away from zero
        acc = rng.normal(size=6)
        _, h = measurement_residual(arm, x, meas.translation, meas.rotation, acc)
        num = np.empty_like(h)
        for j in range(21):
            e = np.zeros(21)
            e[j] = eps
            rp = measurement_residual(arm, x + e, meas.translation, meas.rotation, acc)[0]
            rm = measurement_residual(arm, x - e, meas.translation, meas.rotation, acc)[0]
            num[:, j] = -(rp - rm) / (2 * eps)
        # Central differences: truncation ~eps² * |d³r| and rounding ~1e-16 * |r| / eps, both < 1e-7 here.
        np.testing.assert_allclose(h, num, atol=1e-7 * max(1.0, np.abs(h).max()))


def test_ekf_on_a_general_urdf(tmp_path):
    """y up, shoulder away from the origin, hand frame offset, unaligned joint frames:
    the EKF's model is the URDF's, so its Jacobian is exact there too and it tracks
    a noisy session as on the shipped arm."""
    from urdf_variants import combined

    path, kwargs, _ = combined(tmp_path)
    arm = ArmModel.from_urdf(path, **kwargs)
    rng = np.random.default_rng(8)
    x = np.concatenate([arm.random_configurations(1, rng)[0], rng.normal(size=7), rng.normal(size=7)])
    meas = arm.hand_pose(x[:7] + 0.03)
    acc = rng.normal(size=6)
    _, h = measurement_residual(arm, x, meas.translation, meas.rotation, acc)
    num = np.empty_like(h)
    for j in range(21):
        e = np.zeros(21)
        e[j] = 1e-6
        rp = measurement_residual(arm, x + e, meas.translation, meas.rotation, acc)[0]
        rm = measurement_residual(arm, x - e, meas.translation, meas.rotation, acc)[0]
        num[:, j] = -(rp - rm) / 2e-6
    np.testing.assert_allclose(h, num, atol=1e-7 * max(1.0, np.abs(h).max()))
    rec = simulate_session(arm, "hand_to_mouth", duration=4.0, seed=0)
    err = error_report(estimate(arm, rec, method="ekf").q, rec.reference_array(arm.joint_names))
    # Same sensors and noise as on the shipped arm, where the EKF stays near 0.2° mean RMS.
    assert err.mean_rms_deg < 0.5 and err.rms_deg.max() < 1.0


# ------------------------------------------------------- noise derivation
def test_closed_form_covariance_matches_monte_carlo(arm):
    """The propagated variance of the closed-form angles equals the spread of the
    closed form over many noisy copies of one static sample."""
    from armik_pin.solvers.closed_form.analytic import estimate as analytic_estimate

    pose_noise = PoseNoise(position_std=0.2e-3, orientation_std=math.radians(0.3))  # optical tracker
    noise = SensorNoise(ADXL202_WHITE.white_std, pose_noise.position_std, pose_noise.orientation_std)
    # A static configuration whose elbow is well away from the top/bottom of the swivel circle.
    q = np.radians([60.0, 40.0, 30.0, 80.0, 10.0, 10.0, 5.0])
    n = 3000
    rng = np.random.default_rng(2)
    exact = measure(arm, np.tile(q, (n, 1)))
    pos = exact.hand_position + pose_noise.position_std * rng.standard_normal((n, 3))
    from armik_pin.model.noise import exp_so3
    from armik_pin.io.recording import quaternion_from_rotation

    rot = exact.hand_rotation @ exp_so3(pose_noise.orientation_std * rng.standard_normal((n, 3)))
    sa = ADXL202_WHITE.white_std
    rec = Recording(
        t=np.arange(n) * 0.01,
        hand_position=pos,
        hand_quaternion=quaternion_from_rotation(rot),
        acc_a=exact.acc_a + sa * rng.standard_normal((n, 3)),
        acc_b=exact.acc_b + sa * rng.standard_normal((n, 3)),
    )
    est = analytic_estimate(arm, rec, initial=q)
    assert np.all(est.status == "ok")
    emp = np.var(est.q - q, axis=0)
    pred = np.diag(closed_form_covariance(arm, q, noise))
    # Sample variance of n Gaussian draws: relative std sqrt(2/n) = 2.6 %; 5 sigma plus
    # the (second-order) linearisation error.
    np.testing.assert_allclose(emp, pred, rtol=0.15)
    # The elbow-height formula alone, on its own.
    h = est.elbow_height
    assert abs(np.std(h) / height_std(arm, sa) - 1.0) < 0.15


# ------------------------------------------------------------- orderings
def test_filters_improve_in_the_expected_order(arm, session, results):
    """Weaker, robust versions of the benchmark's orderings, on one session."""
    _, ref = session
    rms = {m: error_report(e.q, ref).rms_deg for m, e in results.items()}
    assert rms["kalman"].mean() < 0.8 * rms["analytic"].mean()
    assert rms["ekf"].mean() < 0.8 * rms["kalman"].mean()
    # RTS uses the future too: no joint clearly worse than the causal filter.
    assert np.all(rms["smoother"] <= 1.05 * rms["kalman"] + 1e-3)


def test_every_filter_reports_a_std(arm, session, results):
    rec, ref = session
    for m in ("kalman", "smoother", "ekf"):
        est = results[m]
        assert est.std is not None and est.std.shape == (len(rec), 7)
        assert np.all(np.isfinite(est.std[1:])) and np.all(est.std[1:] > 0)
    # The smoother's covariance is never larger than the filter's (it adds information).
    assert np.all(results["smoother"].std <= results["kalman"].std * (1 + 1e-9) + 1e-15)
    # (whether the EKF's std is honest is test_ekf_std_is_consistent_with_its_errors's)


def _white_jerk_path(arm, q0, psd, n, dt, rng):
    """A sample path of the filters' own motion model: per joint a white-jerk integrator chain of
    density ``psd`` [rad²/s⁵], discretised exactly (white_jerk_matrices), from rest at ``q0``."""
    from armik_pin.solvers.filters.motion import white_jerk_matrices

    f, q1 = white_jerk_matrices(dt, 3)
    chol = np.linalg.cholesky(psd * q1)
    x = np.zeros((7, 3))
    x[:, 0] = q0
    out = np.empty((n, 7, 3))
    for k in range(n):
        if k:
            x = x @ f.T + rng.standard_normal((7, 3)) @ chol.T
        out[k] = x
    return out[:, :, 0], out[:, :, 1], out[:, :, 2]


def test_ekf_std_is_consistent_with_its_errors(arm):
    """Normalised estimation error: on data drawn from the EKF's own models (white-jerk motion of the
    filter's density, white Gaussian hand-pose and accelerometer noise of the filter's levels; no
    gate, no adaptation), the error of each joint divided by the reported std is standard normal.
    Over M independent runs (the last sample of each, 1.2 s in: past the start's transient, during
    which the std is still the conservative prior's) the sum of squared z-scores of a joint is
    chi-square with M degrees of freedom: it must lie in the central 1 - 1e-3/7 band (every joint;
    a std off by a factor 1.5 either way falls outside it for M = 60)."""
    from scipy.stats import chi2

    from armik_pin.model.noise import exp_so3

    sp, sr, sa = OPTICAL_TRACKER.position_std, OPTICAL_TRACKER.orientation_std, ADXL202_WHITE.white_std
    noise = SensorNoise(sa, sp, sr)
    psd, dt, n, runs = 0.2, 0.01, 120, 60
    rng = np.random.default_rng(31)
    q0 = np.radians([40.0, 30.0, 20.0, 70.0, 10.0, 5.0, 0.0])
    ekf = EKFEstimator(arm, rate=1.0 / dt, noise=noise, jerk_density=psd, gate_probability=None, adaptive_noise=None)
    z2 = np.zeros(7)
    for run in range(runs):
        q, v, a = _white_jerk_path(arm, q0, psd, n, dt, rng)
        assert arm.within_limits(q).all()
        m = measure(arm, q, v, a)
        pos = m.hand_position + sp * rng.standard_normal((n, 3))
        rot = m.hand_rotation @ exp_so3(sr * rng.standard_normal((n, 3)))
        acc_a = m.acc_a + sa * rng.standard_normal((n, 3))
        acc_b = m.acc_b + sa * rng.standard_normal((n, 3))
        ekf.reset()
        for k in range(n):
            qk, _ = ekf.step(pin.SE3(rot[k], pos[k]), acc_a[k], acc_b[k], dt)
        z2 += ((qk - q[-1]) / ekf.std) ** 2
    alpha = 1e-3 / 7
    lo, hi = chi2.ppf(alpha / 2, runs), chi2.ppf(1 - alpha / 2, runs)
    assert np.all((z2 > lo) & (z2 < hi)), (z2 / runs, lo / runs, hi / runs)

def test_rts_smoother_equals_the_batch_least_squares_solution():
    """RTS over the joint filter = the exact MAP of the linear-Gaussian model over the whole
    sequence (normal equations of every prior, process and measurement term)."""
    from armik_pin.solvers.filters.joint_kf import JointKalmanFilter
    from armik_pin.solvers.filters.kalman import FilterRun, FilterSettings
    from armik_pin.solvers.filters.motion import white_jerk_matrices
    from armik_pin.solvers.filters.smoother import smooth

    rng = np.random.default_rng(4)
    n, dt, r, psd = 40, 0.01, 1e-4, 720.0
    z = np.cumsum(rng.normal(scale=0.01, size=(n, 7)), axis=0) + rng.normal(scale=0.01, size=(n, 7))
    kf = JointKalmanFilter(np.full(7, r), np.full(7, psd), order=3)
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
    settings = FilterSettings(np.full(7, r), np.full(7, psd), 3, 1 / dt, SensorNoise(1.0, 1.0, 1.0), False)
    run = FilterRun(mf[:, :, 0], np.sqrt(cf[:, :, 0, 0]), np.full(n, "ok"), z, mp, cp, mf, cf, np.full(n, dt), 0, settings, 0.0)
    ms, cs = smooth(run)
    f, q1 = white_jerk_matrices(dt, 3)
    qinv = np.linalg.inv(psd * q1)
    for j in range(7):
        # Unknowns x_0..x_{n-1} (3 each): prior on x_0 (the initialisation, which used z[0]),
        # process terms, and measurements z[1:].
        hess = np.zeros((3 * n, 3 * n))
        grad = np.zeros(3 * n)
        p0inv = np.linalg.inv(p0[j])
        hess[:3, :3] += p0inv
        grad[:3] += p0inv @ m0[j]
        for k in range(n - 1):
            a = np.zeros((3, 3 * n))
            a[:, 3 * k : 3 * k + 3] = -f
            a[:, 3 * k + 3 : 3 * k + 6] = np.eye(3)
            hess += a.T @ qinv @ a
        for k in range(1, n):
            hess[3 * k, 3 * k] += 1.0 / r
            grad[3 * k] += z[k, j] / r
        x = np.linalg.solve(hess, grad).reshape(n, 3)
        cov = np.linalg.inv(hess)
        # The dense normal equations are badly conditioned (cond(Q) ~ 7e10 at dt = 10 ms),
        # so they are accurate to ~1e-7 relative; the recursions agree with them to that.
        scale = np.abs(x).max(axis=0)  # per state component: angle, velocity, acceleration
        np.testing.assert_allclose(ms[:, j] / scale, x / scale, rtol=0, atol=1e-7)
        np.testing.assert_allclose(cs[:, j, 0, 0], np.diag(cov)[::3], rtol=1e-6)


# ----------------------------------------------------------- convergence
#: Samples (0.5 s at 100 Hz) after which a filter started 0.2 rad off on every
#: joint must agree with the normally initialised filter to CONVERGENCE_TOL.
CONVERGENCE_SAMPLES = 50
CONVERGENCE_TOL = math.radians(0.5)


@pytest.mark.parametrize("method", ["kalman", "ekf"])
def test_converges_from_a_wrong_initial_state(arm, session, results, method):
    rec, ref = session
    start = np.clip(ref[0] + 0.2 * np.array([1, -1, 1, 1, -1, 1, -1]), arm.lower + 0.01, arm.upper - 0.01)
    est = estimate(arm, rec, method=method, initial_state=start, initial_std=0.3)
    # It really started off: after the first update it still differs from the normal start by
    # more than the tolerance it must converge to (so the agreement below is a convergence).
    assert np.abs(est.q[0] - results[method].q[0]).max() > CONVERGENCE_TOL
    np.testing.assert_allclose(est.q[CONVERGENCE_SAMPLES:], results[method].q[CONVERGENCE_SAMPLES:], atol=CONVERGENCE_TOL)


# ------------------------------------------------------ batch == streaming
def test_kalman_streaming_equals_batch(arm, session, results):
    rec, _ = session
    kf = KalmanEstimator(arm, rate=rec.rate)
    q = np.empty((len(rec), 7))
    std = np.empty((len(rec), 7))
    for k in range(len(rec)):
        dt = None if k == 0 else rec.t[k] - rec.t[k - 1]
        q[k], status = kf.step(_pose(rec, k), rec.acc_a[k], rec.acc_b[k], dt)
        std[k] = kf.std
        assert status == results["kalman"].status[k]
    np.testing.assert_allclose(q, results["kalman"].q, atol=1e-12, rtol=0)
    np.testing.assert_allclose(std, results["kalman"].std, atol=1e-12, rtol=1e-9)


def test_kalman_compiled_closed_form_equals_python(arm, session, results):
    """``kalman`` with the hinted closed form in the Python kernels (``jit=False``) gives the
    compiled run's numbers: the kernels agree to rounding (test_analytic), and the
    filter is a contraction, so rounding stays rounding (1e-10 rad over the session)."""
    rec, _ = session
    py = estimate(arm, rec, method="kalman", jit=False)
    np.testing.assert_array_equal(py.status, results["kalman"].status)
    np.testing.assert_allclose(py.q, results["kalman"].q, atol=1e-10, rtol=0)
    np.testing.assert_allclose(py.extra["closed_form"], results["kalman"].extra["closed_form"], atol=1e-10, rtol=0)


def test_ekf_streaming_equals_batch(arm, session, results):
    rec, _ = session
    f = EKFEstimator(arm, rate=rec.rate)
    n = 200
    q = np.empty((n, 7))
    for k in range(n):
        dt = None if k == 0 else rec.t[k] - rec.t[k - 1]
        q[k], status = f.step(pin.SE3(rec.hand_rotation()[k], rec.hand_position[k]), rec.acc_a[k], rec.acc_b[k], dt)
        assert status == results["ekf"].status[k]
    np.testing.assert_allclose(q, results["ekf"].q[:n], atol=1e-12, rtol=0)


# --------------------------------------------------------- missing samples
def _with_gap(rec: Recording, start: int, stop: int) -> Recording:
    acc_a = rec.acc_a.copy()
    pos = rec.hand_position.copy()
    acc_a[start:stop] = np.nan
    pos[start + 3 : stop] = np.nan
    return Recording(rec.t, pos, rec.hand_quaternion, acc_a, rec.acc_b, rec.reference)


@pytest.mark.parametrize("method", ["kalman", "smoother", "ekf"])
def test_missing_samples_are_prediction_steps(arm, session, results, method):
    rec, ref = session
    start, stop = 300, 315
    gap = _with_gap(rec, start, stop)
    est = estimate(arm, gap, method=method)
    assert np.all(est.status[start:stop] == "missing")
    assert np.all(np.isfinite(est.q)) and np.all(np.isfinite(est.std[1:]))
    if method != "smoother":
        # Predict-only: the std grows monotonically through the gap.
        assert np.all(np.diff(est.std[start - 1 : stop], axis=0) > 0)
    else:
        # Filled from both sides: tighter than the causal filter in the gap.
        kal = estimate(arm, gap, method="kalman")
        assert np.all(est.std[start:stop] < kal.std[start:stop])
    # Away from the gap the estimate is the clean one (the gap is forgotten within 1 s).
    after = slice(stop + 100, None)
    np.testing.assert_allclose(est.q[after], results[method].q[after], atol=math.radians(0.5))
    # And in the gap the prediction stays near the truth (15 samples of extrapolation).
    assert np.degrees(np.abs(est.q[start:stop] - ref[start:stop])).max() < 10.0


def test_kalman_missing_sample_is_a_prediction_step(arm):
    from armik_pin.solvers.filters.motion import white_jerk_matrices

    kf = KalmanEstimator(arm, rate=100.0)
    q0 = np.radians([30.0, 20.0, 10.0, 60.0, 0.0, 10.0, 0.0])
    kf.update(q0, "ok")
    kf.update(q0 + 0.01, "ok")
    mean, std = kf.filter.mean.copy(), kf.std.copy()
    q, out = kf.update(np.full(7, np.nan), "missing")
    f, _ = white_jerk_matrices(0.01, 3)
    np.testing.assert_allclose(q, (mean @ f.T)[:, 0], atol=1e-15)
    assert out == "missing" and np.all(kf.std > std)


@pytest.mark.parametrize("status", ["reach_clamped", "swivel_unobservable", "euler_singular", "height_clamped"])
def test_kalman_degenerate_samples_are_weighted_updates(arm, status):
    """A degenerate sample is an update weighted by the closed form's propagated variance at it
    (a straight arm: the rank-deficient hand Jacobian's null directions get MAX_VARIANCE)."""
    from armik_pin.solvers.filters.motion import white_jerk_matrices
    from armik_pin.solvers.filters.noise_model import MAX_VARIANCE

    kf = KalmanEstimator(arm, rate=100.0)
    q0 = np.radians([30.0, 20.0, 10.0, 60.0, 0.0, 10.0, 0.0])
    kf.update(q0, "ok")
    kf.update(q0 + 0.01, "ok")
    mean, cov = kf.filter.mean.copy(), kf.filter.cov.copy()
    z = q0.copy()
    z[3] = 0.0  # straight arm: the hand Jacobian has rank 5
    q, out = kf.update(z, status)
    r = kf.settings.sample_variance(arm, arm.model.createData(), z)
    assert np.all(r <= MAX_VARIANCE) and r.max() > 0.1  # unobservable directions weigh ~nothing
    f, qd = white_jerk_matrices(0.01, 3)
    mp = mean @ f.T
    pp = f @ cov @ f.T + kf.settings.psd[:, None, None] * qd
    expected = mp[:, 0] + pp[:, 0, 0] / (pp[:, 0, 0] + r) * (z - mp[:, 0])
    np.testing.assert_allclose(q, np.clip(expected, arm.lower, arm.upper), atol=1e-12)
    assert out == status


# ------------------------------------------------------------------ gating
def test_ekf_gates_a_hand_pose_glitch(arm, session, results):
    rec, ref = session
    k0 = 400
    pos = rec.hand_position.copy()
    pos[k0] += np.array([0.03, -0.02, 0.02])  # a 4 cm marker glitch
    glitch = Recording(rec.t, pos, rec.hand_quaternion, rec.acc_a, rec.acc_b, rec.reference)
    est = estimate(arm, glitch, method="ekf")
    assert est.status[k0] == ekf_mod.GATED
    assert est.extra["gated_pose"][k0] and not est.extra["gated_accel"][k0]
    # At the glitch the filter predicts and uses the accelerometers only: within 0.5° of the
    # clean estimate; every other sample equals the clean one to 0.05° (the glitch left no trace).
    clean = results["ekf"].q
    np.testing.assert_allclose(est.q[k0], clean[k0], atol=math.radians(0.5))
    others = np.arange(len(rec)) != k0
    np.testing.assert_allclose(est.q[others], clean[others], atol=math.radians(0.05))
    # No false alarms on the clean session (gate false-alarm rate 1e-4 per block and sample).
    assert np.mean(results["ekf"].status == ekf_mod.GATED) < 0.01


# ------------------------------------------------------------------ limits
@pytest.mark.parametrize("start", ["beyond the stop", "closed form"])
def test_ekf_respects_joint_limits(arm, start):
    """An elbow held straight, on its lower limit: the noisy estimate must never leave the limits,
    and its error stays within its own reported std at every sample, the start included."""
    from scipy.stats import norm

    from armik_pin.sim.motions import via_point_motion
    from armik_pin.sim.simulate import simulate_motion

    a = np.radians([40.0, 30.0, 10.0, 0.0, 10.0, 0.0, 0.0])
    b = np.radians([70.0, 20.0, -10.0, 0.0, -10.0, 10.0, 0.0])
    motion = via_point_motion(np.array([a, b, a]), [1.0, 1.0])
    rec = simulate_motion(arm, motion, np.arange(200) * 0.01, accel_noise=ADXL202, pose_noise=ROBOT_ENCODERS, seed=1)
    # "beyond the stop": an explicit initial state 5° beyond the limit; the first projection
    # must bring it back.
    opts = {"initial_state": a - np.radians([0, 0, 0, 5.0, 0, 0, 0])} if start == "beyond the stop" else {}
    with warnings.catch_warnings():
        warnings.simplefilter("error", NoiseModelWarning)  # the encoder preset is the data's: nothing to report
        est = estimate(arm, rec, method="ekf", **opts)
    # The angles are inside the limits by construction (the projection clips them). What the
    # projection must also do is set the velocity pointing further out to zero, so the
    # prediction does not push the state through the stop again at every sample.
    at_lower = est.q <= arm.lower
    at_upper = est.q >= arm.upper
    vel = est.extra["velocity"]
    assert at_lower[:, 3].sum() > 50  # pinned at the stop for a good part of the time
    assert np.all(vel[at_lower] >= 0.0) and np.all(vel[at_upper] <= 0.0)
    # The transient is bounded at every sample by the filter's own std: |error| / std is
    # standard normal when the std is honest, so over the 200 x 7 values it stays below the
    # two-sided Bonferroni quantile of a 1 % test. (Before the fix, clipping one joint of a
    # correlated update left a state the hand pose contradicted: the gate rejected it and the
    # elbow ran 35° off in 0.1 s with |error| / std up to 5.4; and the first update of an
    # explicit initial state was a prediction over dt that turned the 5° mismatch into a
    # 3 rad/s elbow velocity.)
    ref = rec.reference_array(arm.joint_names)
    k = norm.ppf(1.0 - 0.01 / (2 * ref.size))
    z = np.abs(est.q - ref) / est.std
    assert np.all(z < k), (z.max(), k, np.unravel_index(np.argmax(z), z.shape))
    assert not est.extra["gated_pose"].any() and not est.extra["gated_accel"].any()


@pytest.mark.parametrize("task, pose_noise", [("reach_forward", ROBOT_ENCODERS), ("circle_drawing", OPTICAL_TRACKER)])
def test_ekf_start_transient_is_within_its_std(arm, task, pose_noise):
    """From the closed-form start on, with the matching presets, |error| / std of every joint at
    every sample (the first ones included: the start's covariance is the closed form's own,
    propagated from the sensor noise) stays below the two-sided Bonferroni quantile of a 1 %
    test over the 200 x 7 values. White accelerometer noise: the filter treats the ADXL202's
    per-run bias and scale errors as white noise of the same variance, which over a rest of a
    few tenths of a second makes its std of the swivel too small for the constant part of the
    error (reach_forward seed 2 with the full ADXL202 model: |error| / std 5.6 at 0.29 s)."""
    from scipy.stats import norm

    rec = simulate_session(arm, task, duration=2.0, accel_noise=ADXL202_WHITE, pose_noise=pose_noise, seed=2)
    ref = rec.reference_array(arm.joint_names)
    est = estimate(arm, rec, method="ekf", pose_noise=pose_noise, accel_noise=ADXL202_WHITE)
    z = np.abs(est.q - ref) / est.std
    k = norm.ppf(1.0 - 0.01 / (2 * ref.size))
    assert np.all(z < k), (z.max(), k, np.unravel_index(np.argmax(z), z.shape))


# -------------------------------------------------------------------- CLI
def test_cli_writes_std_columns(arm, tmp_path):
    from armik_pin.cli import main
    from armik_pin.io import write_recording

    base = ArmModel.default()
    rec = simulate_session(base, "reach_forward", duration=2.0, seed=0)
    path = tmp_path / "rec.csv"
    write_recording(rec, path)
    out = tmp_path / "est.csv"
    for method in ("kalman", "smoother", "ekf"):
        assert main(["estimate", str(path), "--method", method, "--with-std", "-o", str(out)]) == 0
        header = out.read_text().splitlines()[0].split(",")
        assert header[-7:] == ["std_" + j for j in base.joint_names]
        values = np.loadtxt(out, delimiter=",", skiprows=1, usecols=range(len(header) - 7, len(header)))
        want = estimate(base, rec, method=method).std
        np.testing.assert_allclose(values[1:], want[1:], rtol=1e-6)


def test_bad_options_are_reported(arm, session):
    from armik_pin.exceptions import InputError

    rec, _ = session
    with pytest.raises(InputError, match="motion"):
        estimate(arm, rec, method="kalman", motion="constant_jerk")
    with pytest.raises(InputError, match="gate_probability"):
        estimate(arm, rec, method="ekf", gate_probability=1.5)
    with pytest.raises(InputError, match="initial_state"):
        estimate(arm, rec, method="ekf", initial_state=np.zeros(5))
    assert kalman_mod.motion_psd(1.0, 1.0, 3) == pytest.approx(720.0)


def test_gate_threshold_is_the_chi_square_quantile():
    from scipy.stats import chi2

    for p in (0.5, 0.99, 0.9999, 0.999999):
        assert ekf_mod.chi2_quantile_6dof(p) == pytest.approx(chi2.ppf(p, 6), rel=1e-10)
    assert EKFEstimator(ArmModel.default()).gate == pytest.approx(chi2.ppf(0.9999, 6), rel=1e-10)


# ------------------------------------------------ fixes of the Vicon-trial review
def test_streaming_variance_cache_matches_the_full_model(arm, session):
    """The cached slow factors + the sample's exact dh/dψ give the full model's variance:
    the std within 2 % at the median sample and within 25 % at the 90th percentile (the rest
    are samples near the circle's extrema, where the std changes by orders of magnitude)."""
    rec, _ = session
    kf = KalmanEstimator(arm, rate=rec.rate)
    data = arm.model.createData()
    rel = []
    for k in range(0, 300):
        kf.step(_pose(rec, k), rec.acc_a[k], rec.acc_b[k])
        if k == 0:
            continue
        approx = np.array(kf._cache.variance(kf._z, kf._analytic.last))
        exact = kf.settings.sample_variance(arm, data, np.array(kf._z))
        rel.append(np.abs(np.sqrt(approx / exact) - 1.0))
    rel = np.array(rel)
    assert np.median(rel) < 0.02 and np.percentile(rel, 90) < 0.25


def test_kalman_stays_in_the_limits_through_a_straight_arm_hold(arm):
    """The elbow extends fast to straight and stays there with the wrist 1 cm beyond reach
    (``reach_clamped``, as on the Vicon trial): the filter keeps the elbow at its stop instead of
    predicting it past the limit (the first version went 150° past it)."""
    n, dt = 120, 0.01
    t = np.arange(n) * dt
    q = np.tile(np.radians([40.0, 30.0, 10.0, 0.0, 10.0, 5.0, 0.0]), (n, 1))
    # elbow 60° -> 0° in 0.3 s (about 3.5 rad/s at the middle), then held straight
    s = np.clip(t / 0.3, 0.0, 1.0)
    q[:, 3] = np.radians(60.0) * (1.0 - (10 * s**3 - 15 * s**4 + 6 * s**5))
    v = np.gradient(q, dt, axis=0)
    a = np.gradient(v, dt, axis=0)
    from armik_pin.sim.simulate import recording_from_trajectory

    rec = recording_from_trajectory(arm, t, q, v, a)
    pos = rec.hand_position.copy()
    s0 = np.asarray(arm.shoulder_position)
    hold = t > 0.35
    d = pos[hold] - s0
    pos[hold] = s0 + d * (1.0 + 0.01 / np.linalg.norm(d, axis=1))[:, None]
    rec = Recording(rec.t, pos, rec.hand_quaternion, rec.acc_a, rec.acc_b, rec.reference)
    est = estimate(arm, rec, method="kalman")
    assert np.all(est.status[hold] == "reach_clamped")
    # (inside the limits by construction: the filter projects onto them after every update)
    # straight arm: after the filter's lag (0.1 s after the hold starts) the elbow is at its
    # stop within 1°, and the unobservable shoulder rotation / pronation split stays
    # within 1° of the truth (the held swivel follows the filter, it does not run away).
    late = t > 0.45
    assert np.abs(est.q[late, 3] - arm.lower[3]).max() < math.radians(1.0)
    assert np.abs(est.q[late] - q[late]).max() < math.radians(1.0)


def test_kalman_holds_the_swivel_of_a_straight_arm(arm):
    """The paper's rule, the Kalman filter's zero-rate pseudo-measurement: while the arm is straight
    the swivel (here shoulder rotation against pronation) cannot be seen, so it is held — the
    estimate does not carry the rate it had just before (shoulder rotation +40° and pronation
    -30° in 0.3 s while the elbow extends) through the straight stretch."""
    from armik_pin.sim.simulate import recording_from_trajectory

    n, dt = 150, 0.01
    t = np.arange(n) * dt
    q = np.tile(np.radians([40.0, 30.0, 10.0, 0.0, 10.0, 5.0, 0.0]), (n, 1))
    s = np.clip(t / 0.4, 0.0, 1.0)
    q[:, 3] = np.radians(70.0) * (1.0 - (10 * s**3 - 15 * s**4 + 6 * s**5))  # straight at 0.4 s
    q[:, 2] += np.radians(40.0) * np.minimum(t, 0.3) / 0.3
    q[:, 4] -= np.radians(30.0) * np.minimum(t, 0.3) / 0.3
    v = np.gradient(q, dt, axis=0)
    rec = recording_from_trajectory(arm, t, q, v, np.gradient(v, dt, axis=0))
    pos = rec.hand_position.copy()
    s0 = np.asarray(arm.shoulder_position)
    hold = t > 0.45
    d = pos[hold] - s0
    pos[hold] = s0 + d * (1.0 + 0.005 / np.linalg.norm(d, axis=1))[:, None]  # 5 mm beyond reach
    rec = Recording(rec.t, pos, rec.hand_quaternion, rec.acc_a, rec.acc_b, rec.reference)
    est = estimate(arm, rec, method="kalman")
    held = np.isin(est.status, ["reach_clamped", "swivel_unobservable"])
    assert held[hold].all()
    first = int(np.flatnonzero(hold)[0])
    # through the straight stretch shoulder rotation and pronation stay where they were
    # (without the pseudo-measurement they run on by 20°, then drift back by 15°)
    drift = np.degrees(np.abs(est.q[first:, [2, 4]] - est.q[first, [2, 4]])).max()
    assert drift < 2.0, drift


def test_ekf_reacquires_after_a_persistent_hand_pose_offset(arm, session, results):
    """A persistent 2 cm offset of the hand pose (e.g. a marker cluster slipping) is rejected
    max_gated times, then accepted until the innovation is back in the gate: no periodic
    10-of-11 rejections for the rest of the session."""
    rec, _ = session
    k0 = 300
    pos = rec.hand_position.copy()
    pos[k0:] += np.array([0.02, 0.0, 0.0])
    shifted = Recording(rec.t, pos, rec.hand_quaternion, rec.acc_a, rec.acc_b, rec.reference)
    ekf = EKFEstimator(arm, rate=rec.rate)
    gated = []
    for k in range(len(rec)):
        ekf.step(_pose(shifted, k), shifted.acc_a[k], shifted.acc_b[k])
        gated.append(ekf.last_gated[0])
    gated = np.array(gated)
    assert gated[k0 : k0 + ekf.max_gated].all() and not gated[k0 + ekf.max_gated]
    # (The offset pose contradicts the accelerometers, so either block fails now and
    # then; the rule "accept one, then gate again" rejected ~10 of every 11 samples.)
    assert np.mean(gated[k0:]) < 0.25


def test_cli_estimate_forwards_noise_presets(arm, tmp_path):
    from armik_pin.cli import main
    from armik_pin.io import write_recording

    rec = simulate_session(arm, "reach_forward", duration=1.0, seed=1)
    path = tmp_path / "rec.csv"
    write_recording(rec, path)
    out = tmp_path / "est.csv"
    assert main(["estimate", str(path), "--method", "kalman", "--pose-noise", "optical", "--noise", "adxl202-white",
                 "--with-std", "-o", str(out)]) == 0  # fmt: skip
    header = out.read_text().splitlines()[0].split(",")
    values = np.loadtxt(out, delimiter=",", skiprows=1, usecols=range(len(header) - 7, len(header)))
    want = estimate(arm, rec, method="kalman", accel_noise=ADXL202_WHITE, pose_noise=OPTICAL_TRACKER).std
    default = estimate(arm, rec, method="kalman").std
    np.testing.assert_allclose(values[1:], want[1:], rtol=1e-6)
    assert np.abs(want[1:] - default[1:]).max() > 1e-4  # the preset really changed the filter
    # a method without a noise model rejects the options with a clear error (exit code 2)
    assert main(["estimate", str(path), "--method", "analytic", "--noise", "none", "-o", str(out)]) == 2


def test_ekf_restarts_from_the_closed_form_after_a_long_gap(arm, session, results):
    """A gap longer than max_gated samples: the next complete sample restarts the EKF from the
    closed form hinted by its prediction, and it is back on the clean estimate within 0.5 s."""
    rec, ref = session
    k0, gap = 300, 30
    pos = rec.hand_position.copy()
    pos[k0 : k0 + gap] = np.nan
    holed = Recording(rec.t, pos, rec.hand_quaternion, rec.acc_a, rec.acc_b, rec.reference)
    est = estimate(arm, holed, method="ekf")
    k1 = k0 + gap
    assert np.all(est.status[k0:k1] == "missing") and est.status[k1] != ekf_mod.GATED
    # the restart sample is a closed-form solution of that sample: the closed form of the
    # sample alone, hinted by the restart itself, gives it back
    alone = estimate(arm, holed.slice(k1, k1 + 1), method="analytic", initial=est.q[k1])
    np.testing.assert_allclose(est.q[k1], alone.q[0], atol=1e-9)
    np.testing.assert_allclose(est.q[k1 + 50 :], results["ekf"].q[k1 + 50 :], atol=math.radians(0.5))


# ------------------------------------------------------------- the Vicon trial
def _shared_c3d():
    import os
    from pathlib import Path

    env = os.environ.get("ARMIK_SHARED_DATA")
    base = Path(env) if env else Path(__file__).resolve().parents[2] / "shared" / "data"
    return base / "pyomeca_markers_analogs.c3d", "pyomeca_right_arm"


@pytest.fixture(scope="module")
def vicon():
    c3d, markers = _shared_c3d()
    if not c3d.is_file():
        pytest.skip(f"the shared pyomeca recording {c3d} is absent (set ARMIK_SHARED_DATA to its folder)")
    import warnings

    from armik_pin.mocap.importer import import_c3d

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = import_c3d(c3d, markers, noise=ADXL202, seed=0)
        clean = import_c3d(c3d, markers, noise=None)
    return res.arm, res.recording, clean.recording


def _joint_rms_deg(arm, q, ref):
    e = np.angle(np.exp(1j * (q - ref)))
    ok = np.all(np.isfinite(e), axis=1)
    return np.degrees(np.sqrt(np.mean(e[ok] ** 2, axis=0)))


def test_vicon_trial_filters_fix_the_branch_and_stay_in_the_limits(vicon):
    """On the real trial (0.65 s of straight arm, 0.3 s marker gaps): the elbow angle, which the
    hand pose fixes, stays as exact as the closed form's (the first version had 30° RMS even
    without accelerometer noise); the filters pick the elbow branch their prediction supports
    (the closed form's own continuity rule is wrong on most frames where the candidates are
    > 2 cm apart); the EKF does not diverge."""
    arm, rec, clean = vicon
    ref = rec.reference_array(arm.joint_names)
    an = estimate(arm, rec, method="analytic")
    cand = an.extra["elbow_candidates"]
    ok = np.isin(an.status, ["ok", "height_clamped"]) & np.all(np.isfinite(ref), axis=1)
    sep = np.linalg.norm(cand[:, 0] - cand[:, 1], axis=1)
    sel = ok & (sep > 0.02)

    def wrong(q):
        e = np.array([arm.elbow_position(x) for x in q[sel]])
        e_ref = np.array([arm.elbow_position(x) for x in ref[sel]])
        d = np.linalg.norm(cand[sel] - e[:, None], axis=2)
        d_ref = np.linalg.norm(cand[sel] - e_ref[:, None], axis=2)
        return int(np.sum(np.argmin(d, axis=1) != np.argmin(d_ref, axis=1)))

    # the closed form's continuity alone keeps the branch on most frames (no oscillation
    # between the candidates); the filters fix it on as many
    assert wrong(an.q) < 0.1 * sel.sum()
    for method in ("kalman", "smoother"):
        est = estimate(arm, rec, method=method)
        assert wrong(est.q) < 0.1 * sel.sum()
    quiet = estimate(arm, clean, method="kalman")
    assert _joint_rms_deg(arm, quiet.q, ref)[3] < 2.0
    # The EKF is within the paper's published accuracy (about 3.5° mean joint RMS with an
    # end-effector robot) with the optical preset, and with the encoder preset too: the
    # marker-based hand pose disagrees with it by millimetres (skin motion, segment length
    # spread), which the adaptive noise finds in the innovations and reports.
    # (even against the optical preset the markers' hand orientation is ~1° off the rigid
    # model: reported, with the advice to check the model)
    with pytest.warns(NoiseModelWarning, match="check the arm model"):
        ekf = estimate(arm, rec, method="ekf", pose_noise=OPTICAL_TRACKER)
    assert np.mean(_joint_rms_deg(arm, ekf.q, ref)) < 3.5
    with pytest.warns(NoiseModelWarning, match="--pose-noise optical") as record:
        ekf = estimate(arm, rec, method="ekf")
    assert np.mean(_joint_rms_deg(arm, ekf.q, ref)) < 3.5
    w = next(r.message for r in record if isinstance(r.message, NoiseModelWarning))
    assert w.block == "hand pose" and w.data_std[0] > 10.0 * w.assumed_std[0]  # mm against 0.03 mm


def test_ekf_with_noiseless_presets_stays_finite(arm):
    """The noiseless presets make S numerically singular (variances ~1e-24): the update falls
    back to the minimum-norm gain instead of raising numpy's LinAlgError, and the std stays
    finite. The gate and the adaptive noise then react to the filter's own linearisation
    error, and the warning says how to turn them off; with both off, the estimate stays on
    the truth."""
    from armik_pin.model.noise import NOISELESS_ACC, NOISELESS_POSE

    rec = simulate_session(arm, "reach_forward", duration=1.0, accel_noise=NOISELESS_ACC, pose_noise=NOISELESS_POSE, seed=2)
    ref = rec.reference_array(arm.joint_names)
    noiseless = {"accel_noise": NOISELESS_ACC, "pose_noise": NOISELESS_POSE}
    with pytest.warns(NoiseModelWarning, match="gate_probability=None, adaptive_noise=None"):
        est = estimate(arm, rec, method="ekf", **noiseless)
    assert np.all(np.isfinite(est.q)) and np.all(np.isfinite(est.std))
    est = estimate(arm, rec, method="ekf", gate_probability=None, adaptive_noise=None, **noiseless)
    assert np.abs(np.angle(np.exp(1j * (est.q - ref)))).max() < math.radians(0.1)
    assert np.all(np.isfinite(est.std))


def test_straight_arm_covariance_keeps_only_the_swivel_unobservable(arm):
    """At a straight arm the hand Jacobian has rank 5; the reach clamp observes the elbow to
    second order (q4² = |δd| / H4), so the only unobservable direction is the swivel: a
    self-motion that keeps the hand pose and the elbow angle."""
    from armik_pin.solvers.filters.noise_model import EXTREMUM as _EXTREMUM
    from armik_pin.solvers.filters.noise_model import CovarianceModel as _CovarianceModel

    noise = SensorNoise.from_models()
    q = np.radians([40.0, 30.0, 10.0, 0.0, 10.0, 5.0, 0.0])
    model = _CovarianceModel(arm, noise)
    parts = model.parts(arm.model.createData(), q)
    assert len(parts["null"]) == 1
    v = parts["null"][0]
    j = arm.frame_jacobian(q, arm.hand_frame)
    assert np.abs(j @ v).max() < 1e-9 and abs(v[3]) < 1e-9
    d = np.linalg.norm(arm.wrist_position(q) - np.asarray(arm.shoulder_position))
    h4 = arm.upper_arm_length * arm.forearm_length / (2.0 * d)
    var4 = noise.position_std / (_EXTREMUM * h4)
    assert parts["pose"][3, 3] <= var4 * (1.0 + 1e-9)


def test_ekf_adapts_to_a_noisier_hand_pose_and_says_so(arm):
    """A hand pose from an optical tracker (0.2 mm, 0.3° per axis) filtered with the robot-encoder
    preset (0.03 mm, 0.03°): covariance matching on the innovations finds the tracker's own
    noise level (within 25 % over a 10 s session: the EWMA over ~1 s of 3 axes has a ~10 %
    spread, and it starts from the preset), the filter uses it, and the warning names the
    block, both levels and the preset to use. With the matching preset nothing adapts (the
    EKF's prior innovations are within H P Hᵀ + R) and nothing is reported."""
    import warnings

    from armik_pin.model.noise import OPTICAL_TRACKER

    rec = simulate_session(arm, "reach_forward", duration=10.0, accel_noise=ADXL202, pose_noise=OPTICAL_TRACKER, seed=5)
    with pytest.warns(NoiseModelWarning, match="hand pose.*--pose-noise optical") as record:
        est = estimate(arm, rec, method="ekf")
    w = next(r.message for r in record if isinstance(r.message, NoiseModelWarning))
    assert w.block == "hand pose" and w.total == len(rec)
    np.testing.assert_allclose(w.assumed_std, [ROBOT_ENCODERS.position_std, ROBOT_ENCODERS.orientation_std], rtol=1e-12)
    np.testing.assert_allclose(w.data_std, [OPTICAL_TRACKER.position_std, OPTICAL_TRACKER.orientation_std], rtol=0.25)
    np.testing.assert_allclose(np.nanmedian(est.extra["noise_std"][:, :2], axis=0), w.data_std, rtol=1e-12)
    assert w.count == int(est.extra["gated_pose"].sum())
    assert w.samples == np.flatnonzero(est.extra["gated_pose"])[:10].tolist()
    assert np.all(est.status[w.samples] == "gated")
    with warnings.catch_warnings():
        warnings.simplefilter("error", NoiseModelWarning)
        est = estimate(arm, rec, method="ekf", pose_noise=OPTICAL_TRACKER)
    assert est.extra["gated_pose"].sum() <= ekf_mod.GATED_WARNING_SHARE * len(rec)
    np.testing.assert_allclose(est.extra["noise_std"][-1, :2], [OPTICAL_TRACKER.position_std, OPTICAL_TRACKER.orientation_std])


def test_kalman_update_uses_the_step_variance_model(arm):
    """``update(z, status)`` with the closed-form angles that ``step`` filtered gives ``step``'s
    numbers: on noise-free data the angles reproduce the measured hand pose, so the swivel
    circle ``update`` rebuilds from them by forward kinematics is the measured one (to
    rounding) and both weigh every sample with the same variance."""
    from armik_pin.exceptions import InputError
    from armik_pin.model.noise import NOISELESS_ACC, NOISELESS_POSE

    rec = simulate_session(arm, "hand_to_mouth", duration=3.0, accel_noise=NOISELESS_ACC, pose_noise=NOISELESS_POSE, seed=4)
    a, b = KalmanEstimator(arm, rate=rec.rate), KalmanEstimator(arm, rate=rec.rate)
    for k in range(len(rec)):
        qa, st = a.step(_pose(rec, k), rec.acc_a[k], rec.acc_b[k])
        assert st == "ok"
        qb, _ = b.update(a.closed_form, st)
        np.testing.assert_allclose(qb, qa, atol=1e-9, rtol=0)
        np.testing.assert_allclose(b.std, a.std, rtol=1e-9)
    with pytest.raises(InputError, match="finite for status 'ok'"):
        b.update(np.full(7, np.nan), "ok")
    with pytest.raises(InputError, match="7 joint angles"):
        b.update(np.zeros(6), "ok")


def test_filters_compile_before_the_first_sample(arm, monkeypatch):
    """A control loop must not stall at its first sample: the estimators compile the hinted
    closed form (about 0.4 s) when constructed, once per arm and process; their steps,
    including the first, compile nothing."""
    from armik_pin.solvers.closed_form import hinted
    from armik_pin.solvers.jit import have_compiler

    if not have_compiler():
        pytest.skip("no C compiler (cc/gcc) on the PATH: nothing is compiled")
    calls = []
    real = hinted.compile_function
    monkeypatch.setattr(hinted, "compile_function", lambda *a, **k: calls.append(a[2]) or real(*a, **k))
    fresh = ArmModel.default()  # nothing compiled for this arm yet
    rec = simulate_session(fresh, "reach_forward", duration=0.1, seed=0)
    for cls in (KalmanEstimator, EKFEstimator):
        est = cls(fresh, rate=rec.rate)
        assert est._analytic._kernel is not None and est._analytic._kernel.compiled
        n = len(calls)
        for k in range(len(rec)):
            est.step(_pose(rec, k), rec.acc_a[k], rec.acc_b[k])
        assert len(calls) == n, cls.__name__
    assert calls == ["the hinted closed form"]  # the EKF reused the Kalman filter's
    assert KalmanEstimator(fresh, rate=rec.rate, jit=False)._analytic._kernel is False


@pytest.mark.parametrize("name", ["AnalyticEstimator", "KalmanEstimator", "EKFEstimator", "RefinedEstimator"])
def test_streaming_estimators_refuse_bad_samples_alike(arm, name):
    """Every streaming estimator parses a sample with the same code: a zero quaternion, a
    non-numeric or a 2-component reading is the project's InputError naming the input (a zero
    quaternion was read as the identity rotation by three of them), a non-finite one is a
    missing sample."""
    import armik_pin
    from armik_pin.exceptions import InputError

    est = getattr(armik_pin, name)(arm)
    q = 0.5 * (arm.lower + arm.upper)
    pose = arm.hand_pose(q)
    g = [0.0, 9.81, 0.0]
    with pytest.raises(InputError, match="hand quaternion is zero"):
        est.step((pose.translation, [0.0, 0.0, 0.0, 0.0]), g, g)
    with pytest.raises(InputError, match="acc_a must be 3 specific-force components"):
        est.step(pose, np.array(["1", "2", "x"]), g)
    with pytest.raises(InputError, match="acc_b must have 3 components"):
        est.step(pose, g, g[:2])
    _, status = est.step(pose, [np.nan, 0.0, 0.0], g)
    assert status == "missing"
