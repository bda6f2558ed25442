<?xml version="1.0"?>
<!-- A desktop delta haptic device (Novint Falcon / Force Dimension omega.3 class), spanning tree.
     Three motor arms at 120 deg about world z (base plane z = 0, the platform above it, gravity -z).
     Each arm (length L_a = 0.100 m) ends in an elbow; the leg's parallelogram (a pair of rods of
     length L_b = 0.170 m with ball joints) is modelled as ONE rod with the pair's mass on a
     universal joint at the elbow (two revolutes in series, a massless cross between them); the
     platform-side balls are the sidecar's point loops (rod end = platform attachment point). The
     platform rides on massless prismatic x, y, z joints: its rotation is zero by construction,
     which is what the parallelograms' own loops enforce on a real delta (a modelling equivalence:
     see delta.toml for what it neglects).
     Geometry (a documented choice sized to the Falcon's 4 in cube workspace): motor axes at
     R = 0.080 m from the axis, platform attachment points at r = 0.030 m.
     Masses (documented choices): arm 40 g (aluminium, 100 x 10 x 10 mm), rod pair 16 g
     (2 x 8 g carbon-fibre rods), platform with handle 60 g. Units: SI. -->
<robot name="delta_haptic">
  <link name="base"/>
  <!-- leg 0: radial direction at 0 deg -->
  <joint name="motor_0" type="revolute">
    <parent link="base"/><child link="arm_0"/>
    <origin xyz="0.080000000000 0.000000000000 0" rpy="0 0 0.000000000000"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1.2" upper="1.5" effort="10" velocity="20"/>
  </joint>
  <link name="arm_0">
    <inertial><origin xyz="0.05 0 0"/><mass value="0.04"/>
      <inertia ixx="6.666667e-07" iyy="3.366667e-05" izz="3.366667e-05" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="elbow_0_a" type="revolute">
    <parent link="arm_0"/><child link="cross_0"/>
    <origin xyz="0.1 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="0" velocity="50"/>
  </joint>
  <link name="cross_0"/>
  <joint name="elbow_0_b" type="revolute">
    <parent link="cross_0"/><child link="rod_0"/>
    <origin xyz="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="0" velocity="50"/>
  </joint>
  <link name="rod_0">
    <inertial><origin xyz="0 0 0.085"/><mass value="0.016"/>
      <inertia ixx="3.866667e-05" iyy="3.866667e-05" izz="2.666667e-07" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="rod_0_end_fixed" type="fixed">
    <parent link="rod_0"/><child link="rod_0_end"/><origin xyz="0 0 0.17"/>
  </joint>
  <link name="rod_0_end"/>
  <!-- leg 1: radial direction at 120 deg -->
  <joint name="motor_1" type="revolute">
    <parent link="base"/><child link="arm_1"/>
    <origin xyz="-0.040000000000 0.069282032303 0" rpy="0 0 2.094395102393"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1.2" upper="1.5" effort="10" velocity="20"/>
  </joint>
  <link name="arm_1">
    <inertial><origin xyz="0.05 0 0"/><mass value="0.04"/>
      <inertia ixx="6.666667e-07" iyy="3.366667e-05" izz="3.366667e-05" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="elbow_1_a" type="revolute">
    <parent link="arm_1"/><child link="cross_1"/>
    <origin xyz="0.1 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="0" velocity="50"/>
  </joint>
  <link name="cross_1"/>
  <joint name="elbow_1_b" type="revolute">
    <parent link="cross_1"/><child link="rod_1"/>
    <origin xyz="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="0" velocity="50"/>
  </joint>
  <link name="rod_1">
    <inertial><origin xyz="0 0 0.085"/><mass value="0.016"/>
      <inertia ixx="3.866667e-05" iyy="3.866667e-05" izz="2.666667e-07" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="rod_1_end_fixed" type="fixed">
    <parent link="rod_1"/><child link="rod_1_end"/><origin xyz="0 0 0.17"/>
  </joint>
  <link name="rod_1_end"/>
  <!-- leg 2: radial direction at 240 deg -->
  <joint name="motor_2" type="revolute">
    <parent link="base"/><child link="arm_2"/>
    <origin xyz="-0.040000000000 -0.069282032303 0" rpy="0 0 4.188790204786"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1.2" upper="1.5" effort="10" velocity="20"/>
  </joint>
  <link name="arm_2">
    <inertial><origin xyz="0.05 0 0"/><mass value="0.04"/>
      <inertia ixx="6.666667e-07" iyy="3.366667e-05" izz="3.366667e-05" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="elbow_2_a" type="revolute">
    <parent link="arm_2"/><child link="cross_2"/>
    <origin xyz="0.1 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="0" velocity="50"/>
  </joint>
  <link name="cross_2"/>
  <joint name="elbow_2_b" type="revolute">
    <parent link="cross_2"/><child link="rod_2"/>
    <origin xyz="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="0" velocity="50"/>
  </joint>
  <link name="rod_2">
    <inertial><origin xyz="0 0 0.085"/><mass value="0.016"/>
      <inertia ixx="3.866667e-05" iyy="3.866667e-05" izz="2.666667e-07" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="rod_2_end_fixed" type="fixed">
    <parent link="rod_2"/><child link="rod_2_end"/><origin xyz="0 0 0.17"/>
  </joint>
  <link name="rod_2_end"/>
  <!-- the platform on massless prismatic x, y, z joints (translation only) -->
  <joint name="platform_x" type="prismatic">
    <parent link="base"/><child link="slider_x"/><axis xyz="1 0 0"/>
    <limit lower="-0.3" upper="0.3" effort="0" velocity="5"/>
  </joint>
  <link name="slider_x"/>
  <joint name="platform_y" type="prismatic">
    <parent link="slider_x"/><child link="slider_y"/><axis xyz="0 1 0"/>
    <limit lower="-0.3" upper="0.3" effort="0" velocity="5"/>
  </joint>
  <link name="slider_y"/>
  <joint name="platform_z" type="prismatic">
    <parent link="slider_y"/><child link="platform"/><axis xyz="0 0 1"/>
    <limit lower="-0.3" upper="0.5" effort="0" velocity="5"/>
  </joint>
  <link name="platform">
    <inertial><origin xyz="0 0 0"/><mass value="0.06"/>
      <inertia ixx="2.250000e-05" iyy="2.250000e-05" izz="3.600000e-05" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="platform_att_0_fixed" type="fixed">
    <parent link="platform"/><child link="platform_att_0"/><origin xyz="0.030000000000 0.000000000000 0"/>
  </joint>
  <link name="platform_att_0"/>
  <joint name="platform_att_1_fixed" type="fixed">
    <parent link="platform"/><child link="platform_att_1"/><origin xyz="-0.015000000000 0.025980762114 0"/>
  </joint>
  <link name="platform_att_1"/>
  <joint name="platform_att_2_fixed" type="fixed">
    <parent link="platform"/><child link="platform_att_2"/><origin xyz="-0.015000000000 -0.025980762114 0"/>
  </joint>
  <link name="platform_att_2"/>
  <joint name="handle_fixed" type="fixed">
    <parent link="platform"/><child link="handle_tip"/><origin xyz="0 0 0.04"/>
  </joint>
  <link name="handle_tip"/>
</robot>
