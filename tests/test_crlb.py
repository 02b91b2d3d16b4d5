"""Cramér–Rao bound: against an independent finite-difference Fisher information and a small Monte-Carlo."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from armik_pin import ArmModel, InputError, Recording, crlb, estimate
from armik_pin.crlb import BoundModel
from armik_pin.metrics import angle_error, bound_report
from armik_pin.model.noise import exp_so3
from armik_pin.io.recording import quaternion_from_rotation
from armik_pin.sim.simulate import measure
from armik_pin.solvers.filters.ekf_model import measurement_residual
from armik_pin.solvers.filters.noise_model import SensorNoise, height_std

NOISE = SensorNoise(accel_std=0.0176, position_std=1e-3, orientation_std=math.radians(0.5))


@pytest.fixture(scope="module")
def arm():
    return ArmModel.default()


def _measurements(arm, q, information):
    """Measurement vector at rest from simulate.measure (independent of the bound's code):
    hand position, hand rotation (as the SE3 log relative to ``q``'s own pose), then the elbow
    height above the shoulder or the six specific-force axes."""
    m = measure(arm, q)
    pos, rot = m.hand_position[0], m.hand_rotation[0]
    if information == "paper":
        tail = [float(arm.up @ (arm.elbow_position(q) - arm.shoulder_position))]
    else:
        tail = list(m.acc_a[0]) + list(m.acc_b[0])
    return pos, rot, np.array(tail)


def _fd_jacobian(arm, q, information, eps=1e-6):
    """Central differences: position [m], rotation vector in the hand frame, then the tail."""
    pos0, rot0, _ = _measurements(arm, q, information)
    cols = []
    for k in range(7):
        dq = np.zeros(7)
        dq[k] = eps
        pp, rp, tp = _measurements(arm, q + dq, information)
        pm, rm, tm = _measurements(arm, q - dq, information)
        dpos = rot0.T @ (pp - pm) / (2 * eps)  # hand frame: the noise is isotropic, either frame works
        drot = (pin.log3(rot0.T @ rp) - pin.log3(rot0.T @ rm)) / (2 * eps)
        cols.append(np.concatenate([dpos, drot, (tp - tm) / (2 * eps)]))
    return np.array(cols).T


@pytest.mark.parametrize("information", ["paper", "full"])
def test_bound_is_the_inverse_fisher_information_of_finite_differences(arm, information):
    rng = np.random.default_rng(3)
    sh = height_std(arm, NOISE.accel_std)
    sig = [NOISE.position_std] * 3 + [NOISE.orientation_std] * 3
    sig += [sh] if information == "paper" else [NOISE.accel_std] * 6
    w = 1.0 / np.array(sig)
    for q in arm.random_configurations(4, rng, margin=0.2):
        h = _fd_jacobian(arm, q, information) * w[:, None]
        expected = np.sqrt(np.diag(np.linalg.inv(h.T @ h)))
        got = crlb(arm, q, NOISE, information)
        np.testing.assert_allclose(got, expected, rtol=1e-4)


def test_full_bound_with_motion_uses_the_ekf_model(arm):
    """With known velocity and acceleration the Jacobian is the EKF's (∂/∂q of the specific force)."""
    rng = np.random.default_rng(4)
    q = arm.random_configurations(1, rng, margin=0.2)[0]
    v, a = rng.normal(0, 1.0, 7), rng.normal(0, 3.0, 7)
    model = BoundModel(arm, NOISE, "full")
    eps = 1e-6
    cols = []
    for k in range(7):
        dq = np.zeros(7)
        dq[k] = eps
        fp = measure(arm, q + dq, v, a)
        fm = measure(arm, q - dq, v, a)
        cols.append(np.concatenate([fp.acc_a[0] - fm.acc_a[0], fp.acc_b[0] - fm.acc_b[0]]) / (2 * eps))
    np.testing.assert_allclose(model.jacobian(q, v, a)[6:], np.array(cols).T, atol=2e-5)
    # and at rest it equals the static specialisation
    np.testing.assert_allclose(model.jacobian(q, np.zeros(7), np.zeros(7)), model.jacobian(q), atol=1e-12)
    assert np.all(crlb(arm, q, NOISE, "full", velocity=v, acceleration=a) > 0)


def test_paper_bound_is_the_closed_forms_first_order_covariance(arm):
    """Away from the swivel extrema the closed form's propagated covariance (kalman) is the bound."""
    from armik_pin.solvers.filters.noise_model import closed_form_covariance

    q = np.radians([40.0, 30.0, 20.0, 80.0, 10.0, 5.0, -5.0])
    cov = closed_form_covariance(arm, q, NOISE)
    b = crlb(arm, q, NOISE, "paper")
    # The regularisation term of the closed-form covariance is c H σ_eff against (dh/dψ)²;
    # at this pose it changes the variances by well under 5 %.
    np.testing.assert_allclose(b, np.sqrt(np.diag(cov)), rtol=0.05)


def test_straight_arm_swivel_is_unbounded(arm):
    """A straight arm (elbow at 0): the swivel moves neither the hand nor the elbow, so the joints
    of that self-motion (the null space of the finite-difference Jacobian) get an infinite bound
    with the paper's information; all accelerometer axes see the upper arm's rotation."""
    q = np.radians([30.0, 20.0, 10.0, 0.0, 0.0, 0.0, 0.0])
    _, s, vt = np.linalg.svd(_fd_jacobian(arm, q, "paper"))
    null = vt[s < 1e-6 * s[0]]
    assert len(null) >= 1
    expected = np.any(np.abs(null) > 1e-4, axis=0)
    assert expected[2] and expected[4]  # shoulder rotation and pronation: the swivel of a straight arm
    b = crlb(arm, q, NOISE, "paper")
    np.testing.assert_array_equal(np.isinf(b), expected)
    full = crlb(arm, q, NOISE, "full")
    assert np.all(np.isfinite(full))


def _noisy(arm, q, m, rng):
    meas = measure(arm, q)
    pos = meas.hand_position + NOISE.position_std * rng.standard_normal((m, 3))
    rot = meas.hand_rotation[0] @ exp_so3(NOISE.orientation_std * rng.standard_normal((m, 3)))
    fa = meas.acc_a + NOISE.accel_std * rng.standard_normal((m, 3))
    fb = meas.acc_b + NOISE.accel_std * rng.standard_normal((m, 3))
    return pos, rot, fa, fb


def test_monte_carlo_of_the_closed_form_and_gauss_newton_meet_the_bound(arm):
    """At a well-conditioned pose the closed form (paper) and a per-sample Gauss–Newton of all 12
    measurements (full) are efficient: their spread equals the bound. 400 trials: the std of
    a std estimate is 1/sqrt(800) = 3.5 %; tolerance 15 % (the issue's target)."""
    rng = np.random.default_rng(11)
    q = np.radians([50.0, 40.0, 10.0, 90.0, 10.0, 10.0, -5.0])
    m = 400
    pos, rot, fa, fb = _noisy(arm, q, m, rng)
    rec = Recording(t=np.arange(m) * 0.01, hand_position=pos, hand_quaternion=quaternion_from_rotation(rot), acc_a=fa, acc_b=fb)
    cf = estimate(arm, rec, method="analytic", initial=np.tile(q, (m, 1))).q
    sd = np.sqrt(np.mean(angle_error(cf, np.tile(q, (m, 1))) ** 2, axis=0))
    np.testing.assert_allclose(sd / crlb(arm, q, NOISE, "paper"), 1.0, atol=0.15)
    model = BoundModel(arm, NOISE, "full")
    w = model.weights
    x = np.zeros(21)
    gn = []
    for k in range(m):
        qk = cf[k].copy()
        for _ in range(6):
            x[:7] = qk
            r, h = measurement_residual(arm, x, pos[k], rot[k], np.concatenate([fa[k], fb[k]]))
            a = h[:, :7] * w[:, None]
            qk = qk + np.linalg.solve(a.T @ a, a.T @ (r * w))
        gn.append(qk)
    sd = np.sqrt(np.mean(angle_error(np.array(gn), np.tile(q, (m, 1))) ** 2, axis=0))
    np.testing.assert_allclose(sd / crlb(arm, q, NOISE, "full"), 1.0, atol=0.15)


def test_full_information_contains_the_papers(arm):
    """At rest the elbow height is a linear function of the two axial readings (h = l_u G / |g|),
    which the full information holds with the rest: the full bound is never above the paper's.
    And a noisier accelerometer raises the full bound."""
    rng = np.random.default_rng(5)
    qs = arm.random_configurations(8, rng, margin=0.2)
    full = crlb(arm, qs, NOISE, "full")
    assert np.all(full <= crlb(arm, qs, NOISE, "paper") * (1 + 1e-9))
    noisy = SensorNoise(accel_std=10 * NOISE.accel_std, position_std=NOISE.position_std, orientation_std=NOISE.orientation_std)
    assert np.all(crlb(arm, qs, noisy, "full") >= full * (1 - 1e-9))


def test_crlb_rejects_bad_input(arm):
    with pytest.raises(InputError, match="paper"):
        crlb(arm, np.zeros(7), NOISE, "everything")
    with pytest.raises(InputError, match="SensorNoise"):
        crlb(arm, np.zeros(7), noise=(1.0, 2.0))
    with pytest.raises(InputError, match=r"\(7,\)"):
        crlb(arm, np.zeros(6), NOISE)
    with pytest.raises(InputError, match="not finite"):
        crlb(arm, [np.nan] + [0.0] * 6, NOISE)


def test_filters_carry_the_bound(arm):
    """kalman and smoother: the paper bound at their own estimate; ekf: the full bound."""
    import warnings

    from armik_pin import simulate_session

    rec = simulate_session(arm, task="reach_forward", duration=2.0, seed=2)
    q_ref = rec.reference_array(arm.joint_names)
    for method, information in (("kalman", "paper"), ("smoother", "paper"), ("ekf", "full")):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the EKF's start-up transient on a 2 s session; not what is tested
            est = estimate(arm, rec, method=method)
        b = est.extra["crlb"]
        assert b.shape == (len(rec), 7) and est.timing["crlb"] > 0
        expected = crlb(arm, est.q[10], SensorNoise.from_models(), information)
        np.testing.assert_allclose(b[10], expected, rtol=1e-12)
        rep = bound_report(est.q, q_ref, b, arm.joint_names)
        assert rep.n_used == len(rec) and np.all(rep.bound_rms_deg > 0)
    assert "crlb" not in estimate(arm, rec, method="analytic").extra


def test_validate_prints_the_bound_beside_the_errors(arm, tmp_path, capsys):
    from armik_pin import simulate_session
    from armik_pin.cli import main
    from armik_pin.crlb import crlb_along
    from armik_pin.io import write_recording

    rec = simulate_session(arm, task="circle_drawing", duration=2.0, seed=4)
    write_recording(rec, tmp_path / "r.csv")
    assert main(["validate", str(tmp_path / "r.csv"), "--methods", "analytic,kalman"]) == 0
    out = capsys.readouterr().out
    lines = {ln.split()[0]: ln.split()[1:] for ln in out.splitlines() if ln.strip()}
    q_ref = rec.reference_array(arm.joint_names)
    paper = np.degrees(np.nanmedian(crlb_along(arm, q_ref, SensorNoise.from_models(), "paper"), axis=0))
    full = np.degrees(np.nanmedian(crlb_along(arm, q_ref, SensorNoise.from_models(), "full"), axis=0))
    # the bound table: joint, analytic, kalman, bound paper, bound full (3 decimals)
    row = [ln for ln in out.splitlines() if ln.startswith("elbow_flexion") and len(ln.split()) == 5][0].split()
    assert float(row[3]) == pytest.approx(paper[3], abs=6e-4) and float(row[4]) == pytest.approx(full[3], abs=6e-4)
    assert "error / bound (RMS)" in out and lines["against"] == ["the", "bound", "paper", "paper"]
