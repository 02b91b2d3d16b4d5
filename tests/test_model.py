"""ArmModel: FK of the shipped arm by hand, derived geometry, URDF variants,
left arms, non-S-R-S rejection, name errors, the URDF generator and CLI."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from urdf_variants import (
    MIRROR,
    all_variants,
    default_arm,
    left,
    not_srs,
    off_axis_placements,
    unaligned,
    whole_body,
)

from armik_pin import ArmModel, ArmParameters, FrameNotFound, JointNotFound, ModelError, NotSRSError, generate_urdf
from armik_pin.model.anthropometry import FOREARM_FRACTION, JOINT_NAMES, UPPER_ARM_FRACTION
from armik_pin.cli import main

REPO = Path(__file__).resolve().parents[1]

# The generator prints lengths rounded to 1e-6 m; the expected geometry uses
# the same rounding, so FK must agree to floating-point precision.
TOL = 1e-12


def _r6(x: float) -> float:
    return float(np.round(x, 6))


@pytest.fixture(scope="module")
def arm() -> ArmModel:
    return ArmModel.default()


@pytest.fixture(scope="module")
def dims():
    p = ArmParameters.from_height()
    lu, lf, lh = _r6(p.upper_arm), _r6(p.forearm), _r6(p.hand)
    shoulder = np.array([0.0, _r6(-p.shoulder_width / 2.0), 0.0])
    return lu, lf, lh, shoulder


def _q(**angles) -> np.ndarray:
    q = np.zeros(7)
    for name, value in angles.items():
        q[JOINT_NAMES.index(name)] = value
    return q


X, Y, Z = np.eye(3)


# ------------------------------------------------------------------ shipped FK
def test_fk_arm_hanging(arm, dims):
    lu, lf, lh, s = dims
    q = np.zeros(7)
    np.testing.assert_allclose(arm.elbow_position(q), s - lu * Z, atol=TOL)
    np.testing.assert_allclose(arm.wrist_position(q), s - (lu + lf) * Z, atol=TOL)
    hand = arm.hand_pose(q)
    # Palm centre: 0.4 hand lengths below the wrist, 1.5 cm towards the body (+y for a right arm).
    np.testing.assert_allclose(hand.translation, s - (lu + lf + 0.4 * lh) * Z + 0.015 * Y, atol=TOL)
    np.testing.assert_allclose(hand.rotation, np.eye(3), atol=TOL)


def test_fk_arm_forward(arm, dims):
    # Shoulder flexion 90 deg about -y turns the hanging arm (-z) to +x.
    lu, lf, _, s = dims
    q = _q(shoulder_flexion=math.pi / 2)
    np.testing.assert_allclose(arm.elbow_position(q), s + lu * X, atol=TOL)
    np.testing.assert_allclose(arm.wrist_position(q), s + (lu + lf) * X, atol=TOL)
    np.testing.assert_allclose(arm.hand_pose(q).rotation, pin.rpy.rpyToMatrix(0.0, -math.pi / 2, 0.0), atol=TOL)


def test_fk_elbow_at_90(arm, dims):
    # Elbow flexion 90 deg (axis -y): upper arm hangs, forearm horizontal forward.
    lu, lf, _, s = dims
    q = _q(elbow_flexion=math.pi / 2)
    np.testing.assert_allclose(arm.elbow_position(q), s - lu * Z, atol=TOL)
    np.testing.assert_allclose(arm.wrist_position(q), s - lu * Z + lf * X, atol=TOL)


def test_fk_abduction_90(arm, dims):
    # Abduction 90 deg about -x lifts a right arm to the side (-y).
    lu, lf, _, s = dims
    q = _q(shoulder_abduction=math.pi / 2)
    np.testing.assert_allclose(arm.wrist_position(q), s - (lu + lf) * Y, atol=TOL)


def test_derived_values(arm, dims):
    lu, lf, lh, s = dims
    assert arm.nq == 7
    assert arm.joint_names == JOINT_NAMES
    assert abs(arm.upper_arm_length - lu) < TOL
    assert abs(arm.forearm_length - lf) < TOL
    assert abs(arm.elbow_axial_offset) < TOL
    np.testing.assert_allclose(arm.shoulder_position, s, atol=TOL)
    np.testing.assert_allclose(arm.up, Z, atol=0)
    np.testing.assert_allclose(arm.wrist_in_hand, [0.0, -0.015, 0.4 * lh], atol=TOL)
    # Sensors at 0.25 and 0.80 of the upper arm, on its axis, y towards the shoulder.
    for acc, frac in zip(arm.accelerometers, (0.25, 0.80)):
        assert abs(acc.distance - _r6(frac * lu)) < TOL
        np.testing.assert_allclose(acc.axis, Y, atol=TOL)
        np.testing.assert_allclose(acc.offset, 0.0, atol=TOL)
    # Limits from the AAOS table, in radians.
    assert abs(arm.upper[JOINT_NAMES.index("elbow_flexion")] - _r6(math.radians(150.0))) < TOL


def test_segment_lengths_constant_over_random_q(arm, dims):
    lu, lf, _, _ = dims
    rng = np.random.default_rng(11)
    for q in arm.random_configurations(20, rng):
        e, w = arm.elbow_position(q), arm.wrist_position(q)
        assert abs(np.linalg.norm(e - arm.shoulder_position) - lu) < 1e-12
        assert abs(np.linalg.norm(w - e) - lf) < 1e-12
        np.testing.assert_allclose(arm.hand_pose(q).act(arm.wrist_in_hand), w, atol=1e-12)


# ---------------------------------------------------------------- variants
def test_from_urdf_shipped_file_equals_default(arm, tmp_path):
    v = default_arm(tmp_path)
    other = ArmModel.from_urdf(REPO / "urdf" / "human_arm.urdf")
    q = arm.random_configurations(1, np.random.default_rng(2))[0]
    np.testing.assert_allclose(other.hand_pose(q).homogeneous, arm.hand_pose(q).homogeneous, atol=1e-15)
    assert ArmModel.from_urdf(v.path).joint_names == arm.joint_names


@pytest.fixture(scope="module")
def variants(tmp_path_factory):
    return all_variants(tmp_path_factory.mktemp("variants"))


def test_variants_derived_quantities(arm, variants):
    rng = np.random.default_rng(5)
    qs = arm.random_configurations(6, rng)
    names = []
    for v in variants:
        names.append(v.name)
        m = ArmModel.from_urdf(v.path, **v.kwargs)
        assert m.nq == 7, v.name
        assert abs(m.upper_arm_length - arm.upper_arm_length) < 1e-12, v.name
        assert abs(m.forearm_length - arm.forearm_length) < 1e-12, v.name
        np.testing.assert_allclose(m.shoulder_position, v.map_point(arm.shoulder_position), atol=1e-12, err_msg=v.name)
        np.testing.assert_allclose(m.up, -v.gravity / np.linalg.norm(v.gravity), atol=1e-15, err_msg=v.name)
        # Wrist centre in the hand frame: default one seen through the mirror and the hand offset.
        w_def = MIRROR @ arm.wrist_in_hand if v.mirrored else arm.wrist_in_hand
        np.testing.assert_allclose(m.wrist_in_hand, v.hand_offset.actInv(w_def), atol=1e-12, err_msg=v.name)
        for acc, acc_def in zip(m.accelerometers, arm.accelerometers):
            assert abs(acc.distance - acc_def.distance) < 1e-12, v.name
        for q in qs:
            exp = v.expected_hand_pose(arm.hand_pose(q))
            np.testing.assert_allclose(m.hand_pose(q).homogeneous, exp.homogeneous, atol=1e-12, err_msg=v.name)
            np.testing.assert_allclose(m.elbow_position(q), v.map_point(arm.elbow_position(q)), atol=1e-12)
            np.testing.assert_allclose(m.wrist_position(q), v.map_point(arm.wrist_position(q)), atol=1e-12)
    assert {"y_up", "shoulder_offset", "hand_offset", "left", "unaligned", "whole_body", "combined"} <= set(names)


def test_y_up_variant_geometry(arm, variants):
    # y up: the hanging arm points along -y in the variant's base frame.
    v = next(x for x in variants if x.name == "y_up")
    m = ArmModel.from_urdf(v.path, **v.kwargs)
    d = m.wrist_position(np.zeros(7)) - m.shoulder_position
    np.testing.assert_allclose(d, -(arm.upper_arm_length + arm.forearm_length) * Y, atol=1e-12)


def test_unaligned_is_really_unaligned_with_same_fk(arm, tmp_path):
    v = unaligned(tmp_path)
    full = pin.buildModelFromUrdf(str(v.path))
    kinds = [full.joints[full.getJointId(j)].shortname() for j in JOINT_NAMES]
    assert kinds.count("JointModelRevoluteUnaligned") >= 6
    m = ArmModel.from_urdf(v.path)
    q = arm.random_configurations(5, np.random.default_rng(8))
    for qi in q:
        # Joint frames differ from the default arm's ...
        d_u = m.forward(qi).oMi[m.joint_ids[3]].rotation.copy()
        d_d = arm.forward(qi).oMi[arm.joint_ids[3]].rotation.copy()
        assert np.abs(d_u - d_d).max() > 0.1
        # ... but every frame the method uses is where it was.
        np.testing.assert_allclose(m.hand_pose(qi).homogeneous, arm.hand_pose(qi).homogeneous, atol=1e-12)
        for name in ("acc_a", "acc_b"):
            np.testing.assert_allclose(
                m.frame_placement(qi, name).homogeneous, arm.frame_placement(qi, name).homogeneous, atol=1e-12
            )


def test_left_arm_is_mirror_of_right(arm, tmp_path):
    # Mirror M = diag(1,-1,1): for a reflection, M R(a, t) M = R(-M a, t), and
    # the generator's left axes are -M a_right (pseudo-vectors), so every
    # position of the left chain at q is M times the right chain's at the same q.
    m = ArmModel.from_urdf(left(tmp_path).path)
    np.testing.assert_allclose(m.shoulder_position, MIRROR @ arm.shoulder_position, atol=1e-15)
    assert m.shoulder_position[1] > 0.1  # the left shoulder is on the subject's left (+y)
    for q in arm.random_configurations(10, np.random.default_rng(3)):
        np.testing.assert_allclose(m.wrist_position(q), MIRROR @ arm.wrist_position(q), atol=1e-12)
        np.testing.assert_allclose(m.elbow_position(q), MIRROR @ arm.elbow_position(q), atol=1e-12)
        np.testing.assert_allclose(
            m.hand_pose(q).rotation, MIRROR @ arm.hand_pose(q).rotation @ MIRROR, atol=1e-12
        )
    # Flexion still brings the left arm forward; abduction lifts it to the left (+y).
    lw = m.upper_arm_length + m.forearm_length
    np.testing.assert_allclose(m.wrist_position(_q(shoulder_flexion=math.pi / 2)), m.shoulder_position + lw * X, atol=1e-12)
    np.testing.assert_allclose(m.wrist_position(_q(shoulder_abduction=math.pi / 2)), m.shoulder_position + lw * Y, atol=1e-12)


def test_whole_body_locks_other_joints(arm, tmp_path):
    v = whole_body(tmp_path)
    full = pin.buildModelFromUrdf(str(v.path))
    assert full.nq == 16
    m = ArmModel.from_urdf(v.path, **v.kwargs)
    assert m.nq == 7 and m.model.nq == 7
    assert m.joint_names == JOINT_NAMES
    # joints=None finds the default names among the 16.
    m2 = ArmModel.from_urdf(v.path)
    assert m2.joint_names == JOINT_NAMES
    # A wrong count or a non-chain selection is refused.
    with pytest.raises(ModelError, match="exactly 7"):
        ArmModel.from_urdf(v.path, joints=list(JOINT_NAMES[:6]))
    mixed = ["left_" + j for j in JOINT_NAMES[:3]] + list(JOINT_NAMES[3:])
    with pytest.raises(ModelError, match="serial chain"):
        ArmModel.from_urdf(v.path, joints=mixed)


def test_off_axis_placements(arm, variants):
    for v in variants:
        m = ArmModel.from_urdf(v.path, **{**v.kwargs, "accelerometers": off_axis_placements(v)})
        for acc, acc_def in zip(m.accelerometers, arm.accelerometers):
            assert abs(np.linalg.norm(acc.offset) - 0.01) < 1e-12, v.name
            assert abs(acc.distance - acc_def.distance) < 1e-12, v.name
            np.testing.assert_allclose(acc.axis, acc_def.axis, atol=1e-12, err_msg=v.name)


# ---------------------------------------------------------------- rejection
@pytest.mark.parametrize("which", ["shoulder", "wrist"])
def test_not_srs_rejected_naming_joints(tmp_path, which):
    v = not_srs(tmp_path, which)
    with pytest.raises(NotSRSError) as info:
        ArmModel.from_urdf(v.path, **v.kwargs)
    assert info.value.joints == list(v.offending)
    for j in v.offending:
        assert repr(j) in str(info.value)
    # The 2 cm shift: the worst axis misses the least-squares point by a
    # clearly non-zero amount (between 1/3 and 1 of the shift).
    assert 0.02 / 3 <= info.value.distance <= 0.02 + 1e-12


def test_not_srs_within_tolerance_accepted(tmp_path):
    v = not_srs(tmp_path, "wrist", shift=1e-7)
    assert ArmModel.from_urdf(v.path).nq == 7


def test_unknown_names_list_valid(tmp_path):
    path = default_arm(tmp_path).path
    with pytest.raises(JointNotFound) as info:
        ArmModel.from_urdf(path, joints=["elbow"] + list(JOINT_NAMES[1:]))
    assert "'elbow'" in str(info.value) and "'elbow_flexion'" in str(info.value)
    assert info.value.valid == list(JOINT_NAMES)
    with pytest.raises(FrameNotFound) as info:
        ArmModel.from_urdf(path, hand_frame="palm")
    assert "'palm'" in str(info.value) and "'hand'" in str(info.value) and "'acc_a'" in str(info.value)
    with pytest.raises(FrameNotFound) as info:
        ArmModel.from_urdf(path, accelerometers=["acc_a", "acc_c"])
    assert "'acc_c'" in str(info.value) and "'acc_b'" in str(info.value)
    with pytest.raises(FrameNotFound) as info:
        ArmModel.from_urdf(path, accelerometers=[{"name": "s1", "parent": "humerus"}, "acc_b"])
    assert "'humerus'" in str(info.value) and "'upper_arm'" in str(info.value)


def test_missing_urdf_file(tmp_path):
    with pytest.raises(ModelError, match="does not exist"):
        ArmModel.from_urdf(tmp_path / "nope.urdf")


# ---------------------------------------------------------------- generator
def test_generator_reproduces_shipped_file():
    assert generate_urdf() == (REPO / "urdf" / "human_arm.urdf").read_text()


def test_cli_urdf_left_scaled(tmp_path, capsys):
    out = tmp_path / "x.urdf"
    assert main(["urdf", "--height", "1.62", "--side", "left", "-o", str(out)]) == 0
    assert "wrote" in capsys.readouterr().out
    lu, lf = _r6(UPPER_ARM_FRACTION * 1.62), _r6(FOREARM_FRACTION * 1.62)
    root = ET.parse(out).getroot()
    origins = {j.get("name"): j.find("origin").get("xyz") for j in root.findall("joint")}
    assert [float(x) for x in origins["elbow_flexion"].split()] == [0.0, 0.0, -lu]
    assert [float(x) for x in origins["wrist_flexion"].split()] == [0.0, 0.0, -lf]
    m = ArmModel.from_urdf(out)
    assert abs(m.upper_arm_length - lu) < TOL
    assert abs(m.forearm_length - lf) < TOL
    assert m.shoulder_position[1] > 0.0  # left arm: shoulder on +y
    assert out.read_text() == generate_urdf(ArmParameters.from_height(1.62, side="left"))


def test_cli_urdf_explicit_lengths_stdout(capsys):
    assert main(["urdf", "--upper-arm", "0.3", "--forearm", "0.25"]) == 0
    text = capsys.readouterr().out
    assert text == generate_urdf(ArmParameters.from_height(upper_arm=0.3, forearm=0.25))


@pytest.mark.parametrize("which", ["shoulder", "wrist"])
def test_not_srs_says_which_joint_is_off_the_centre(tmp_path, which):
    # not_srs shifts one joint's origin 2 cm along the segment, perpendicular to
    # its axis: the other two axes still meet, and that joint is 2.0 cm away.
    v = not_srs(tmp_path, which)
    # (shoulder: abduction and rotation move together, the flexion axis is the one off)
    joint = "shoulder_flexion" if which == "shoulder" else "wrist_deviation"
    with pytest.raises(NotSRSError, match=rf"joint '{joint}' is 2\.0 cm from the {which} centre \(where the axes of"):
        ArmModel.from_urdf(v.path, **v.kwargs)


def test_elbow_roll_off_the_wrist_is_named_as_the_reason(tmp_path):
    # A roll at the elbow about an axis across the forearm (not along it) is
    # not part of a spherical wrist: it is one forearm length from the wrist centre.
    text = (Path(__file__).resolve().parents[1] / "urdf" / "human_arm.urdf").read_text()
    start = text.index('<joint name="forearm_pronation"')
    end = text.index("</joint>", start)
    block = text[start:end].replace('<axis xyz="0.0 0.0 1.0"/>', '<axis xyz="0.7071067811865476 0.7071067811865476 0.0"/>')
    path = tmp_path / "elbow_roll.urdf"
    path.write_text(text[:start] + block + text[end:])
    forearm = ArmModel.default().forearm_length
    with pytest.raises(NotSRSError, match=rf"joint 'forearm_pronation' is {forearm * 100:.1f} cm from the wrist centre "
                                          r"\(where the axes of 'wrist_flexion' and 'wrist_deviation' meet\): it is not "
                                          r"part of a spherical wrist"):  # fmt: skip
        ArmModel.from_urdf(path)
