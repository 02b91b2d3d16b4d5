"""CasADi kinematics (armik_pin.solvers.refine.symbolic) against Pinocchio.

Expected values come from Pinocchio's own forward kinematics and frame
Jacobians of the same reduced model, and from central finite differences of
Pinocchio's forward kinematics; both on the shipped arm and on a URDF whose
joint frames are rotated (RevoluteUnaligned axes).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from armik_pin import ArmModel, ModelError
from armik_pin.solvers.refine.symbolic import SymbolicArm, joint_rotation, log3, numeric, se3_residual

import urdf_variants

N_CONFIGS = 25
#: Values: both sides compose the same products of double-precision rotations.
TOL_VALUE = 1e-12
#: Central differences with step 1e-6 rad: truncation ~h²·|d³f| ≈ 1e-12, rounding ~eps/h ≈ 1e-10.
FD_STEP = 1e-6
TOL_FD = 1e-8


@pytest.fixture(scope="module", params=["shipped", "unaligned"])
def arm(request, tmp_path_factory):
    if request.param == "shipped":
        return ArmModel.default()
    variant = urdf_variants.unaligned(tmp_path_factory.mktemp("unaligned"))
    return ArmModel.from_urdf(variant.path, **variant.kwargs)


@pytest.fixture(scope="module")
def sym(arm):
    return SymbolicArm(arm)


@pytest.fixture(scope="module")
def configs(arm):
    return arm.random_configurations(N_CONFIGS, np.random.default_rng(20261213))


def test_unaligned_variant_really_has_unaligned_axes(tmp_path):
    arm = ArmModel.from_urdf(urdf_variants.unaligned(tmp_path).path)
    kinds = {arm.model.joints[j].shortname() for j in arm.joint_ids}
    assert kinds == {"JointModelRevoluteUnaligned"}
    axes = arm.joint_axes_local
    assert np.all(np.sum(np.abs(axes) > 1e-6, axis=1) >= 2)  # no axis along a frame axis


def test_joint_placements_match_pinocchio(arm, sym, configs):
    f = ca.Function("placements", [sym.q], [ca.horzcat(*sym.joint_rotations), ca.horzcat(*sym.joint_positions)])
    for q in configs:
        pin.forwardKinematics(arm.model, arm.data, q)
        rots, poss = (np.asarray(x) for x in f(q))
        for k, jid in enumerate(arm.joint_ids):
            m = arm.data.oMi[jid]
            np.testing.assert_allclose(rots[:, 3 * k : 3 * k + 3], m.rotation, rtol=0, atol=TOL_VALUE)
            np.testing.assert_allclose(poss[:, k], m.translation, rtol=0, atol=TOL_VALUE)


def test_frames_elbow_wrist_height_match_pinocchio(arm, sym, configs):
    names = [arm.hand_frame] + [s.name for s in arm.accelerometers]
    for q in configs:
        for name in names:
            rot, pos = numeric(sym.frame(name), q)
            m = arm.frame_placement(q, name)
            np.testing.assert_allclose(rot, m.rotation, rtol=0, atol=TOL_VALUE)
            np.testing.assert_allclose(pos, m.translation, rtol=0, atol=TOL_VALUE)
        rot, pos = numeric(sym.hand_pose, q)
        np.testing.assert_allclose(pos, arm.hand_pose(q).translation, rtol=0, atol=TOL_VALUE)
        elbow = arm.elbow_position(q)
        np.testing.assert_allclose(numeric(sym.elbow, q)[0], elbow, rtol=0, atol=TOL_VALUE)
        np.testing.assert_allclose(numeric(sym.wrist, q)[0], arm.wrist_position(q), rtol=0, atol=TOL_VALUE)
        h = float(sym.elbow_height(q))
        assert h == pytest.approx(float(arm.up @ (elbow - arm.shoulder_position)), abs=TOL_VALUE)


@pytest.mark.parametrize("reference", ["LOCAL_WORLD_ALIGNED", "LOCAL", "WORLD"])
def test_frame_jacobians_match_pinocchio(arm, sym, configs, reference):
    ref = getattr(pin.ReferenceFrame, reference)
    for name in (arm.hand_frame, arm.accelerometers[1].name):
        jac = sym.frame_jacobian(name, reference)
        for q in configs[:10]:
            expected = pin.computeFrameJacobian(arm.model, arm.data, q, arm.frame_id(name), ref)
            np.testing.assert_allclose(numeric(jac, q)[0], expected, rtol=0, atol=TOL_VALUE)


def test_jacobians_match_finite_differences(arm, sym, configs):
    jac = sym.frame_jacobian(arm.hand_frame)
    for q in configs[:8]:
        j = numeric(jac, q)[0]
        je = numeric(sym.elbow_jacobian, q)[0]
        jw = numeric(sym.wrist_jacobian, q)[0]
        fd = np.zeros((6, 7))
        fde, fdw = np.zeros((3, 7)), np.zeros((3, 7))
        for i in range(7):
            dq = np.zeros(7)
            dq[i] = FD_STEP
            mp, mm = arm.hand_pose(q + dq), arm.hand_pose(q - dq)
            fd[:3, i] = (mp.translation - mm.translation) / (2 * FD_STEP)
            # angular velocity in the base frame: log(R+ R-ᵀ) / 2h
            fd[3:, i] = pin.log3(mp.rotation @ mm.rotation.T) / (2 * FD_STEP)
            fde[:, i] = (arm.elbow_position(q + dq) - arm.elbow_position(q - dq)) / (2 * FD_STEP)
            fdw[:, i] = (arm.wrist_position(q + dq) - arm.wrist_position(q - dq)) / (2 * FD_STEP)
        np.testing.assert_allclose(j, fd, rtol=0, atol=TOL_FD)
        np.testing.assert_allclose(je, fde, rtol=0, atol=TOL_FD)
        np.testing.assert_allclose(jw, fdw, rtol=0, atol=TOL_FD)


def test_log3_matches_pinocchio_and_is_smooth_at_identity():
    rng = np.random.default_rng(7)
    r = ca.SX.sym("R", 3, 3)
    f = ca.Function("log3", [r], [log3(r)])
    for _ in range(50):
        w = rng.normal(size=3)
        w *= rng.uniform(0.0, 3.0) / np.linalg.norm(w)
        rot = pin.exp3(w)
        np.testing.assert_allclose(np.asarray(f(rot)).ravel(), pin.log3(rot), rtol=0, atol=1e-12)
    # Derivative of the pose residual at a perfectly matched pose: finite and
    # equal to the (LOCAL) angular Jacobian; rotation error is measured in the frame.
    arm = ArmModel.default()
    sym = SymbolicArm(arm)
    q = arm.random_configurations(1, rng)[0]
    rot, pos = sym.frame_expr(arm.hand_frame)
    m = arm.hand_pose(q)
    e = se3_residual(rot, pos, ca.DM(m.rotation), ca.DM(m.translation))
    val, jac = (np.asarray(x) for x in ca.Function("e", [sym.q], [e, ca.jacobian(e, sym.q)])(q))
    np.testing.assert_allclose(val.ravel(), 0.0, atol=1e-15)
    assert np.all(np.isfinite(jac))
    local = arm.frame_jacobian(q, arm.hand_frame, pin.LOCAL)
    np.testing.assert_allclose(jac[3:], local[3:], rtol=0, atol=1e-12)


def test_other_joint_types_are_rejected():
    with pytest.raises(ModelError, match="JointModelPX"):
        joint_rotation(pin.JointModelPX(), ca.SX.sym("q"), "slider")
    with pytest.raises(ModelError, match="revolute"):
        joint_rotation(pin.JointModelSpherical(), ca.SX.sym("q"), "ball")
