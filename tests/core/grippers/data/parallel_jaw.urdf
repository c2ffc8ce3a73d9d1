<?xml version="1.0"?>
<!-- URDF copy of graspstudio's parametric parallel_jaw gripper (defaults: 85 mm opening, 45 mm fingers).
     base_link origin = back face of the palm; +z = approach (towards the fingertips); +x = closing axis. -->
<robot name="parallel_jaw_urdf">
  <mujoco>
    <compiler discardvisual="false" fusestatic="false"/>
  </mujoco>
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.01"/>
      <mass value="0.4"/>
      <inertia ixx="3.333e-05" ixy="0" ixz="0" iyy="3.534e-04" iyz="0" izz="3.701e-04"/>
    </inertial>
    <collision name="palm">
      <origin xyz="0 0 0.01"/>
      <geometry><box size="0.101 0.03 0.02"/></geometry>
    </collision>
  </link>
  <link name="right_finger">
    <inertial>
      <origin xyz="0.004 0 0.0225"/>
      <mass value="0.03"/>
      <inertia ixx="6.063e-06" ixy="0" ixz="0" iyy="5.223e-06" iyz="0" izz="1.16e-06"/>
    </inertial>
    <collision name="right_pad">
      <origin xyz="0.004 0 0.0225"/>
      <geometry><box size="0.008 0.02 0.045"/></geometry>
    </collision>
  </link>
  <link name="left_finger">
    <inertial>
      <origin xyz="-0.004 0 0.0225"/>
      <mass value="0.03"/>
      <inertia ixx="6.063e-06" ixy="0" ixz="0" iyy="5.223e-06" iyz="0" izz="1.16e-06"/>
    </inertial>
    <collision name="left_pad">
      <origin xyz="-0.004 0 0.0225"/>
      <geometry><box size="0.008 0.02 0.045"/></geometry>
    </collision>
  </link>
  <!-- q = inward travel from fully open (0) to touching at the centre (0.0425) -->
  <joint name="right_finger_joint" type="prismatic">
    <parent link="base_link"/><child link="right_finger"/>
    <origin xyz="0.0425 0 0.02"/>
    <axis xyz="-1 0 0"/>
    <limit lower="0" upper="0.0425" effort="20" velocity="0.2"/>
    <dynamics damping="1.0"/>
  </joint>
  <joint name="left_finger_joint" type="prismatic">
    <parent link="base_link"/><child link="left_finger"/>
    <origin xyz="-0.0425 0 0.02"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="0.0425" effort="20" velocity="0.2"/>
    <dynamics damping="1.0"/>
    <mimic joint="right_finger_joint" multiplier="1" offset="0"/>
  </joint>
</robot>
