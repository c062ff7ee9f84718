"""A dm_control environment for any scenario, and the Lyapunov controller as
its policy::

    env = lyapmj.env.load("arm-wall")           # or a .toml file, or a Scenario
    policy = lyapmj.policy("arm-wall")
    ts = env.reset()
    while not ts.last():
        ts = env.step(policy(ts))

The physics is the scenario's MJCF, started where ``lyapmj run`` starts it and
stepped through the same loop (physics.Loop), one MuJoCo step per control
step, so a rollout with the policy is the physics run of ``lyapmj run``.

* Observation (a dict): ``q`` and ``v`` (the robot's coordinates and velocity
  coordinates, in ``coords`` / ``velocities`` order), ``tip`` (the controlled
  point, the thesis's (x1, x2)) and ``margins`` (every W_i, in
  ``scenario.potential.names`` order).
* Action: the accelerations u = dv/dt, one per velocity coordinate, unbounded.
* Reward: 1 - min(1, e / e0) where e is the controlled point's distance to its
  target and e0 that distance at the start: 0 at the start or worse, 1 at the
  target; 0 whenever the state is outside D(V) (some W_i <= 0).
* Termination: the episode ends (discount 0) when the state leaves D(V) or
  becomes non-finite, and after the scenario's duration (discount 1).
* ``Task.violations``: the claims the current state breaks
  (lyapmj.claims, ``Claim.one_state``); the Gymnasium environment's ``cost``.
"""

from __future__ import annotations

import collections
import os

import numpy as np

# dm_control picks its OpenGL backend when imported; with no display, ask for
# EGL (off-screen) instead of failing over GLFW.
if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"

from dm_control import mujoco as dm_mujoco  # noqa: E402
from dm_control.mujoco import wrapper  # noqa: E402
from dm_control.rl import control  # noqa: E402
from dm_env import specs  # noqa: E402

from lyapmj import physics as lyphysics  # noqa: E402
from lyapmj.errors import RenderError, ScenarioError  # noqa: E402
from lyapmj.physics import load as load_scenario  # noqa: E402
from lyapmj.scenarios.scenario import Scenario  # noqa: E402

__all__ = ["Task", "load", "policy", "view"]


def _scenario(scenario, variant=None) -> Scenario:
    return load_scenario(scenario, variant) if not isinstance(scenario, Scenario) else scenario


# what the closed loop of lyapmj run adds between the state and the actuators,
# which an environment leaves to its policy: each step's action is the policy's
_LOOP_ONLY = {"physics.obs_noise": lambda a: a.obs_noise != 0, "physics.obs_delay": lambda a: a.obs_delay != 0,
              "physics.outside_domain": lambda a: a.outside_domain != "stop",
              "physics.act_delay": lambda a: a.act_delay != 0, "physics.control_period": lambda a: a.control_period != 1}


def _refuse_loop_only(s: Scenario):
    """A scenario whose disturbances, noise, delays or held control the
    environment would silently drop is refused, naming the field."""
    if s.disturbances:
        raise ScenarioError("disturbance", "not applied in an environment (its policy gives each step's action): "
                                           "run the scenario with lyapmj run, or drop the list")
    for key, set_here in _LOOP_ONLY.items():
        if set_here(s.physics.actuation):
            raise ScenarioError(key, "not applied in an environment (its policy gives each step's action): "
                                     "run the scenario with lyapmj run, or leave it at its default")



def checked_action(action, nv: int) -> np.ndarray:
    """The action as the compiled loop takes it, (nv,) finite floats; a
    ValueError naming the expected shape for anything else (the loop reads
    nv numbers from it, past the end of a shorter array)."""
    a = np.asarray(action)
    if a.dtype.kind not in "iuf":
        raise ValueError(f"action: expected {nv} real numbers, shape ({nv},), got dtype {a.dtype}")
    if a.shape != (nv,):
        raise ValueError(f"action: expected shape ({nv},), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"action: expected finite numbers, shape ({nv},), got {a.tolist()}")
    # a writable copy: numba types a read-only array apart, and would compile the step again for it
    return np.array(a, dtype=float)


class Task(control.Task):
    def __init__(self, scenario: Scenario, scene: lyphysics.Scene):
        super().__init__()
        self.scenario, self.scene = scenario, scene
        self.loop = None
        self._point = scenario.robot.point_names.index(scenario.controlled_point)
        p0 = scenario.robot.positions(scenario.q0[None])[0, self._point]
        self.e0 = max(float(np.linalg.norm(p0 - scenario.target)), 1e-12)

    def initialize_episode(self, physics):
        d0 = self.scene.data_at(self.scenario.q0, self.scenario.v0)
        d = physics.data.ptr
        d.qpos[:], d.qvel[:], d.act[:] = d0.qpos, d0.qvel, d0.act
        self.loop = lyphysics.Loop(self.scene, self.scenario.v0)
        self.loop.read(d)

    def after_step(self, physics):
        # read once per step, before reward, observation and termination look
        self.loop.read(physics.data.ptr)

    def action_spec(self, physics):
        return specs.Array(shape=(len(self.scenario.robot.velocities),), dtype=float, name="u")

    def before_step(self, action, physics):
        q, v = self.loop.last
        self.loop.apply(physics.data.ptr, q, v, checked_action(action, len(self.scenario.robot.velocities)))

    def observation_spec(self, physics):
        # declared, not read off a first observation: a spec is asked for before any episode starts
        s = self.scenario
        return collections.OrderedDict(
            q=specs.Array(shape=(len(s.robot.coords),), dtype=float, name="q"),
            v=specs.Array(shape=(len(s.robot.velocities),), dtype=float, name="v"),
            tip=specs.Array(shape=(2,), dtype=float, name="tip"),
            margins=specs.Array(shape=(len(s.potential.names),), dtype=float, name="margins"))

    def get_observation(self, physics):
        q, v = self.loop.last
        pos = self.scenario.robot.positions(q[None])[0, self._point]
        W = self.scenario.potential.margins(q[None])[0][0]
        return collections.OrderedDict(q=q.copy(), v=v.copy(), tip=pos.copy(), margins=W.copy())

    def _margins(self):
        q, _ = self.loop.last
        return self.scenario.potential.margins(q[None])[0][0]

    def get_reward(self, physics):
        q, v = self.loop.last
        W = self._margins()
        if W.size and W.min() <= 0:
            return 0.0
        pos = self.scenario.robot.positions(q[None])[0, self._point]
        e = float(np.linalg.norm(pos - self.scenario.target))
        return 1.0 - min(1.0, e / self.e0)

    def violations(self, physics) -> list[str]:
        """The claims the current state breaks (lyapmj.claims: those one state
        can break): outside D(V), a collision, a grip lost, a chassis tipped."""
        from lyapmj.claims import registry as claims
        from lyapmj.judge import metrics
        q, v = self.loop.last
        V = self.scenario.controller.V(q, v)
        qpos = physics.data.qpos[None]
        got = metrics.state_violations(self.scene, q, self._margins(), V, qpos,
                                       lyphysics.clearance(self.scene, qpos), lyphysics.tilt_of(self.scene, qpos))
        return [c.name for c in claims.BUILTIN if c.one_state and got[c.name][0]]

    def get_termination(self, physics):
        q, v = self.loop.last
        W = self._margins()
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))) or (W.size and W.min() <= 0):
            return 0.0
        return None


def load(scenario, variant: str | None = None, duration: float | None = None) -> control.Environment:
    """A dm_control ``control.Environment`` for a built-in name, a .toml file or
    a Scenario; ``duration`` defaults to the scenario's."""
    s = _scenario(scenario, variant)
    _refuse_loop_only(s)
    scene = lyphysics.Scene(s)
    phys = dm_mujoco.Physics.from_model(wrapper.MjModel(scene.model))
    return control.Environment(phys, Task(s, scene), time_limit=s.duration if duration is None else duration,
                               n_sub_steps=1, legacy_step=False)


def view(scenario, variant: str | None = None):
    """dm_control's interactive viewer with the controller running (needs a display)."""
    if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
        raise RenderError("view", "needs a display (DISPLAY is not set); use lyapmj run --video off-screen")
    from dm_control import viewer
    s = _scenario(scenario, variant)
    viewer.launch(lambda: load(s), policy=policy(s))


def policy(scenario, variant: str | None = None):
    """The scenario's controller as a policy: u of a dm_control time step, or
    of an observation (the Gymnasium environment's), counting time in the
    environment's steps from the first call."""
    s = _scenario(scenario, variant)
    dt, calls = float(lyphysics.Scene(s).model.opt.timestep), [0]

    def act(time_step):
        o = getattr(time_step, "observation", time_step)
        t = calls[0] * dt
        calls[0] += 1
        return s.controller.u(t, np.asarray(o["q"], float), np.asarray(o["v"], float))
    return act
