"""Disturbances as data: what a real robot meets, on the controller's
observation, its action, the generalized forces or a body.

A scenario's ``[[disturbance]]`` entries become, for one run, signals sampled
at every physics step (``signals``): the compiled loop adds a row of each per
step (lyapmj.physics.loop), so that a disturbance costs no Python and a
rerun, from the seeds written to metrics.json, is the same bit for bit.

Each entry is a shape in time, s(t), times its size:

* ``impulse``: 1 on [start, start + duration), times exp(-(t - start) / decay)
  where ``decay`` is given;
* ``step``: 1 from ``start`` on;
* ``uniform``: a draw from U(-1, 1) per step and channel;
* ``white_noise``: a draw from N(0, 1) per step and channel (the amplitude is
  the standard deviation per step: not scaled by the time step);
* ``periodic``: sin(2 pi frequency (t - start) + phase), the phase drawn from
  the entry's seed unless given;

every shape only inside [start, start + duration) (duration: for ever where
not given). ``on``:

* ``observation``: added to the q and v the controller reads (named ``coords``
  among the robot's coordinates and velocities, default all);
* ``action``: added to the u the actuators get (named velocities);
* ``force``: generalized forces on named coordinates (MuJoCo's ``qfrc_applied``
  at each coordinate's degree of freedom);
* ``push``: a force ``force = [fx, fy, fz]`` (world frame) and a torque on a
  named ``body`` (``xfrc_applied``), at a ``point`` in the body's frame (its
  centre of mass where not given); ``every``: repeated with this period from
  its start; ``random_start = [lo, hi]``: the start drawn from the seed.

Forces and pushes exist only in physics: the kinematic reference has no
masses. The reference applies the observation and action disturbances, the
same rows held over the same physics steps (lyapmj.reference.integrate.integrate's
``signals``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lyapmj.errors import ScenarioError

__all__ = ["Disturbance", "ON", "SHAPES", "Signals", "read", "signals"]

ON = ("observation", "action", "force", "push")
SHAPES = ("impulse", "step", "uniform", "white_noise", "periodic")


@dataclass(frozen=True)
class Disturbance:
    """One ``[[disturbance]]`` entry, checked against its robot."""

    on: str
    shape: str
    channels: tuple             # indices: into (q, v) for observation, v for action, q for force; () for push
    amplitude: float            # the size of observation, action and force disturbances
    start: float
    duration: float | None      # None: for ever
    decay: float | None         # impulse only
    frequency: float | None     # periodic only
    phase: float | None         # periodic: None draws it from the seed
    body: str | None            # push only
    force: tuple                # push: (fx, fy, fz), world frame
    torque: tuple               # push: (tx, ty, tz), world frame
    point: tuple | None         # push: in the body's frame; None: its centre of mass
    every: float | None         # push: its period
    random_start: tuple | None  # push: (lo, hi)
    seed: int | None            # None: derived from the run's seed and the entry's index


def read(entries, robot) -> tuple:
    """The ``disturbance`` list of a scenario (``schema.Section`` entries), checked."""
    return tuple(_read_one(d, robot) for d in entries)


def _read_one(d, robot) -> Disturbance:
    on, shape = d.read("on"), d.read("shape")
    if shape == "impulse" and d.read("duration") is None:
        raise ScenarioError(d.at("duration"), "an impulse needs a duration")
    if shape == "periodic" and d.read("frequency") is None:
        raise ScenarioError(d.at("frequency"), "a periodic disturbance needs a frequency")
    for key, only in (("decay", "impulse"), ("frequency", "periodic"), ("phase", "periodic")):
        if d.has(key) and shape != only:
            raise ScenarioError(d.at(key), f"only for shape = {only!r}")
    push = on == "push"
    for key in ("body", "force", "torque", "point", "every", "random_start"):
        if d.has(key) and not push:
            raise ScenarioError(d.at(key), "only for on = 'push'")
    for key in ("amplitude", "coords"):
        if d.has(key) and push:
            raise ScenarioError(d.at(key), "a push has a force and a torque, not " + key)
    if push and not d.has("body"):
        raise ScenarioError(d.at("body"), "missing")
    if not push and d.read("amplitude") is None:
        raise ScenarioError(d.at("amplitude"), "missing")
    return Disturbance(on=on, shape=shape, channels=() if push else _channels(d, on, robot),
                       amplitude=d.read("amplitude"), start=d.read("start"), duration=d.read("duration"),
                       decay=d.read("decay"), frequency=d.read("frequency"), phase=d.read("phase"),
                       body=d.read("body"), force=d.read("force"), torque=d.read("torque"), point=d.read("point"),
                       every=d.read("every"), random_start=_window(d), seed=d.read("seed"))


def _channels(d, on, robot):
    names = {"observation": (*robot.coords, *robot.velocities), "action": robot.velocities,
             "force": robot.coords}[on]
    given = d.read("coords")
    if given is None:
        return tuple(range(len(names)))
    for n in given:
        if n not in names:
            raise ScenarioError(d.at("coords"), f"{n!r} is not one of {list(names)}")
    return tuple(names.index(n) for n in given)


def _window(d):
    w = d.read("random_start")
    if w is not None and not 0 <= w[0] <= w[1]:
        raise ScenarioError(d.at("random_start"), f"expected 0 <= lo <= hi, got {list(w)}")
    return w


def seeds(disturbances, run_seed: int) -> list[int]:
    """Each entry's seed: its own, or one derived from the run's seed and its index."""
    return [d.seed if d.seed is not None else
            int(np.random.SeedSequence([run_seed, i]).generate_state(1)[0]) for i, d in enumerate(disturbances)]


def shape(d: Disturbance, t, channels: int, rng, start: float) -> np.ndarray:
    """s(t) at the times t, (len(t), channels), starting at ``start``."""
    end = np.inf if d.duration is None else start + d.duration
    on = ((t >= start) & (t < end))[:, None]
    if d.shape == "impulse":
        s = np.ones((len(t), channels)) if d.decay is None else \
            np.exp(-np.maximum(t - start, 0.0) / d.decay)[:, None].repeat(channels, 1)
    elif d.shape == "step":
        s = np.ones((len(t), channels))
    elif d.shape == "uniform":
        s = rng.uniform(-1.0, 1.0, (len(t), channels))
    elif d.shape == "white_noise":
        s = rng.standard_normal((len(t), channels))
    else:                                       # periodic
        phase = rng.uniform(0.0, 2 * np.pi) if d.phase is None else d.phase
        s = np.sin(2 * np.pi * d.frequency * (t - start) + phase)[:, None].repeat(channels, 1)
    return np.where(on, s, 0.0)


def _push(d: Disturbance, t, rng):
    """A push's (force, torque) per step, (len(t), 6), its repetitions summed;
    and when it ends (None: it repeats to the end)."""
    first = d.start if d.random_start is None else float(rng.uniform(*d.random_start))
    starts = [first] if d.every is None else np.arange(first, t[-1] + d.every, d.every)
    wrench = np.array([*d.force, *d.torque])
    s = sum(shape(d, t, 1, rng, st) for st in starts)
    return s * wrench, (first + d.duration if d.every is None and d.duration is not None else None)


@dataclass
class Signals:
    """A run's disturbances, a row per physics step 0 .. n: added to (q, v) as
    read, to u as sent, the generalized forces (model nv) and each pushed
    body's (force, torque). An array with no rows: none of that kind."""

    obs: np.ndarray         # (n + 1, nq + nv) or (0, nq + nv)
    act: np.ndarray         # (n + 1, nv) or (0, nv)
    qfrc: np.ndarray        # (n + 1, model nv) or (0, model nv)
    push: np.ndarray        # (n + 1, pushes, 6)
    bodies: np.ndarray      # (pushes,) body ids
    points: np.ndarray      # (pushes, 3) in the body's frame
    at_com: np.ndarray      # (pushes,) bool: no point given
    seeds: list             # each entry's seed, in order
    dt: float               # the physics step the rows are sampled at
    last_end: float | None  # when the last disturbance ends (None: none, or one goes on for ever)


def signals(disturbances, n: int, dt: float, nq: int, nv: int, dofs, model_nv: int, bodies, run_seed: int) -> Signals:
    """The signals of a run of n steps of dt. ``dofs``: each coordinate's
    degree of freedom; ``bodies``: the pushed bodies' ids, in order."""
    t = np.arange(n + 1) * dt
    ss = seeds(disturbances, run_seed)
    obs, act, qfrc = np.zeros((0, nq + nv)), np.zeros((0, nv)), np.zeros((0, model_nv))
    pushes, points, at_com, ends = [], [], [], []
    for d, seed in zip(disturbances, ss):
        rng = np.random.default_rng(seed)
        if d.on == "push":
            wrench, end = _push(d, t, rng)
            pushes.append(wrench)
            points.append(d.point or (0.0, 0.0, 0.0))
            at_com.append(d.point is None)
            ends.append(end)
            continue
        ends.append(None if d.duration is None else d.start + d.duration)
        s = d.amplitude * shape(d, t, len(d.channels), rng, d.start)
        if d.on == "observation":
            obs = obs if len(obs) else np.zeros((n + 1, nq + nv))
            obs[:, list(d.channels)] += s
        elif d.on == "action":
            act = act if len(act) else np.zeros((n + 1, nv))
            act[:, list(d.channels)] += s
        else:
            qfrc = qfrc if len(qfrc) else np.zeros((n + 1, model_nv))
            qfrc[:, [int(dofs[c]) for c in d.channels]] += s
    return Signals(obs=obs, act=act, qfrc=qfrc,
                   push=np.stack(pushes, axis=1) if pushes else np.zeros((n + 1, 0, 6)),
                   bodies=np.asarray(bodies, np.int64).reshape(-1), points=np.array(points, float).reshape(-1, 3),
                   at_com=np.array(at_com, bool), seeds=ss, dt=float(dt),
                   last_end=None if not ends or None in ends else float(max(ends)))
