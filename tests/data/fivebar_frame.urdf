<?xml version="1.0"?>
<robot name="fivebar_frame">
  <link name="base"></link>
  <link name="prox1"><inertial><origin xyz="-0.015 0.04 0"/><mass value="0.12"/><inertia ixx="8e-05" ixy="0" ixz="0" iyy="3e-05" iyz="0" izz="0.0001"/></inertial></link>
  <link name="dist1"><inertial><origin xyz="0.04 0.035 0"/><mass value="0.1"/><inertia ixx="5e-05" ixy="0" ixz="0" iyy="6e-05" iyz="0" izz="0.0001"/></inertial></link>
  <link name="loop1_link"><inertial><origin xyz="0.005 0 0"/><mass value="0.02"/><inertia ixx="2e-06" ixy="0" ixz="0" iyy="2e-06" iyz="0" izz="3e-06"/></inertial></link>
  <link name="closure_a"></link>
  <link name="closure_b"></link>
  <link name="prox2"><inertial><origin xyz="0.015 0.04 0"/><mass value="0.12"/><inertia ixx="8e-05" ixy="0" ixz="0" iyy="3e-05" iyz="0" izz="0.0001"/></inertial></link>
  <link name="dist2"><inertial><origin xyz="-0.04 0.035 0"/><mass value="0.1"/><inertia ixx="5e-05" ixy="0" ixz="0" iyy="6e-05" iyz="0" izz="0.0001"/></inertial></link>
  <joint name="mot1" type="revolute"><parent link="base"/><child link="prox1"/><origin xyz="-0.05 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-3.14" upper="3.14" effort="1" velocity="20"/></joint>
  <joint name="free1" type="revolute"><parent link="prox1"/><child link="dist1"/><origin xyz="-0.03 0.08 0" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-3.14" upper="3.14" effort="1" velocity="20"/></joint>
  <joint name="loop1" type="revolute"><parent link="dist1"/><child link="loop1_link"/><origin xyz="0.08 0.07 0" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-3.14" upper="3.14" effort="1" velocity="20"/></joint>
  <joint name="closedloop1_A" type="fixed"><parent link="loop1_link"/><child link="closure_a"/><origin xyz="0 0 0" rpy="0 0 0"/></joint>
  <joint name="mot2" type="revolute"><parent link="base"/><child link="prox2"/><origin xyz="0.05 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-3.14" upper="3.14" effort="1" velocity="20"/></joint>
  <joint name="free2" type="revolute"><parent link="prox2"/><child link="dist2"/><origin xyz="0.03 0.08 0" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-3.14" upper="3.14" effort="1" velocity="20"/></joint>
  <joint name="closedloop1_B" type="fixed"><parent link="dist2"/><child link="closure_b"/><origin xyz="-0.08 0.07 0" rpy="0 0 0"/></joint>
</robot>
