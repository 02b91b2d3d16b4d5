"""The closed-form estimator (armik_pin.solvers.closed_form.analytic) against Pinocchio.

Expected values come from the model through Pinocchio (forward kinematics,
the exact sensor simulator) or from geometry re-derived here, never from a
run of the estimator.
"""

from __future__ import annotations

import math
import re
import warnings

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation
from urdf_variants import all_variants

from armik_pin.model.anthropometry import generate_urdf
from armik_pin.result import STATUSES
from armik_pin.estimate import estimate as estimate_any
from armik_pin.exceptions import InputError, SensorGeometryError, SensorGeometryWarning
from armik_pin.model.arm import AccelerometerPlacement, ArmModel, angle_wrap
from armik_pin.io.recording import Recording, quaternion_from_rotation
from armik_pin.sim.simulate import measure, off_axis_placements, recording_from_trajectory
from armik_pin.solvers.closed_form.analytic import (
    AnalyticEstimator,
    angles_from_elbow,
    elbow_height,
    estimate,
    height_noise_gain,
    wrist_from_hand,
)
from armik_pin.solvers.closed_form.swivel import elbow_candidates, swivel_circle

N_RANDOM = 10_000


@pytest.fixture(scope="module")
def arm() -> ArmModel:
    return ArmModel.default()


def _offset_elbow_urdf(tmp_path, offset: float = 0.02):
    """The shipped arm with the forearm moved ``offset`` along the elbow axis (still S-R-S)."""
    xml = generate_urdf()
    old = '<joint name="forearm_pronation" type="revolute">\n    <parent link="elbow_link"/>\n    <child link="forearm"/>\n    <origin xyz="0.0 0.0 0.0"'
    assert old in xml
    xml = xml.replace(old, old.replace('xyz="0.0 0.0 0.0"', f'xyz="0.0 {offset!r} 0.0"'))
    path = tmp_path / "offset_elbow.urdf"
    path.write_text(xml)
    return path


@pytest.fixture(scope="module")
def arms(tmp_path_factory) -> dict[str, ArmModel]:
    """The shipped arm, every variant of tests/urdf_variants.py, and an elbow with axial offset."""
    tmp = tmp_path_factory.mktemp("variants")
    out = {"shipped": ArmModel.default()}
    for v in all_variants(tmp):
        out[v.name] = ArmModel.from_urdf(v.path, **v.kwargs)
    out["elbow_offset"] = ArmModel.from_urdf(_offset_elbow_urdf(tmp))
    return out


def _true_height(arm, q) -> np.ndarray:
    e = np.array([arm.elbow_position(x) for x in q])
    return (e - arm.shoulder_position) @ arm.up


def _wrapped_dist(a, b) -> np.ndarray:
    return np.sqrt(np.sum(angle_wrap(np.asarray(a) - np.asarray(b)) ** 2, axis=-1))


def _is_exact_solution(arm, q, position, rotation, height, tol=1e-9) -> bool:
    """``q`` reproduces the measured hand pose and elbow height (forward kinematics by Pinocchio)."""
    pose = arm.hand_pose(q)
    h = (arm.elbow_position(q) - arm.shoulder_position) @ arm.up
    return (
        np.abs(pose.translation - position).max() < tol
        and np.abs(pose.rotation - rotation).max() < tol
        and abs(h - height) < tol
    )


def _stream(arm, rec: Recording, initial=None, **kw):
    est = AnalyticEstimator(arm, initial=initial, **kw)
    qs, st = [], []
    for k in range(len(rec)):
        q, s = est.step((rec.hand_position[k], rec.hand_quaternion[k]), rec.acc_a[k], rec.acc_b[k])
        qs.append(q)
        st.append(s)
    return np.array(qs), np.array(st)


def _multisine(arm, t, scale=0.4, speed=1.0):
    """A smooth joint trajectory inside the limits with exact derivatives."""
    c = 0.5 * (arm.lower + arm.upper)
    amp = scale * (arm.upper - arm.lower)
    w = speed * np.array([0.7, 1.1, 1.3, 0.9, 1.7, 2.1, 1.5]) * 2.0
    ph = np.array([0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0])
    arg = np.outer(t, w) + ph
    return c + amp * np.sin(arg), amp * w * np.cos(arg), -amp * w**2 * np.sin(arg)


# --------------------------------------------------------------- elbow height
def test_elbow_height_at_rest_hanging_is_minus_upper_arm(arm):
    m = measure(arm, np.zeros(7))
    # at q = 0 the shipped arm hangs straight down: elbow l_u below the shoulder
    assert elbow_height(arm, m.acc_a, m.acc_b)[0] == pytest.approx(-arm.upper_arm_length, abs=1e-12)


def test_elbow_height_exact_during_fast_motion_on_every_arm(arms):
    rng = np.random.default_rng(1)
    for name, arm in arms.items():
        q = arm.random_configurations(300, rng)
        v = rng.normal(0.0, 4.0, q.shape)  # rad/s: fast
        a = rng.normal(0.0, 40.0, q.shape)  # rad/s²
        m = measure(arm, q, v, a)
        h = elbow_height(arm, m.acc_a, m.acc_b)
        # on-axis sensors: the centripetal term cancels exactly, the tangential one is perpendicular
        assert np.abs(h - _true_height(arm, q)).max() < 1e-11, name


def test_off_axis_height_error_within_derived_bound(arm):
    off = ArmModel.default(accelerometers=off_axis_placements(arm, 0.01))
    rng = np.random.default_rng(2)
    q = off.random_configurations(300, rng)
    v = rng.normal(0.0, 3.0, q.shape)
    a = rng.normal(0.0, 30.0, q.shape)
    m = measure(off, q, v, a)
    err = np.abs(elbow_height(off, m.acc_a, m.acc_b) - _true_height(off, q))
    # Extra axial term of a sensor d off the axis: |d| (|alpha| + |omega|²) at most; combined by
    # G = (r_b f_a - r_a f_b)/(r_b - r_a) and h = -l_u G / g.
    ra, rb = (s.distance for s in off.accelerometers)
    d = max(np.linalg.norm(s.offset) for s in off.accelerometers)
    j3 = off.joint_ids[2]
    bound = []
    for k in range(len(q)):
        pin.forwardKinematics(off.model, off.data, q[k], v[k], a[k])
        w = np.linalg.norm(off.data.v[j3].angular)
        al = np.linalg.norm(off.data.a[j3].angular)
        bound.append(off.upper_arm_length / 9.81 * d * (al + w * w) * (ra + rb) / abs(rb - ra))
    assert d == pytest.approx(0.01, abs=1e-9)
    assert np.all(err <= np.array(bound) + 1e-12)
    assert err.max() > 1e-6  # the off-axis terms are really there


def test_sensor_geometry_error_and_warning(arm):
    same = [
        AccelerometerPlacement("s1", "upper_arm", (0.0, 0.0, -0.1), (math.pi / 2, 0.0, 0.0)),
        AccelerometerPlacement("s2", "upper_arm", (0.01, 0.0, -0.1), (math.pi / 2, 0.0, 0.0)),
    ]
    bad = ArmModel.default(accelerometers=same)
    with pytest.raises(SensorGeometryError, match="same|both"):
        elbow_height(bad, np.zeros((1, 3)), np.zeros((1, 3)))
    with pytest.raises(SensorGeometryError):
        AnalyticEstimator(bad)
    close = [
        AccelerometerPlacement("s1", "upper_arm", (0.0, 0.0, -0.10), (math.pi / 2, 0.0, 0.0)),
        AccelerometerPlacement("s2", "upper_arm", (0.0, 0.0, -0.12), (math.pi / 2, 0.0, 0.0)),
    ]
    near = ArmModel.default(accelerometers=close)
    # independent noise sigma on both readings: sigma_G = sqrt(r_a² + r_b²)/|r_b - r_a| sigma
    assert height_noise_gain(near) == pytest.approx(math.hypot(0.10, 0.12) / 0.02, rel=1e-9)
    with pytest.warns(SensorGeometryWarning, match="amplify"):
        elbow_height(near, np.zeros((1, 3)), np.zeros((1, 3)))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        elbow_height(arm, np.zeros((1, 3)), np.zeros((1, 3)))  # shipped sensors: gain 1.5, no warning
    assert height_noise_gain(arm) < 5.0


# ------------------------------------------------------------- circle geometry
def test_wrist_and_circle_contain_the_true_elbow(arms):
    rng = np.random.default_rng(3)
    for name, arm in arms.items():
        q = arm.random_configurations(200, rng)
        m = measure(arm, q)
        w = wrist_from_hand(arm, m.hand_position, m.hand_rotation)
        w_true = np.array([arm.wrist_position(x) for x in q])
        e_true = np.array([arm.elbow_position(x) for x in q])
        assert np.abs(w - w_true).max() < 1e-12, name
        circ = swivel_circle(arm, w)
        r = e_true - circ.centre
        assert np.abs(np.linalg.norm(r, axis=1) - circ.radius).max() < 1e-12, name
        assert np.abs(np.sum(r * circ.normal, axis=1)).max() < 1e-12, name
        cand, status = elbow_candidates(arm, w, _true_height(arm, q))
        d = np.linalg.norm(cand - e_true[:, None, :], axis=2).min(axis=1)
        assert np.abs(d[status == "ok"]).max() < 1e-9, name
        # both candidates are on both spheres and at the measured height
        for i in range(2):
            assert np.abs(np.linalg.norm(cand[:, i] - arm.shoulder_position, axis=1) - arm.upper_arm_length).max() < 1e-12
            assert np.abs(np.linalg.norm(cand[:, i] - w, axis=1) - arm.forearm_length).max() < 1e-12
            ok = status == "ok"
            assert np.abs(((cand[:, i] - arm.shoulder_position) @ arm.up - _true_height(arm, q))[ok]).max() < 1e-12


# ------------------------------------------------------------------ round trip
def _round_trip(arm, name, n, seed, perturb):
    rng = np.random.default_rng(seed)
    q = arm.random_configurations(n, rng)
    rec = recording_from_trajectory(arm, np.arange(n) * 0.01, q)
    hint = q + perturb * rng.choice([-1.0, 1.0], size=q.shape)
    est = estimate(arm, rec, initial=hint)
    flagged = est.status != "ok"
    assert flagged.mean() < 0.01, (name, est.status_counts())
    assert set(np.unique(est.status)) <= set(STATUSES)
    assert np.all(np.isfinite(est.q))
    exact = np.abs(angle_wrap(est.q - q)).max(axis=1) < 1e-8
    other = ~flagged & ~exact
    # One sample has two exact solutions (the elbow on either side of the circle at
    # that height); where the hint is nearer the other one, that one is the answer.
    rot = rec.hand_rotation()
    for k in np.flatnonzero(other):
        assert _is_exact_solution(arm, est.q[k], rec.hand_position[k], rot[k], est.elbow_height[k]), (name, k)
        assert arm.within_limits(est.q[k], tol=1e-9), (name, k)
        assert _wrapped_dist(est.q[k], hint[k]) <= _wrapped_dist(q[k], hint[k]) + 1e-12, (name, k)
    return est, exact, other, flagged


@pytest.mark.parametrize(
    "name",
    [
        "shipped",
        "y_up",
        "shoulder_offset",
        "hand_offset",
        "left",
        "unaligned",
        "whole_body",
        "whole_body_left",
        "combined",
        "elbow_offset",
    ],
)
def test_random_round_trip_every_angle_back(arms, name):
    arm = arms[name]
    # hint = truth: every unflagged sample exactly back
    est, exact, other, flagged = _round_trip(arm, name, N_RANDOM, 10, 0.0)
    assert not other.any(), name
    assert exact[~flagged].all()
    # hint = truth ± 0.1 rad on every joint: back, except where the hint is nearer the
    # mirror solution (checked above to be exact too); those are few.
    est, exact, other, flagged = _round_trip(arm, name, N_RANDOM, 11, 0.1)
    assert other.mean() < 0.03, (name, other.mean())
    assert (exact | other | flagged).all()


def test_elbow_axial_offset_is_handled(arms):
    arm = arms["elbow_offset"]
    assert abs(arm.elbow_axial_offset) == pytest.approx(0.02, abs=1e-9)


def test_independent_batch_equals_streaming_with_reset(arm):
    rng = np.random.default_rng(4)
    q = arm.random_configurations(400, rng)
    rec = recording_from_trajectory(arm, np.arange(400) * 0.01, q)
    hint = q + 0.1 * rng.choice([-1.0, 1.0], size=q.shape)
    est = estimate(arm, rec, initial=hint)
    for k in range(0, 400, 7):
        s = AnalyticEstimator(arm, initial=hint[k])
        qk, st = s.step((rec.hand_position[k], rec.hand_quaternion[k]), rec.acc_a[k], rec.acc_b[k])
        assert np.abs(qk - est.q[k]).max() < 1e-12
        assert st == est.status[k]


# ----------------------------------------------------------------- trajectories
@pytest.mark.parametrize("name", ["shipped", "unaligned", "left", "elbow_offset"])
def test_fast_motion_on_axis_sensors_exact(arms, name):
    arm = arms[name]
    t = np.arange(0.0, 6.0, 0.005)
    q, v, a = _multisine(arm, t, speed=2.0)
    assert np.abs(v).max() > 5.0  # rad/s: fast
    rec = recording_from_trajectory(arm, t, q, v, a)
    est = estimate(arm, rec, initial=q[0])
    ok = est.status == "ok"
    assert ok.mean() > 0.99
    assert np.abs(angle_wrap(est.q - q))[ok].max() < 1e-8
    assert np.abs(est.elbow_height - _true_height(arm, q)).max() < 1e-11


def test_task_trajectories_exact(arm):
    from armik_pin.sim.tasks import TASKS, task_trajectory

    for task in TASKS:
        tr = task_trajectory(arm, task, rate=100.0, seed=1)
        rec = recording_from_trajectory(arm, tr.t, tr.q, tr.v, tr.a)
        est = estimate(arm, rec, initial=tr.q[0])
        ok = est.status == "ok"
        assert ok.mean() > 0.98, (task, est.status_counts())
        assert np.abs(angle_wrap(est.q - tr.q))[ok].max() < 1e-8, task


@pytest.mark.parametrize("task", ["reach_forward", "hand_to_mouth", "lateral_raise", "circle_drawing"])
def test_off_axis_sensors_bounded_error(arm, task):
    from armik_pin.sim.tasks import task_trajectory

    off = ArmModel.default(accelerometers=off_axis_placements(arm, 0.01))
    tr = task_trajectory(off, task, rate=100.0, seed=0)
    rec = recording_from_trajectory(off, tr.t, tr.q, tr.v, tr.a)
    est = estimate(off, rec, initial=tr.q[0])
    assert np.all(np.isfinite(est.q))
    err = np.degrees(np.abs(angle_wrap(est.q - tr.q)))
    e_true = np.array([off.elbow_position(x) for x in tr.q])
    elbow_err = np.linalg.norm(est.extra["elbow"] - e_true, axis=1)
    # the elbow angle does not use the accelerometers: still exact
    assert err[:, 3].max() < 1e-8
    # measured by benchmarks/bench_analytic.py: RMS at most 2.3°, elbow within 8 mm on these tasks;
    # the bounds leave a factor ~2 (a lost branch would give tens of degrees and centimetres)
    assert np.sqrt(np.mean(err**2, axis=0)).max() < 5.0
    assert elbow_err.max() < 0.015
    assert err.max() > 1e-3  # the sensors really are off the axis


def _swivel_side(arm, q) -> np.ndarray:
    """(e - c)·y_u of the true elbow: which side of the circle it is on (re-derived here)."""
    out = []
    up = arm.up
    for x in q:
        s, e, w = arm.shoulder_position, arm.elbow_position(x), arm.wrist_position(x)
        n = (w - s) / np.linalg.norm(w - s)
        c = s + ((e - s) @ n) * n
        xu = -(up - (up @ n) * n)
        xu /= np.linalg.norm(xu)
        out.append((e - c) @ np.cross(n, xu))
    return np.array(out)


def _rotate_arm(q, rot: np.ndarray) -> np.ndarray:
    """Shipped arm: the configuration whose whole arm is ``rot`` (about the shoulder) times that of ``q``.

    The shipped shoulder is Rot(-y, q1) Rot(-x, q2) Rot(z, q3) = Ry(-q1) Rx(-q2) Rz(q3): the
    intrinsic YXZ Euler angles (-q1, -q2, q3) (decomposed here by SciPy, an independent code).
    """
    s = Rotation.from_euler("YXZ", [-q[0], -q[1], q[2]]).as_matrix()
    a, b, c = Rotation.from_matrix(rot @ s).as_euler("YXZ")
    out = np.array(q, dtype=float)
    out[:3] = (-a, -b, c)
    return out


def test_branch_kept_when_passing_close_to_the_top_of_the_circle(arm):
    q0 = np.radians([40.0, 30.0, 10.0, 70.0, 10.0, 5.0, 0.0])
    s, w = arm.shoulder_position, arm.wrist_position(q0)
    n = (w - s) / np.linalg.norm(w - s)
    side0 = _swivel_side(arm, [q0])[0]
    # swivel the rigid arm about the shoulder-wrist line: the elbow runs along the circle
    phis = np.linspace(0.0, 2.0 * np.pi, 2001)
    sides = _swivel_side(arm, [_rotate_arm(q0, Rotation.from_rotvec(p * n).as_matrix()) for p in phis[::10]])
    # first swivel angle where the elbow changes side (the top or bottom of the circle)
    k = int(np.flatnonzero(np.sign(sides) != np.sign(side0))[0])
    lo, hi = phis[::10][k - 1], phis[::10][k]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if np.sign(_swivel_side(arm, [_rotate_arm(q0, Rotation.from_rotvec(mid * n).as_matrix())])[0]) == np.sign(side0):
            lo = mid
        else:
            hi = mid
    phi_meet = lo
    # go to 0.02 rad short of the meeting point and come back
    tt = np.linspace(0.0, 1.0, 301)
    path = (phi_meet - 0.02) * np.sin(np.pi * tt) ** 2
    q = np.array([_rotate_arm(q0, Rotation.from_rotvec(p * n).as_matrix()) for p in path])
    side = _swivel_side(arm, q)
    assert np.all(np.sign(side) == np.sign(side0))
    assert np.abs(side).min() < 0.01  # candidates within 2 cm of each other
    rec = recording_from_trajectory(arm, tt, q)
    est = estimate(arm, rec, initial=q[0])
    e_true = np.array([arm.elbow_position(x) for x in q])
    assert np.abs(est.extra["elbow"] - e_true).max() < 1e-9
    sep = np.linalg.norm(est.extra["elbow_candidates"][:, 0] - est.extra["elbow_candidates"][:, 1], axis=1)
    assert sep.min() < 0.02
    qs, _ = _stream(arm, rec, initial=q[0])
    assert np.abs(qs - est.q).max() < 1e-12


def test_branch_follows_a_crossing_of_the_bottom(arm):
    # swivel the elbow through the bottom of the circle at constant speed: the elbow changes side
    q0 = np.radians([30.0, 20.0, 0.0, 90.0, 0.0, 0.0, 0.0])
    s, w = arm.shoulder_position, arm.wrist_position(q0)
    n = (w - s) / np.linalg.norm(w - s)
    path = np.linspace(-0.6, 0.6, 241)
    q = np.array([_rotate_arm(q0, Rotation.from_rotvec(p * n).as_matrix()) for p in path])
    side = _swivel_side(arm, q)
    assert side[0] * side[-1] < 0  # it really crosses
    rec = recording_from_trajectory(arm, np.arange(len(q)) * 0.01, q)
    est = estimate(arm, rec, initial=q[0])
    e_true = np.array([arm.elbow_position(x) for x in q])
    ok = est.status == "ok"
    assert np.abs(est.extra["elbow"] - e_true)[ok].max() < 1e-7


# ------------------------------------------------------------------- degenerate
def test_missing_samples_nan_out_and_recover(arm):
    t = np.arange(0.0, 2.0, 0.01)
    q, v, a = _multisine(arm, t)
    rec = recording_from_trajectory(arm, t, q, v, a)
    rec.hand_position[20:25] = np.nan
    rec.acc_b[60] = np.nan
    est = estimate(arm, rec, initial=q[0])
    miss = np.zeros(len(t), dtype=bool)
    miss[20:25] = True
    miss[60] = True
    assert np.all(est.status[miss] == "missing")
    assert np.all(np.isnan(est.q[miss]))
    assert np.all(est.status[~miss] == "ok")
    assert np.abs(angle_wrap(est.q[~miss] - q[~miss])).max() < 1e-8
    qs, st = _stream(arm, rec, initial=q[0])
    assert np.array_equal(st, est.status)
    assert np.nanmax(np.abs(qs - est.q)) < 1e-12
    assert np.array_equal(np.isnan(qs), np.isnan(est.q))


def test_reach_and_height_clamped_give_finite_answers(arm):
    rng = np.random.default_rng(5)
    q = arm.random_configurations(50, rng, margin=0.2)
    rec = recording_from_trajectory(arm, np.arange(50) * 0.01, q)
    s = arm.shoulder_position
    # hand pushed 0.5 m further out along the shoulder-wrist line: out of reach
    w = np.array([arm.wrist_position(x) for x in q])
    u = (w - s) / np.linalg.norm(w - s, axis=1, keepdims=True)
    far = Recording(rec.t, rec.hand_position + 0.5 * u, rec.hand_quaternion, rec.acc_a, rec.acc_b)
    est = estimate(arm, far)
    assert np.all(est.status == "reach_clamped")
    assert np.all(np.isfinite(est.q))
    w_est = np.array([arm.wrist_position(x) for x in est.q])
    reach = np.linalg.norm(w_est - s, axis=1)
    assert np.abs(reach - (arm.upper_arm_length + arm.forearm_length)).max() < 1e-9  # fully stretched
    assert np.abs(np.sum((w_est - s) * u, axis=1) - reach).max() < 1e-9  # along the measured line
    # both readings shifted by -30 m/s² along the sensor axis: G drops by 30, h rises by 30 l_u / g
    axis_a, axis_b = (acc.axis for acc in arm.accelerometers)
    high = Recording(rec.t, rec.hand_position, rec.hand_quaternion, rec.acc_a - 30 * axis_a, rec.acc_b - 30 * axis_b)
    est = estimate(arm, high)
    assert np.all(est.elbow_height - _true_height(arm, q) == pytest.approx(30 * arm.upper_arm_length / 9.81))
    assert np.all(np.isin(est.status, ["height_clamped", "swivel_unobservable"]))
    assert (est.status == "height_clamped").sum() > 40
    assert np.all(np.isfinite(est.q))
    # the elbow goes to the top of its circle
    e_est = np.array([arm.elbow_position(x) for x in est.q])
    circ = swivel_circle(arm, w)
    top = circ.centre + circ.radius[:, None] * (arm.up - (circ.normal @ arm.up)[:, None] * circ.normal) / np.linalg.norm(
        arm.up - (circ.normal @ arm.up)[:, None] * circ.normal, axis=1, keepdims=True
    )
    hc = est.status == "height_clamped"
    assert np.abs(e_est - top)[hc].max() < 1e-9


def test_arm_straight_and_vertical_line_hold_the_swivel(arm):
    # approach a pose whose shoulder-wrist line is vertical by tilting the rigid arm
    q0 = np.radians([30.0, 40.0, 10.0, 80.0, 0.0, 0.0, 0.0])
    s, w = arm.shoulder_position, arm.wrist_position(q0)
    n = (w - s) / np.linalg.norm(w - s)
    down = -arm.up
    axis = np.cross(n, down)
    ang = math.atan2(np.linalg.norm(axis), n @ down)
    axis /= np.linalg.norm(axis)
    lam = np.concatenate([np.linspace(0.9, 1.0, 51), np.linspace(1.0, 0.9, 51)[1:]])
    q = np.array([_rotate_arm(q0, Rotation.from_rotvec(x * ang * axis).as_matrix()) for x in lam])
    rec = recording_from_trajectory(arm, np.arange(len(q)) * 0.01, q)
    est = estimate(arm, rec, initial=q[0])
    un = est.status == "swivel_unobservable"
    assert un[50] and un.sum() >= 3
    assert np.all(np.isfinite(est.q))
    e_true = np.array([arm.elbow_position(x) for x in q])
    e_est = np.array([arm.elbow_position(x) for x in est.q])
    # held swivel: close to the truth while unobservable, exact again afterwards
    assert np.abs(e_est - e_true)[un].max() < 5e-3
    ok = est.status == "ok"
    assert ok[-1] and np.abs(angle_wrap(est.q - q))[ok].max() < 1e-8
    qs, st = _stream(arm, rec, initial=q[0])
    assert np.array_equal(st, est.status) and np.abs(qs - est.q).max() < 1e-12
    # arm exactly straight: radius 0, finite answer, flagged
    straight = np.zeros((1, 7))
    straight[0, :3] = np.radians([20.0, 30.0, 0.0])
    rec = recording_from_trajectory(arm, [0.0], straight)
    est = estimate(arm, rec)
    assert est.status[0] == "swivel_unobservable" and np.all(np.isfinite(est.q))
    assert np.abs(arm.hand_pose(est.q[0]).translation - rec.hand_position[0]).max() < 1e-9


def test_euler_singular_keeps_the_free_angle(arm):
    # shipped shoulder: abduction 90° aligns the rotation axis with the flexion axis
    k = np.arange(21)
    q = np.zeros((21, 7))
    q[:, 0] = np.radians(20.0 + k)
    q[:, 1] = np.radians(80.0 + k)
    q[:, 2] = np.radians(-10.0 + 0.5 * k)
    q[:, 3] = np.radians(60.0)
    # and the distal group: wrist flexion 90° (beyond the limit) aligns deviation with pronation
    q[:, 5] = np.radians(80.0 + k)
    rec = recording_from_trajectory(arm, k * 0.01, q)
    est = estimate(arm, rec, initial=q[0])
    assert est.status[10] == "euler_singular"
    assert est.extra["flags"][10] & (8 | 16) == 8 | 16
    rot = rec.hand_rotation()
    assert _is_exact_solution(arm, est.q[10], rec.hand_position[10], rot[10], est.elbow_height[10])
    assert est.q[10, 0] == est.q[9, 0]  # free shoulder angle held
    assert est.q[10, 4] == est.q[9, 4]  # free distal angle held
    others = np.arange(21) != 10
    assert np.all(est.status[others] == "ok")
    assert np.abs(angle_wrap(est.q - q))[others].max() < 1e-8
    qs, st = _stream(arm, rec, initial=q[0])
    assert np.array_equal(st, est.status) and np.abs(qs - est.q).max() < 1e-12


# ------------------------------------------------------- batch vs streaming, API
def test_batch_equals_streaming_on_a_long_fast_recording(arm):
    t = np.arange(0.0, 15.0, 0.01)
    q, v, a = _multisine(arm, t, scale=0.45, speed=1.5)
    rec = recording_from_trajectory(arm, t, q, v, a)
    rec.acc_a[[100, 101, 700]] = np.nan
    est = estimate(arm, rec, initial=q[0], chunk_size=256)
    qs, st = _stream(arm, rec, initial=q[0])
    assert np.array_equal(st, est.status)
    assert np.nanmax(np.abs(qs - est.q)) < 1e-12
    whole = estimate(arm, rec, initial=q[0])  # other chunking, same numbers
    assert np.nanmax(np.abs(whole.q - est.q)) < 1e-12
    ok = est.status == "ok"
    assert np.abs(angle_wrap(est.q - q))[ok].max() < 1e-8


def test_estimate_dispatch_and_extra(arm):
    t = np.arange(0.0, 1.0, 0.01)
    q, v, a = _multisine(arm, t)
    rec = recording_from_trajectory(arm, t, q, v, a)
    est = estimate_any(arm, rec, method="analytic", initial=q[0])
    n = len(t)
    assert est.method == "analytic" and est.q.shape == (n, 7)
    assert est.extra["elbow_candidates"].shape == (n, 2, 3)
    assert est.extra["branch"].shape == (n,) and set(np.unique(est.extra["branch"])) <= {0, 1}
    e_true = np.array([arm.elbow_position(x) for x in q])
    chosen = est.extra["elbow_candidates"][np.arange(n), est.extra["branch"]]
    assert np.abs(chosen - e_true).max() < 1e-9
    assert np.abs(est.elbow_height - _true_height(arm, q)).max() < 1e-12
    # swivel angle: 0 at the lowest point, so cos(psi) follows from the height
    circ = swivel_circle(arm, est.extra["wrist"])
    hh = (circ.centre - arm.shoulder_position) @ arm.up - circ.half_height * np.cos(est.extra["swivel_angle"])
    assert np.abs(hh - est.elbow_height).max() < 1e-9
    assert est.timing["total"] > 0.0


def test_step_accepts_se3_and_quaternion_and_validates(arm):
    q = np.radians([30.0, 20.0, 10.0, 50.0, 10.0, 5.0, 0.0])
    m = measure(arm, q)
    pose = pin.SE3(m.hand_rotation[0], m.hand_position[0])
    a = AnalyticEstimator(arm, initial=q)
    q1, s1 = a.step(pose, m.acc_a[0], m.acc_b[0])
    a.reset()
    quat = quaternion_from_rotation(m.hand_rotation)[0]
    q2, s2 = a.step((m.hand_position[0], quat), list(m.acc_a[0]), tuple(m.acc_b[0]))
    assert s1 == s2 == "ok"
    assert np.abs(angle_wrap(q1 - q)).max() < 1e-9 and np.abs(angle_wrap(q2 - q)).max() < 1e-9
    assert a.elbow is not None and a.branch in (0, 1)
    with pytest.raises(InputError):
        a.step("not a pose", m.acc_a[0], m.acc_b[0])
    with pytest.raises(InputError):
        a.step(pose, [1.0, 2.0], m.acc_b[0])
    with pytest.raises(InputError):
        AnalyticEstimator(arm, initial=np.zeros(6))
    with pytest.raises(InputError):
        AnalyticEstimator(arm, swivel_tolerance=-1.0)
    qn, sn = a.step(pose, [np.nan, 0.0, 0.0], m.acc_b[0])
    assert sn == "missing" and np.all(np.isnan(qn))


# ------------------------------------------------------------- known elbow
@pytest.mark.parametrize("name", ["shipped", "y_up", "left", "unaligned", "combined", "elbow_offset"])
def test_angles_from_elbow_exact(arms, name):
    arm = arms[name]
    rng = np.random.default_rng(6)
    q = arm.random_configurations(2000, rng)
    e = np.array([arm.elbow_position(x) for x in q])
    w = np.array([arm.wrist_position(x) for x in q])
    rot = np.array([arm.hand_pose(x).rotation for x in q])
    qe, st = angles_from_elbow(arm, e, w, rot)
    ok = st == "ok"
    assert ok.mean() > 0.999
    assert np.abs(angle_wrap(qe - q))[ok].max() < 1e-8
    # a marker 3 cm beyond the elbow along the upper arm gives the same angles (only its swivel matters)
    s = arm.shoulder_position
    qm, _ = angles_from_elbow(arm, s + 1.1 * (e - s), w, rot)
    assert np.abs(angle_wrap(qm - qe))[ok].max() < 1e-8
    # missing marker: NaN, flagged
    e[5] = np.nan
    qn, sn = angles_from_elbow(arm, e, w, rot)
    assert sn[5] == "missing" and np.all(np.isnan(qn[5])) and sn[6] == st[6]


def test_joint_range_wider_than_a_turn_keeps_continuity(tmp_path):
    # shoulder rotation limited to ±3.5 rad (more than a full turn): the 2π representative
    # must follow the previous sample, not a fixed range
    xml = generate_urdf()
    old = 'lower="-1.570796" upper="1.22173"'
    assert xml.count(old) == 1
    path = tmp_path / "wide.urdf"
    path.write_text(xml.replace(old, 'lower="-3.5" upper="3.5"'))
    arm = ArmModel.from_urdf(path)
    t = np.arange(0.0, 1.0, 0.01)
    q = np.tile(np.radians([40.0, 30.0, 0.0, 70.0, 10.0, 5.0, 0.0]), (len(t), 1))
    q[:, 2] = np.linspace(-3.3, 3.3, len(t))  # through ±π
    rec = recording_from_trajectory(arm, t, q)
    est = estimate(arm, rec, initial=q[0])
    assert np.all(est.status == "ok")
    assert np.abs(est.q - q).max() < 1e-8  # no wrapping: the same numbers, beyond ±π
    qs, st = _stream(arm, rec, initial=q[0])
    assert np.abs(qs - est.q).max() < 1e-12
    ind = estimate(arm, rec, initial=q)  # each sample on its own: nearest its hint
    assert np.abs(ind.q - q).max() < 1e-8


def test_estimate_rejects_unknown_option(arm):
    rec = recording_from_trajectory(arm, [0.0], np.zeros((1, 7)))
    with pytest.raises(InputError, match="unknown option"):
        estimate(arm, rec, swivel_tol=1e-3)
    with pytest.raises(InputError, match="chunk_size"):
        estimate(arm, rec, chunk_size=0)
    with pytest.raises(InputError, match="initial"):
        estimate(arm, rec, initial=np.zeros((2, 7)))


def test_step_hint_equals_a_fresh_estimator_with_that_initial(arm):
    """``step(..., hint=h)`` solves the sample as a first sample with ``initial=h`` would be, and
    ``hint_elbow`` is the model's elbow point."""
    rng = np.random.default_rng(11)
    qs = arm.random_configurations(40, rng, margin=0.05)
    est = AnalyticEstimator(arm)
    for q in qs:
        m = measure(arm, q[None], np.zeros((1, 7)), np.zeros((1, 7)))
        m.acc_a, m.acc_b = m.acc_a[0], m.acc_b[0]
        pose = arm.hand_pose(q)
        hint = q + rng.normal(scale=0.1, size=7)
        got, st = est.step(pose, m.acc_a, m.acc_b, hint=hint)
        want, st2 = AnalyticEstimator(arm, initial=np.clip(hint, arm.lower, arm.upper)).step(pose, m.acc_a, m.acc_b)
        if np.all(hint >= arm.lower) and np.all(hint <= arm.upper):
            # the hinted step runs compiled (the same kernels, rounding only: see
            # test_compiled_hinted_step_equals_the_python_kernels)
            np.testing.assert_allclose(got, want, atol=1e-12, rtol=0)
            assert st == st2
        np.testing.assert_allclose(est.hint_elbow(hint), arm.elbow_position(hint), atol=1e-14)
    with pytest.raises(InputError):
        est.step(pose, m.acc_a, m.acc_b, hint=[0.0] * 6)


def _wide_pronation_urdf(tmp_path):
    """The shipped arm with a pronation range wider than a turn (±4 rad: the 2π representative
    is chosen by the hint, the kernels' "wide" path)."""
    xml = generate_urdf()
    start = xml.index('<joint name="forearm_pronation"')
    end = xml.index("</joint>", start)
    joint = xml[start:end]
    wide = re.sub(r'lower="[^"]*"', 'lower="-4.0"', re.sub(r'upper="[^"]*"', 'upper="4.0"', joint))
    assert wide != joint
    path = tmp_path / "wide_pronation.urdf"
    path.write_text(xml.replace(joint, wide))
    return path


def test_compiled_hinted_step_equals_the_python_kernels(arms, tmp_path):
    """The compiled hinted solve (armik_pin.solvers.closed_form.hinted) gives the Python kernels' result.

    Both run the same kernels (CasADi SX backend vs plain floats), so every
    sample must agree to rounding: angles, elbow, circle and swivel to 1e-12,
    the status and the chosen branch exactly. The samples cover every path:
    random configurations with hints off by 0.3 rad (either candidate,
    either bend, limit ties and violations), noisy accelerometers (heights
    outside the circle: ``height_clamped``), hands pushed out of reach
    (``reach_clamped``), straight, vertical arms (held swivel, which the
    kernel leaves to Python), on every URDF variant and an arm whose
    pronation range is wider than a turn.
    """
    from armik_pin.solvers.jit import have_compiler

    if not have_compiler():
        pytest.skip("no C compiler (cc/gcc) on the PATH: the hinted solve runs in Python only")
    rng = np.random.default_rng(23)
    wide = ArmModel.from_urdf(_wide_pronation_urdf(tmp_path))
    assert wide.upper[4] - wide.lower[4] > 2.0 * math.pi
    for name, arm in {**arms, "wide_pronation": wide}.items():
        fast = AnalyticEstimator(arm, jit=True)
        slow = AnalyticEstimator(arm, jit=False)
        qs = arm.random_configurations(1000, rng)
        qs[:20] = np.clip(0.0, arm.lower, arm.upper)  # hanging straight arm: vertical, unobservable
        m = measure(arm, qs, np.zeros_like(qs), np.zeros_like(qs))
        counts = {"compiled": 0, "python": 0}
        statuses = set()
        rows = {"fast": [], "slow": []}
        for k, q in enumerate(qs):
            pose = arm.hand_pose(q)
            if k % 10 == 1:  # hand 5 cm further out along the shoulder-wrist line: out of reach
                d = arm.wrist_position(q) - arm.shoulder_position
                pose = pin.SE3(pose.rotation, pose.translation + 0.05 * d / np.linalg.norm(d))
            a = m.acc_a[k] + rng.normal(scale=0.3, size=3)
            b = m.acc_b[k] + rng.normal(scale=0.3, size=3)
            hint = q + rng.normal(scale=0.3, size=7)
            for key, est in (("fast", fast), ("slow", slow)):
                got, st = est.step(pose, a, b, hint=hint)
                c = est.last.circ
                rows[key].append((st, est.branch, [*got, *est.elbow, est.swivel, *est.last.wrist,
                                  *(v for key in sorted(c) for v in np.atleast_1d(c[key]))]))  # fmt: skip
            counts["python" if fast._kernel.outputs[9] else "compiled"] += 1
            statuses.add(st)
        for (st, br, x), (st2, br2, y) in zip(rows["fast"], rows["slow"]):
            assert (st, br) == (st2, br2), name
        fx = np.array([r[2] for r in rows["fast"]], dtype=float)
        sx = np.array([r[2] for r in rows["slow"]], dtype=float)
        np.testing.assert_allclose(fx, sx, atol=1e-12, rtol=0, err_msg=name)
        assert fast._kernel is not False and fast._kernel.compiled
        assert counts["compiled"] > 900 and counts["python"] >= 20, (name, counts)
        assert {"ok", "height_clamped", "reach_clamped", "swivel_unobservable"} <= statuses, (name, statuses)


def test_hinted_step_without_a_compiler(monkeypatch):
    """No C compiler on the PATH: ``jit=None`` runs the Python kernels (same numbers),
    ``jit=True`` raises the project's SolverError with the compiler's message."""
    from armik_pin.exceptions import SolverError

    arm = ArmModel.default()  # a fresh arm: nothing compiled for it yet
    q = np.radians([30.0, 40.0, 10.0, 60.0, 10.0, 5.0, -5.0])
    m = measure(arm, q[None], np.zeros((1, 7)), np.zeros((1, 7)))
    hint = q + 0.05
    want, _ = AnalyticEstimator(arm, jit=False).step(arm.hand_pose(q), m.acc_a[0], m.acc_b[0], hint=hint)
    monkeypatch.setenv("PATH", "")
    est = AnalyticEstimator(arm)
    got, st = est.step(arm.hand_pose(q), m.acc_a[0], m.acc_b[0], hint=hint)
    assert est._kernel is False and st == "ok"
    np.testing.assert_array_equal(got, want)
    np.testing.assert_allclose(got, q, atol=1e-9)
    with pytest.raises(SolverError, match="hinted closed form") as info:
        AnalyticEstimator(arm, jit=True).step(arm.hand_pose(q), m.acc_a[0], m.acc_b[0], hint=hint)
    assert info.value.backend_message
