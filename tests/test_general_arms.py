"""Every estimator on random S-R-S arms with general (oblique, non-orthogonal) joint axes.

The arms come from ``tests/srs_arms.py`` (seeded): arbitrary shoulder,
elbow and wrist axes, the elbow joint's origin off the elbow point, the
wrist centre off the elbow point along and across the elbow axis, left and
right, z up and y up, and spherical groups that are singular at q = 0
(z-y-z). None of them has the shipped arm's orthogonal axes, so the general
three-axis decomposition of the closed form runs on all of them.

Expected values are derived from the model through Pinocchio (forward
kinematics, the exact sensor simulator) or from geometry written here (the
swivel angle from the true elbow, wrist and shoulder), never from a run of
an estimator.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from srs_arms import design_matrix, random_srs_arm

from armik_pin.result import STATUSES
from armik_pin.estimate import estimate as estimate_any
from armik_pin.exceptions import NotSRSError
from armik_pin.model.arm import ArmModel, angle_wrap
from armik_pin.model.noise import NOISELESS_ACC, NOISELESS_POSE, OPTICAL_TRACKER
from armik_pin.sim.simulate import recording_from_trajectory
from armik_pin.solvers.closed_form.analytic import AnalyticEstimator
from armik_pin.solvers.closed_form.analytic import estimate as analytic_estimate
from armik_pin.solvers.filters.ekf import EKFEstimator
from armik_pin.solvers.filters.kalman import KalmanEstimator

#: (seed, side, up, singular) of the arms: every option at least twice.
DESIGNS = design_matrix(8)
IDS = [f"{s}-{side}-{up}-{sing}" for s, side, up, sing in DESIGNS]


@pytest.fixture(scope="module")
def general_arms(tmp_path_factory) -> dict:
    folder = tmp_path_factory.mktemp("srs_arms")
    out = {}
    for seed, side, up, singular in DESIGNS:
        design = random_srs_arm(folder, seed, side, up, singular)
        out[(seed, side, up, singular)] = (design, ArmModel.from_urdf(design.path, **design.kwargs))
    return out


def _true_height(arm, q) -> np.ndarray:
    e = np.array([arm.elbow_position(x) for x in q])
    return (e - arm.shoulder_position) @ arm.up


def _true_swivel(arm, q) -> np.ndarray:
    """Swivel angle of the true elbow [rad], written here from its definition: 0 with the elbow
    at the lowest point of its circle, positive towards ``n × lowest`` (n: shoulder → wrist)."""
    out = []
    s, up = np.asarray(arm.shoulder_position), np.asarray(arm.up)
    for x in q:
        e, w = arm.elbow_position(x), arm.wrist_position(x)
        n = (w - s) / np.linalg.norm(w - s)
        m = (e - s) - ((e - s) @ n) * n
        low = -(up - (up @ n) * n)
        low /= np.linalg.norm(low)
        out.append(math.atan2(m @ np.cross(n, low), m @ low))
    return np.array(out)


def _multisine(arm, t, scale=0.35, speed=1.0):
    c = 0.5 * (arm.lower + arm.upper)
    amp = scale * (arm.upper - arm.lower)
    w = speed * np.array([0.7, 1.1, 1.3, 0.9, 1.7, 2.1, 1.5]) * 2.0
    ph = np.array([0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0])
    arg = np.outer(t, w) + ph
    return c + amp * np.sin(arg), amp * w * np.cos(arg), -amp * w**2 * np.sin(arg)


def _pose_exact(arm, q, position, rotation, height, tol=1e-9) -> bool:
    pose = arm.hand_pose(q)
    h = (arm.elbow_position(q) - arm.shoulder_position) @ arm.up
    return (
        np.abs(pose.translation - position).max() < tol
        and np.abs(pose.rotation - rotation).max() < tol
        and abs(h - height) < tol
    )


# ------------------------------------------------------------------ the arms
def test_generated_arms_are_general(general_arms):
    """The model derives the design's geometry; the axes really are oblique; the z-y-z groups
    really are singular at q = 0 (and accepted); a group with two parallel axes is refused."""
    for (seed, side, up, singular), (design, arm) in general_arms.items():
        np.testing.assert_allclose(arm.shoulder_position, design.shoulder, atol=1e-9)
        np.testing.assert_allclose(arm.elbow_position(np.zeros(7)), design.elbow, atol=1e-9)
        np.testing.assert_allclose(arm.wrist_position(np.zeros(7)), design.wrist, atol=1e-9)
        assert arm.upper_arm_length == pytest.approx(design.upper_arm_length, abs=1e-9)
        assert arm.forearm_length == pytest.approx(design.forearm_length, abs=1e-9)
        assert abs(arm.elbow_axial_offset) == pytest.approx(abs(design.axial_offset), abs=1e-9)
        _, dirs = arm.joint_axes(np.zeros(7))
        cos = np.abs(np.sum(dirs[:-1] * dirs[1:], axis=1))
        assert cos[[0, 1, 4, 5]].min() > 0.04, (seed, cos)  # neighbours not orthogonal
        # neither the URDF axes nor the base-frame axes are along a coordinate axis
        assert np.abs(arm.joint_axes_local).max(axis=1).max() < 0.999
        up_ok = np.array([0.0, 1.0, 0.0]) if up == "y" else np.array([0.0, 0.0, 1.0])
        np.testing.assert_allclose(arm.up, up_ok, atol=1e-15)
        for group, on in (((0, 1, 2), singular in ("shoulder", "both")), ((4, 5, 6), singular in ("wrist", "both"))):
            det = abs(np.linalg.det(dirs[list(group)]))
            assert (det < 1e-9) if on else (det > 0.1), (seed, group, det)
        assert (arm.shoulder_position[1] < arm.wrist_position(np.zeros(7))[1] + 1.0)  # finite numbers
        # left arms are the mirror image of the right design (y of the thorax frame)
        assert design.side == side


def test_a_group_with_parallel_axes_is_refused(tmp_path):
    design = random_srs_arm(tmp_path, 7, degenerate=True)
    with pytest.raises(NotSRSError, match="coplanar or parallel"):
        ArmModel.from_urdf(design.path, **design.kwargs)


def test_left_arm_is_the_mirror_image(tmp_path):
    right = random_srs_arm(tmp_path, 3, "right")
    left = random_srs_arm(tmp_path, 3, "left")
    ar, al = (ArmModel.from_urdf(d.path, **d.kwargs) for d in (right, left))
    rng = np.random.default_rng(0)
    # the same q: the mirrored elbow and wrist (about the thorax's sagittal plane, moved
    # into the room by the shared base placement)
    mirror = np.diag([1.0, -1.0, 1.0])
    for q in ar.random_configurations(20, rng):
        for fn in ("elbow_position", "wrist_position"):
            pr = getattr(ar, fn)(q) - ar.shoulder_position
            pl = getattr(al, fn)(q) - al.shoulder_position
            # base rotation about the vertical is shared: compare in the thorax frame
            rot = _base_rotation(ar)
            np.testing.assert_allclose(rot.T @ pl, mirror @ (rot.T @ pr), atol=1e-9)


def _base_rotation(arm) -> np.ndarray:
    return arm.model.frames[arm.model.getFrameId("thorax")].placement.rotation


# ------------------------------------------------------------------ closed form
@pytest.mark.parametrize("key", DESIGNS, ids=IDS)
def test_closed_form_exact_on_general_arms(general_arms, key):
    """Random configurations back exactly (hint = truth), or, with a hint 0.1 rad off, either
    the truth or the other exact solution (hand pose and height met) nearer the hint."""
    design, arm = general_arms[key]
    rng = np.random.default_rng(key[0])
    n = 2000
    q = arm.random_configurations(n, rng)
    rec = recording_from_trajectory(arm, np.arange(n) * 0.01, q)
    est = analytic_estimate(arm, rec, initial=q)
    flagged = est.status != "ok"
    assert flagged.mean() < 0.01, est.status_counts()
    assert set(np.unique(est.status)) <= set(STATUSES)
    err = np.abs(angle_wrap(est.q - q)).max(axis=1)
    assert err[~flagged].max() < 1e-8
    hint = q + 0.1 * rng.choice([-1.0, 1.0], size=q.shape)
    est = analytic_estimate(arm, rec, initial=hint)
    flagged = est.status != "ok"
    exact = np.abs(angle_wrap(est.q - q)).max(axis=1) < 1e-8
    rot = rec.hand_rotation()
    other = np.flatnonzero(~flagged & ~exact)
    assert len(other) < 0.05 * n
    for k in other:
        # the other elbow candidate: an exact solution too (hand pose and height met), in the
        # limits and nearer the hint
        assert _pose_exact(arm, est.q[k], rec.hand_position[k], rot[k], est.elbow_height[k]), k
        assert arm.within_limits(est.q[k], tol=1e-9)
        d_est = np.linalg.norm(angle_wrap(est.q[k] - hint[k]))
        assert d_est <= np.linalg.norm(angle_wrap(q[k] - hint[k])) + 1e-12


def _rotation_out_of_reach(arm, q, rotation) -> bool:
    """Whether the hand rotation differs from the one at ``q`` by more than 1e-9 (Frobenius)."""
    return np.abs(arm.hand_pose(q).rotation - rotation).max() > 1e-9


def test_ok_samples_meet_the_hand_pose_and_unreachable_rotations_are_flagged(general_arms):
    """With non-orthogonal axes not every rotation is reachable by Rot(a1,q1) Rot(a2,q2) Rot(a3,q3):
    for a given elbow the shoulder's or the wrist's rotation can be out of reach of its three axes.
    Every sample the closed form calls ``ok`` meets the hand pose exactly: with a hint nearer
    the mirror elbow whose rotation is out of reach the exact candidate is taken (the first
    version clipped cos(q2 - gamma) and returned the mirror as ``ok``, the hand mm to cm off),
    and a candidate imposed by continuity (here: :meth:`AnalyticEstimator.mirror_last`) whose
    rotation is out of reach is flagged ``reach_clamped`` (flag bit 64), its hand rotation off.
    The streaming step with the same hint (compiled and Python kernels) agrees with the batch."""
    from armik_pin.solvers.closed_form.flags import FLAG_ROTATION, FLAG_UNOBSERVABLE

    flagged_mirrors = 0
    for key, (design, arm) in general_arms.items():
        rng = np.random.default_rng(key[0])
        n = 2000
        q = arm.random_configurations(n, rng)
        rec = recording_from_trajectory(arm, np.arange(n) * 0.01, q)
        rng.choice([-1.0, 1.0], size=q.shape)  # the same hints as test_closed_form_exact_on_general_arms
        hint = q + 0.1 * rng.choice([-1.0, 1.0], size=q.shape)
        est = analytic_estimate(arm, rec, initial=hint)
        rot = rec.hand_rotation()
        # (that every ``ok`` sample meets the hand pose: test_closed_form_exact_on_general_arms,
        # on the same samples and hints)
        # every sample has an exact solution inside the limits (the truth), whichever candidate
        # the hint is nearer: none is left with a rotation out of reach (but where the swivel is
        # held: its direction comes from the hint, not from a candidate)
        flags = est.extra["flags"]
        held = (flags & FLAG_UNOBSERVABLE) != 0
        assert not np.any(flags[~held] & FLAG_ROTATION), key
        assert np.all(est.status[~held] != "reach_clamped"), key
        for k in np.flatnonzero(flags & FLAG_ROTATION):
            assert est.status[k] == "reach_clamped" and _rotation_out_of_reach(arm, est.q[k], rot[k]), (key, k)
        # streaming, hinted, on a part of the samples: the same result; then the mirror candidate
        for jit in (None, False) if key == DESIGNS[0] else (False,):  # the compiled kernel: on one arm
            s = AnalyticEstimator(arm, jit=jit)
            for k in range(0, n, 25):
                pose = (rec.hand_position[k], rec.hand_quaternion[k])
                qk, st = s.step(pose, rec.acc_a[k], rec.acc_b[k], hint=hint[k])
                assert st == est.status[k], (key, k, jit)
                if s.branch < 0:
                    # (a held swivel: the hinted step carries over the hint's elbow side, the
                    # batch the hint's elbow point, see AnalyticEstimator.step)
                    continue
                # (to rounding: not the same operations as the vectorised batch; near a z-y-z
                # group's singularity the angles carry a few 1e-12 rad of it)
                np.testing.assert_allclose(qk, est.q[k], atol=1e-10, rtol=0)
                qm, sm = s.mirror_last(pose, tuple(hint[k]))
                out = _rotation_out_of_reach(arm, np.array(qm), rot[k])
                if sm == "ok":
                    assert _pose_exact(arm, np.array(qm), rec.hand_position[k], rot[k], s.height), (key, k)
                elif sm == "reach_clamped" and not est.status[k] == "reach_clamped":
                    assert out, (key, k)  # flagged because its rotation is out of reach
                    flagged_mirrors += jit is False
    # the case occurs on these arms (the test can fail): mirrors whose rotation is out of reach
    assert flagged_mirrors >= 20, flagged_mirrors


def _crossings(arm, q) -> int:
    """Number of times the middle angle of a three-axis group crosses its ``gamma``, where the
    group's two solutions (q1, gamma + delta, q3) and (q1', gamma - delta, q3') meet."""
    from armik_pin.solvers.closed_form.swivel import geometry

    G = geometry(arm)
    total = 0
    for j, euler in ((1, G.shoulder_euler), (5, G.distal_euler)):
        if euler.orthogonal:
            continue
        x = np.sin(q[:, j] - euler.gamma)
        total += int(np.sum(np.sign(x[1:]) != np.sign(x[:-1])))
    return total


@pytest.mark.parametrize("key", DESIGNS, ids=IDS)
def test_closed_form_trajectory_batch_equals_streaming_with_swivel_sign(general_arms, key):
    """A fast trajectory: exact; batch and streaming give the same angles, statuses, branches
    and swivel angle WITH its sign, and that swivel is the true elbow's (derived here)."""
    design, arm = general_arms[key]
    t = np.arange(0.0, 4.0, 0.01)
    q, v, a = _multisine(arm, t, speed=1.5)
    rec = recording_from_trajectory(arm, t, q, v, a)
    est = analytic_estimate(arm, rec, initial=q[0], chunk_size=97)
    ok = est.status == "ok"
    assert ok.mean() > 0.97, est.status_counts()
    # every sample an exact solution of its measurements (the angles themselves: see
    # test_euler_branch_followed_where_the_two_solutions_meet)
    rot = rec.hand_rotation()
    for k in np.flatnonzero(ok):
        assert _pose_exact(arm, est.q[k], rec.hand_position[k], rot[k], est.elbow_height[k]), k
    assert arm.within_limits(est.q[ok], tol=1e-9).all()
    assert np.abs(est.elbow_height - _true_height(arm, q)).max() < 1e-10
    swivel = est.extra["swivel_angle"]
    truth = _true_swivel(arm, q)
    assert np.abs(angle_wrap(swivel - truth))[ok].max() < 1e-7
    assert (swivel[ok] > 0.05).any() and (swivel[ok] < -0.05).any()  # both signs occur
    s = AnalyticEstimator(arm, initial=q[0])
    for k in range(len(t)):
        qk, st = s.step((rec.hand_position[k], rec.hand_quaternion[k]), rec.acc_a[k], rec.acc_b[k])
        assert st == est.status[k], k
        assert s.branch == est.extra["branch"][k], k
        np.testing.assert_allclose(qk, est.q[k], atol=1e-12, rtol=0)
        assert abs(s.swivel - swivel[k]) < 1e-12, k


def test_euler_branch_followed_where_the_two_solutions_meet(general_arms):
    """With non-orthogonal axes the two solutions of a three-axis group, (q1, gamma + delta, q3)
    and (q1', gamma - delta, q3'), MEET where q2 crosses gamma (no singularity: both exact), so
    right after the crossing the other solution is the one nearest the previous estimate (the
    first version took it: a smooth trajectory came back on the mirror Euler branch, up to
    0.26 rad off on arm 107). The choice refers to the previous estimates' extrapolation: on
    smooth trajectories the closed form's angles are the true ones at every ``ok`` sample, and
    batch = streaming also across missing samples and chunk boundaries."""
    bad, crossings = [], 0
    for key, (design, arm) in general_arms.items():
        t = np.arange(0.0, 4.0, 0.01)
        q, v, a = _multisine(arm, t, speed=1.5)
        crossings += _crossings(arm, q)
        rec = recording_from_trajectory(arm, t, q, v, a)
        est = analytic_estimate(arm, rec, initial=q[0])
        ok = est.status == "ok"
        assert ok.mean() > 0.97, est.status_counts()
        err = np.abs(angle_wrap(est.q - q))[ok].max()
        if err > 1e-8:
            bad.append((key, float(err)))
        # gaps: the extrapolation restarts from the previous estimate; batch = streaming
        pos = rec.hand_position.copy()
        pos[[57, 58, 131, 200]] = np.nan
        gappy = type(rec)(rec.t, pos, rec.hand_quaternion, rec.acc_a, rec.acc_b)
        batch = analytic_estimate(arm, gappy, initial=q[0], chunk_size=61)
        s = AnalyticEstimator(arm, initial=q[0])
        for k in range(len(t)):
            qk, st = s.step((pos[k], rec.hand_quaternion[k]), rec.acc_a[k], rec.acc_b[k])
            assert st == batch.status[k], (key, k)
            np.testing.assert_allclose(qk, batch.q[k], atol=1e-12, rtol=0)
    assert crossings >= 8, crossings  # the solutions meet on these trajectories (the test can fail)
    assert not bad, bad


@pytest.mark.parametrize("key", [d for d in DESIGNS if d[3] != "none"][:3], ids=lambda d: f"{d[0]}-{d[3]}")
def test_closed_form_through_the_zyz_singularity(general_arms, key):
    """A z-y-z group passing through its singularity at q = 0: exact away from it, flagged
    ``euler_singular`` at it with the hand pose and height still met, batch = streaming."""
    design, arm = general_arms[key]
    n = 41
    t = np.arange(n) * 0.01
    q = np.tile(0.5 * (arm.lower + arm.upper), (n, 1))
    q[:, 3] = 0.5 * (arm.lower[3] + arm.upper[3])
    lam = np.linspace(-1.0, 1.0, n)
    groups = [g for g, on in (((0, 1, 2), key[3] in ("shoulder", "both")), ((4, 5, 6), key[3] in ("wrist", "both"))) if on]
    for g in groups:
        q[:, g[0]] = 0.3 + 0.2 * lam
        q[:, g[1]] = 0.2 * lam  # middle angle through 0: the first and third axes align at sample 20
        q[:, g[2]] = -0.2 + 0.1 * lam
    rec = recording_from_trajectory(arm, t, q)
    est = analytic_estimate(arm, rec, initial=q[0])
    assert est.status[20] == "euler_singular"
    rot = rec.hand_rotation()
    # at the singularity q2 comes from an acos at ±1, which turns rounding (1e-16) into
    # sqrt(2e-16) ~ 1.5e-8 rad: the pose is met to that
    assert _pose_exact(arm, est.q[20], rec.hand_position[20], rot[20], est.elbow_height[20], tol=1e-7)
    for g in groups:
        assert est.q[20, g[0]] == est.q[19, g[0]]  # the free first angle is held
    others = np.arange(n) != 20
    assert np.all(est.status[others] == "ok")
    assert np.abs(angle_wrap(est.q - q))[others].max() < 1e-7
    s = AnalyticEstimator(arm, initial=q[0])
    for k in range(n):
        qk, st = s.step((rec.hand_position[k], rec.hand_quaternion[k]), rec.acc_a[k], rec.acc_b[k])
        assert st == est.status[k]
        np.testing.assert_allclose(qk, est.q[k], atol=1e-12, rtol=0)


# ------------------------------------------------------------------ the other estimators
@pytest.mark.parametrize("key", DESIGNS[:4], ids=IDS[:4])
def test_every_method_exact_on_a_held_pose(general_arms, key):
    """Noise-free samples of a held configuration: every method returns it (the filters start
    from the exact closed form at rest and see measurements that agree with it). (``refined``,
    whose CasADi problem takes seconds to build per arm, on the first arm only.)"""
    design, arm = general_arms[key]
    rng = np.random.default_rng(key[0] + 1)
    q0 = arm.random_configurations(1, rng, margin=0.1)[0]
    n = 30
    q = np.tile(q0, (n, 1))
    rec = recording_from_trajectory(arm, np.arange(n) * 0.01, q)
    noiseless = {"accel_noise": NOISELESS_ACC, "pose_noise": NOISELESS_POSE}
    methods = [
        ("analytic", {}),
        ("kalman", noiseless),
        ("smoother", noiseless),
        ("ekf", {**noiseless, "gate_probability": None, "adaptive_noise": None}),
        ("robust", {}),
    ]
    if key == DESIGNS[0]:
        methods.append(("refined", {}))
    for method, opts in methods:
        est = estimate_any(arm, rec, method=method, initial=q0, **opts)
        assert np.all(est.status == "ok"), (method, est.status_counts())
        np.testing.assert_allclose(angle_wrap(est.q - q), 0.0, atol=1e-8, err_msg=method)


def _elbow_on_true_side(arm, q_est, q_true, cands, sel) -> np.ndarray:
    e = np.array([arm.elbow_position(x) for x in q_est[sel]])
    et = np.array([arm.elbow_position(x) for x in q_true[sel]])
    d = np.linalg.norm(cands[sel] - e[:, None], axis=2)
    dt = np.linalg.norm(cands[sel] - et[:, None], axis=2)
    return np.argmin(d, axis=1) == np.argmin(dt, axis=1)


@pytest.mark.parametrize("key", DESIGNS[::2], ids=IDS[::2])
def test_filters_batch_equals_streaming_and_keep_the_branch(general_arms, key):
    """The Kalman filter and the RTS smoother keep the true elbow branch on a noise-free trajectory,
    the EKF on a noisy one (optical-tracker hand pose, white accelerometer noise), wherever the two
    candidates are more than 3 cm apart; the Kalman filter and the EKF give the same angles and
    statuses streaming as in batch."""
    from armik_pin.model.noise import ADXL202_WHITE
    from armik_pin.sim.simulate import add_noise

    design, arm = general_arms[key]
    t = np.arange(0.0, 3.0, 0.01)
    q, v, a = _multisine(arm, t, scale=0.3, speed=0.8)
    clean = recording_from_trajectory(arm, t, q, v, a)
    rec = add_noise(clean, ADXL202_WHITE, OPTICAL_TRACKER, seed=key[0])
    opts = {"accel_noise": ADXL202_WHITE, "pose_noise": OPTICAL_TRACKER}
    an = analytic_estimate(arm, clean, initial=q[0])
    cands = an.extra["elbow_candidates"]
    sel = np.linalg.norm(cands[:, 0] - cands[:, 1], axis=1) > 0.03
    assert sel.mean() > 0.5
    for method, data in (("kalman", clean), ("smoother", clean), ("ekf", rec)):
        est = estimate_any(arm, data, method=method, **opts)
        assert np.all(np.isfinite(est.q)), method
        assert _elbow_on_true_side(arm, est.q, q, cands, sel).all(), method
    for cls, method in ((KalmanEstimator, "kalman"), (EKFEstimator, "ekf")):
        batch = estimate_any(arm, rec, method=method, **opts)
        f = cls(arm, rate=rec.rate, **opts)
        qs, st = [], []
        for k in range(len(t)):
            pose = (rec.hand_position[k], rec.hand_quaternion[k])
            qk, sk = f.step(pose, rec.acc_a[k], rec.acc_b[k], None if k == 0 else t[k] - t[k - 1])
            qs.append(qk)
            st.append(sk)
        assert list(st) == list(batch.status), method
        np.testing.assert_allclose(np.array(qs), batch.q, atol=1e-10, rtol=0, err_msg=method)
