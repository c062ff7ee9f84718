<!-- Ali (2006), chapter 4, Table 4.1: two planar 3-link arms (links 3, 3, 2)
     holding a rigid bar of length l = 2.6. Arm 1's base at the origin, arm 2's
     at x = d = 6.6 (a reconstruction: scenario dual-arm-bar.toml says why). The
     bar is a planar body (slides x, y and a hinge about z) pinned to each tip by
     a connect equality: its length is held, its tilt is free, and whether the
     chain closes is measured, never assumed. -->
<mujoco model="dual-arm-bar">
  <include file="arm_defaults.xml"/>
  <!-- a closed chain holds far better under the discrete integrator than
       under implicitfast, at the same cost per step -->
  <option integrator="discrete"/>
  <worldbody>
    <body name="arm1_base" childclass="arm">
      <geom name="arm1_mount" class="visual" type="cylinder" size="0.25 0.06"/>
      <site name="arm1_base"/>
      <body name="arm1_link1">
        <joint name="arm1_theta1"/>
        <geom name="arm1_link1" fromto="0 0 0 3 0 0"/>
        <body name="arm1_link2" pos="3 0 0">
          <joint name="arm1_theta2"/>
          <site name="arm1_elbow1"/>
          <geom name="arm1_link2" fromto="0 0 0 3 0 0"/>
          <body name="arm1_link3" pos="3 0 0">
            <joint name="arm1_theta3"/>
            <site name="arm1_elbow2"/>
            <geom name="arm1_link3" fromto="0 0 0 2 0 0"/>
            <site name="arm1_tip" pos="2 0 0"/>
            <site name="arm1_end_effector" pos="2 0 0"/>
          </body>
        </body>
      </body>
    </body>
    <body name="arm2_base" pos="6.6 0 0" childclass="arm">
      <geom name="arm2_mount" class="visual" type="cylinder" size="0.25 0.06"/>
      <site name="arm2_base"/>
      <body name="arm2_link1">
        <joint name="arm2_theta1"/>
        <geom name="arm2_link1" fromto="0 0 0 3 0 0"/>
        <body name="arm2_link2" pos="3 0 0">
          <joint name="arm2_theta2"/>
          <site name="arm2_elbow1"/>
          <geom name="arm2_link2" fromto="0 0 0 3 0 0"/>
          <body name="arm2_link3" pos="3 0 0">
            <joint name="arm2_theta3"/>
            <site name="arm2_elbow2"/>
            <geom name="arm2_link3" fromto="0 0 0 2 0 0"/>
            <site name="arm2_tip" pos="2 0 0"/>
            <site name="arm2_end_effector" pos="2 0 0"/>
          </body>
        </body>
      </body>
    </body>
    <!-- the bar, centred between the tips of Table 4.1: (2, 5.196) and (4.6, 5.196) -->
    <body name="bar" pos="3.3 5.196152422706632 0">
      <joint name="bar_x" type="slide" axis="1 0 0"/>
      <joint name="bar_y" type="slide" axis="0 1 0"/>
      <joint name="bar_yaw" type="hinge" axis="0 0 1"/>
      <geom name="bar" type="box" size="1.3 0.04 0.04" density="100" rgba="0.85 0.7 0.2 1"/>
      <site name="bar_end1" pos="-1.3 0 0"/>
      <site name="bar_end2" pos="1.3 0 0"/>
    </body>
  </worldbody>
  <contact>
    <!-- each tip holds its end of the bar: the grip is the connect below, not a contact -->
    <exclude body1="bar" body2="arm1_link3"/>
    <exclude body1="bar" body2="arm2_link3"/>
  </contact>
  <equality>
    <connect name="grip1" site1="bar_end1" site2="arm1_tip"/>
    <connect name="grip2" site1="bar_end2" site2="arm2_tip"/>
  </equality>
  <actuator>
    <general class="accel" name="arm1_theta1" joint="arm1_theta1"/>
    <general class="accel" name="arm1_theta2" joint="arm1_theta2"/>
    <general class="accel" name="arm1_theta3" joint="arm1_theta3"/>
    <general class="accel" name="arm2_theta1" joint="arm2_theta1"/>
    <general class="accel" name="arm2_theta2" joint="arm2_theta2"/>
    <general class="accel" name="arm2_theta3" joint="arm2_theta3"/>
  </actuator>
</mujoco>
