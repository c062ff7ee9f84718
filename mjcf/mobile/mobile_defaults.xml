<!-- Shared defaults of the mobile-manipulator scenes (Ali (2006), chapters 5 and 6).
     Units: 1 thesis unit of length = 1 m, of time = 1 s; gravity 9.81 m/s^2 along -z.
     Provenance of every number: README.md beside this file. -->
<mujoco>
  <compiler angle="radian" autolimits="true"/>
  <!-- dt = 1 ms as for the arms: the largest alpha (200, Tables 6.1-6.2) gives
       alpha*dt = 0.2 under a zero-order hold. implicitfast keeps the stiff
       velocity servos stable. -->
  <option timestep="0.001" integrator="implicitfast"/>
  <default>
    <default class="arm">
      <joint type="hinge" axis="0 0 1"/>
      <geom type="capsule" size="0.08" density="125" rgba="0.25 0.45 0.8 1"/>
      <site size="0.06" rgba="0.9 0.3 0.2 1" group="3"/>
    </default>
    <default class="chassis">
      <geom type="box" rgba="0.55 0.55 0.5 1"/>
    </default>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="1" rgba="0.2 0.2 0.2 1"/>
    </default>
    <!-- hinge wheels of radius 0.5 rolling about their y axis; 5 kg each -->
    <default class="wheel">
      <joint type="hinge" axis="0 1 0"/>
      <geom type="ellipsoid" size="0.5 0.1 0.5" mass="5" friction="1 0.005 0.0001" solref="0.002 1"
            rgba="0.15 0.15 0.15 1"/>
    </default>
    <!-- frictionless casters: condim 1 with priority, or the contact would take
         the floor's condim and the casters would grip -->
    <default class="caster">
      <geom type="sphere" size="0.2" condim="1" priority="1" mass="1" rgba="0.4 0.4 0.4 1"/>
    </default>
    <!-- Acceleration command into a velocity servo: act' = ctrl, force = kv (act - rate),
         in the same step (actearly). As for the arms (mjcf/arm3/arm_defaults.xml). -->
    <default class="accel">
      <general dyntype="integrator" gainprm="1e8" biastype="affine" biasprm="0 0 -1e8" actearly="true"/>
    </default>
    <!-- The same command for joints that act through the floor contacts (wheels,
         steering), with kv = 3e3: a servo much stiffer than the contact (solref
         2 ms) chatters against it (at kv = 1e5 a 1 m/s^2 command bounced the
         chassis on its wheels and doubled the normal forces; at 1e7-1e8 the
         first step of the published initial state exceeds MuJoCo's acceleration
         bound). Measured on a 1 m/s^2 command: rms acceleration error 1e-3 of
         the command, lateral slip 1e-3 m/s, tilt 1e-6 rad (README.md). -->
    <default class="drive">
      <general dyntype="integrator" gainprm="3e3" biastype="affine" biasprm="0 0 -3e3" actearly="true"/>
    </default>
    <!-- The arm's joints on a chassis that stands on contacts: kv = 3e4. The
         contact solver sees the servo's explicit force kv dt u, not its implicit
         damping, so a 1e8 servo (right for the arm on its planar base, where no
         contact carries the chassis) makes a first step of 1.4 rad/s^2 on theta2
         jolt the chassis with 15 times its weight. 3e4 keeps the positive
         control's physics within 1e-3 of its kinematic reference. -->
    <default class="accel_on_wheels">
      <general dyntype="integrator" gainprm="3e4" biastype="affine" biasprm="0 0 -3e4" actearly="true"/>
    </default>
    <!-- The planar base's servos take velocity references (ctrl = A(q) v). -->
    <default class="servo">
      <velocity kv="1e8"/>
    </default>
  </default>
  <visual>
    <global offwidth="640" offheight="480"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" width="256" height="256" rgb1="0.9 0.9 0.88" rgb2="0.8 0.8 0.78"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true"/>
  </asset>
</mujoco>
