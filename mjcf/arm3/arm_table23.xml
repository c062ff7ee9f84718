<!-- Anchored planar 3-link arm of Ali (2006), Table 2.3: links 3, 2, 1.
     Provenance of every number: README.md beside this file. -->
<mujoco model="arm3_table23">
  <include file="arm_defaults.xml"/>
  <!-- implicitfast keeps the stiff velocity servos stable -->
  <option integrator="implicitfast"/>
  <worldbody>
    <body name="base" childclass="arm">
      <geom name="mount" class="visual" type="cylinder" size="0.25 0.06"/>
      <site name="base"/>
      <body name="link1">
        <joint name="theta1"/>
        <geom name="link1_mount" class="visual" fromto="0 0 0 0.25 0 0"/>
        <geom name="link1" fromto="0.25 0 0 3 0 0"/>
        <body name="link2" pos="3 0 0">
          <joint name="theta2"/>
          <site name="elbow1"/>
          <geom name="link2" fromto="0 0 0 2 0 0"/>
          <body name="link3" pos="2 0 0">
            <joint name="theta3"/>
            <site name="elbow2"/>
            <geom name="link3" fromto="0 0 0 1 0 0"/>
            <site name="tip" pos="1 0 0"/>
            <!-- the thesis's (x1, x2): the tip, unless a scenario variant moves it -->
            <site name="end_effector" pos="1 0 0"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <general class="accel" name="theta1" joint="theta1"/>
    <general class="accel" name="theta2" joint="theta2"/>
    <general class="accel" name="theta3" joint="theta3"/>
  </actuator>
</mujoco>
