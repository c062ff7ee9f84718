<!-- Shared defaults of the arm scenes. The motion is planar in the horizontal x-y
     plane: every hinge turns about z and gravity (along -z) does no work on it,
     so the kinematic thesis model and the physics see the same (gravity-free)
     planar problem. -->
<mujoco>
  <compiler angle="radian" autolimits="true"/>
  <!-- dt = 1 ms: the largest alpha (300, Table 3.2) gives alpha*dt = 0.3 under a
       zero-order hold. The integrator is set by each robot's own file, once
       (dm_control's MJCF library refuses an option set twice with different
       values, where MuJoCo's loader takes the later one). -->
  <option timestep="0.001"/>
  <default>
    <default class="arm">
      <joint type="hinge" axis="0 0 1"/>
      <geom type="capsule" size="0.05" density="100" rgba="0.25 0.45 0.8 1"/>
      <site size="0.06" rgba="0.9 0.3 0.2 1" group="3"/>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="1" rgba="0.35 0.35 0.4 1"/>
      </default>
    </default>
    <!-- Acceleration command into a velocity servo: act' = ctrl = u,
         force = kv (act - qvel), applied in the same step (actearly).
         Under implicitfast the realised acceleration falls short of u by about
         M / (kv dt) of its change per step; with joint inertias M of order 10 to 40
         kg m^2, kv = 1e8 makes that ~4e-4 (measured: rms 8e-4 of u on arm-wall;
         1e-2 at kv = 1e7, 8e-2 at 1e6). Stable under implicitfast. -->
    <default class="accel">
      <general dyntype="integrator" gainprm="1e8" biastype="affine" biasprm="0 0 -1e8" actearly="true"/>
    </default>
    <default class="obstacle">
      <geom type="box" rgba="0.55 0.55 0.5 1"/>
    </default>
  </default>
  <visual>
    <global offwidth="640" offheight="480"/>
  </visual>
</mujoco>
