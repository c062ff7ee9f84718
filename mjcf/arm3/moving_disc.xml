<!-- The moving obstacle of Ali (2006), Table 3.2: a circle of radius 1 on two
     slides (x9, x10) driven by its own acceleration commands (u4, u5). qpos of its slides
     is its centre because the body frame is at the origin. In a file of its
     own so that MuJoCo's loader and dm_control's MJCF library, which places an
     included file's bodies after the including file's own, give one body order.
     The circle is a pillar (a vertical capsule) about the arm's plane: its
     distance to a link is the planar one (README.md). Its mass is that of a
     cylinder of density 20, written out: the slides see only the mass. -->
<mujoco model="moving_disc">
  <worldbody>
    <body name="disc">
      <joint name="disc_x" type="slide" axis="1 0 0"/>
      <joint name="disc_y" type="slide" axis="0 1 0"/>
      <geom name="disc" type="capsule" size="1 0.3" mass="37.69911184" rgba="0.8 0.5 0.3 1"/>
      <site name="disc" size="0.06" group="3"/>
    </body>
  </worldbody>
  <actuator>
    <!-- the arms' acceleration command (class "accel" of arm_defaults.xml),
         written out: this file stands alone, and the arm's file brings the defaults -->
    <general name="disc_x" joint="disc_x" dyntype="integrator" gainprm="1e8" biastype="affine" biasprm="0 0 -1e8" actearly="true"/>
    <general name="disc_y" joint="disc_y" dyntype="integrator" gainprm="1e8" biastype="affine" biasprm="0 0 -1e8" actearly="true"/>
  </actuator>
</mujoco>
