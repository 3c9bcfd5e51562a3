<?xml version="1.0"?>
<!-- PR2 torso and right arm, written for Funnel from the joint table in the public
     pr2_description package (origins, axes, limits; all rpy are zero). No meshes. -->
<robot name="pr2_right_arm">
  <link name="base_footprint"/>
  <link name="base_link"/>
  <link name="torso_lift_link"/>
  <link name="r_shoulder_pan_link"/>
  <link name="r_shoulder_lift_link"/>
  <link name="r_upper_arm_roll_link"/>
  <link name="r_upper_arm_link"/>
  <link name="r_elbow_flex_link"/>
  <link name="r_forearm_roll_link"/>
  <link name="r_forearm_link"/>
  <link name="r_wrist_flex_link"/>
  <link name="r_wrist_roll_link"/>
  <link name="r_gripper_palm_link"/>
  <link name="r_gripper_tool_frame"/>
  <link name="r_gripper_l_finger_link"/>
  <joint name="base_footprint_joint" type="fixed">
    <origin xyz="0 0 0.051" rpy="0 0 0"/>
    <parent link="base_footprint"/>
    <child link="base_link"/>
  </joint>
  <joint name="torso_lift_joint" type="prismatic">
    <origin xyz="-0.05 0 0.739675" rpy="0 0 0"/>
    <parent link="base_link"/>
    <child link="torso_lift_link"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="0.33" effort="30" velocity="3.0"/>
  </joint>
  <joint name="r_shoulder_pan_joint" type="revolute">
    <origin xyz="0 -0.188 0" rpy="0 0 0"/>
    <parent link="torso_lift_link"/>
    <child link="r_shoulder_pan_link"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.2854" upper="0.7146" effort="30" velocity="3.0"/>
  </joint>
  <joint name="r_shoulder_lift_joint" type="revolute">
    <origin xyz="0.1 0 0" rpy="0 0 0"/>
    <parent link="r_shoulder_pan_link"/>
    <child link="r_shoulder_lift_link"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.5236" upper="1.3963" effort="30" velocity="3.0"/>
  </joint>
  <joint name="r_upper_arm_roll_joint" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="r_shoulder_lift_link"/>
    <child link="r_upper_arm_roll_link"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.9" upper="0.8" effort="30" velocity="3.0"/>
  </joint>
  <joint name="r_upper_arm_joint" type="fixed">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="r_upper_arm_roll_link"/>
    <child link="r_upper_arm_link"/>
  </joint>
  <joint name="r_elbow_flex_joint" type="revolute">
    <origin xyz="0.4 0 0" rpy="0 0 0"/>
    <parent link="r_upper_arm_link"/>
    <child link="r_elbow_flex_link"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.3213" upper="0" effort="30" velocity="3.0"/>
  </joint>
  <joint name="r_forearm_roll_joint" type="continuous">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="r_elbow_flex_link"/>
    <child link="r_forearm_roll_link"/>
    <axis xyz="1 0 0"/>
    <limit effort="30" velocity="3.6"/>
  </joint>
  <joint name="r_forearm_joint" type="fixed">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="r_forearm_roll_link"/>
    <child link="r_forearm_link"/>
  </joint>
  <joint name="r_wrist_flex_joint" type="revolute">
    <origin xyz="0.321 0 0" rpy="0 0 0"/>
    <parent link="r_forearm_link"/>
    <child link="r_wrist_flex_link"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.18" upper="0" effort="30" velocity="3.0"/>
  </joint>
  <joint name="r_wrist_roll_joint" type="continuous">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="r_wrist_flex_link"/>
    <child link="r_wrist_roll_link"/>
    <axis xyz="1 0 0"/>
    <limit effort="30" velocity="3.6"/>
  </joint>
  <joint name="r_gripper_palm_joint" type="fixed">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="r_wrist_roll_link"/>
    <child link="r_gripper_palm_link"/>
  </joint>
  <joint name="r_gripper_tool_joint" type="fixed">
    <origin xyz="0.18 0 0" rpy="0 0 0"/>
    <parent link="r_gripper_palm_link"/>
    <child link="r_gripper_tool_frame"/>
  </joint>
  <!-- The gripper's actuated joint (its other finger joints mimic this one). -->
  <joint name="r_gripper_l_finger_joint" type="revolute">
    <origin xyz="0.07691 0.01 0" rpy="0 0 0"/>
    <parent link="r_gripper_palm_link"/>
    