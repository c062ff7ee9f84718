<!-- The scene of car_wheeled.xml: the world it moves in (its floor and light;
     the robot, its model and its provenance: car_wheeled.xml). -->
<mujoco model="car-wheeled">
  <include file="car_wheeled.xml"/>
  <worldbody>
    <light name="top" pos="0 0 30" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 1" material="grid" friction="1 0.005 0.0001" solref="0.002 1"/>
  </worldbody>
</mujoco>
