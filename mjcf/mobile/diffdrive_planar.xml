<!-- Differential-drive mobile manipulator as published (Ali (2006), system (5.6);
     the "thesis" variant): the same chassis and arm as scene_diffdrive_wheeled.xml
     on a planar base (slide x, slide y, hinge yaw) whose velocity servos realise
     the kinematic model's rates A(q) v. The wheels and casters are drawn, not
     simulated: (5.6) does not couple the turning rate to them. -->
<mujoco model="diffdrive-planar">
  <include file="mobile_defaults.xml"/>
  <worldbody>
    <body name="chassis" pos="0 0 0.5">
      <joint name="base_x" type="slide" axis="1 0 0"/>
      <joint name="base_y" type="slide" axis="0 1 0"/>
      <joint name="base_yaw" type="hinge" axis="0 0 1"/>
      <site name="G" size="0.05" group="3"/>
      <geom name="chassis" class="chassis" pos="0.5 0 0.15" size="1.3 0.75 0.2" mass="100"/>
      <geom name="caster_front" class="visual" type="sphere" pos="1.5 0 -0.3" size="0.2"/>
      <geom name="caster_rear" class="visual" type="sphere" pos="-0.5 0 -0.3" size="0.2"/>
      <geom name="wheel_right" class="visual" type="cylinder" pos="0 -1 0" size="0.5 0.1" euler="1.5707963 0 0" mass="5"/>
      <geom name="wheel_left" class="visual" type="cylinder" pos="0 1 0" size="0.5 0.1" euler="1.5707963 0 0" mass="5"/>
      <geom name="post" class="visual" type="cylinder" pos="1 0 0.5" size="0.1 0.15"/>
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
    <velocity class="servo" name="base_x" joint="base_x"/>
    <velocity class="servo" name="base_y" joint="base_y"/>
    <velocity class="servo" name="base_yaw" joint="base_yaw"/>
    <general class="accel" name="theta1" joint="theta1"/>
    <general class="accel" name="theta2" joint="theta2"/>
  </actuator>
</mujoco>
