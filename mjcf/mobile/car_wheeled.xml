<!-- Car-like mobile manipulator on real wheels (Ali (2006), chapter 6; the
     "wheeled" variant): a tricycle. Free-joint chassis; two rear wheels on an
     axle of track 2 driven through an open differential (the fixed tendon
     "drive": equal torques, the mean wheel rate servoed); one steered front
     wheel, a wheelbase l = 3.5 ahead (Tables 6.1-6.2), rolling freely; the 2-link
     arm (l1 = l2 = 2) mounted above the front axle, where system (6.7) puts it. -->
<mujoco model="car-wheeled">
  <include file="mobile_defaults.xml"/>
  <worldbody>
    <body name="chassis" pos="0 0 0.5">
      <freejoint name="chassis"/>
      <site name="G" size="0.05" group="3"/>
      <geom name="chassis" class="chassis" pos="1.05 0 0.15" size="1.75 0.75 0.2" mass="100"/>
      <!-- the nose over the front wheel carries the arm -->
      <geom name="nose" class="chassis" pos="3.5 0 0.65" size="0.7 0.3 0.1" mass="10"/>
      <body name="wheel_rear_right" pos="0 -1 0" childclass="wheel">
        <joint name="wheel_rear_right"/>
        <geom name="wheel_rear_right"/>
      </body>
      <body name="wheel_rear_left" pos="0 1 0" childclass="wheel">
        <joint name="wheel_rear_left"/>
        <geom name="wheel_rear_left"/>
      </body>
      <body name="steer" pos="3.5 0 0">
        <joint name="phi" type="hinge" axis="0 0 1"/>
        <geom name="fork" class="visual" type="box" pos="0 0 0.3" size="0.05 0.15 0.2" mass="1"/>
        <body name="wheel_front" childclass="wheel">
          <joint name="wheel_front"/>
          <geom name="wheel_front"/>
        </body>
      </body>
      <body name="link1" pos="3.5 0 0.9" childclass="arm">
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
  <tendon>
    <fixed name="drive">
      <joint joint="wheel_rear_right" coef="0.5"/>
      <joint joint="wheel_rear_left" coef="0.5"/>
    </fixed>
  </tendon>
  <actuator>
    <general class="drive" name="drive" tendon="drive"/>
    <general class="drive" name="phi" joint="phi"/>
    <general class="accel_on_wheels" name="theta1" joint="theta1"/>
    <general class="accel_on_wheels" name="theta2" joint="theta2"/>
  </actuator>
</mujoco>
