"""ISB angles: known segment orientations built independently, invariance over URDF variants."""

from __future__ import annotations

import math

import numpy as np
import pytest
from urdf_variants import all_variants, whole_body

from armik_pin import ArmModel, ModelError, isb_angles

#: An arm whose joints ARE the ISB rotations, in an ISB-aligned base (x anterior, y up, z right):
#: humerus = Ry(q1) Rx(q2 - pi/2) Ry(q3) (joint 2's frame turned by -pi/2 about x so the
#: shoulder axes are independent at q = 0), forearm = humerus Rz(q4) Ry(q5),
#: hand = forearm Rz(q6) Rx(q7); segments along -y of their frames.
ISB_CHAIN = """<?xml version="1.0"?>
<robot name="isb_chain">
  <link name="base"/><link name="l1"/><link name="l2"/><link name="upper"/><link name="l4"/>
  <link name="fore"/><link name="l6"/><link name="hand_link"/><link name="hand"/>
  <link name="acc_a"/><link name="acc_b"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-1.5" upper="2.5" effort="1" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/><axis xyz="1 0 0"/><limit lower="-1.55" upper="1.55" effort="1" velocity="1"/></joint>
  <joint name="j3" type="revolute"><parent link="l2"/><child link="upper"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-1.5" upper="1.5" effort="1" velocity="1"/></joint>
  <joint name="j4" type="revolute"><parent link="upper"/><child link="l4"/>
    <origin xyz="0 -0.3 0" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="0" upper="2.6" effort="1" velocity="1"/></joint>
  <joint name="j5" type="revolute"><parent link="l4"/><child link="fore"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-0.2" upper="2.9" effort="1" velocity="1"/></joint>
  <joint name="j6" type="revolute"><parent link="fore"/><child link="l6"/>
    <origin xyz="0 -0.25 0" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-1.2" upper="1.2" effort="1" velocity="1"/></joint>
  <joint name="j7" type="revolute"><parent link="l6"/><child link="hand_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/><limit lower="-0.5" upper="0.5" effort="1" velocity="1"/></joint>
  <joint name="hf" type="fixed"><parent link="hand_link"/><child link="hand"/><origin xyz="0 -0.08 0"/></joint>
  <joint name="fa" type="fixed"><parent link="upper"/><child link="acc_a"/><origin xyz="0 -0.08 0"/></joint>
  <joint name="fb" type="fixed"><parent link="upper"/><child link="acc_b"/><origin xyz="0 -0.25 0"/></joint>
</robot>
"""


def _chain(tmp_path, shoulder_z=0.2):
    path = tmp_path / f"isb_chain_{shoulder_z}.urdf"
    path.write_text(ISB_CHAIN.replace('xyz="0 0 0.2"', f'xyz="0 0 {shoulder_z}"'))
    return ArmModel.from_urdf(path, gravity=(0.0, -9.81, 0.0))


def test_isb_angles_of_known_segment_orientations(tmp_path):
    """Plane of elevation q1, elevation pi/2 - q2, axial rotation q3, then q4..q7 exactly."""
    arm = _chain(tmp_path)
    rng = np.random.default_rng(7)
    q = arm.random_configurations(60, rng, margin=0.05)
    q = q[np.abs(q[:, 1]) < math.pi / 2 - 0.3]  # out of the gimbal-lock region
    res = isb_angles(arm, q)
    assert res.side == "right"
    expected = np.column_stack([q[:, 0], math.pi / 2 - q[:, 1], q[:, 2], q[:, 3], q[:, 4], q[:, 5], q[:, 6]])
    np.testing.assert_allclose(res.angles, expected, atol=1e-9)
    np.testing.assert_allclose(res.extra["carrying_angle"], 0.0, atol=1e-9)
    np.testing.assert_allclose(res.extra["wrist_axial"], 0.0, atol=1e-9)
    assert not res.gimbal_lock.any()
    one = isb_angles(arm, q[0])
    np.testing.assert_allclose(one.angles, expected[0], atol=1e-9)


def test_gimbal_lock_is_flagged(tmp_path):
    arm = _chain(tmp_path)
    q = np.zeros((4, 7))
    q[:, 3] = 1.0
    q[:, 1] = math.pi / 2 - np.radians([5.0, 14.0, 16.0, 90.0])
    res = isb_angles(arm, q)
    np.testing.assert_array_equal(res.gimbal_lock, [True, True, False, False])
    np.testing.assert_allclose(res.angles[:, 1], np.radians([5.0, 14.0, 16.0, 90.0]), atol=1e-9)
    nan = isb_angles(arm, np.vstack([q[:1], np.full((1, 7), np.nan)]))
    assert np.isnan(nan.angles[1]).all() and not np.isnan(nan.angles[0]).any()


def test_side_must_be_given_when_the_shoulder_is_on_the_midline(tmp_path):
    arm = _chain(tmp_path, shoulder_z=0.0)
    with pytest.raises(ModelError, match="side='right' or side='left'"):
        isb_angles(arm, np.zeros(7))
    q = np.array([0.3, 0.2, 0.1, 1.0, 0.5, 0.1, 0.1])
    np.testing.assert_allclose(isb_angles(arm, q, side="right").angles[3:], q[3:], atol=1e-9)


@pytest.fixture(scope="module")
def arm():
    return ArmModel.default()


def test_shipped_arm_anatomical_poses(arm):
    """Derived from the shipped arm's documented axes: q = 0 hangs down, thumb forward."""
    def angles(deg):
        return np.degrees(isb_angles(arm, np.radians(deg)).angles)

    hang = angles([0, 0, 0, 0, 0, 0, 0])
    np.testing.assert_allclose(hang[[1, 3, 5, 6]], 0.0, atol=1e-9)
    assert hang[4] == pytest.approx(90.0)  # thumb forward = 90° pronation from palm forward
    flex = angles([90, 0, 0, 0, 0, 0, 0])  # forward flexion: sagittal plane
    np.testing.assert_allclose(flex[:2], [90.0, 90.0], atol=1e-9)
    abd = angles([0, 90, 0, 0, 0, 0, 0])  # abduction: frontal plane
    np.testing.assert_allclose(abd[:2], [0.0, 90.0], atol=1e-9)
    bent = angles([0, 0, 0, 60, 30, 20, 10])
    # elbow flexion 60, pronation 90 + 30, wrist flexion 20, q7 = radial deviation 10 -> -10 (ulnar +)
    np.testing.assert_allclose(bent[3:], [60.0, 120.0, 20.0, -10.0], atol=1e-9)
    assert isb_angles(arm, np.zeros(7)).gimbal_lock


def test_isb_angles_do_not_depend_on_the_urdf(arm, tmp_path):
    """The same arm written differently (rerooted, y up, unaligned joint frames, hand moved,
    whole body, mirrored to a left arm) gives the same ISB angles at the same q."""
    rng = np.random.default_rng(8)
    q = arm.random_configurations(15, rng, margin=0.1)
    ref = isb_angles(arm, q).angles
    variants = all_variants(tmp_path) + [whole_body(tmp_path, "left")]
    names = set()
    for v in variants:
        path, kwargs, _ = v
        other = ArmModel.from_urdf(path, **kwargs)
        thorax = v.link("thorax") if "thorax" in other.frame_names else None
        res = isb_angles(other, q, thorax=thorax)
        assert res.side == ("left" if v.mirrored else "right"), v.name
        np.testing.assert_allclose(res.angles, ref, atol=1e-8, err_msg=v.name)
        names.add(v.name)
    assert {"left", "unaligned", "y_up", "combined"} <= names


