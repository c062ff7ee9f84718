<!-- Differential-drive mobile manipulator on real wheels (Ali (2006), chapter 5;
     the "wheeled" variant): free-joint chassis, two driven hinge wheels on an axle
     of length L = 2, two frictionless casters, a 2-link arm (l1 = l2 = 2,
     Tables 5.1-5.2) mounted l_G = 1 ahead of the axle midpoint G. -->
<mujoco model="diffdrive-wheeled">
  <include file="mobile_defaults.xml"/>
  <worldbody>
    <body name="chassis" pos="0 0 0.5">
      <freejoint name="chassis"/>
      <site name="G" size="0.05" group="3"/>
      <geom name="chassis" class="chassis" pos="0.5 0 0.15" size="1.3 0.75 0.2" mass="100"/>
      <geom name="caster_front" class="caster" pos="1.5 0 -0.3"/>
      <geom name="caster_rear" class="caster" pos="-0.5 0 -0.3"/>
      <geom name="post" class="visual" type="cylinder" pos="1 0 0.5" size="0.1 0.15"/>
      <body name="wheel_right" pos="0 -1 0" childclass="wheel">
        <joint name="wheel_right"/>
        <geom name="wheel_right"/>
      </body>
      <body name="wheel_left" pos="0 1 0" childclass="wheel">
        <joint name="wheel_left"/>
        <geom name="wheel_left"/>
      </body>
      <body name="link1" pos="1 0 0.65" childclass="arm">
        <joint name="theta1"/>
        <site name="F"/>
        <geom name="link1" fromto="0 0 0 2 0 0"/>
        <body name="link2" pos="2 0 0">
          <joint name="theta2"/>
          <site name="elbow1"/>
          <geom name="link2" fromto="0 0 0 2 0 0"/>
          <site name="tip" pos="2 0 0"/>
          <site name="end_effector" pos="2 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <general class="drive" name="wheel_right" joint="wheel_right"/>
    <general class="drive" name="wheel_left" joint="wheel_left"/>
    <general class="accel_on_wheels" name="theta1" joint="theta1"/>
    <general class="accel_on_wheels" name="theta2" joint="theta2"/>
  </actuator>
</mujoco>
