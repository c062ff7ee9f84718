"""The signed distance of every judged geom pair along any trajectory
(physics or kinematic), by setting qpos and asking MuJoCo, so that both
engines are judged by one geometry; and the cheap lower bounds that let a
sweep's run skip the distance of a pair far away."""

from __future__ import annotations

import math

import mujoco
import numpy as np
from numba import njit


from lyapmj.physics.scene import Scene
from lyapmj.physics.mjc import DISTMAX, _mj_geomDistance, _mj_kinematics


_CAPSULE, _SPHERE = int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_SPHERE)
# A bound is kept only where it lies this far above the least distance
# measured (and 0): the bound and MuJoCo's distance round differently (a
# face-plane bound is MuJoCo's distance where a face is nearest), and the
# true distance behind a kept bound must lie above the least for certain.
BOUND_SLACK = 1e-9


@njit(cache=True, error_model="numpy", inline="always")
def _box_bound(xpos, xmat, size, kind, rbound, box, g):
    """A lower bound on the distance between geom g and the box geom ``box``
    wherever it is positive: the farthest g lies beyond one of the box's six
    face planes (a separating plane; g as its capsule's axis and radius, a
    sphere, or else its bounding sphere). Twenty-odd multiplications, where
    MuJoCo's capsule-box distance costs a quarter of a physics step."""
    if kind[g] == _CAPSULE:
        r, h = size[g, 0], size[g, 1]
    elif kind[g] == _SPHERE:
        r, h = size[g, 0], 0.0
    else:
        r, h = rbound[g], 0.0
    lb = -np.inf
    for i in range(3):                       # the box's axis i: column i of its frame
        nx, ny, nz = xmat[box, i], xmat[box, 3 + i], xmat[box, 6 + i]
        c = nx * (xpos[g, 0] - xpos[box, 0]) + ny * (xpos[g, 1] - xpos[box, 1]) + nz * (xpos[g, 2] - xpos[box, 2])
        e = abs(h * (nx * xmat[g, 2] + ny * xmat[g, 5] + nz * xmat[g, 8]))   # the axis's half extent along n
        lb = max(lb, abs(c) - e - size[box, i] - r)
    return lb


@njit(cache=True, error_model="numpy", inline="always")
def _sphere_bound(xpos, rbound, a, b):
    """A lower bound on the distance between geoms a and b: their bounding spheres'."""
    dx, dy, dz = xpos[a, 0] - xpos[b, 0], xpos[a, 1] - xpos[b, 1], xpos[a, 2] - xpos[b, 2]
    return math.sqrt(dx * dx + dy * dy + dz * dz) - rbound[a] - rbound[b]



@njit(cache=True, error_model="numpy")
def _clearance(maddr, daddr, dqpos, qpos, pairs, out):
    for i in range(qpos.shape[0]):
        dqpos[:] = qpos[i]
        _mj_kinematics(maddr, daddr)
        for j in range(pairs.shape[0]):
            out[i, j] = _mj_geomDistance(maddr, daddr, pairs[j, 0], pairs[j, 1], DISTMAX, 0)


def clearance(scene: Scene, qpos) -> np.ndarray:
    """Signed distance (N, n_pairs) of every judged pair at each full qpos (N, nq)."""
    m = scene.model
    d = scene.spare("clearance")
    qpos = np.ascontiguousarray(qpos, dtype=float)
    out = np.empty((len(qpos), len(scene.pairs)))
    _clearance(m._address, d._address, d.qpos, qpos, scene.pair_ids, out)
    return out

