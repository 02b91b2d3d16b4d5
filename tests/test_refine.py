"""Methods ``refined`` and ``refined_window`` (armik_pin.solvers.refine.pointwise, refine_window).

Expected values are derived, not pasted: measurements come from the
simulator (Pinocchio), the closed form from ``armik_pin.solvers.closed_form.analytic``,
heights and residuals from the model (SymbolicArm/Pinocchio), and
optimality is checked against a dense sample of feasible configurations
built independently (random perturbations projected onto the height
surface by Newton steps on the model's elbow height) and by the first-order
(KKT) conditions. (No test asserts that outputs are inside the joint limits:
the solvers clip every iterate, so that cannot fail; what the limits must do
to the solution is what the optimality checks test, and what they must not
do — change a solution inside them — is compared with wider limits.)
"""

from __future__ import annotations

import dataclasses
import shutil

import casadi as ca
import numpy as np
import pytest

import armik_pin as ap
from armik_pin.model.anthropometry import ArmParameters, generate_urdf
from armik_pin.exceptions import InputError, SolverError
from armik_pin.metrics import error_report
from armik_pin.model.noise import NOISELESS_ACC, NOISELESS_POSE
from armik_pin.io.recording import Recording, quaternion_from_rotation
from armik_pin.sim.simulate import measure, simulate_session
from armik_pin.solvers.closed_form import analytic
from armik_pin.solvers.refine import pointwise as refine
from armik_pin.solvers.refine import window as refine_window

#: Height tolerance required by the issue [m].
HEIGHT_TOL = 1e-6


@pytest.fixture(scope="module")
def arm():
    return ap.ArmModel.default()


@pytest.fixture(scope="module")
def narrow(tmp_path_factory):
    """The shipped arm with shoulder flexion limited to [-60°, 40°] and elbow flexion to [0°, 90°]."""
    params = ArmParameters.from_height()
    limits = dict(params.limits_deg)
    limits["shoulder_flexion"] = (-60.0, 40.0)
    limits["elbow_flexion"] = (0.0, 90.0)
    path = tmp_path_factory.mktemp("narrow") / "narrow.urdf"
    path.write_text(generate_urdf(dataclasses.replace(params, limits_deg=limits)))
    return ap.ArmModel.from_urdf(path)


@pytest.fixture(scope="module")
def problem(narrow):
    return refine.problem_for(narrow)


def static_recording(arm, q, scale_acc=1.0, hand_shift=None):
    """Static samples of configurations q (N, 7), measured exactly by the simulator."""
    q = np.atleast_2d(q)
    m = measure(arm, q)
    pos = m.hand_position.copy()
    if hand_shift is not None:
        pos = pos + hand_shift
    return Recording(
        t=np.arange(q.shape[0]) * 0.01,
        hand_position=pos,
        hand_quaternion=quaternion_from_rotation(m.hand_rotation),
        acc_a=m.acc_a * scale_acc,
        acc_b=m.acc_b * scale_acc,
        reference={name: q[:, i] for i, name in enumerate(arm.joint_names)},
    )


def outside_configurations(narrow, n, rng):
    """Configurations inside the shipped limits with one joint 0.05–0.3 rad beyond the narrow limit."""
    out = []
    while len(out) < n:
        q = narrow.random_configurations(1, rng, margin=0.1)[0]
        j = int(rng.choice([0, 3]))
        q[j] = narrow.upper[j] + rng.uniform(0.05, 0.3)
        out.append(q)
    return np.array(out)


def project_to_height(sym, arm, q, h, iters=30):
    """Newton steps along the height gradient (joints off their limits) until the elbow is at h."""
    q = np.clip(q.copy(), arm.lower, arm.upper)
    fh = ca.Function("fh", [sym.q], [sym.elbow_height_expr, ca.gradient(sym.elbow_height_expr, sym.q)])
    for _ in range(iters):
        val, g = (np.asarray(x).ravel() for x in fh(q))
        c = float(val[0]) - h
        if abs(c) < 1e-12:
            break
        free = (q > arm.lower) & (q < arm.upper)
        g = g * free
        q = np.clip(q - c * g / (g @ g), arm.lower, arm.upper)
    return q, abs(float(fh(q)[0]) - h)


# ----------------------------------------------------------------- consistent
def test_consistent_samples_equal_the_closed_form(arm):
    rng = np.random.default_rng(11)
    q = arm.random_configurations(40, rng, margin=0.05)
    rec = static_recording(arm, q)
    hints = q + rng.normal(0.0, 0.05, q.shape)
    seed = analytic.estimate(arm, rec, initial=hints)
    est = ap.estimate(arm, rec, method="refined", initial=hints)
    assert est.method == "refined"
    good = seed.status == "ok"
    assert good.mean() > 0.9
    np.testing.assert_allclose(est.q[good], seed.q[good], rtol=0, atol=1e-9)
    assert not est.extra["refined"][good].any()
    assert np.all(est.status[good] == "ok")


def test_streaming_consistent_samples_equal_the_closed_form(arm):
    rec = simulate_session(
        arm, "reach_forward", 1.0, accel_noise=NOISELESS_ACC, pose_noise=NOISELESS_POSE, seed=3
    )
    closed = analytic.AnalyticEstimator(arm)
    ref = refine.RefinedEstimator(arm)
    rot = rec.hand_rotation()
    for k in range(len(rec)):
        pose = (rec.hand_position[k], rec.hand_quaternion[k])
        q0, s0 = closed.step(pose, rec.acc_a[k], rec.acc_b[k])
        q1, s1 = ref.step(pose, rec.acc_a[k], rec.acc_b[k])
        assert s1 == s0
        np.testing.assert_allclose(q1, q0, rtol=0, atol=1e-9)
    assert rot.shape == (len(rec), 3, 3)


# ------------------------------------------------------------ limit violations
def test_limit_violations_are_refined_to_a_feasible_local_optimum(narrow, problem):
    rng = np.random.default_rng(5)
    q_true = outside_configurations(narrow, 12, rng)
    rec = static_recording(narrow, q_true)
    seed = analytic.estimate(narrow, rec, initial=q_true)
    # keep the poses whose closed-form solution (exact: the pose and height are met) violates a limit
    outside = ~narrow.within_limits(seed.q)
    assert outside.sum() >= 6
    keep = np.flatnonzero(outside)[:6]
    q_true = q_true[keep]
    rec = static_recording(narrow, q_true)
    seed = analytic.estimate(narrow, rec, initial=q_true)
    assert not narrow.within_limits(seed.q).any()
    h = seed.elbow_height
    pos, rot = rec.hand_position, rec.hand_rotation()
    prev = np.clip(seed.q, narrow.lower, narrow.upper)
    res = problem.solve(seed.q, pos, rot, h, q_prev=prev)
    assert res.converged.all()
    sym = problem.sym
    heights = np.array([float(sym.elbow_height(x)) for x in res.q])
    np.testing.assert_allclose(heights, h, rtol=0, atol=HEIGHT_TOL)
    best = problem.cost(res.q, pos, rot, prev)
    for k in range(len(q_true)):
        # dense feasible sample near the solution: perturb, project on the height, keep the feasible ones
        cand = res.q[k] + rng.uniform(-0.03, 0.03, size=(300, 7)) * rng.uniform(0.01, 1.0, size=(300, 1))
        feas = []
        for x in cand:
            xp, err = project_to_height(sym, narrow, x, h[k])
            if err < 1e-10 and narrow.within_limits(xp):
                feas.append(xp)
        feas = np.array(feas)
        assert len(feas) > 150
        costs = problem.cost(feas, np.repeat(pos[k : k + 1], len(feas), 0), np.repeat(rot[k : k + 1], len(feas), 0), np.repeat(prev[k : k + 1], len(feas), 0))
        # no feasible neighbour is better (relative margin: rounding of the cost)
        assert costs.min() >= best[k] * (1 - 1e-9) - 1e-9


def test_refined_method_on_limit_violations(narrow):
    rng = np.random.default_rng(6)
    q_true = outside_configurations(narrow, 8, rng)
    rec = static_recording(narrow, q_true)
    est = ap.estimate(narrow, rec, method="refined", initial=q_true)
    assert np.all(np.isfinite(est.q))
    assert est.extra["refined"].all()
    assert np.all(est.status == "ok")
    # the height is a band of 3 sigma of the (default ADXL202) height noise around the measurement
    band = float(est.extra["height_band"])
    np.testing.assert_allclose(band, 3.0 * refine.height_band_std(narrow, "adxl202"), rtol=1e-12)
    assert np.abs(est.extra["height_residual"]).max() <= band + HEIGHT_TOL
    exact = ap.estimate(narrow, rec, method="refined", initial=q_true, height_band=0.0)
    assert np.abs(exact.extra["height_residual"]).max() <= HEIGHT_TOL
    # the residual reported is the model's: recompute with Pinocchio
    for k in range(len(rec)):
        m = narrow.hand_pose(est.q[k])
        np.testing.assert_allclose(est.extra["hand_residual"][k, :3], m.translation - rec.hand_position[k], atol=1e-12)


# ------------------------------------------------------------------ inconsistent
def test_hand_out_of_reach_gives_finite_answer_and_status(arm):
    rng = np.random.default_rng(8)
    q = arm.random_configurations(5, rng, margin=0.1)
    q[:, 3] = arm.lower[3] + 0.05  # nearly straight elbow
    m = measure(arm, q)
    away = m.hand_position - arm.shoulder_position
    shift = 0.08 * away / np.linalg.norm(away, axis=1, keepdims=True)  # 8 cm beyond reach
    rec = static_recording(arm, q, hand_shift=shift)
    seed = analytic.estimate(arm, rec, initial=q)
    assert np.all(seed.status == "reach_clamped")
    est = ap.estimate(arm, rec, method="refined", initial=q)
    assert np.all(np.isfinite(est.q))
    assert np.all(est.status == "reach_clamped")
    assert np.abs(est.extra["height_residual"]).max() <= float(est.extra["height_band"]) + HEIGHT_TOL
    # the hand is as near as the arm allows: at most the 8 cm offset (plus the hand
    # frame's own reach), and closer than the closed form's clamped pose
    err = np.linalg.norm(est.extra["hand_residual"][:, :3], axis=1)
    seed_err = np.linalg.norm([arm.hand_pose(x).translation - p for x, p in zip(seed.q, rec.hand_position)], axis=1)
    assert np.all(err <= seed_err + 1e-9)
    assert np.all(err > 0.01)


def test_impossible_height_gives_slack_status(arm):
    # arm hanging (elbow lowest); readings scaled by 1.1 put the elbow 10 % of l_u below its lowest point
    q = np.zeros((3, 7))
    q[:, 3] = [0.3, 0.8, 1.2]
    rec = static_recording(arm, q, scale_acc=1.1)
    h = analytic.elbow_height(arm, rec.acc_a, rec.acc_b)
    np.testing.assert_allclose(h, -1.1 * arm.upper_arm_length, rtol=1e-9)
    est = ap.estimate(arm, rec, method="refined")
    assert np.all(np.isfinite(est.q))
    assert np.all(est.status == "height_slack")
    problem = refine.problem_for(arm)
    achieved = np.array([float(problem.sym.elbow_height(x)) for x in est.q])
    # the nearest reachable height: the lowest one
    np.testing.assert_allclose(achieved, problem.h_min, atol=HEIGHT_TOL)
    np.testing.assert_allclose(problem.h_min, -arm.upper_arm_length, atol=1e-9)
    np.testing.assert_allclose(est.extra["height_residual"], achieved - h, atol=1e-12)


def test_missing_samples(arm):
    rng = np.random.default_rng(9)
    q = arm.random_configurations(4, rng, margin=0.1)
    rec = static_recording(arm, q)
    rec.hand_position[1] = np.nan
    est = ap.estimate(arm, rec, method="refined", initial=q)
    assert est.status[1] == "missing" and np.all(np.isnan(est.q[1]))
    assert np.all(np.isfinite(est.q[[0, 2, 3]]))
    streaming = refine.RefinedEstimator(arm)
    qs, st = streaming.step((rec.hand_position[1], rec.hand_quaternion[1]), rec.acc_a[1], rec.acc_b[1])
    assert st == "missing" and np.all(np.isnan(qs))


# ------------------------------------------------------------------ streaming
def test_streaming_matches_batch_on_limit_violations(narrow):
    rec = simulate_session(
        ap.ArmModel.default(), "reach_forward", 1.5, accel_noise=NOISELESS_ACC, pose_noise=NOISELESS_POSE, seed=2
    )
    batch = ap.estimate(narrow, rec, method="refined")
    assert batch.extra["refined"].sum() > 10
    stream = refine.RefinedEstimator(narrow)
    q = np.array([stream.step((rec.hand_position[k], rec.hand_quaternion[k]), rec.acc_a[k], rec.acc_b[k])[0] for k in range(len(rec))])
    # batch processes each run of refined samples like the stream (same starts, same
    # previous-solution terms, same warm starts). The inputs differ only by rounding
    # (the stream's rotation comes from the normalised quaternion, ~1e-16), which the
    # problem amplifies by its conditioning, (σ_q / σ_R)² ≈ 4e6 between the prior and
    # the orientation weights: agreement to 1e-7 rad.
    np.testing.assert_allclose(q, batch.q, rtol=0, atol=1e-7)


# ------------------------------------------------------------------ trajectory
def test_window_mode_is_smoother_and_more_accurate(arm):
    rec = simulate_session(arm, "reach_forward", 2.0, seed=4)
    ref = rec.reference_array(arm.joint_names)
    per = ap.estimate(arm, rec, method="refined")
    win = ap.estimate(arm, rec, method="refined_window", window=80, overlap=15)
    assert win.method == "refined_window"
    e_per = error_report(per.q, ref).mean_rms_deg
    e_win = error_report(win.q, ref).mean_rms_deg
    assert e_win < e_per
    rough_per = np.abs(np.diff(per.q, 2, axis=0)).mean()
    rough_win = np.abs(np.diff(win.q, 2, axis=0)).mean()
    assert rough_win < 0.2 * rough_per


def test_window_hard_height_meets_the_height(arm):
    rec = simulate_session(arm, "reach_forward", 0.4, seed=5)
    win = ap.estimate(arm, rec, method="refined_window", window=40, overlap=5, height="hard", guess="refined")
    sym = refine.problem_for(arm).sym
    h = np.array([float(sym.elbow_height(x)) for x in win.q])
    ok = win.status == "ok"
    np.testing.assert_allclose(h[ok], win.elbow_height[ok], atol=HEIGHT_TOL)


def test_window_backend_errors_are_solver_errors(arm):
    rec = simulate_session(arm, "reach_forward", 0.2, seed=6)
    with pytest.raises(SolverError) as info:
        refine_window.estimate(arm, rec, window=10, overlap=2, ipopt_options={"no_such_option": 1})
    assert info.value.solver == "ipopt" and "no_such_option" in info.value.backend_message


# -------------------------------------------------------------------- inputs
def test_bad_inputs(arm, problem):
    with pytest.raises(InputError):
        refine.RefineWeights(position_std=-1.0, orientation_std=1e-3)
    with pytest.raises(InputError):
        problem.solve(np.full((1, 7), np.nan), np.zeros((1, 3)), np.eye(3)[None], np.zeros(1))
    rec = simulate_session(arm, "reach_forward", 0.2, seed=6)
    with pytest.raises(InputError):
        refine_window.estimate(arm, rec, window=10, overlap=5)
    with pytest.raises(InputError):
        refine_window.estimate(arm, rec, height="medium")


@pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None, reason="no C compiler for CasADi's JIT")
def test_compiled_and_interpreted_solvers_agree(narrow, problem):
    plain = refine.RefinementProblem(narrow, problem.weights, jit=False)
    rng = np.random.default_rng(12)
    q_true = outside_configurations(narrow, 3, rng)
    rec = static_recording(narrow, q_true)
    seed = analytic.estimate(narrow, rec, initial=q_true)
    args = (seed.q, rec.hand_position, rec.hand_rotation(), seed.elbow_height)
    np.testing.assert_allclose(plain.solve(*args).q, problem.solve(*args).q, atol=1e-10)


def test_jit_writes_nothing_in_the_working_directory(tmp_path, monkeypatch):
    """CasADi's JIT writes its C source and library to the working directory by default (which
    may be read-only, or a user's data folder): ours go to the temporary directory, and the
    compiled function evaluates like the interpreted one."""
    import casadi as ca

    from armik_pin.solvers.jit import compile_function, have_compiler

    if not have_compiler():
        pytest.skip("no C compiler (cc/gcc) on the PATH")
    monkeypatch.chdir(tmp_path)
    x = ca.SX.sym("x", 2)
    fun = ca.Function("probe", [x], [ca.vertcat(ca.sin(x[0]) * x[1], ca.atan2(x[1], x[0]))])
    compiled, ok = compile_function(fun, True, "the probe")
    assert ok and list(tmp_path.iterdir()) == []
    np.testing.assert_allclose(np.array(compiled([0.3, -1.2])), np.array(fun([0.3, -1.2])), rtol=0, atol=1e-15)


def _kkt_residuals(problem, arm, q, pos, rot, h, prev):
    """First-order optimality of one refined sample, checked without the solver: the cost gradient
    by central differences of ``problem.cost``, the height gradient by CasADi on the symbolic
    model; the multiplier of the height from the free joints (least squares). Returns the
    stationarity residual of the free joints and the signed residuals of the joints at a limit
    (>= 0 at a lower limit, <= 0 at an upper one for a minimum), relative to |gradient|."""
    eps = 1e-7
    grad = np.empty(7)
    for j in range(7):
        e = np.zeros(7)
        e[j] = eps
        cp = problem.cost(q[None] + e, pos[None], rot[None], prev[None])[0]
        cm = problem.cost(q[None] - e, pos[None], rot[None], prev[None])[0]
        grad[j] = (cp - cm) / (2 * eps)
    fh = ca.Function("fh", [problem.sym.q], [ca.gradient(problem.sym.elbow_height_expr, problem.sym.q)])
    a = np.asarray(fh(q)).ravel()
    lower = q <= arm.lower + 1e-9
    upper = q >= arm.upper - 1e-9
    free = ~(lower | upper)
    af = float(a[free] @ a[free])
    lam = -float(a[free] @ grad[free]) / af if af > 1e-16 else 0.0
    r = (grad + lam * a) / max(np.abs(grad).max(), 1.0)
    return r[free], r[lower], r[upper]


def test_refined_limit_solutions_meet_the_kkt_conditions(narrow, problem):
    """Every refined solution the solver calls converged, with joints at a limit, is a constrained
    minimum (first order): the free joints stationary, the multipliers of the active limits of the
    right sign. (A first version stopped, "converged", at its start point whenever the QP step
    predicted no decrease because of negative curvature: costs up to 6x the minimum's.)"""
    rng = np.random.default_rng(15)
    q_true = outside_configurations(narrow, 16, rng)
    rec = static_recording(narrow, q_true)
    seed = analytic.estimate(narrow, rec, initial=q_true)
    pos, rot, h = rec.hand_position, rec.hand_rotation(), seed.elbow_height
    prev = np.clip(seed.q, narrow.lower, narrow.upper)
    res = problem.solve(seed.q, pos, rot, h, q_prev=prev)
    assert res.converged.sum() >= len(q_true) // 2
    active = 0
    for k in np.flatnonzero(res.converged):
        free, lower, upper = _kkt_residuals(problem, narrow, res.q[k], pos[k], rot[k], h[k], prev[k])
        active += len(lower) + len(upper)
        # central differences of a cost ~1e9: truncation and rounding ~1e-6 of |gradient|
        if len(free):
            assert np.abs(free).max() < 1e-5, (k, free)
        assert np.all(lower > -1e-5) and np.all(upper < 1e-5), (k, lower, upper)
    assert active >= 8  # the limits really are active


def test_refinement_bounds_change_nothing_inside_the_limits(arm, narrow, problem):
    """The refinement keeps every iterate in the box of the limits (clip and active set). On
    problems whose solution is inside the narrow arm's limits — targets 0.02 to 0.1 rad inside
    its narrowed shoulder-flexion and elbow limits, starts 0.05 rad off (clipped into the box,
    many onto a narrowed bound) — it gives what the same problem of the shipped arm (the same
    geometry, wider limits there) gives: the narrowed bounds changed nothing. (Away from the
    singularities, where the hand pose fixes every angle: smallest singular value of the hand
    Jacobian above 0.03.)"""
    import pinocchio as pin

    rng = np.random.default_rng(21)
    q = narrow.random_configurations(60, rng, margin=0.3)
    for k in range(len(q)):  # shoulder flexion near a narrowed limit, or the elbow near its upper one
        d = rng.uniform(0.02, 0.1)
        if rng.uniform() < 0.6:
            q[k, 0] = (narrow.lower[0] + d) if rng.uniform() < 0.5 else (narrow.upper[0] - d)
        else:
            q[k, 3] = narrow.upper[3] - d
    frame = narrow.model.getFrameId("hand")
    sv = np.array([np.linalg.svd(pin.computeFrameJacobian(narrow.model, narrow.data, x, frame, pin.LOCAL),
                                 compute_uv=False).min() for x in q])  # fmt: skip
    q = q[sv > 0.03][:24]
    assert len(q) == 24
    assert np.all(arm.within_limits(q)) and not np.allclose(arm.upper[[0, 3]], narrow.upper[[0, 3]])
    rec = static_recording(narrow, q)
    h = analytic.estimate(narrow, rec, initial=q).elbow_height
    start = np.clip(q + rng.choice([-0.05, 0.05], size=q.shape), narrow.lower, narrow.upper)
    assert ((start[:, [0, 3]] == narrow.lower[[0, 3]]) | (start[:, [0, 3]] == narrow.upper[[0, 3]])).sum() >= 6
    args = (start, rec.hand_position, rec.hand_rotation(), h)
    res = problem.solve(*args, q_prev=start)
    wide = refine.problem_for(arm).solve(*args, q_prev=start)
    # compared where both converged to a solution inside the narrow limits
    both = res.converged & wide.converged & narrow.within_limits(wide.q, tol=-1e-3)
    assert both.sum() >= 18, (res.converged, wide.converged)
    # equal to what convergence leaves free: the height to HEIGHT_TOL (an upper-arm elevation of
    # HEIGHT_TOL / l_u), a few times over
    np.testing.assert_allclose(res.q[both], wide.q[both], rtol=0, atol=3.0 * HEIGHT_TOL / narrow.upper_arm_length)
    # mostly at the target (the prior pulls a little toward the start; a few local solutions
    # elsewhere, the same with both limits)
    assert np.mean(np.abs(wide.q[both] - q[both]).max(axis=1) < 1e-3) > 0.8
