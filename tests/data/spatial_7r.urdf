<?xml version="1.0"?>
<robot name="spatial_7r">
  <link name="base"></link>
  <link name="l1"><inertial><origin xyz="0.03 0.01 0.02"/><mass value="0.060000000000000005"/><inertia ixx="2e-05" ixy="0" ixz="0" iyy="3e-05" iyz="0" izz="2.5e-05"/></inertial></link>
  <joint name="r1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-3.14" upper="3.14" effort="1" velocity="20"/></joint>
  <link name="l2"><inertial><origin xyz="0.03 0.01 0.02"/><mass value="0.07"/><inertia ixx="2e-05" ixy="0" ixz="0" iyy="3e-05" iyz="0" izz="2.5e-05"/></inertial></link>
  <joint name="r2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0 0 0.1" rpy="0.2 0 0.5"/><axis xyz="0 1 0"/><limit lower="-3.14" upper="3.14" effort="1" velocity="20"/></joint>
  <link name="l3"><inertial><origin xyz="0.03 0.01 0.02"/><mass value="0.08"/><inertia ixx="2e-05" ixy="0" ixz="0" iyy="3e-05" iyz="0" izz="2.5e-05"/></inertial></link>
  <joint name="r3" type="revolute"><parent link="l2"/><child link="l3"/><origin xyz="0.1 0 0.02" rpy="0.3 0 0.4"/><axis xyz="1 0 0"/><limit lower="-3.14" upper="3.14" effort="1" velocity="20"/></joint>
  <link name="l4"><inertial><origin xyz="0.03 0.01 0.02"/><mass value="0.09"/><inertia ixx="2e-05" ixy="0" ixz="0" iyy="3e-05" iyz="0" izz="2.5e-05"/></inertial></link>
  <joint name="r4" type="revolute"><parent link="l3"/><child link="l4"/><origin xyz="0.02 0.1 0" rpy="0.4 0 0.3"/><axis xyz="0 0.6 0.8"/><limit lower="-3.14" upper="3.14" effort="1" velocity="20"/></joint>
  <link name="l5"><inertial><origin xyz="0.03 0.01 0.02"/><mass value="0.1"/><inertia ixx="2e-05" ixy="0" ixz="0" iyy="3e-05" iyz="0" izz="2.5e-05"/></inertial></link>
  <joint name="r5" type="revolute"><parent link="l4"/><child link="l5"/><origin xyz="0 0.03 0.1" rpy="0.5 0 0.2"/><axis xyz="0.8 0 0.6"/><limit lower="-3.14" upper="3.14" effort="1" velocity="20"/></joint>
  <link name="l6"><inertial><origin xyz="0.03 0.01 0.02"/><mass value="0.11"/><inertia ixx="2e-05" ixy="0" ixz="0" iyy="3e-05" iyz="0" izz="2.5e-05"/></inertial></link>
  <joint name="r6" type="revolute"><parent link="l5"/><child link="l6"/><origin xyz="0.1 -0.02 0" rpy="0.6 0 0.1"/><axis xyz="0 1 0"/><limit lower="-3.14" upper="3.14" effort="1" velocity="20"/></joint>
  <link name="l7"><inertial><origin xyz="0.03 0.01 0.02"/><mass value="0.12000000000000001"/><inertia ixx="2e-05" ixy="0" ixz="0" iyy="3e-05" iyz="0" izz="2.5e-05"/></inertial></link>
  <joint name="r7" type="revolute"><parent link="l6"/><child link="l7"/><origin xyz="-0.02 0.05 0.08" rpy="0.7 0 0.0"/><axis xyz="0.6 0.8 0"/><limit lower="-3.14" upper="3.14" effort="1" velocity="20"/></joint>
  <link name="tip"></link>

  <joint name="tip_fixed" type="fixed"><parent link="l7"/><child link="tip"/><origin xyz="0.05 0.02 0.03" rpy="0.3 -0.2 0.5"/></joint>
  <link name="anchor"></link>
  <joint name="anchor_fixed" type="fixed"><parent link="base"/><child link="anchor"/><origin xyz="0.23197534913064866 0.16327764013559382 0.29094979900346141" rpy="-3.0662513639412796 -0.46293248259692255 0.73511122386468253"/></joint>
</robot>
