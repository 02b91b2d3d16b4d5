"""Error metrics: segment orientation errors, hand-pose residual, far-off fraction.

Expected values are derived: a joint rotated by delta turns every segment it
moves by exactly |delta| about that joint's axis (geodesic angle |delta|) and
leaves the proximal ones unchanged; a measured pose displaced by a known
rigid motion gives that displacement as residual; the mirror elbow on the
swivel circle keeps the hand pose but moves the upper arm.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import least_squares

from armik_pin.cli import main
from armik_pin.exceptions import InputError
from armik_pin.metrics import SEGMENTS, ErrorStats, error_report, rotation_angle
from armik_pin.model.arm import ArmModel
from armik_pin.model.noise import exp_so3
from armik_pin.io.recording import quaternion_from_rotation

from urdf_variants import unaligned, whole_body


@pytest.fixture(scope="module")
def arm():
    return ArmModel.default()


def _inside(arm, n, seed, margin=math.radians(20.0)):
    return arm.random_configurations(n, np.random.default_rng(seed), margin=margin)


# --------------------------------------------------------------- kinematics
@pytest.mark.parametrize("variant", [None, unaligned, whole_body])
def test_batch_forward_matches_pinocchio(tmp_path, variant):
    if variant is None:
        arm = ArmModel.default()
    else:
        path, kwargs, _ = variant(tmp_path)
        arm = ArmModel.from_urdf(path, **kwargs)
    q = arm.random_configurations(40, np.random.default_rng(3))
    rots, pos = arm.batch_forward(q)
    seg = arm.segment_rotations(q)
    hp, hr = arm.hand_poses(q)
    elbow = arm.elbow_positions(q)
    wrist = arm.wrist_positions(q)
    ids = arm.joint_ids
    for k in range(q.shape[0]):
        data = arm.forward(q[k])
        for i, jid in enumerate(ids):
            np.testing.assert_allclose(rots[k, i], data.oMi[jid].rotation, atol=1e-12)
            np.testing.assert_allclose(pos[k, i], data.oMi[jid].translation, atol=1e-12)
        # Segments: the bodies moved by the third and fifth joints, and the hand frame.
        np.testing.assert_allclose(seg["upper_arm"][k], data.oMi[ids[2]].rotation, atol=1e-12)
        np.testing.assert_allclose(seg["forearm"][k], data.oMi[ids[4]].rotation, atol=1e-12)
        np.testing.assert_allclose(seg["hand"][k], data.oMf[arm.hand_frame_id].rotation, atol=1e-12)
        np.testing.assert_allclose(hr[k], data.oMf[arm.hand_frame_id].rotation, atol=1e-12)
        np.testing.assert_allclose(hp[k], data.oMf[arm.hand_frame_id].translation, atol=1e-12)
        np.testing.assert_allclose(elbow[k], arm.elbow_position(q[k]), atol=1e-12)
        np.testing.assert_allclose(wrist[k], arm.wrist_position(q[k]), atol=1e-12)


def test_batch_forward_rejects_bad_shape(arm):
    with pytest.raises(InputError, match=r"\(N, 7\)"):
        arm.batch_forward(np.zeros((4, 6)))


def test_rotation_angle_is_the_geodesic():
    rng = np.random.default_rng(0)
    axes = rng.standard_normal((50, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate([[0.0, 1e-9, 1e-4, math.pi - 1e-6, math.pi], rng.uniform(0, math.pi, 45)])
    base = exp_so3(rng.standard_normal((50, 3)))
    other = base @ exp_so3(axes * angles[:, None])
    np.testing.assert_allclose(rotation_angle(base, other), angles, atol=1e-9, rtol=0)
    np.testing.assert_allclose(rotation_angle(other, base), angles, atol=1e-9, rtol=0)


# ------------------------------------------------------------ angle metrics
def test_estimate_equal_to_reference_gives_zero(arm):
    q = _inside(arm, 60, 1)
    p, r = arm.hand_poses(q)
    rep = error_report(q, q, arm, hand_pose=(p, r))
    assert rep.mean_rms_deg == 0.0 and rep.elbow_rms_cm == 0.0 and rep.far_off_fraction == 0.0
    for s in SEGMENTS:
        assert rep.orientation_deg[s].max < 1e-6
    assert rep.hand_residual_mm.max < 1e-9 and rep.hand_residual_deg.max < 1e-6
    assert rep.n_residual == 60


@pytest.mark.parametrize(
    "joint, moved",
    [(0, ("upper_arm", "forearm", "hand")), (2, ("upper_arm", "forearm", "hand")), (3, ("forearm", "hand")),
     (4, ("forearm", "hand")), (5, ("hand",)), (6, ("hand",))],
)  # fmt: skip
def test_one_joint_perturbation_gives_its_angle_on_distal_segments(arm, joint, moved):
    q_ref = _inside(arm, 80, 2)
    delta = np.random.default_rng(joint).uniform(-math.radians(40), math.radians(40), 80)
    q_est = q_ref.copy()
    q_est[:, joint] += delta
    rep = error_report(q_est, q_ref, arm)
    want = ErrorStats.of(np.degrees(np.abs(delta)))
    for s in SEGMENTS:
        got = rep.orientation_deg[s]
        if s in moved:
            assert got.rms == pytest.approx(want.rms, abs=1e-7)
            assert got.median == pytest.approx(want.median, abs=1e-7)
            assert got.max == pytest.approx(want.max, abs=1e-7)
        else:
            assert got.max < 1e-6
    # The per-joint RMS sees only that joint; the far-off fraction counts |delta| > 20°.
    assert rep.rms_deg[joint] == pytest.approx(want.rms, abs=1e-9)
    assert rep.far_off_fraction == pytest.approx(np.mean(np.abs(delta) > math.radians(20.0)), abs=0)


def test_far_off_fraction_wraps_and_uses_any_joint(arm):
    q_ref = _inside(arm, 10, 4)
    q_est = q_ref.copy()
    q_est[0, 1] += 2 * math.pi + math.radians(5.0)  # 5° after wrapping: not far off
    q_est[1, 6] += math.radians(21.0)  # far off
    q_est[2, :] += math.radians(19.0)  # every joint 19° off: not far off
    q_est[3, 3] -= math.radians(25.0)  # far off
    rep = error_report(q_est, q_ref, arm)
    assert rep.far_off_fraction == pytest.approx(0.2, abs=0)
    assert error_report(q_est, q_ref, far_off_deg=18.0).far_off_fraction == pytest.approx(0.3, abs=0)


def _mirror_elbow(arm, q):
    """The configuration with the same hand pose and the elbow at the other
    candidate of the same height (reflected in the vertical plane through the
    shoulder-wrist line), solved here by least squares on Pinocchio's FK."""
    s = arm.shoulder_position
    w = arm.wrist_position(q)
    e = arm.elbow_position(q)
    n = (w - s) / np.linalg.norm(w - s)
    c = s + n * float((e - s) @ n)
    x_u = -arm.up + n * float(arm.up @ n)
    x_u /= np.linalg.norm(x_u)
    y_u = np.cross(n, x_u)
    r = e - c
    e_mirror = c + x_u * float(r @ x_u) - y_u * float(r @ y_u)
    target = arm.hand_pose(q)

    def residual(x):
        h = arm.hand_pose(x)
        return np.concatenate([h.translation - target.translation, pin.log3(target.rotation.T @ h.rotation),
                               arm.elbow_position(x) - e_mirror])  # fmt: skip

    start = q.copy()
    start[2] -= 2.0 * math.atan2(float(r @ y_u), float(r @ x_u))
    sol = least_squares(residual, start, xtol=1e-15, ftol=1e-15, gtol=1e-15)
    assert np.max(np.abs(residual(sol.x))) < 1e-9
    return sol.x, float(np.linalg.norm(e_mirror - e))


def test_mirrored_elbow_is_far_off_but_fits_the_hand(arm):
    q_ref = np.radians(np.array([[40.0, 25.0, 20.0, 90.0, 10.0, 5.0, 0.0]] * 4))
    q_ref[:, 0] += np.radians([0.0, 5.0, 10.0, 15.0])
    q_est = q_ref.copy()
    q_est[1], d_elbow = _mirror_elbow(arm, q_ref[1])
    rep = error_report(q_est, q_ref, arm, hand_pose=arm.hand_poses(q_ref))
    assert rep.far_off_fraction == pytest.approx(0.25, abs=0)
    # The same hand pose: no hand orientation error and no residual ...
    assert rep.orientation_deg["hand"].max < 1e-6
    assert rep.hand_residual_mm.max < 1e-6 and rep.hand_residual_deg.max < 1e-6
    # ... but the elbow is on the other side: one sample of four at the reflected distance.
    assert rep.elbow_rms_cm == pytest.approx(100.0 * d_elbow / 2.0, rel=1e-6)
    assert rep.orientation_deg["upper_arm"].max > 20.0


def test_hand_residual_of_a_known_displacement(arm):
    q = _inside(arm, 30, 5)
    p, r = arm.hand_poses(q)
    rng = np.random.default_rng(6)
    shift = rng.standard_normal((30, 3))
    shift *= 0.003 / np.linalg.norm(shift, axis=1, keepdims=True)  # 3 mm
    axis = rng.standard_normal((30, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    tilt = np.radians(np.linspace(0.5, 4.0, 30))
    measured = (p + shift, r @ exp_so3(axis * tilt[:, None]))
    rep = error_report(q, q, arm, hand_pose=measured)
    assert rep.hand_residual_mm.rms == pytest.approx(3.0, abs=1e-9)
    assert rep.hand_residual_deg.max == pytest.approx(4.0, abs=1e-7)
    assert rep.hand_residual_deg.median == pytest.approx(np.degrees(np.median(tilt)), abs=1e-7)
    # Quaternions (x, y, z, w) give the same; a missing measured sample is left out and counted.
    quat = quaternion_from_rotation(measured[1])
    pos = measured[0].copy()
    pos[7] = np.nan
    rep_q = error_report(q, q, arm, hand_pose=(pos, quat))
    assert rep_q.n_residual == 29 and rep_q.n_used == 30
    assert rep_q.hand_residual_mm.rms == pytest.approx(3.0, abs=1e-9)


def test_bad_hand_pose_arguments(arm):
    q = _inside(arm, 5, 7)
    p, r = arm.hand_poses(q)
    with pytest.raises(InputError, match="needs the arm model"):
        error_report(q, q, hand_pose=(p, r))
    with pytest.raises(InputError, match=r"\(5, 3\)"):
        error_report(q, q, arm, hand_pose=(p[:4], r[:4]))
    with pytest.raises(InputError, match="Recording or a"):
        error_report(q, q, arm, hand_pose=p)
    with pytest.raises(InputError, match="far_off_deg"):
        error_report(q, q, arm, far_off_deg=0.0)


def test_validate_prints_the_new_errors(arm, tmp_path, capsys):
    from armik_pin.estimate import estimate
    from armik_pin.io import read_recording

    out = tmp_path / "rec.csv"
    assert main(["simulate", "--task", "reach_forward", "--duration", "3", "-o", str(out)]) == 0
    assert main(["validate", str(out), "--methods", "analytic"]) == 0
    lines = capsys.readouterr().out.splitlines()
    rec = read_recording(out)
    rep = error_report(estimate(arm, rec, method="analytic").q, rec.reference_array(arm.joint_names), arm,
                       hand_pose=rec)  # fmt: skip
    rows = {line[:25].strip(): line[25:].split() for line in lines if line[:25].strip()}
    assert float(rows["samples >20 deg off [%]"][0]) == pytest.approx(100 * rep.far_off_fraction, abs=0.006)
    for seg, label in (("upper_arm", "upper arm"), ("forearm", "forearm"), ("hand", "hand")):
        assert float(rows[f"{label} rms [deg]"][0]) == pytest.approx(rep.orientation_deg[seg].rms, abs=0.006)
        assert float(rows[f"{label} max [deg]"][0]) == pytest.approx(rep.orientation_deg[seg].max, abs=0.006)
    assert float(rows["residual rms [mm]"][0]) == pytest.approx(rep.hand_residual_mm.rms, abs=0.006)
    assert float(rows["residual max [deg]"][0]) == pytest.approx(rep.hand_residual_deg.max, abs=0.006)
