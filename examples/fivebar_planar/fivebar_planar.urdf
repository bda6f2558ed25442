<?xml version="1.0"?>
<!--
  A second mechanism for the generic loader: a plain planar five-bar (no wrist), larger than the
  built-in device, lying in the horizontal x-y plane (gravity -z, so it does no work).
  Base separation 0.06 m, proximal links 0.10 m, distal links 0.15 m; aluminium bars with bearings.
  The tree is cut at the distal-distal joint; fivebar_planar.toml declares the closure.
-->
<robot name="fivebar_planar">
  <link name="base"/>

  <joint name="motor_a" type="revolute">
    <parent link="base"/><child link="proximal_a"/>
    <origin xyz="-0.03 0 0"/><axis xyz="0 0 1"/>
    <limit lower="1.2" upper="3.6" effort="1" velocity="20"/>
  </joint>
  <link name="proximal_a">
    <inertial><origin xyz="0.05 0 0"/><mass value="0.05"/>
      <inertia ixx="1e-6" ixy="0" ixz="0" iyy="4.2e-5" iyz="0" izz="4.2e-5"/></inertial>
  </link>
  <joint name="elbow_a" type="revolute">
    <parent link="proximal_a"/><child link="distal_a"/>
    <origin xyz="0.10 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.1" upper="-0.05" effort="0" velocity="40"/>
  </joint>
  <link name="distal_a">
    <inertial><origin xyz="0.075 0 0"/><mass value="0.06"/>
      <inertia ixx="1e-6" ixy="0" ixz="0" iyy="1.13e-4" iyz="0" izz="1.13e-4"/></inertial>
  </link>
  <joint name="tip_a_joint" type="fixed">
    <parent link="distal_a"/><child link="tip_a"/><origin xyz="0.15 0 0"/>
  </joint>
  <link name="tip_a"/>

  <joint name="motor_b" type="revolute">
    <parent link="base"/><child link="proximal_b"/>
    <origin xyz="0.03 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-0.5" upper="1.9" effort="1" velocity="20"/>
  </joint>
  <link name="proximal_b">
    <inertial><origin xyz="0.05 0 0"/><mass value="0.05"/>
      <inertia ixx="1e-6" ixy="0" ixz="0" iyy="4.2e-5" iyz="0" izz="4.2e-5"/></inertial>
  </link>
  <joint name="elbow_b" type="revolute">
    <parent link="proximal_b"/><child link="distal_b"/>
    <origin xyz="0.10 0 0"/><axis xyz="0 0 1"/>
    <limit lower="0.05" upper="3.1" effort="0" velocity="40"/>
  </joint>
  <link name="distal_b">
    <inertial><origin xyz="0.075 0 0"/><mass value="0.06"/>
      <inertia ixx="1e-6" ixy="0" ixz="0" iyy="1.13e-4" iyz="0" izz="1.13e-4"/></inertial>
  </link>
  <joint name="tip_b_joint" type="fixed">
    <parent link="distal_b"/><child link="tip_b"/><origin xyz="0.15 0 0"/>
  </joint>
  <link name="tip_b"/>
</robot>
