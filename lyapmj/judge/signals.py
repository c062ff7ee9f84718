"""The named signals of a run: what a claim in temporal logic (lyapmj.claims.stl)
reads, and what trajectory.npz holds by name.

Every signal is a series over the run's samples, shape (N,), named by an
identifier (letters, digits, ``_``): a pair's clearance is
``clearance_link3_wall``, not ``link3|wall``. ``CATALOGUE`` documents each
family with its unit and where it exists (docs/metrics.md prints it);
``names(scene)`` lists a scene's signals without computing them, and
``of_run(scene, traj)`` gives them, each computed when first read.
"""

from __future__ import annotations

from collections import namedtuple
from collections.abc import Mapping

import numpy as np

from lyapmj.claims.stl import ident

__all__ = ["CATALOGUE", "Signals", "names", "of_run"]

# (name, unit, where it exists, what it is); <...> is filled per scene
CATALOGUE = (
    ("t", "time", "every run", "the sample's time"),
    ("V", "V's", "every run", "the Lyapunov function of the controller"),
    ("least_margin", "W's", "a potential with margins", "the least margin W_i of D(V)"),
    ("W<i>", "W's", "each margin of the potential", "the margin W_i (by the potential's name: W1, W2, ...)"),
    ("q_<coord>", "the coordinate's", "each coordinate", "the robot's coordinate"),
    ("v_<velocity>", "the coordinate's per time", "each velocity coordinate", "the robot's velocity coordinate"),
    ("u_<velocity>", "per time squared", "each velocity coordinate", "the acceleration commanded"),
    ("clearance", "length", "a judged pair that is not an intended contact",
     "the least signed distance (MuJoCo's) over the judged pairs that are not intended contacts"),
    ("clearance_<geom1>_<geom2>", "length", "each judged pair", "the pair's signed distance (MuJoCo's)"),
    ("error", "length", "every run", "the controlled point's distance to its target"),
    ("error_<point>", "length", "each point with a target",
     "the point's distance to its target over the axes it is attracted on"),
    ("grip_error", "length", "a held object", "the largest grip error over every hold"),
    ("grip_<hold>_<point>", "length", "each grip of each hold",
     "the grip point's distance from where it holds the object"),
    ("tilt", "rad", "a platform", "the chassis's z axis from the vertical (0 where it has no tilting joint)"),
    ("slip", "length per time", "a platform", "the reference point's sideways speed (the magnitude of its lateral velocity)"),
    ("slip_longitudinal", "length per time", "a platform",
     "its velocity along the heading minus what its wheel speeds give"),
    ("torque_<velocity>", "N m or N", "each measured velocity's actuator, in physics",
     "the force the joint got from its drive over the step from the sample (the last sample holds the last step's)"),
)

def _makers(scene, traj=None) -> dict:
    """name -> a function of nothing giving the signal (None for ``traj``: names only)."""
    s = scene.scenario
    out = {"t": lambda: traj.t, "V": lambda: traj.V}
    names = s.potential.names
    if len(names):
        out["least_margin"] = lambda: np.min(traj.W, axis=1)
    for i, n in enumerate(names):
        out[ident(n)] = lambda i=i: traj.W[:, i]
    for i, c in enumerate(s.robot.coords):
        out[f"q_{ident(c)}"] = lambda i=i: traj.q[:, i]
    for i, c in enumerate(s.robot.velocities):
        out[f"v_{ident(c)}"] = lambda i=i: traj.v[:, i]
        out[f"u_{ident(c)}"] = lambda i=i: traj.u[:, i]
    judged = ~scene.intended
    if judged.any():
        out["clearance"] = lambda: np.min(traj.clearance[:, judged], axis=1)
    for j, p in enumerate(scene.pair_names):
        out[f"clearance_{ident(p.replace('|', '_'))}"] = lambda j=j: traj.clearance[:, j]
    out["error"] = lambda: s.target_error(traj.q)
    for point, (axes, target) in _targets(s).items():
        out[f"error_{ident(point)}"] = lambda p=point, a=axes, g=target: np.linalg.norm(
            (s.robot.point_path(traj.q, p) - g)[:, a], axis=1)
    if scene.holds:
        out["grip_error"] = lambda: np.max([_grips(scene, traj, h) for h in scene.holds], axis=(0, 2))
    for h in scene.holds:
        for k, p in enumerate(h.hold.points):
            out[f"grip_{ident(h.hold.name)}_{ident(p)}"] = lambda h=h, k=k: _grips(scene, traj, h)[:, k]
    if getattr(s.robot, "platform", None):
        out["tilt"] = lambda: np.broadcast_to(platform_motion(s, traj).tilt, traj.t.shape)
        out["slip"] = lambda: np.abs(platform_motion(s, traj).lateral)
        out["slip_longitudinal"] = lambda: platform_motion(s, traj).longitudinal
    if traj is None or traj.physics is not None:
        for i in scene.velocities.meas_idx:
            out[f"torque_{ident(s.robot.velocities[i])}"] = lambda i=i: _torque(scene, traj, i)
    return out


def _targets(s) -> dict:
    """point -> (its attracted axes, its target) for every point with a target."""
    axes, targets = {}, {}
    for a in s.attract:
        axes.setdefault(a.point, set()).update(a.axes)
        targets.setdefault(a.point, np.array(a.target))
    out = {p: (sorted(axes[p]), targets[p]) for p in axes}
    for p, g in s.other_targets.items():
        out[p] = (list(range(len(g))), np.asarray(g))
    return out


def _grips(scene, traj, hb):
    return grip_errors(scene, hb, traj.q, scene.qpos_along(traj))


def _torque(scene, traj, i):
    k = list(scene.velocities.meas_idx).index(i)
    if traj.physics.drive is None:
        raise ValueError("signals: the physics record says nothing of its drives; the engine records it "
                         "(lyapmj.physics.measured) before the judge reads it")
    tau = traj.physics.drive.tau[k]
    return np.append(tau, tau[-1:]) if len(tau) else np.full(len(traj.t), np.nan)


# ------------------------------------------------- what the signals read ----
# A platform's motion per sample (``platform_motion``): its reference point's
# velocity across and along the heading against the model's, its turning
# slip, its speed, and its chassis's tilt (rad; one 0 where it cannot tilt).
Motion = namedtuple("Motion", "lateral longitudinal turning speed tilt")


def platform_motion(s, traj) -> Motion:
    """A wheeled platform's ``Motion`` over a run (see ``platform_metrics``)."""
    ix, iy, ith = (s.robot.coords.index(c) for c in s.robot.platform)
    implied = np.matmul(s.robot.A(traj.q), traj.v[:, :, None])[:, :, 0]
    ph = traj.physics
    actual = implied if ph is None else ph.qdot
    c, sn = np.cos(traj.q[:, ith]), np.sin(traj.q[:, ith])
    lateral = -actual[:, ix] * sn + actual[:, iy] * c
    longitudinal = (actual[:, ix] - implied[:, ix]) * c + (actual[:, iy] - implied[:, iy]) * sn
    turning = actual[:, ith] - implied[:, ith]
    tilt = np.zeros(1) if ph is None else ph.platform_tilt
    return Motion(lateral, longitudinal, turning, np.hypot(actual[:, ix], actual[:, iy]), tilt)


def grip_errors(scene, hb, q, qpos):
    """(N, 2): how far each grip point (the hold's two points, at robot
    coordinates q) is from where it holds the object, the object placed by
    the full state qpos: its centre at its rest position plus its slides,
    its grips half the offset's length before and after it along its own x
    axis (turned by its hinge). For a kinematic trajectory, whose qpos puts
    the object at the first point (``Scene.qpos_of``), that is 0 and the
    hold's residual ``|p2 - p1 - offset|``."""
    s = scene.scenario
    centre = hb.rest + qpos[:, hb.qadr[:2]]
    yaw = qpos[:, hb.qadr[2]]
    axis = np.stack([np.cos(yaw), np.sin(yaw)], axis=1)
    half = 0.5 * np.linalg.norm(hb.hold.offset)
    ends = (centre - half * axis, centre + half * axis)
    return np.stack([np.linalg.norm(s.robot.point_path(q, p) - e, axis=1) for p, e in zip(hb.hold.points, ends)],
                    axis=1)


def names(scene, physics: bool = True) -> list[str]:
    """The signals a run of this scene has (``physics``: a physics run's, with
    its drives' torques), in the catalogue's order."""
    return [n for n in _makers(scene) if physics or not n.startswith("torque_")]


class Signals(Mapping):
    """A run's signals by name, each computed when first read and kept."""

    def __init__(self, scene, traj):
        self._make, self._got = _makers(scene, traj), {}

    def __getitem__(self, name):
        if name not in self._got:
            self._got[name] = np.asarray(self._make[name](), dtype=float)
        return self._got[name]

    def __iter__(self):
        return iter(self._make)

    def __len__(self):
        return len(self._make)


def of_run(scene, traj) -> Signals:
    """The named signals of one run.

    Args:
        scene: the run's Scene.
        traj: the run's Trajectory, either engine's, its clearance judged.

    Returns:
        Signals: a mapping name -> (N,) array (``CATALOGUE``: t, V, error,
        clearance, least_margin, each W_i, each pair's clearance, ...),
        each computed when first read.
    """
    return Signals(scene, traj)
