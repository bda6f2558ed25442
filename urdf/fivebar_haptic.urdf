<?xml version="1.0"?>
<!--
  Five-dof haptic mechanism of Vlachos & Papadopoulos (urological training simulator):
  a planar two-dof five-bar linkage carrying a three-dof spherical wrist and the endoscope.

  Frames and units: SI (m, kg, kg m^2, rad). The five-bar moves in the world x-y plane, the
  patient's plane of symmetry, which is VERTICAL: gravity is -y (declared in the sidecar
  fivebar_haptic.toml, since URDF has no gravity element). Every five-bar joint turns about z.

  URDF holds a tree, so the loop is cut at the distal-distal joint: the left chain carries the
  wrist; the right chain ends in the link "distal_right_tip". The sidecar file declares the loop
  closure "distal_left_tip" == "distal_right_tip" (origins coincide).

  Geometry (chosen by a sweep of the planar five-bar Jacobian condition number over the paper's
  0.1 m x 0.1 m task workspace, centred at (0, 0.16) m, elbows-out assembly mode):
    base separation d = 0.04 m, proximal links l1 = 0.12 m, distal links l2 = 0.18 m.
    Over the workspace cond(dp/dq) <= 1.3 and the elbow angles stay within 87..143 deg of straight,
    far from the singular (folded or stretched) configurations.

  Masses and inertias: light aluminium bar links, 12 mm x 5 mm section (2700 kg/m^3), plus
  bearings, capstan drums and fasteners (the "+" terms below), as in the low-mass design the paper
  describes (its refs. [14], [15]). Slender-bar inertia m (L^2 + w^2)/12 about the centre of mass.
    proximal: bar 0.016 kg + drum sector and bearing housing 0.029 kg = 0.045 kg
    distal:   bar 0.024 kg + elbow and end bearings 0.036 kg       = 0.060 kg
    wrist yaw gimbal:   0.035 kg (fork plus the pitch motor, a 16 mm coreless DC motor)
    wrist pitch gimbal: 0.030 kg (ring plus the roll motor)
    endoscope: a 0.26 m mock endoscope (tube and handle) of 0.090 kg, from 0.10 m behind the wrist
               centre to its tip 0.16 m ahead, centre of mass 0.03 m ahead of the wrist centre.
  Motor and drive parameters (torque constant, amplifier gain, rotor inertia, capstan ratio,
  peak/continuous torque) are in the sidecar file; the reflected rotor inertia J_rotor N^2 becomes
  Pinocchio's armature of each actuated joint.
-->
<robot name="fivebar_haptic">
  <link name="base_link"/>

  <!-- ============ left chain: motor 1, proximal, elbow (passive), distal, wrist ============ -->
  <joint name="motor_left" type="revolute">
    <parent link="base_link"/>
    <child link="proximal_left"/>
    <origin xyz="-0.02 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="1.75" upper="4.01" effort="1.22" velocity="20"/>
  </joint>
  <link name="proximal_left">
    <inertial>
      <origin xyz="0.06 0 0" rpy="0 0 0"/>
      <mass value="0.045"/>
      <inertia ixx="1.08e-06" ixy="0" ixz="0" iyy="5.454e-05" iyz="0" izz="5.454e-05"/>
    </inertial>
    <visual><origin xyz="0.06 0 0"/><geometry><box size="0.12 0.012 0.005"/></geometry></visual>
  </link>

  <joint name="elbow_left" type="revolute">
    <parent link="proximal_left"/>
    <child link="distal_left"/>
    <origin xyz="0.12 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.05" upper="-0.09" effort="0" velocity="40"/>
  </joint>
  <link name="distal_left">
    <inertial>
      <origin xyz="0.09 0 0" rpy="0 0 0"/>
      <mass value="0.060"/>
      <inertia ixx="1.44e-06" ixy="0" ixz="0" iyy="1.627e-04" iyz="0" izz="1.627e-04"/>
    </inertial>
    <visual><origin xyz="0.09 0 0"/><geometry><box size="0.18 0.012 0.005"/></geometry></visual>
  </link>
  <!-- the five-bar endpoint, as seen from the left chain: one side of the loop closure -->
  <joint name="distal_left_tip_joint" type="fixed">
    <parent link="distal_left"/>
    <child link="distal_left_tip"/>
    <origin xyz="0.18 0 0" rpy="0 0 0"/>
  </joint>
  <link name="distal_left_tip"/>

  <!-- ============ spherical wrist at the five-bar endpoint: yaw (Z'), pitch (Y'), roll (X') ======
       The yaw origin turns back the distal link's angle at the home pose (42.16 deg), so that the
       wrist is near zero there and the endoscope axis X' points along world +x. -->
  <joint name="wrist_yaw" type="revolute">
    <parent link="distal_left_tip"/>
    <child link="wrist_yaw_link"/>
    <origin xyz="0 0 0" rpy="0 0 -0.735869"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.309" upper="1.309" effort="0.21" velocity="20"/>
  </joint>
  <link name="wrist_yaw_link">
    <inertial>
      <origin xyz="0 0 0.01" rpy="0 0 0"/>
      <mass value="0.035"/>
      <inertia ixx="6.0e-06" ixy="0" ixz="0" iyy="6.0e-06" iyz="0" izz="4.0e-06"/>
    </inertial>
  </link>

  <joint name="wrist_pitch" type="revolute">
    <parent link="wrist_yaw_link"/>
    <child link="wrist_pitch_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.7854" upper="0.7854" effort="0.21" velocity="20"/>
  </joint>
  <link name="wrist_pitch_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.030"/>
      <inertia ixx="4.0e-06" ixy="0" ixz="0" iyy="4.0e-06" iyz="0" izz="4.0e-06"/>
    </inertial>
  </link>

  <joint name="wrist_roll" type="revolute">
    <parent link="wrist_pitch_link"/>
    <child link="endoscope"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.3161" upper="3.3161" effort="0.21" velocity="30"/>
  </joint>
  <link name="endoscope">
    <inertial>
      <origin xyz="0.03 0 0" rpy="0 0 0"/>
      <mass value="0.090"/>
      <inertia ixx="7.2e-07" ixy="0" ixz="0" iyy="5.07e-04" iyz="0" izz="5.07e-04"/>
    </inertial>
    <visual><origin xyz="0.03 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.004" length="0.26"/></geometry></visual>
  </link>
  <!-- the tool-tip frame, 0.16 m ahead of the wrist centre along X' -->
  <joint name="tool_tip_joint" type="fixed">
    <parent link="endoscope"/>
    <child link="tool_tip"/>
    <origin xyz="0.16 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tool_tip"/>

  <!-- ============ right chain: motor 2, proximal, elbow (passive), distal ============ -->
  <joint name="motor_right" type="revolute">
    <parent link="base_link"/>
    <child link="proximal_right"/>
    <origin xyz="0.02 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.87" upper="1.39" effort="1.22" velocity="20"/>
  </joint>
  <link name="proximal_right">
    <inertial>
      <origin xyz="0.06 0 0" rpy="0 0 0"/>
      <mass value="0.045"/>
      <inertia ixx="1.08e-06" ixy="0" ixz="0" iyy="5.454e-05" iyz="0" izz="5.454e-05"/>
    </inertial>
    <visual><origin xyz="0.06 0 0"/><geometry><box size="0.12 0.012 0.005"/></geometry></visual>
  </link>

  <joint name="elbow_right" type="revolute">
    <parent link="proximal_right"/>
    <child link="distal_right"/>
    <origin xyz="0.12 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.09" upper="3.05" effort="0" velocity="40"/>
  </joint>
  <link name="distal_right">
    <inertial>
      <origin xyz="0.09 0 0" rpy="0 0 0"/>
      <mass value="0.060"/>
      <inertia ixx="1.44e-06" ixy="0" ixz="0" iyy="1.627e-04" iyz="0" izz="1.627e-04"/>
    </inertial>
    <visual><origin xyz="0.09 0 0"/><geometry><box size="0.18 0.012 0.005"/></geometry></visual>
  </link>
  <joint name="distal_right_tip_joint" type="fixed">
    <parent link="distal_right"/>
    <child link="distal_right_tip"/>
    <origin xyz="0.18 0 0" rpy="0 0 0"/>
  </joint>
  <link name="distal_right_tip"/>
</robot>
