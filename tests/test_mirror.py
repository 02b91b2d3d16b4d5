"""The filters' elbow-branch test (armik_pin.solvers.filters.mirror) and what it fixes in kalman/smoother."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from urdf_variants import combined, unaligned

from armik_pin.estimate import estimate
from armik_pin.metrics import error_report
from armik_pin.model.arm import ArmModel
from armik_pin.sim.simulate import simulate_session
from armik_pin.solvers.closed_form.analytic import AnalyticEstimator
from armik_pin.solvers.filters.kalman import KalmanEstimator
from armik_pin.solvers.filters.mirror import BRANCH_PERSISTENCE, MirrorTest


def _static_readings(arm: ArmModel, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Specific force of both sensors at rest, in their frames: R_sᵀ (-g) (Pinocchio's placements)."""
    data = arm.model.createData()
    pin.framesForwardKinematics(arm.model, data, q)
    return tuple(data.oMf[s.frame_id].rotation.T @ (-arm.gravity) for s in arm.accelerometers)


def _hand(arm: ArmModel, q: np.ndarray) -> pin.SE3:
    return arm.hand_pose(q)


@pytest.mark.parametrize("which", ["default", "unaligned", "combined"])
def test_transverse_gravity_term_is_what_each_candidate_predicts(which, tmp_path):
    """At rest, γ (the gravity term along κ) equals c = |g| up·(n × m) of the true candidate and
    -c of its mirror, on the shipped arm and on non-planar, rotated outside models (exact data)."""
    if which == "default":
        arm = ArmModel.default()
    else:
        path, kwargs, _ = (unaligned if which == "unaligned" else combined)(tmp_path)
        arm = ArmModel.from_urdf(path, **kwargs)
    test = MirrorTest(arm, accel_std=0.01)
    rng = np.random.default_rng(3)
    checked = 0
    for q in arm.random_configurations(200, rng, margin=0.1):
        an = AnalyticEstimator(arm, initial=q)
        fa, fb = _static_readings(arm, q)
        z, status = an.step(_hand(arm, q), fa, fb)
        s = an.last
        if status != "ok" or s.branch < 0:
            continue
        e0, e1 = (np.array(e) for e in s.cands)
        if np.linalg.norm(e0 - e1) < 0.02:
            continue
        assert np.allclose(z, q, atol=1e-7)  # the hint picked the true candidate
        gamma, c = test.components(s, fa.tolist(), fb.tolist())
        assert gamma == pytest.approx(c, abs=1e-9)
        assert abs(c) > 1e-3
        assert test.log_ratio(s, fa.tolist(), fb.tolist()) < 0.0
        # the mirror predicts -c: solving with the other candidate flips the sign of c
        an.mirror_last(_hand(arm, q), q)
        gamma_m, c_m = test.components(an.last, fa.tolist(), fb.tolist())
        assert gamma_m == pytest.approx(gamma, abs=1e-9)
        assert c_m == pytest.approx(-c, abs=1e-9)
        checked += 1
    assert checked > 50


def test_a_settled_choice_needs_the_persistence_time_against_it():
    """Once the readings have backed a candidate, even overwhelming contrary samples switch only
    after BRANCH_PERSISTENCE seconds of them (evidence per sample is capped), at any rate."""
    arm = ArmModel.default()
    q = np.radians([30.0, 40.0, 20.0, 60.0, 0.0, 0.0, 0.0])
    fa, fb = _static_readings(arm, q)
    an = AnalyticEstimator(arm, initial=q)
    an.step(_hand(arm, q), fa, fb)
    true_sample = an.last
    an.mirror_last(_hand(arm, q), q)
    mirror_sample = an.last
    for rate in (100.0, 1000.0):
        dt = 1.0 / rate
        test = MirrorTest(arm, accel_std=0.05)
        for _ in range(5):
            assert not test.update(true_sample, fa.tolist(), fb.tolist(), dt)
        assert test.settled
        # now the filter sits on the mirror: every sample says so
        steps = 0
        while not test.update(mirror_sample, fa.tolist(), fb.tolist(), dt):
            steps += 1
            assert steps < 10 * rate
        assert steps + 1 >= math.floor(BRANCH_PERSISTENCE * rate)


def test_kalman_leaves_the_mirror_elbow_at_rest():
    """The README's first example (reach_forward, default presets): the paper's filter left the
    bottom of the swivel circle on the mirror elbow and stayed there at rest (30° off); with the
    branch test its elbow is the true candidate at every rest sample where the two are apart,
    and kalman and smoother are no worse than the closed form."""
    arm = ArmModel.default()
    rec = simulate_session(arm, "reach_forward", seed=0)
    ref = rec.reference_array(arm.joint_names)
    an = estimate(arm, rec, method="analytic")
    kf = estimate(arm, rec, method="kalman")
    sm = estimate(arm, rec, method="smoother")
    assert kf.extra["mirror_switch"].sum() >= 1
    rms = {m: error_report(e.q, ref).rms_deg.mean() for m, e in (("analytic", an), ("kalman", kf), ("smoother", sm))}
    assert rms["kalman"] <= rms["analytic"]
    assert rms["smoother"] <= rms["analytic"]
    # last half second: the arm rests; every elbow the filter uses and gives is nearer the true candidate
    cands = an.extra["elbow_candidates"]
    rest = np.flatnonzero(rec.t >= rec.t[-1] - 0.5)
    apart = 0
    for k in rest:
        e_true = arm.elbow_position(ref[k])
        e0, e1 = cands[k]
        if np.linalg.norm(e0 - e1) < 0.02:
            continue
        mirror = e1 if np.linalg.norm(e0 - e_true) < np.linalg.norm(e1 - e_true) else e0
        for q in (kf.q[k], kf.extra["closed_form"][k], sm.q[k]):
            e = arm.elbow_position(q)
            assert np.linalg.norm(e - e_true) < np.linalg.norm(e - mirror)
        apart += 1
    assert apart > 25
    # without the test the filter is the one that sat on the mirror (the regression this guards)
    paper = estimate(arm, rec, method="kalman", mirror_test=False)
    assert error_report(paper.q, ref).rms_deg.mean() > rms["analytic"]


def test_smoother_does_not_smooth_across_a_branch_switch():
    """A switch restarts the forward filter; the backward pass starts a new segment there."""
    from armik_pin.solvers.filters.kalman import run_filter
    from armik_pin.solvers.filters.smoother import smooth

    arm = ArmModel.default()
    rec = simulate_session(arm, "reach_forward", seed=0, duration=4.0)
    run = run_filter(arm, rec)
    assert run.restart[run.first]
    ks = np.flatnonzero(run.restart[run.first + 1 :]) + run.first + 1
    assert ks.size >= 1 and run.mirror[ks].all()  # at least one switch to the mirror
    ms, _ = smooth(run)
    for k in ks:
        np.testing.assert_array_equal(ms[k - 1], run.mean_filt[k - 1])


def test_kalman_mirror_test_option_is_checked():
    arm = ArmModel.default()
    from armik_pin.exceptions import InputError

    with pytest.raises(InputError, match="mirror_test"):
        KalmanEstimator(arm, mirror_test="yes")
