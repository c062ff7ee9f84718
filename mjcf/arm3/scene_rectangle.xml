<!-- Ali (2006), Table 2.2: the arm in the rectangle [0, 4.5] x [0, 6] with the
     fixed circle of centre (2.7, 3.5) and radius 1. Walls are 1 thick (boxes of
     half-size 0.5) so no capsule can tunnel through a thin face. The circle is a
     pillar (a vertical capsule) about the arm's plane: its distance to a link
     is the planar one (README.md). -->
<mujoco model="arm-rectangle">
  <include file="arm_table22.xml"/>
  <worldbody>
    <geom name="ground" type="plane" pos="2.25 3 -0.35" size="8 8 0.1" contype="0" conaffinity="0" group="2" rgba="0.92 0.92 0.9 1"/>
    <light name="top" pos="2.25 3 12" dir="0 0 -1" directional="true"/>
    <geom name="left_wall" class="obstacle" pos="-0.5 3 0" size="0.5 4 0.3"/>
    <geom name="right_wall" class="obstacle" pos="5 3 0" size="0.5 4 0.3"/>
    <geom name="floor" class="obstacle" pos="2.25 -0.5 0" size="3.25 0.5 0.3"/>
    <geom name="roof" class="obstacle" pos="2.25 6.5 0" size="3.25 0.5 0.3"/>
    <geom name="circle" class="obstacle" type="capsule" pos="2.7 3.5 0" size="1 0.3" rgba="0.8 0.5 0.3 1"/>
  </worldbody>
</mujoco>
