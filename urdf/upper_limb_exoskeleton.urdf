<?xml version="1.0" encoding="utf-8"?>
<!-- An upper-limb exoskeleton, shoulder to a hand handle (armik-pin example device).
     Seven revolute joints whose axes are deliberately NOT aligned with the anatomical ones
     (tilted 5-20 deg) and whose joint origins are offset 2-5 cm from each other, as on a
     real exoskeleton worn over the arm. The handle frame "exo_handle" is the tool frame.
     Visuals are simple shapes (cylinders along each link, boxes at the joints). -->
<robot name="upper_limb_exoskeleton">
  <material name="exo_frame"><color rgba="0.55 0.58 0.62 1.0"/></material>
  <material name="exo_joint"><color rgba="0.15 0.2 0.3 1.0"/></material>
  <material name="exo_handle"><color rgba="0.9 0.45 0.1 1.0"/></material>
  <link name="exo_base">
    <visual><geometry><box size="0.035 0.035 0.035"/></geometry><material name="exo_joint"/></visual>
    <inertial><mass value="0.3"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <link name="exo_link1">
    <visual><geometry><box size="0.035 0.035 0.035"/></geometry><material name="exo_joint"/></visual>
    <visual><origin xyz="0.015 -0.0125 -0.0075" rpy="2.111216 0.799686 1.282394"/><geometry><cylinder radius="0.012" length="0.041833"/></geometry><material name="exo_frame"/></visual>
    <inertial><mass value="0.3"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <link name="exo_link2">
    <visual><geometry><box size="0.035 0.035 0.035"/></geometry><material name="exo_joint"/></visual>
    <visual><origin xyz="0 -0.0125 -0.075" rpy="2.976444 0.000000 0.000000"/><geometry><cylinder radius="0.012" length="0.152069"/></geometry><material name="exo_frame"/></visual>
    <inertial><mass value="0.3"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <link name="exo_upper_arm">
    <visual><geometry><box size="0.035 0.035 0.035"/></geometry><material name="exo_joint"/></visual>
    <visual><origin xyz="0.015 0.01 -0.105" rpy="-3.046641 0.141266 -1.958865"/><geometry><cylinder radius="0.012" length="0.213073"/></geometry><material name="exo_frame"/></visual>
    <inertial><mass value="0.3"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <link name="exo_elbow_link">
    <visual><geometry><box size="0.035 0.035 0.035"/></geometry><material name="exo_joint"/></visual>
    <visual><origin xyz="0 0.015 -0.045" rpy="-2.819842 0.000000 0.000000"/><geometry><cylinder radius="0.012" length="0.0948683"/></geometry><material name="exo_frame"/></visual>
    <inertial><mass value="0.3"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <link name="exo_forearm">
    <visual><geometry><box size="0.035 0.035 0.035"/></geometry><material name="exo_joint"/></visual>
    <visual><origin xyz="0.0125 0 -0.09" rpy="3.141593 0.138006 3.141593"/><geometry><cylinder radius="0.012" length="0.181728"/></geometry><material name="exo_frame"/></visual>
    <inertial><mass value="0.3"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <link name="exo_wrist_link">
    <visual><geometry><box size="0.035 0.035 0.035"/></geometry><material name="exo_joint"/></visual>
    <visual><origin xyz="0 0.015 -0.02" rpy="-2.498092 0.000000 0.000000"/><geometry><cylinder radius="0.012" length="0.05"/></geometry><material name="exo_frame"/></visual>
    <inertial><mass value="0.3"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <link name="exo_handle_link">
    <visual><geometry><box size="0.035 0.035 0.035"/></geometry><material name="exo_joint"/></visual>
    <visual><origin xyz="0 0 -0.0225" rpy="0.000000 0.000000 0.000000"/><geometry><cylinder radius="0.012" length="0.045"/></geometry><material name="exo_frame"/></visual>
    <inertial><mass value="0.3"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <link name="exo_handle">
    <visual><origin xyz="0 0 0" rpy="1.5707963 0 0"/><geometry><cylinder radius="0.016" length="0.11"/></geometry><material name="exo_handle"/></visual>
    <inertial><mass value="0.3"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <joint name="exo_shoulder_1" type="revolute"><parent link="exo_base"/><child link="exo_link1"/><origin xyz="0.0 0.0 0.0" rpy="0 0 0"/><axis xyz="0.260130 0.170085 0.950475"/><limit lower="-2.9" upper="2.9" effort="50" velocity="3"/></joint>
  <joint name="exo_shoulder_2" type="revolute"><parent link="exo_link1"/><child link="exo_link2"/><origin xyz="0.03 -0.025 -0.015" rpy="0 0 0"/><axis xyz="0.200603 -0.962893 -0.180542"/><limit lower="-2.9" upper="2.9" effort="50" velocity="3"/></joint>
  <joint name="exo_shoulder_3" type="revolute"><parent link="exo_link2"/><child link="exo_upper_arm"/><origin xyz="0.0 -0.025 -0.15" rpy="0 0 0"/><axis xyz="0.119731 -0.099776 -0.987780"/><limit lower="-2.9" upper="2.9" effort="50" velocity="3"/></joint>
  <joint name="exo_elbow" type="revolute"><parent link="exo_upper_arm"/><child link="exo_elbow_link"/><origin xyz="0.03 0.02 -0.21" rpy="0 0 0"/><axis xyz="0.149746 -0.968355 0.199661"/><limit lower="-0.3" upper="2.8" effort="50" velocity="3"/></joint>
  <joint name="exo_forearm_roll" type="revolute"><parent link="exo_elbow_link"/><child link="exo_forearm"/><origin xyz="0.0 0.03 -0.09" rpy="0 0 0"/><axis xyz="-0.100357 0.150535 -0.983498"/><limit lower="-2.9" upper="2.9" effort="50" velocity="3"/></joint>
  <joint name="exo_wrist_1" type="revolute"><parent link="exo_forearm"/><child link="exo_wrist_link"/><origin xyz="0.025 0.0 -0.18" rpy="0 0 0"/><axis xyz="0.955994 0.251577 -0.150946"/><limit lower="-2.9" upper="2.9" effort="50" velocity="3"/></joint>
  <joint name="exo_wrist_2" type="revolute"><parent link="exo_wrist_link"/><child link="exo_handle_link"/><origin xyz="0.0 0.03 -0.04" rpy="0 0 0"/><axis xyz="0.199502 -0.947634 0.249377"/><limit lower="-2.9" upper="2.9" effort="50" velocity="3"/></joint>
  <joint name="exo_handle_fixed" type="fixed"><parent link="exo_handle_link"/><child link="exo_handle"/><origin xyz="0 0 -0.045" rpy="0 0 0"/></joint>
</robot>
