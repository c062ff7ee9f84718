"""The one place that touches MuJoCo.

    scene       the Scene and its parts: coordinate map, velocity map, judged pairs, held bodies
    mjc         MuJoCo's C functions, called from compiled code
    loop        the compiled closed loop, ``simulate`` and ``Loop``
    rollouts    runs of one model stepped together (mujoco.batch.Batch)
    distance    the clearance: the signed distance of every judged pair, and its cheap bounds
    drawing     the scene's geoms in the plane, for figures

* ``Scene``: the compiled MJCF of a scenario, the map from the robot's named
  coordinates to joints and actuators, the geom pairs to judge, and the bodies
  the robot holds (placed as the thesis assumes for a kinematic trajectory).
* ``simulate``: closed-loop physics. At every step the controller reads q, v
  from ``qpos``/``qvel`` and its acceleration u goes to a velocity servo as an
  acceleration command (``dyntype="integrator"``, ``actearly``: the servo's
  reference velocity integrates u inside MuJoCo's step; the realised
  acceleration falls short by about M / (kv dt), see mjcf/arm3/arm_defaults.xml).
  Recorded beside the command: the realised acceleration (qvel' - qvel) / dt,
  the full qpos, actuator forces, and the violation and force of equality
  constraints (closed chains). The loop is compiled (numba calls MuJoCo's
  ``mj_step``); ``Loop`` gives the dm_control environment its read and apply.
* ``clearance``: the signed distance of every judged geom pair along any
  trajectory (physics or kinematic), by setting qpos and asking MuJoCo, so
  both engines are judged by one geometry.

How the robot's coordinates meet the model is data (``scenario.physics``):
by default coordinate i is joint ``coords[i]`` and velocity i its rate with
actuator ``coords[i]`` (the arms, A(q) = I). A wheeled platform reads its pose
from a free joint and its velocities from wheel joints or a differential
tendon (v = r * wheel rate); the thesis's planar base keeps its velocities
internal and moves its joints through velocity servos at A(q) v.
"""

from lyapmj.physics.rollouts import simulate_batch
from lyapmj.physics.distance import BOUND_SLACK, clearance
from lyapmj.physics.drawing import shapes_2d, site_positions
from lyapmj.physics.loop import (DONE, LEFT, NONFINITE, WARNED, Loop, bare_cost, chassis_tilt, run_steps, signals_of,
                                 measured, simulate, tilt_of)
from lyapmj.physics.mjc import DISTMAX
from lyapmj.physics.scene import (CoordinateMap, HeldBody, Pair, Scene, VelocityMap, BY_BOX, BY_SPHERES, NOT_BOUNDED,
                                  actuate, check_model, load, coordinate_map, held_bodies, judged_pairs,
                                  velocity_map)

__all__ = ["BOUND_SLACK", "BY_BOX", "BY_SPHERES", "CoordinateMap", "DISTMAX", "DONE", "HeldBody", "LEFT", "Loop",
           "NONFINITE", "NOT_BOUNDED", "Pair", "Scene", "VelocityMap", "WARNED", "actuate", "bare_cost", "chassis_tilt",
           "check_model", "load", "clearance", "coordinate_map", "held_bodies", "judged_pairs", "shapes_2d",
           "run_steps", "signals_of", "simulate", "simulate_batch", "site_positions", "tilt_of", "velocity_map",
           "measured"]
