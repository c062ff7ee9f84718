<!-- The scene of dual_arm_bar.xml: the world it moves in (its floor and light;
     the robot, its model and its provenance: dual_arm_bar.xml). -->
<mujoco model="dual-arm-bar">
  <include file="dual_arm_bar.xml"/>
  <worldbody>
    <geom name="ground" type="plane" pos="3.3 3 -0.35" size="10 10 0.1" contype="0" conaffinity="0" group="2" rgba="0.92 0.92 0.9 1"/>
    <light name="top" pos="3.3 3 12" dir="0 0 -1" directional="true"/>
  </worldbody>
</mujoco>
