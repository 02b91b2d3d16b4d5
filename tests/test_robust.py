"""The default method ``robust``: its kernels against Pinocchio, exactness, and the discrete solution kept.

Expected values come from the model (Pinocchio forward kinematics and frame
placements), from physics (a static arm reads ``-Rᵀ g``) or from a second,
independent computation (explicit rotation matrices by ``pinocchio.exp3``,
dense evaluation instead of Newton steps).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from shared_data import shared_data

import armik_pin as ap
from armik_pin.exceptions import InputError
from armik_pin.io.recording import quaternion_from_rotation
from armik_pin.model.arm import angle_wrap
from armik_pin.model.noise import NOISELESS_ACC, NOISELESS_POSE
from armik_pin.solvers.robust import options as robust
from armik_pin.solvers.closed_form.analytic import angles_from_elbow, angles_from_swivel, wrist_from_hand
from armik_pin.solvers.backends import SCALAR, VECTOR
from armik_pin.solvers.closed_form.swivel import circle_kernel, geometry
from armik_pin.solvers.robust.grid import (
    grid_basis,
    local_minimum,
    poe_poses,
    quadratic_form,
    rotate_about,
    sensor_terms,
    shoulder_rotation,
)
from urdf_variants import off_axis_placements, unaligned, y_up

# Rounding of a few dozen double-precision operations on values of order 1.
EXACT = 1e-9


@pytest.fixture(scope="module")
def arm():
    return ap.ArmModel.default()


@pytest.fixture(scope="module")
def arms(tmp_path_factory):
    """The shipped arm with sensors 1 cm off the axis, and two outside variants (y up; unaligned joint frames)."""
    tmp = tmp_path_factory.mktemp("robust_arms")
    out = [ap.ArmModel.default(accelerometers=off_axis_placements())]
    for v in (y_up(tmp), unaligned(tmp)):
        out.append(ap.ArmModel.from_urdf(v.path, **{**v.kwargs, "accelerometers": off_axis_placements(v)}))
    return out


def _static_recording(arm, q: np.ndarray, n: int = 120, rate: float = 100.0) -> ap.Recording:
    """A recording of the arm held still at ``q``: hand pose by FK, readings ``-Rᵀ g`` of each sensor frame."""
    data = arm.forward(q)
    hand = data.oMf[arm.hand_frame_id]
    f = [data.oMf[s.frame_id].rotation.T @ (-arm.gravity) for s in arm.accelerometers]
    quat = quaternion_from_rotation(hand.rotation)
    return ap.Recording(
        t=np.arange(n) / rate,
        hand_position=np.tile(hand.translation, (n, 1)),
        hand_quaternion=np.tile(quat, (n, 1)),
        acc_a=np.tile(f[0], (n, 1)),
        acc_b=np.tile(f[1], (n, 1)),
        reference={name: np.full(n, v) for name, v in zip(arm.joint_names, q)},
    )


def _mirror(arm, q: np.ndarray) -> np.ndarray | None:
    """The mirror configuration: the elbow reflected across the vertical plane through the shoulder-wrist line."""
    s = np.asarray(arm.shoulder_position)
    w = arm.wrist_position(q)
    e = arm.elbow_position(q)
    n = (w - s) / np.linalg.norm(w - s)
    normal = np.cross(n, arm.up)
    if np.linalg.norm(normal) < 0.2:
        return None
    normal /= np.linalg.norm(normal)
    e_m = e - 2.0 * ((e - s) @ normal) * normal
    qm, st = angles_from_elbow(arm, e_m[None], w[None], arm.hand_pose(q).rotation[None], previous=q)
    if st[0] != "ok" or np.linalg.norm(e_m - e) < 0.05 or not arm.within_limits(qm[0], tol=-0.05):
        return None
    return qm[0]


# ------------------------------------------------------------------- kernels
def test_swivel_family_is_the_model(arms):
    """Turning the elbow by psi about the shoulder-wrist line is what Pinocchio gives for the closed-form angles."""
    rng = np.random.default_rng(3)
    for arm in arms:
        G = geometry(arm)
        s = np.asarray(arm.shoulder_position)
        data0 = arm.forward(np.zeros(7))
        sensors = [(data0.oMf[x.frame_id].translation - s, data0.oMf[x.frame_id].rotation.copy()) for x in arm.accelerometers]
        for q in arm.random_configurations(20, rng, margin=0.1):
            hand = arm.hand_pose(q)
            w = wrist_from_hand(arm, hand.translation[None], hand.rotation[None])[0]
            circ = circle_kernel(SCALAR, G, *w)
            n = np.array(circ["n"])
            x0 = np.array(circ["xu"])
            q0, st = angles_from_swivel(arm, w[None], x0[None], hand.rotation[None], previous=q)
            s0 = shoulder_rotation(SCALAR, G.b[:3], *q0[0, :3])
            psi = rng.uniform(-math.pi, math.pi)
            direction = rotate_about(tuple(n), tuple(x0), math.cos(psi), math.sin(psi))
            qp, st = angles_from_swivel(arm, w[None], np.array([direction]), hand.rotation[None], previous=q)
            data = arm.forward(qp[0])
            # the hand pose is reproduced exactly whatever the swivel
            np.testing.assert_allclose(data.oMf[arm.hand_frame_id].homogeneous, hand.homogeneous, atol=EXACT)
            rot_n = pin.exp3(n * psi)
            for (d, r0), sensor in zip(sensors, arm.accelerometers):
                u, _, _, _ = sensor_terms(s0, tuple(n), tuple(d), (0.0, 0.0, 0.0))
                v = rotate_about(tuple(n), u, math.cos(psi), math.sin(psi))
                placement = data.oMf[sensor.frame_id]
                np.testing.assert_allclose(s + np.array(v), placement.translation, atol=EXACT)
                s0m = np.array(s0).reshape(3, 3)
                np.testing.assert_allclose(rot_n @ s0m @ r0, placement.rotation, atol=EXACT)


def test_quadratic_form_is_the_squared_residual():
    """The six coefficients reproduce |Rot(n, psi) z - (a(psi) - g)|² computed with explicit rotation matrices."""
    rng = np.random.default_rng(5)
    g = np.array([0.0, 0.0, -9.81])
    psi = np.linspace(-math.pi, math.pi, 37)
    basis = grid_basis(psi)
    for _ in range(20):
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        z, uu, nu2, pu2, extra = (rng.normal(scale=3.0, size=3) for _ in range(5))
        w = np.array(quadratic_form(tuple(z), tuple(uu), tuple(nu2), tuple(pu2), tuple(n), tuple(g), tuple(extra)))
        for k, p in enumerate(psi):
            a = math.cos(p) * uu + math.sin(p) * nu2 + (1.0 - math.cos(p)) * pu2 + extra
            r = pin.exp3(n * p) @ z - (a - g)
            assert w @ basis[:, k] == pytest.approx(r @ r, rel=1e-12, abs=1e-10)


def test_local_minimum_finds_the_minimum():
    """Newton steps land on the minimum a dense evaluation finds within the search span."""
    rng = np.random.default_rng(7)
    g = (0.0, 0.0, -9.81)
    fine = np.linspace(-0.25, 0.25, 50001)
    for _ in range(50):
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        true = rng.uniform(-math.pi, math.pi)
        # readings of a static sensor at swivel `true`, with small noise
        z = pin.exp3(-n * true) @ (-np.array(g)) + rng.normal(scale=0.05, size=3)
        w = quadratic_form(tuple(z), (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, tuple(n), g)
        start = true + rng.uniform(-0.2, 0.2)
        x, f, half = local_minimum(SCALAR, w, start, robust.LOCAL_SPAN, robust.LOCAL_STEP, robust.LOCAL_NEWTON)
        dense = start + fine
        vals = grid_basis(dense).T @ np.array(w)
        h = fine[1] - fine[0]
        if abs(dense[np.argmin(vals)] - start) < 0.24:  # the minimum is inside the span
            assert x == pytest.approx(dense[np.argmin(vals)], abs=h)
            # no worse than the grid's best, no better than it minus the parabola's drop
            # over half a grid step (half-curvature * (h/2)²)
            assert vals.min() - half * (h / 2) ** 2 - 1e-12 <= f <= vals.min() + 1e-12


def test_poe_poses_match_pinocchio(arms):
    rng = np.random.default_rng(11)
    for arm in arms:
        q = arm.random_configurations(50, rng)
        est = ap.estimate(arm, _static_recording(arm, q[0], n=8))  # builds nothing from q; only to run the API
        assert est.method == "robust"
        points, axes = arm.joint_axes(np.zeros(7))
        hand0 = arm.hand_pose(np.zeros(7))
        rot, pos = poe_poses(axes / np.linalg.norm(axes, axis=1)[:, None], points, q, hand0.rotation, hand0.translation)
        for i in range(q.shape[0]):
            m = arm.hand_pose(q[i])
            np.testing.assert_allclose(rot[i], m.rotation, atol=1e-12)
            np.testing.assert_allclose(pos[i], m.translation, atol=1e-12)


def test_vector_and_scalar_kernels_agree(arm):
    rng = np.random.default_rng(13)
    G = geometry(arm)
    q = arm.random_configurations(30, rng)
    s0v = shoulder_rotation(VECTOR, G.b[:3], q[:, 0], q[:, 1], q[:, 2])
    w = [rng.normal(size=6) for _ in range(30)]
    for i in range(30):
        s0s = shoulder_rotation(SCALAR, G.b[:3], *q[i, :3])
        np.testing.assert_allclose([c[i] for c in s0v], s0s, atol=1e-15)
    psi = rng.uniform(-3, 3, size=30)
    wv = tuple(np.array([x[k] for x in w]) for k in range(6))
    xv, fv, hv = local_minimum(VECTOR, wv, psi, 0.3, 0.1, 4)
    for i in range(30):
        xs, fs, hs = local_minimum(SCALAR, tuple(w[i]), psi[i], 0.3, 0.1, 4)
        assert (xv[i], fv[i], hv[i]) == pytest.approx((xs, fs, hs), abs=1e-13)


# -------------------------------------------------------------- exactness
def test_static_arm_is_exact_on_every_model(arms):
    """Noise-free readings of a still arm: the angles back to rounding, on the shipped arm and outside models."""
    rng = np.random.default_rng(17)
    for arm in arms:
        for q in arm.random_configurations(3, rng, margin=0.15):
            rec = _static_recording(arm, q)
            est = ap.estimate(arm, rec, initial=q)
            assert set(est.status) <= {"ok"}
            np.testing.assert_allclose(est.q, np.tile(q, (len(rec), 1)), atol=1e-7)
            assert np.nanmax(est.extra["hand_residual_mm"]) < 1e-6


def test_mirror_hint_does_not_mislead_it(arm):
    """Started from the mirror elbow (inside the limits, same hand pose and height), it returns the truth.

    The closed form with that hint returns the mirror: one sample's radial
    readings cannot tell them apart; the other axes can.
    """
    rng = np.random.default_rng(19)
    found = 0
    for q in arm.random_configurations(400, rng, margin=0.1):
        qm = _mirror(arm, q)
        if qm is None:
            continue
        rec = _static_recording(arm, q, n=60)
        closed = ap.estimate(arm, rec, method="analytic", initial=qm)
        assert np.linalg.norm(arm.elbow_position(closed.q[-1]) - arm.elbow_position(q)) > 0.04
        est = ap.estimate(arm, rec, initial=qm)
        np.testing.assert_allclose(arm.elbow_position(est.q[-1]), arm.elbow_position(q), atol=1e-7)
        stream = ap.RobustEstimator(arm, rate=rec.rate, initial=qm)
        for i in range(len(rec)):
            qs, _ = stream.step((rec.hand_position[i], rec.hand_quaternion[i]), rec.acc_a[i], rec.acc_b[i])
        np.testing.assert_allclose(arm.elbow_position(qs), arm.elbow_position(q), atol=1e-6)
        found += 1
        if found == 3:
            break
    assert found == 3


def test_wrong_stretch_then_right_data_is_recovered(arm):
    """Readings of the mirror pose for 1 s, then of the true pose: both forms end on the truth."""
    rng = np.random.default_rng(23)
    for q in arm.random_configurations(400, rng, margin=0.1):
        qm = _mirror(arm, q)
        if qm is not None:
            break
    good = _static_recording(arm, q, n=250)
    bad = _static_recording(arm, qm, n=100)
    good.acc_a[:100], good.acc_b[:100] = bad.acc_a, bad.acc_b
    est = ap.estimate(arm, good)
    e_true = arm.elbow_position(q)
    assert np.linalg.norm(arm.elbow_position(est.q[50]) - arm.elbow_position(qm)) < 1e-3  # it followed the data
    np.testing.assert_allclose(arm.elbow_position(est.q[-1]), e_true, atol=1e-6)
    stream = ap.RobustEstimator(arm, rate=100.0)
    out = []
    for i in range(len(good)):
        out.append(stream.step((good.hand_position[i], good.hand_quaternion[i]), good.acc_a[i], good.acc_b[i])[0])
    np.testing.assert_allclose(arm.elbow_position(out[-1]), e_true, atol=1e-6)


# ------------------------------------------------------ simulated sessions
@pytest.mark.parametrize("task", ["reach_forward", "random_reaches", "lateral_raise"])
def test_default_presets_sessions(arm, task):
    """The README's first example's kind of data: mean joint RMS ≤ 1° (the issue's target), no sample 20° off,
    and never worse than the closed form it seeds from."""
    rec = ap.simulate_session(arm, task=task, seed=1)
    ref = rec.reference_array(arm.joint_names)
    est = ap.estimate(arm, rec)
    rep = ap.error_report(est.q, ref, arm)
    closed = ap.error_report(ap.estimate(arm, rec, method="analytic").q, ref, arm)
    err = np.degrees(np.abs(angle_wrap(est.q - ref)))
    assert rep.mean_rms_deg <= 1.0
    assert np.nanmax(err) < 20.0
    assert rep.mean_rms_deg <= closed.mean_rms_deg
    # the reported std is of the right size: most errors within 3 std
    z = np.abs(angle_wrap(est.q - ref)) / np.maximum(est.std, 1e-12)
    assert np.mean(z[:, [0, 1, 2, 4]] < 3.0) > 0.8


def test_noise_free_session_is_near_exact(arm):
    """Noise-free readings during motion: only the motion terms' polynomial fit errs (well under 0.1°)."""
    rec = ap.simulate_session(arm, task="reach_forward", seed=2, accel_noise=NOISELESS_ACC, pose_noise=NOISELESS_POSE)
    est = ap.estimate(arm, rec)
    rep = ap.error_report(est.q, rec.reference_array(arm.joint_names), arm)
    assert rep.mean_rms_deg < 0.1
    assert np.nanmax(est.extra["hand_residual_mm"]) < 1e-6


def test_a_wrong_preset_is_only_a_prior(arm):
    """Presets claim 100x less accelerometer noise and 10x less pose noise than the data have: no divergence."""
    rec = ap.simulate_session(arm, task="circle_drawing", seed=0, pose_noise=ap.OPTICAL_TRACKER)
    ref = rec.reference_array(arm.joint_names)
    base = ap.error_report(ap.estimate(arm, rec).q, ref, arm).mean_rms_deg
    wrong = ap.AccelerometerNoise(density=ap.ADXL202.density / 100.0, bandwidth=ap.ADXL202.bandwidth)
    told = ap.estimate(arm, rec, accel_noise=wrong, pose_noise="encoders")
    assert ap.error_report(told.q, ref, arm).mean_rms_deg <= 1.5 * base


def test_streaming_follows_the_offline_estimate(arm):
    rec = ap.simulate_session(arm, task="hand_to_mouth", seed=0)
    ref = rec.reference_array(arm.joint_names)
    stream = ap.RobustEstimator(arm, rate=rec.rate)
    q = np.array([stream.step((p, x), a, b)[0] for p, x, a, b in
                  zip(rec.hand_position, rec.hand_quaternion, rec.acc_a, rec.acc_b)])  # fmt: skip
    rep = ap.error_report(q, ref, arm)
    err = np.degrees(np.abs(angle_wrap(q - ref)))
    assert rep.mean_rms_deg < 1.5
    assert np.nanmax(err) < 20.0
    assert stream.switches == 0


# ---------------------------------------------------------------- bad input
def test_absurd_and_missing_readings(arm):
    rec = ap.simulate_session(arm, task="reach_forward", seed=1)
    ref = rec.reference_array(arm.joint_names)
    clean = ap.estimate(arm, rec)
    rec.acc_a[100] = 1e300
    rec.acc_b[200, 2] = -1e100
    rec.acc_a[300, 1] = np.nan
    est = ap.estimate(arm, rec)
    assert list(est.status[[100, 200, 300]]) == ["gated", "gated", "missing"]
    assert np.all(np.isfinite(est.q[[100, 200]]))
    assert np.all(np.isnan(est.q[300]))
    ok = np.all(np.isfinite(est.q), axis=1)
    np.testing.assert_allclose(est.q[ok], clean.q[ok], atol=math.radians(0.5))
    stream = ap.RobustEstimator(arm, rate=rec.rate)
    for i in range(len(rec)):
        q, st = stream.step((rec.hand_position[i], rec.hand_quaternion[i]), rec.acc_a[i], rec.acc_b[i])
        if i in (100, 200, 300):
            assert st == "missing"
    assert np.all(np.isfinite(q))
    assert ap.error_report(q[None], ref[-1:], arm).mean_rms_deg < 2.0


def test_options_are_checked(arm):
    rec = ap.simulate_session(arm, task="reach_forward", seed=0, duration=0.5)
    with pytest.raises(InputError, match="bins"):
        ap.estimate(arm, rec, bins=4)
    with pytest.raises(InputError, match=r"not a preset; valid names are \['adxl202'"):
        ap.estimate(arm, rec, accel_noise="adxl")
    with pytest.raises(InputError, match="unknown option"):
        ap.estimate(arm, rec, gate=3)
    stream = ap.RobustEstimator(arm, rate=100.0)
    pose = (rec.hand_position[0], rec.hand_quaternion[0])
    for dt in (0.0, -0.01, float("nan"), float("inf")):
        with pytest.raises(InputError, match="dt must be"):
            stream.step(pose, rec.acc_a[0], rec.acc_b[0], dt=dt)
    with pytest.raises(InputError, match="rate"):
        ap.RobustEstimator(arm, rate=0.0)


# ------------------------------------------------------------- real trials


REAL_TRIALS = {
    "pyomeca_vicon": ("pyomeca_markers_analogs.c3d", "pyomeca_right_arm"),
    "bioptim_drinking": ("bioptim_exo_drinking.c3d", "bioptim_exo_right_arm"),
    "bioptim_armpit": ("bioptim_exo_armpit.c3d", "bioptim_exo_right_arm"),
}


@pytest.mark.parametrize("trial", sorted(REAL_TRIALS))
def test_real_trials_meet_the_issue_targets(trial):
    """Real arm motion (accelerometers synthesised from it, ADXL202 noise): ≤ 1.5° mean joint RMS and ≤ 0.5 cm
    elbow RMS with the default presets and with the optical preset (the issue's targets)."""
    from armik_pin.mocap.importer import import_c3d

    name, marker_map = REAL_TRIALS[trial]
    path = shared_data() / name
    if not path.is_file():
        pytest.skip(f"the shared recording {path} is absent (set ARMIK_SHARED_DATA to its folder)")
    res = import_c3d(path, marker_map, noise=ap.ADXL202, seed=0)
    arm, rec = res.arm, res.recording
    ref = rec.reference_array(arm.joint_names)
    for preset in (None, "optical"):
        est = ap.estimate(arm, rec, pose_noise=preset)
        rep = ap.error_report(est.q, ref, arm)
        assert rep.mean_rms_deg <= 1.5, (preset, rep.rms_deg)
        assert rep.elbow_rms_cm <= 0.5, preset
