<!-- Ali (2006), Table 2.3: the arm (links 3, 2, 1) with its end-effector on a
     vertical wall. The wall's face is at x = 4.29788 + 0.05 = 4.34788, where the
     tip capsule (radius 0.05) touches it at t = 0 (section 2.6: the arm is
     "forced to be in contact with the constraint surface"). -->
<mujoco model="arm-wall">
  <include file="arm_table23.xml"/>
  <worldbody>
    <geom name="ground" type="plane" pos="2.5 3 -0.35" size="8 8 0.1" contype="0" conaffinity="0" group="2" rgba="0.92 0.92 0.9 1"/>
    <light name="top" pos="2.5 3 12" dir="0 0 -1" directional="true"/>
    <geom name="wall" class="obstacle" pos="4.84788 3 0" size="0.5 4 0.3"/>
  </worldbody>
</mujoco>
