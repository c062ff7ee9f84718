<!-- The scene of car_planar.xml: the world it moves in (its floor and light;
     the robot, its model and its provenance: car_planar.xml). -->
<mujoco model="car-planar">
  <include file="car_planar.xml"/>
  <worldbody>
    <light name="top" pos="0 0 30" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 1" material="grid" contype="0" conaffinity="0"/>
  </worldbody>
</mujoco>
