<!-- Car-like mobile manipulator as published (Ali (2006), system (6.7); the
     "thesis" variant): the chassis and arm of scene_car_wheeled.xml on a planar
     base (slide x, slide y, hinge yaw at the rear axle midpoint) whose velocity
     servos realise A(q) v. (6.7) has no steering angle: the front wheel is drawn
     straight, not simulated. -->
<mujoco model="car-planar">
  <include file="mobile_defaults.xml"/>
  <worldbody>
    <body name="chassis" pos="0 0 0.5">
      <joint name="base_x" type="slide" axis="1 0 0"/>
      <joint name="base_y" type="slide" axis="0 1 0"/>
      <joint name="base_yaw" type="hinge" axis="0 0 1"/>
      <site name="G" size="0.05" group="3"/>
      <geom name="chassis" class="chassis" pos="1.05 0 0.15" size="1.75 0.75 0.2" mass="100"/>
      <geom name="nose" class="chassis" pos="3.5 0 0.65" size="0.7 0.3 0.1" mass="10"/>
      <geom name="wheel_rear_right" class="visual" type="cylinder" pos="0 -1 0" size="0.5 0.1" euler="1.5707963 0 0" mass="5"/>
      <geom name="wheel_rear_left" class="visual" type="cylinder" pos="0 1 0" size="0.5 0.1" euler="1.5707963 0 0" mass="5"/>
      <geom name="wheel_front" class="visual" type="cylinder" pos="3.5 0 0" size="0.5 0.1" euler="1.5707963 0 0" mass="6"/>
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
  <actuator>
    <velocity class="servo" name="base_x" joint="base_x"/>
    <velocity class="servo" name="base_y" joint="base_y"/>
    <velocity class="servo" name="base_yaw" joint="base_yaw"/>
    <general class="accel" name="theta1" joint="theta1"/>
    <general class="accel" name="theta2" joint="theta2"/>
  </actuator>
</mujoco>
