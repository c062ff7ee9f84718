<!-- Ali (2006), Table 3.2: the arm in the rectangle [0, 4.5] x [0, 6] beside a
     circle of radius 1 (moving_disc.xml) driven by its own acceleration
     commands (u4, u5). The circle starts at (1.2, 5). -->
<mujoco model="arm-moving-obstacle">
  <include file="arm_table22.xml"/>
  <worldbody>
    <geom name="ground" type="plane" pos="2.25 3 -0.35" size="8 8 0.1" contype="0" conaffinity="0" group="2" rgba="0.92 0.92 0.9 1"/>
    <light name="top" pos="2.25 3 12" dir="0 0 -1" directional="true"/>
    <geom name="left_wall" class="obstacle" pos="-0.5 3 0" size="0.5 4 0.3"/>
    <geom name="right_wall" class="obstacle" pos="5 3 0" size="0.5 4 0.3"/>
    <geom name="floor" class="obstacle" pos="2.25 -0.5 0" size="3.25 0.5 0.3"/>
    <geom name="roof" class="obstacle" pos="2.25 6.5 0" size="3.25 0.5 0.3"/>
  </worldbody>
  <include file="moving_disc.xml"/>
</mujoco>
