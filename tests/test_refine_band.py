"""Method ``refined`` with the elbow height as a band |h(q) − h_m| ≤ 3 σ_h (issue 13).

σ_h is checked against the scatter of the measured height (simulated white
accelerometer noise); the band solution against the closed form on
consistent data and against random feasible neighbours (inside the limits
and the band) on limit violations.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_refine import HEIGHT_TOL, narrow, outside_configurations, static_recording  # noqa: F401 (fixture)

import armik_pin as ap
from armik_pin.metrics import error_report
from armik_pin.model.noise import ADXL202_WHITE
from armik_pin.sim.simulate import recording_from_trajectory
from armik_pin.solvers.closed_form import analytic
from armik_pin.solvers.refine import pointwise as refine


def test_height_std_matches_the_scatter_of_the_measured_height():
    # A static arm read by white-noise accelerometers (no calibration errors):
    # the sample standard deviation of the measured height is σ_h.
    arm = ap.ArmModel.default()
    n = 3000
    q = np.tile(0.5 * (arm.lower + arm.upper), (n, 1))
    rec = recording_from_trajectory(arm, np.arange(n) / 100.0, q, np.zeros_like(q), np.zeros_like(q))
    rng = np.random.default_rng(5)
    sigma = ADXL202_WHITE.white_std
    rec.acc_a += rng.normal(0.0, sigma, rec.acc_a.shape)
    rec.acc_b += rng.normal(0.0, sigma, rec.acc_b.shape)
    h = analytic.elbow_height(arm, rec.acc_a, rec.acc_b)
    expected = refine.height_band_std(arm, ADXL202_WHITE)
    # standard error of a standard deviation from 3000 samples: 1.3 %
    assert abs(np.std(h) / expected - 1.0) < 0.05


def test_refined_is_not_worse_than_analytic_on_consistent_data_and_skips_the_solver():
    # reach_forward with the default presets: the closed form is exact for the
    # hand pose; its clamped heights lie inside the band, so refined returns it
    # unchanged without building a solver (the exact equality instead moves
    # the elbow to the biased height).
    arm = ap.ArmModel.default()
    for seed in (0, 1):
        rec = ap.simulate_session(arm, task="reach_forward", duration=4.0, seed=seed)
        q_ref = rec.reference_array(arm.joint_names)
        a = ap.estimate(arm, rec, method="analytic")
        r = ap.estimate(arm, rec, method="refined")
        ra, rr = error_report(a.q, q_ref, arm).rms_deg, error_report(r.q, q_ref, arm).rms_deg
        assert np.all(rr <= ra + 1e-9), (ra, rr)
        assert not r.extra["refined"].any()
        assert np.all(np.abs(r.extra["height_residual"]) <= r.extra["height_band"] + HEIGHT_TOL)
    assert arm not in refine._PROBLEMS  # no solver was built (nor compiled)
    exact = ap.estimate(arm, rec, method="refined", height_band=0.0)
    assert exact.extra["refined"].any()


def test_band_solution_is_feasible_and_no_feasible_neighbour_is_better(narrow):  # noqa: F811
    rng = np.random.default_rng(21)
    q_true = outside_configurations(narrow, 10, rng)
    rec = static_recording(narrow, q_true)
    seed = analytic.estimate(narrow, rec, initial=q_true)
    keep = np.flatnonzero(~narrow.within_limits(seed.q))[:5]
    rec = static_recording(narrow, q_true[keep])
    band = 0.02
    est = ap.estimate(narrow, rec, method="refined", initial=q_true[keep], height_band=band)
    assert narrow.within_limits(est.q).all() and np.all(est.status == "ok")
    res = est.extra["height_residual"]
    assert np.all(np.abs(res) <= band + HEIGHT_TOL)
    problem = refine.problem_for(narrow, height_band=band)
    pos, rot, h = rec.hand_position, rec.hand_rotation(), est.elbow_height
    prev = np.clip(q_true[keep], narrow.lower, narrow.upper)  # each sample on its own: its hint
    best = problem.cost(est.q, pos, rot, prev)
    conv = est.extra["converged"]
    assert conv.sum() >= 3
    for k in np.flatnonzero(conv):
        cand = est.q[k] + rng.uniform(-0.02, 0.02, size=(400, 7)) * rng.uniform(0.01, 1.0, size=(400, 1))
        cand = np.clip(cand, narrow.lower, narrow.upper)  # feasible for the limits
        e, c = refine.pose_height_errors(narrow, cand, np.repeat(pos[k : k + 1], len(cand), 0),
                                         np.repeat(rot[k : k + 1], len(cand), 0), np.full(len(cand), h[k]))  # fmt: skip
        cand = cand[np.abs(c) <= band]
        assert len(cand) > 50
        costs = problem.cost(cand, np.repeat(pos[k : k + 1], len(cand), 0), np.repeat(rot[k : k + 1], len(cand), 0),
                             np.repeat(prev[k : k + 1], len(cand), 0))  # fmt: skip
        assert costs.min() >= best[k] * (1 - 1e-9) - 1e-9
    # A wider band can only lower the cost: the exact equality is a subset of it
    # (the band is solved from the equality's solution; every accepted step lowers
    # the merit). This holds for the samples that stopped at the iteration limit too
    # (on a band edge the solver converges slowly: extra["converged"] says so).
    exact = ap.estimate(narrow, rec, method="refined", initial=q_true[keep], height_band=0.0)
    assert np.all(problem.cost(est.q, pos, rot, prev) <= problem.cost(exact.q, pos, rot, prev) * (1 + 1e-9) + 1e-9)


def test_band_option_checked_and_accel_noise_sets_it():
    arm = ap.ArmModel.default()
    rec = ap.simulate_session(arm, task="reach_forward", duration=0.3, seed=2)
    with pytest.raises(ap.InputError, match="height_band must be a non-negative height"):
        ap.estimate(arm, rec, method="refined", height_band=-1.0)
    est = ap.estimate(arm, rec, method="refined", accel_noise="adxl202-white")
    np.testing.assert_allclose(float(est.extra["height_band"]), 3 * refine.height_band_std(arm, ADXL202_WHITE), rtol=1e-12)
