"""The simulator: physics of the accelerometer model, motions, noise models, CLI.

Every expected value is derived independently: from Pinocchio frame
placements/velocities and gravity (rest, centripetal formula), from finite
differences of Pinocchio forward kinematics (full 3-axis reading, joint
derivatives), from closed-form rotations (misalignment), or from sampling
statistics with tolerances set by the sample size.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from urdf_variants import all_variants, left, y_up

from armik_pin import ArmModel
from armik_pin.cli import main
from armik_pin.exceptions import InputError
from armik_pin.io import read_recording
from armik_pin.sim.motions import CircleSegment, minimum_jerk, via_point_motion
from armik_pin.sim.tasks import LIMIT_MARGIN, TASKS, task_motion, task_trajectory
from armik_pin.model.noise import (
    ADXL202,
    ADXL202_WHITE,
    NOISELESS_ACC,
    NOISELESS_POSE,
    OPTICAL_TRACKER,
    STANDARD_GRAVITY,
    AccelerometerNoise,
    PoseNoise,
)
from armik_pin.io.recording import quaternion_from_rotation
from armik_pin.sim.simulate import (
    add_noise,
    apply_accelerometer_noise,
    measure,
    off_axis_placements,
    recording_from_trajectory,
    simulate_motion,
    simulate_session,
)

EPS = np.finfo(float).eps


@pytest.fixture(scope="module")
def arm() -> ArmModel:
    return ArmModel.default()


@pytest.fixture(scope="module")
def y_up_arm(tmp_path_factory) -> ArmModel:
    v = y_up(tmp_path_factory.mktemp("yup"))
    return ArmModel.from_urdf(v.path, **v.kwargs)


def _sensor_rotations(arm: ArmModel, q: np.ndarray) -> list[list[np.ndarray]]:
    """Base←sensor rotations from a separate Pinocchio data (per sample, per sensor)."""
    data = arm.model.createData()
    out = []
    for qk in q:
        pin.framesForwardKinematics(arm.model, data, qk)
        out.append([data.oMf[s.frame_id].rotation.copy() for s in arm.accelerometers])
    return out


def _breakpoints(motion) -> np.ndarray:
    """Times where a derivative of order >= 3 of the motion may jump."""
    pts = []
    for s in motion.segments:
        pts += [s.t0, s.t1]
        if isinstance(s, CircleSegment):
            pts += [s.t0 + s.ramp, s.t1 - s.ramp]
    return np.array(pts)


def _interior_times(motion, n: int, rng: np.random.Generator, clearance: float) -> np.ndarray:
    """``n`` random times inside the motion, at least ``clearance`` from every breakpoint."""
    bp = _breakpoints(motion)
    out = []
    while len(out) < n:
        t = rng.uniform(motion.start_time, motion.end_time)
        if np.min(np.abs(bp - t)) > clearance:
            out.append(t)
    return np.array(out)


# ------------------------------------------------------------------- physics
@pytest.mark.parametrize("which", ["default", "y_up"])
def test_at_rest_reads_minus_gravity(arm, y_up_arm, which):
    model = arm if which == "default" else y_up_arm
    rng = np.random.default_rng(1)
    q = model.random_configurations(20, rng)
    m = measure(model, q)
    rots = _sensor_rotations(model, q)
    for k in range(len(q)):
        for i, f in enumerate((m.acc_a[k], m.acc_b[k])):
            expected = -rots[k][i].T @ model.gravity
            np.testing.assert_allclose(f, expected, atol=1e-12, rtol=0)
    # The arm hanging at q = 0: each sensor's arm axis (elbow -> shoulder) points
    # straight up, so the reading along it is +|g| (9.81 m/s²), whichever way up is.
    m0 = measure(model, np.zeros(7))
    for f, s in zip((m0.acc_a[0], m0.acc_b[0]), model.accelerometers):
        assert abs(f @ s.axis - np.linalg.norm(model.gravity)) < 1e-12


def test_holds_of_a_session_read_minus_gravity(arm):
    # During the first hold of every task (v = a = 0) a noiseless session reads -Rᵀ g.
    for task in TASKS:
        rec = simulate_session(arm, task, accel_noise=NOISELESS_ACC, pose_noise=NOISELESS_POSE, seed=3)
        motion = task_motion(arm, task, seed=3)
        hold_end = motion.segments[0].t1
        assert np.array_equal(motion.segments[0].start, motion.segments[0].end)
        idx = np.flatnonzero(rec.t < hold_end)[:5]
        q = rec.reference_array(arm.joint_names)[idx]
        rots = _sensor_rotations(arm, q)
        for j, k in enumerate(idx):
            np.testing.assert_allclose(rec.acc_a[k], -rots[j][0].T @ arm.gravity, atol=1e-12, rtol=0)
            np.testing.assert_allclose(rec.acc_b[k], -rots[j][1].T @ arm.gravity, atol=1e-12, rtol=0)


@pytest.mark.parametrize("which", ["default", "y_up"])
def test_reading_along_arm_is_gravity_plus_centripetal(arm, y_up_arm, which):
    """Paper eq. (3) in exact form: f·u = |g| (up·u) + r |ω⊥|² for an on-axis sensor."""
    model = arm if which == "default" else y_up_arm
    data = model.model.createData()
    g = np.linalg.norm(model.gravity)
    worst = 0.0
    largest_centripetal = 0.0
    for task, seed in (("random_reaches", 4), ("circle_drawing", 5), ("hand_to_mouth", 6)):
        # Short durations make the motions fast (several rad/s).
        tr = task_trajectory(model, task, duration=2.5, rate=50.0, seed=seed)
        m = measure(model, tr.q, tr.v, tr.a)
        for k in range(len(tr)):
            pin.forwardKinematics(model.model, data, tr.q[k], tr.v[k], tr.a[k])
            pin.updateFramePlacements(model.model, data)
            for s, f in zip(model.accelerometers, (m.acc_a[k], m.acc_b[k])):
                assert np.linalg.norm(s.offset) < 1e-12  # the shipped sensors are on the axis
                rot = data.oMf[s.frame_id].rotation
                u = rot @ s.axis
                w = pin.getFrameVelocity(model.model, data, s.frame_id, pin.LOCAL_WORLD_ALIGNED).angular
                w_perp = w - (w @ u) * u
                centripetal = s.distance * float(w_perp @ w_perp)
                expected = g * float(model.up @ u) + centripetal
                worst = max(worst, abs(float(f @ s.axis) - expected))
                largest_centripetal = max(largest_centripetal, centripetal)
    assert worst < 1e-9
    # The motions are fast enough for the centripetal term to matter.
    assert largest_centripetal > 1.0


def test_full_reading_equals_finite_difference_acceleration(arm):
    """f = Rᵀ (p̈ − g), p̈ by a central second difference of Pinocchio FK of q(t ± h)."""
    data = arm.model.createData()

    def positions(motion, times):
        q, _, _ = motion.evaluate(times)
        out = np.empty((len(times), 2, 3))
        rots = np.empty((len(times), 2, 3, 3))
        for k, qk in enumerate(q):
            pin.framesForwardKinematics(arm.model, data, qk)
            for i, s in enumerate(arm.accelerometers):
                out[k, i] = data.oMf[s.frame_id].translation
                rots[k, i] = data.oMf[s.frame_id].rotation
        return out, rots

    rng = np.random.default_rng(7)
    h, big_h = 1e-4, 1e-2
    for task in ("random_reaches", "circle_drawing"):
        motion = task_motion(arm, task, duration=3.0, seed=8)
        # Stay 3H away from the joins, where the jerk of a minimum-jerk
        # segment (and so p''') jumps and the Taylor bound below fails.
        t = _interior_times(motion, 25, rng, 3 * big_h)
        p0, r0 = positions(motion, t)
        pp, _ = positions(motion, t + h)
        pm, _ = positions(motion, t - h)
        acc_fd = (pp - 2.0 * p0 + pm) / h**2
        # Truncation error of the second difference: h²/12 max|p''''|; the
        # fourth derivative is estimated by a fourth difference with step H.
        p4 = sum(c * positions(motion, t + j * big_h)[0] for c, j in ((1, -2), (-4, -1), (6, 0), (-4, 1), (1, 2)))
        p4 /= big_h**4
        q, v, a = motion.evaluate(t)
        m = measure(arm, q, v, a)
        for k in range(len(t)):
            for i, f in enumerate((m.acc_a[k], m.acc_b[k])):
                expected = r0[k, i].T @ (acc_fd[k, i] - arm.gravity)
                # 2 x (truncation + rounding 4 eps |p| / h²) for a safety margin.
                tol = 2.0 * (h**2 / 12.0 * np.max(np.abs(p4[k, i])) + 4.0 * EPS * np.max(np.abs(p0[k, i])) / h**2)
                assert np.max(np.abs(f - expected)) < tol, (task, t[k], i, f - expected, tol)
                # The bound itself is tight: 1e-5 m/s² is 1 µg, far below any sensor error.
                assert tol < 1e-5


def test_sensor_offsets_match_a_displaced_frame(arm):
    """measure(..., sensor_offsets) equals a model whose sensor frames sit at the displaced points."""
    placements = off_axis_placements(arm, offset=0.02, direction=(0.3, 0.0, 1.0))
    off = ArmModel.default(accelerometers=placements)
    # Offsets of the new frames in the old sensor frames (orientation kept).
    data = arm.model.createData()
    q0 = np.zeros(7)
    pin.framesForwardKinematics(arm.model, data, q0)
    data_off = off.model.createData()
    pin.framesForwardKinematics(off.model, data_off, q0)
    offsets = np.array(
        [
            data.oMf[s.frame_id].actInv(data_off.oMf[so.frame_id].translation)
            for s, so in zip(arm.accelerometers, off.accelerometers)
        ]
    )
    tr = task_trajectory(arm, "random_reaches", duration=2.0, rate=40.0, seed=2)
    m = measure(arm, tr.q, tr.v, tr.a, sensor_offsets=offsets)
    m_off = measure(off, tr.q, tr.v, tr.a)
    np.testing.assert_allclose(m.acc_a, m_off.acc_a, atol=1e-12, rtol=0)
    np.testing.assert_allclose(m.acc_b, m_off.acc_b, atol=1e-12, rtol=0)
    # ... and the displacement changes the readings (the test can fail).
    m_on = measure(arm, tr.q, tr.v, tr.a)
    assert np.max(np.abs(m_on.acc_a - m_off.acc_a)) > 1e-3


@pytest.mark.parametrize("which", ["default", "left"])
def test_off_axis_placements_geometry(arm, tmp_path, which):
    if which == "default":
        base = arm
        build = lambda pl: ArmModel.default(accelerometers=pl)  # noqa: E731
    else:
        v = left(tmp_path)
        base = ArmModel.from_urdf(v.path, **v.kwargs)
        build = lambda pl: ArmModel.from_urdf(v.path, **{**v.kwargs, "accelerometers": pl})  # noqa: E731
    off = build(off_axis_placements(base, offset=0.01))
    for s, so in zip(base.accelerometers, off.accelerometers):
        assert so.name == s.name + "_off"
        assert abs(so.distance - s.distance) < 1e-12
        assert abs(np.linalg.norm(so.offset - s.offset) - 0.01) < 1e-12
        assert abs(float(so.offset @ so.axis)) < 1e-12
        np.testing.assert_allclose(so.axis, s.axis, atol=1e-12)
    with pytest.raises(InputError, match="along the upper-arm axis"):
        off_axis_placements(base, direction=base.accelerometers[0].axis)


# ------------------------------------------------------------------- motions
def test_minimum_jerk_boundary_conditions_and_derivatives():
    rng = np.random.default_rng(11)
    q0, q1 = rng.uniform(-1, 1, 4), rng.uniform(-1, 1, 4)
    t0, dur = 0.3, 0.8
    for t, q_exp in ((t0, q0), (t0 + dur, q1), (t0 - 0.2, q0), (t0 + dur + 0.5, q1)):
        q, v, a = minimum_jerk(q0, q1, t, t0, dur)
        np.testing.assert_allclose(q, q_exp, atol=1e-15)
        assert np.all(v == 0.0) and np.all(a == 0.0)
    # Mid-time: half way, peak speed 1.875 Δ / T, zero acceleration.
    q, v, a = minimum_jerk(q0, q1, t0 + dur / 2, t0, dur)
    np.testing.assert_allclose(q, (q0 + q1) / 2, atol=1e-15)
    np.testing.assert_allclose(v, 1.875 * (q1 - q0) / dur, atol=1e-14)
    np.testing.assert_allclose(a, 0.0, atol=1e-13)
    # v, a are the derivatives: central differences, error h²/6 max|q'''|
    # (|q'''| <= 60 |Δ| / T³) and h²/6 max|q''''| (<= 360 |Δ| / T⁴).
    h = 1e-5
    t = np.linspace(t0 + 0.01, t0 + dur - 0.01, 50)
    qp, vp, _ = minimum_jerk(q0, q1, t + h, t0, dur)
    qm, vm, _ = minimum_jerk(q0, q1, t - h, t0, dur)
    _, v, a = minimum_jerk(q0, q1, t, t0, dur)
    delta = np.abs(q1 - q0)
    round_q = 4 * EPS * 2.0 / h
    assert np.all(np.abs((qp - qm) / (2 * h) - v) < h**2 / 6 * 60 * delta / dur**3 + round_q)
    round_v = 4 * EPS * np.abs(v).max() / h
    assert np.all(np.abs((vp - vm) / (2 * h) - a) < h**2 / 6 * 360 * delta / dur**4 + round_v)
    with pytest.raises(InputError):
        minimum_jerk(q0, q1, t, t0, 0.0)


def test_via_points_pass_through_and_stop():
    w = np.array([[0.0, 0.1], [0.5, -0.2], [0.5, -0.2], [-0.3, 0.4]])
    d = np.array([1.0, 0.4, 1.5])
    motion = via_point_motion(w, d, t0=2.0)
    times = 2.0 + np.concatenate([[0.0], np.cumsum(d)])
    q, v, a = motion.evaluate(times)
    np.testing.assert_allclose(q, w, atol=1e-15)
    assert np.all(v == 0.0) and np.all(a == 0.0)
    lo, hi = motion.bounds()
    tt = np.linspace(1.5, 7.5, 2001)
    qq, _, _ = motion.evaluate(tt)
    assert np.all(qq >= lo - 1e-15) and np.all(qq <= hi + 1e-15)
    np.testing.assert_allclose(lo, w.min(0))
    np.testing.assert_allclose(hi, w.max(0))


@pytest.mark.parametrize("task", TASKS)
def test_task_derivatives_are_exact(arm, task):
    # Central differences of the analytic q (v) and v (a) at interior times.
    # Truncation h²/6 max|third derivative of the differenced signal| (q''' for
    # v, q'''' for a), estimated by central differences of a with step H;
    # plus rounding 4 eps max|signal| / h; all times a safety factor 2. The
    # truncation grows as h² / T⁴ for a move of duration T, so h shrinks as T²
    # for moves shorter than 0.5 s (the fast tasks).
    motion = task_motion(arm, task, seed=1)
    rng = np.random.default_rng(12)
    shortest = min(s.duration for s in motion.segments if not np.array_equal(s.start, s.end))
    h, big_h = 1e-5 * min(1.0, (shortest / 0.5) ** 2), 1e-3
    t = _interior_times(motion, 40, rng, 3 * big_h)
    q, v, a = motion.evaluate(t)
    qp, vp, ap = motion.evaluate(t + h)
    qm, vm, am = motion.evaluate(t - h)
    _, _, aP = motion.evaluate(t + big_h)
    _, _, aM = motion.evaluate(t - big_h)
    jerk = np.abs((aP - aM) / (2 * big_h))  # q'''
    snap = np.abs((aP - 2 * a + aM) / big_h**2)  # q''''
    tol_v = 2 * (h**2 / 6 * jerk.max() + 4 * EPS * np.abs(q).max() / h) + 1e-12
    tol_a = 2 * (h**2 / 6 * snap.max() + 4 * EPS * np.abs(v).max() / h) + 1e-12
    assert np.max(np.abs((qp - qm) / (2 * h) - v)) < tol_v
    assert np.max(np.abs((vp - vm) / (2 * h) - a)) < tol_a
    assert tol_v < 1e-7 and tol_a < 1e-6
    # C² at every join: position, velocity and acceleration are continuous
    # (probed 1e-11 s either side: the throw's jerk, ~2e4 rad/s³, moves the
    # acceleration by < 1e-6 rad/s² over that span).
    for s in motion.segments[1:]:
        left_ = motion.evaluate([s.t0 - 1e-11])
        right = motion.evaluate([s.t0 + 1e-11])
        for x, y in zip(left_, right):
            np.testing.assert_allclose(x, y, atol=1e-6)


@pytest.mark.parametrize("task", TASKS)
def test_tasks_within_limits_and_deterministic(arm, task):
    for seed in range(4):
        tr = task_trajectory(arm, task, seed=seed)
        assert np.all(tr.q >= arm.lower + LIMIT_MARGIN - 1e-12)
        assert np.all(tr.q <= arm.upper - LIMIT_MARGIN + 1e-12)
        lo, hi = task_motion(arm, task, seed=seed).bounds()
        assert np.all(lo >= arm.lower + LIMIT_MARGIN - 1e-12) and np.all(hi <= arm.upper - LIMIT_MARGIN + 1e-12)
        # Away from the shoulder-Euler singularity (|abduction| = 90°) and from
        # a straight elbow (reach singularity).
        assert np.max(np.abs(tr.q[:, 1])) < math.radians(75)
        assert np.min(tr.q[:, 3]) > math.radians(7)
        # Starts and ends at rest.
        for k in (0, -1):
            assert np.all(tr.v[k] == 0.0) and np.all(tr.a[k] == 0.0)
    a1 = task_trajectory(arm, task, seed=5)
    a2 = task_trajectory(arm, task, seed=5)
    b = task_trajectory(arm, task, seed=6)
    for x, y in ((a1.q, a2.q), (a1.v, a2.v), (a1.a, a2.a)):
        assert np.array_equal(x, y)
    assert not np.array_equal(a1.q[: len(b)], b.q[: len(a1)])


@pytest.mark.parametrize("task", TASKS)
def test_task_duration_and_swivel_observable(arm, task):
    for duration in (3.0, 7.5):
        tr = task_trajectory(arm, task, duration=duration, rate=20.0, seed=2)
        assert abs(tr.t[-1] - duration) < 1e-12 and np.allclose(np.diff(tr.t), 1 / 20.0)
        assert abs(task_motion(arm, task, duration=duration, seed=2).duration - duration) < 1e-9
    # The shoulder-wrist line stays away from vertical (the swivel is observable).
    tr = task_trajectory(arm, task, rate=10.0, seed=0)
    tilt = []
    for q in tr.q:
        sw = arm.wrist_position(q) - arm.shoulder_position
        tilt.append(math.degrees(math.acos(abs(float(sw @ arm.up)) / np.linalg.norm(sw))))
    assert min(tilt) > 15.0


def test_circle_drawing_draws_a_loop(arm):
    motion = task_motion(arm, "circle_drawing", seed=0)
    loop = next(s for s in motion.segments if isinstance(s, CircleSegment))
    # Constant phase rate between the ramps: a whole number of loops.
    t = np.linspace(loop.t0 + loop.ramp, loop.t1 - loop.ramp, 400)
    q, _, _ = motion.evaluate(t)
    hand = measure(arm, q).hand_position
    centre = hand.mean(axis=0)
    radius = np.linalg.norm(hand - centre, axis=1)
    assert 0.08 < radius.min() and radius.max() < 0.17
    np.testing.assert_allclose(loop.end, loop.start, atol=1e-12)


def test_task_errors(arm):
    with pytest.raises(InputError, match="unknown task"):
        task_trajectory(arm, "juggling")
    with pytest.raises(InputError, match="duration"):
        task_trajectory(arm, "reach_forward", duration=-1.0)
    with pytest.raises(InputError, match="rate"):
        task_trajectory(arm, "reach_forward", rate=0.0)


# ---------------------------------------------------------------------- noise
def test_white_noise_statistics():
    noise = ADXL202_WHITE
    sigma = noise.density * math.sqrt(noise.bandwidth)
    # The datasheet numbers: 200 µg/√Hz, 1.6 x 50 Hz -> about 1.8 mg rms.
    assert abs(sigma / STANDARD_GRAVITY - 200e-6 * math.sqrt(80.0)) < 1e-15
    rng = np.random.default_rng(21)
    n = 100_000
    f = np.zeros((n, 3))
    y = noise.apply(f, noise.draw(rng), rng)
    # Sample std of N Gaussian samples has relative std 1/sqrt(2N); 5 sigma bounds.
    for axis in range(3):
        assert abs(np.std(y[:, axis]) / sigma - 1.0) < 5.0 / math.sqrt(2 * n)
        assert abs(np.mean(y[:, axis])) < 5.0 * sigma / math.sqrt(n)
    # Independent between axes and samples.
    assert abs(np.corrcoef(y[:, 0], y[:, 1])[0, 1]) < 5.0 / math.sqrt(n)
    assert abs(np.corrcoef(y[1:, 2], y[:-1, 2])[0, 1]) < 5.0 / math.sqrt(n)


def test_per_run_errors_statistics():
    noise = AccelerometerNoise(bias=(0.1, 0.0, -0.2), bias_std=0.05, scale_error_std=0.01, misalignment_std=0.02)
    rng = np.random.default_rng(22)
    n = 4000
    draws = [noise.draw(rng) for _ in range(n)]
    bias = np.array([d.bias for d in draws])
    scale = np.array([d.scale for d in draws])
    rotvec = np.array([pin.log3(d.rotation) for d in draws])
    tol = 5.0 / math.sqrt(2 * n)
    np.testing.assert_allclose(bias.mean(0), (0.1, 0.0, -0.2), atol=5 * 0.05 / math.sqrt(n))
    assert np.all(np.abs(bias.std(0) / 0.05 - 1) < tol)
    assert np.all(np.abs(scale.std(0) / 0.01 - 1) < tol)
    assert np.all(np.abs(rotvec.std(0) / 0.02 - 1) < tol)
    for d in draws[:10]:
        np.testing.assert_allclose(d.rotation @ d.rotation.T, np.eye(3), atol=1e-14)


def test_misalignment_scale_bias_and_saturation_applied():
    th = 0.03
    scale = np.array([0.02, -0.01, 0.005])
    bias = np.array([0.1, -0.2, 0.05])
    noise = AccelerometerNoise(misalignment=(0.0, 0.0, th), scale_error=scale, bias=bias, saturation=12.0)
    rng = np.random.default_rng(23)
    f = rng.uniform(-10, 10, (50, 3))
    f[0] = (40.0, -40.0, 3.0)  # beyond the range
    y = noise.apply(f, noise.draw(rng), rng)
    # True sensing axes are the modelled ones rotated by th about z.
    ex = np.array([math.cos(th), math.sin(th), 0.0])
    ey = np.array([-math.sin(th), math.cos(th), 0.0])
    ez = np.array([0.0, 0.0, 1.0])
    expected = np.column_stack([f @ ex, f @ ey, f @ ez]) * (1 + scale) + bias
    expected = np.clip(expected, -12.0, 12.0)
    np.testing.assert_allclose(y, expected, atol=1e-13, rtol=0)
    assert y[0, 0] == 12.0 and y[0, 1] == -12.0
    assert np.all(np.abs(y) <= 12.0)
    # The saturation is the ADXL202E's ±2 g range.
    z = ADXL202.apply(np.array([[30.0, -30.0, 1.0]]), NOISELESS_ACC.draw(rng), rng)
    assert z[0, 0] == 2 * STANDARD_GRAVITY and z[0, 1] == -2 * STANDARD_GRAVITY


def test_pose_noise_on_so3():
    rng = np.random.default_rng(24)
    n = 20_000
    p = rng.uniform(-1, 1, (n, 3))
    r = np.array([pin.exp3(w) for w in rng.uniform(-2, 2, (n, 3))])
    pn, rn = OPTICAL_TRACKER.apply(p, r, rng)
    q = quaternion_from_rotation(rn)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-14)
    np.testing.assert_allclose(np.einsum("nij,nkj->nik", rn, rn), np.broadcast_to(np.eye(3), (n, 3, 3)), atol=1e-13)
    # Right-multiplied rotation noise: log(Rᵀ R_noisy) has the stated std per axis.
    dr = np.array([pin.log3(a.T @ b) for a, b in zip(r, rn)])
    tol = 5.0 / math.sqrt(2 * n)
    assert np.all(np.abs(dr.std(0) / OPTICAL_TRACKER.orientation_std - 1) < tol)
    assert np.all(np.abs((pn - p).std(0) / OPTICAL_TRACKER.position_std - 1) < tol)


def test_noise_validation():
    with pytest.raises(InputError, match="density"):
        AccelerometerNoise(density=-1.0)
    with pytest.raises(InputError, match="bias"):
        AccelerometerNoise(bias=(1.0, 2.0))
    with pytest.raises(InputError, match="rate"):
        PoseNoise(rate=0.0)
    with pytest.raises(InputError, match="saturation"):
        AccelerometerNoise(saturation=0.0)


# ------------------------------------------------------------------ sessions
def test_noiseless_session_equals_exact_recording(arm):
    rec = simulate_session(arm, "hand_to_mouth", duration=2.0, accel_noise=NOISELESS_ACC, pose_noise=NOISELESS_POSE)
    tr = task_trajectory(arm, "hand_to_mouth", duration=2.0, seed=0)
    exact = recording_from_trajectory(arm, tr.t, tr.q, tr.v, tr.a)
    for name in ("t", "hand_position", "hand_quaternion", "acc_a", "acc_b"):
        np.testing.assert_array_equal(getattr(rec, name), getattr(exact, name))
    np.testing.assert_array_equal(rec.reference_array(arm.joint_names), tr.q)


def test_session_deterministic_and_noise_levels(arm):
    a = simulate_session(arm, "circle_drawing", duration=3.0, seed=9)
    b = simulate_session(arm, "circle_drawing", duration=3.0, seed=9)
    c = simulate_session(arm, "circle_drawing", duration=3.0, seed=10)
    for name in ("hand_position", "hand_quaternion", "acc_a", "acc_b"):
        assert np.array_equal(getattr(a, name), getattr(b, name))
        assert not np.array_equal(getattr(a, name), getattr(c, name))
    exact = simulate_session(
        arm, "circle_drawing", duration=3.0, seed=9, accel_noise=NOISELESS_ACC, pose_noise=NOISELESS_POSE
    )
    # The same motion under the seed; errors of the order of the presets.
    np.testing.assert_array_equal(a.reference_array(arm.joint_names), exact.reference_array(arm.joint_names))
    err = np.abs(a.hand_position - exact.hand_position)
    assert 0 < err.max() < 6 * 0.03e-3
    np.testing.assert_allclose(np.linalg.norm(a.hand_quaternion, axis=1), 1.0, atol=1e-14)
    acc_err = np.abs(a.acc_a - exact.acc_a)
    assert 1e-3 < acc_err.max() < 1.0


def test_placement_error_equals_displaced_model(arm):
    p = np.array([0.004, -0.003, 0.006])
    noise = AccelerometerNoise(placement_error=p)
    motion = task_motion(arm, "random_reaches", duration=2.0, seed=3)
    t = np.arange(0, 2.0, 0.02)
    rec = simulate_motion(arm, motion, t, accel_noise=noise, pose_noise=NOISELESS_POSE)
    # The true sensors: the model's frames displaced by p in their own axes.
    placements = []
    for s in arm.accelerometers:
        frame = arm.model.frames[s.frame_id]
        placements.append({"name": s.name + "_true", "parent": frame.name, "xyz": tuple(p), "rpy": (0.0, 0.0, 0.0)})
    true_arm = ArmModel.default(accelerometers=placements)
    q, v, a = motion.evaluate(t)
    m = measure(true_arm, q, v, a)
    np.testing.assert_allclose(rec.acc_a, m.acc_a, atol=1e-12, rtol=0)
    np.testing.assert_allclose(rec.acc_b, m.acc_b, atol=1e-12, rtol=0)


@pytest.mark.parametrize("sensor_rate", [25.0, 30.0, 400.0])
def test_sensor_rate_sample_and_hold(arm, sensor_rate):
    motion = task_motion(arm, "reach_forward", duration=2.0, seed=4)
    t = np.arange(201) / 100.0
    noise = AccelerometerNoise(rate=sensor_rate)
    pose = PoseNoise(rate=sensor_rate)
    rec = simulate_motion(arm, motion, t, accel_noise=noise, pose_noise=pose)
    # Recording sample i carries the sensor sample k = floor(t_i * rate),
    # taken at k / rate and evaluated exactly there.
    k = np.floor(t * sensor_rate + 1e-9)
    q, v, a = motion.evaluate(k / sensor_rate)
    m = measure(arm, q, v, a)
    np.testing.assert_allclose(rec.acc_a, m.acc_a, atol=1e-12, rtol=0)
    np.testing.assert_allclose(rec.hand_position, m.hand_position, atol=1e-15, rtol=0)
    np.testing.assert_array_equal(rec.reference_array(arm.joint_names), motion.evaluate(t)[0])
    if sensor_rate < 100.0:
        assert len(np.unique(rec.acc_a[:, 0])) < len(t)


def test_add_noise_and_apply_accelerometer_noise(arm):
    tr = task_trajectory(arm, "lateral_raise", duration=2.0, seed=0)
    exact = recording_from_trajectory(arm, tr.t, tr.q, tr.v, tr.a)
    same = add_noise(exact, NOISELESS_ACC, NOISELESS_POSE)
    np.testing.assert_allclose(same.hand_quaternion, exact.hand_quaternion, atol=1e-15)
    np.testing.assert_array_equal(same.acc_a, exact.acc_a)
    noisy = add_noise(exact, ADXL202_WHITE, OPTICAL_TRACKER, seed=1)
    assert np.array_equal(noisy.reference_array(arm.joint_names), tr.q)
    resid = noisy.acc_b - exact.acc_b
    # 603 x 3 samples of σ: sample std within 5/sqrt(2N).
    assert abs(np.std(resid) / ADXL202_WHITE.white_std - 1) < 5 / math.sqrt(2 * resid.size)
    # The per-sensor function used by the motion-capture synthesis: a held
    # sensor at a quarter of the rate repeats each value 4 times.
    rng = np.random.default_rng(5)
    y = apply_accelerometer_noise(exact.acc_a, AccelerometerNoise(rate=25.0), 100.0, rng)
    np.testing.assert_array_equal(y, exact.acc_a[(np.arange(len(exact)) // 4) * 4])
    with pytest.raises(InputError, match="rate"):
        apply_accelerometer_noise(exact.acc_a, ADXL202, 0.0, rng)


def test_session_on_y_up_arm(y_up_arm):
    rec = simulate_session(y_up_arm, "reach_forward", duration=2.0, accel_noise=NOISELESS_ACC, pose_noise=NOISELESS_POSE)
    q = rec.reference_array(y_up_arm.joint_names)
    assert np.all(y_up_arm.within_limits(q))
    # First sample at rest: -Rᵀ g in the y-up world.
    rots = _sensor_rotations(y_up_arm, q[:1])
    np.testing.assert_allclose(rec.acc_a[0], -rots[0][0].T @ y_up_arm.gravity, atol=1e-12)


def test_sessions_on_every_variant(tmp_path):
    """Tasks stay within the limits of every S-R-S variant URDF, sensors read -Rᵀ g at
    the first (rest) sample, and off-axis placements can be built on each."""
    for v in all_variants(tmp_path):
        model = ArmModel.from_urdf(v.path, **v.kwargs)
        for task in TASKS:
            rec = simulate_session(model, task, duration=1.0, rate=20.0, accel_noise=NOISELESS_ACC,
                                   pose_noise=NOISELESS_POSE, seed=1)
            q = rec.reference_array(model.joint_names)
            assert np.all(model.within_limits(q)), (v.name, task)
            rots = _sensor_rotations(model, q[:1])
            np.testing.assert_allclose(rec.acc_b[0], -rots[0][1].T @ model.gravity, atol=1e-12)
        off = ArmModel.from_urdf(v.path, **{**v.kwargs, "accelerometers": off_axis_placements(model)})
        for s, so in zip(model.accelerometers, off.accelerometers):
            assert abs(so.distance - s.distance) < 1e-9, v.name
            assert abs(np.linalg.norm(so.offset - s.offset) - 0.01) < 1e-9, v.name


# ------------------------------------------------------------------------ CLI
@pytest.mark.parametrize("ext", ["csv", "npz"])
def test_cli_simulate_writes_a_readable_recording(arm, tmp_path, ext, capsys):
    out = tmp_path / f"session.{ext}"
    rc = main(
        ["simulate", "--task", "hand_to_mouth", "--duration", "1.5", "--rate", "50", "--noise", "adxl202",
         "--pose-noise", "optical", "--seed", "3", "-o", str(out)]
    )
    assert rc == 0 and out.is_file()
    assert "wrote" in capsys.readouterr().out
    rec = read_recording(out)
    expected = simulate_session(
        arm, "hand_to_mouth", duration=1.5, rate=50.0, accel_noise=ADXL202, pose_noise=OPTICAL_TRACKER, seed=3
    )
    for name in ("t", "hand_position", "hand_quaternion", "acc_a", "acc_b"):
        np.testing.assert_array_equal(getattr(rec, name), getattr(expected, name))
    np.testing.assert_array_equal(rec.reference_array(arm.joint_names), expected.reference_array(arm.joint_names))


def test_cli_simulate_errors(tmp_path, capsys):
    assert main(["simulate", "--duration", "-2", "-o", str(tmp_path / "x.csv")]) == 2
    assert "duration" in capsys.readouterr().err
    assert main(["simulate", "--seed", "-1", "-o", str(tmp_path / "x.csv")]) == 2
    assert "seed" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["simulate", "--task", "juggling", "-o", str(tmp_path / "x.csv")])
