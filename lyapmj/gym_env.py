"""Gymnasium environments for every scenario (``pip install "lyapmj[gym]"``).

    import gymnasium, lyapmj
    env = gymnasium.make("lyapmj/arm-wall")                     # the scenario's own variant
    env = gymnasium.make("lyapmj/arm-rectangle.whole-body")     # a variant (or variant="whole-body")
    env = gymnasium.make("lyapmj/file", path="mine.toml")       # a scenario file
    policy = lyapmj.policy("arm-wall")
    obs, info = env.reset()
    obs, reward, terminated, truncated, info = env.step(policy(obs))

Each is the dm_control environment of ``lyapmj.env.load`` seen through
Gymnasium's API: the same observations (a dict of ``q``, ``v``, ``tip``,
``margins``), actions (the accelerations u), reward and end: ``terminated``
where the state leaves D(V) or stops being finite (dm_control's discount 0),
``truncated`` at the scenario's duration. ``info["cost"]`` is 1.0 at a step
whose state breaks a claim one state can break (outside D(V), a collision, a
grip lost, a chassis tipped; ``info["violations"]`` names them), else 0.0: the
Safety-Gymnasium convention. ``render_mode="rgb_array"`` draws
the view of lyapmj's videos (lyapmj.output.render.View).

The ids are registered when this module is imported, and by ``import lyapmj``
where Gymnasium is imported already (``gymnasium.make("lyapmj:lyapmj/arm-wall")``
imports lyapmj first); lyapmj does not import Gymnasium itself (a quarter of a
second) for those who do not use it.
"""

from __future__ import annotations

import gymnasium
import numpy as np
from gymnasium import spaces

from lyapmj.scenarios.scenario import builtin_names, variant_names

__all__ = ["LyapmjEnv", "register", "env_ids"]

NAMESPACE = "lyapmj"


def _box(spec):
    return spaces.Box(-np.inf, np.inf, shape=spec.shape, dtype=np.float64)


class LyapmjEnv(gymnasium.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 15}

    def __init__(self, scenario: str = "arm-wall", variant: str | None = None, path: str | None = None,
                 duration: float | None = None, render_mode: str | None = None, width: int = 640,
                 height: int = 480):
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode: {render_mode!r} is not one of {self.metadata['render_modes']}")
        from lyapmj import env as lyenv                    # dm_control when an environment is made, not to register
        self._env = lyenv.load(path if path is not None else scenario, variant, duration)
        task = self._env.task
        self.scenario, self.render_mode = task.scenario, render_mode
        self.observation_space = spaces.Dict({k: _box(s) for k, s in self._env.observation_spec().items()})
        self.action_space = _box(self._env.action_spec())
        self._size, self._view = (width, height), None

    def _obs(self, ts):
        return {k: np.asarray(v, np.float64) for k, v in ts.observation.items()}

    def reset(self, *, seed=None, options=None):
        # every episode starts at the scenario's initial state: the seed has nothing to draw
        super().reset(seed=seed)
        return self._obs(self._env.reset()), {}

    def step(self, action):
        from lyapmj import env as lyenv
        ts = self._env.step(lyenv.checked_action(action, self.action_space.shape[0]))
        end = ts.last()
        broken = self._env.task.violations(self._env.physics)
        return (self._obs(ts), float(ts.reward), bool(end and ts.discount == 0), bool(end and ts.discount != 0),
                {"cost": float(bool(broken)), "violations": broken})

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from lyapmj.output import render
        task = self._env.task
        if self._view is None:
            self._view = render.View(task.scene, self.scenario.q0, *self._size)
        q, _ = task.loop.last
        pts = self.scenario.robot.positions(q[None])[0]
        return self._view.frame(self._env.physics.data.ptr,
                                lambda v: render.mark_target(v.scn, self.scenario.target), pts.mean(axis=0)).copy()

    def close(self):
        if self._view is not None:
            self._view.close()
            self._view = None


def env_ids() -> dict[str, dict]:
    """Every id registered, with the arguments it makes the environment with."""
    ids = {f"{NAMESPACE}/file": {}}
    for name in builtin_names():
        ids[f"{NAMESPACE}/{name}"] = {"scenario": name}
        for v in variant_names(name):
            ids[f"{NAMESPACE}/{name}.{v}"] = {"scenario": name, "variant": v}
    return ids


def register():
    """Register every built-in scenario and variant, and ``lyapmj/file``."""
    for env_id, kwargs in env_ids().items():
        if env_id not in gymnasium.registry:
            gymnasium.register(env_id, entry_point="lyapmj.gym_env:LyapmjEnv", kwargs=kwargs)


register()
