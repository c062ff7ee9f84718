"""The scene's geoms in the x-y plane, and MuJoCo's sites: for figures and tests."""

from __future__ import annotations

from typing import TYPE_CHECKING

import mujoco
import numpy as np

if TYPE_CHECKING:
    from lyapmj.physics.scene import Scene

def site_positions(scene: Scene, q):
    """MuJoCo's (x, y) of every robot point that has a site of its name, (N, n_points, 2)."""
    d = mujoco.MjData(scene.model)
    out = np.full((len(q), len(scene.sites), 2), np.nan)
    for i, qi in enumerate(scene.qpos_of(q)):
        d.qpos[:] = qi
        mujoco.mj_kinematics(scene.model, d)
        ok = scene.sites >= 0
        out[i, ok] = d.site_xpos[scene.sites[ok], :2]
    return out


def shapes_2d(scene: Scene, qpos, moving_only=False):
    """The scene's geoms in the x-y plane at a full qpos, for drawing:
    dicts with ``name``, ``kind`` ("box", "circle", "capsule"), ``static``,
    ``collides`` and the geometry (``center``, ``half``, ``angle`` for a box;
    ``center``, ``radius`` for a circle; ``ends``, ``radius`` for a capsule)."""
    m = scene.model
    d = mujoco.MjData(m)
    d.qpos[:] = qpos
    mujoco.mj_kinematics(m, d)
    out = []
    for g in range(m.ngeom):
        static = m.body_weldid[m.geom_bodyid[g]] == 0
        if moving_only and static:
            continue
        kind, R, c = int(m.geom_type[g]), d.geom_xmat[g].reshape(3, 3), d.geom_xpos[g]
        s = {"name": m.geom(g).name, "static": bool(static),
             "collides": bool(m.geom_contype[g] or m.geom_conaffinity[g])}
        if kind == mujoco.mjtGeom.mjGEOM_BOX:
            s.update(kind="box", center=c[:2].copy(), half=m.geom_size[g, :2].copy(),
                     angle=float(np.arctan2(R[1, 0], R[0, 0])))
        elif kind == mujoco.mjtGeom.mjGEOM_CYLINDER and abs(R[2, 2]) < 0.5:
            # a wheel (axis horizontal) seen from above: a rectangle along its rolling direction
            axis = R[:2, 2] / max(np.linalg.norm(R[:2, 2]), 1e-12)
            s.update(kind="box", center=c[:2].copy(),
                     half=np.array([m.geom_size[g, 0], m.geom_size[g, 1]]),
                     angle=float(np.arctan2(axis[1], axis[0]) + np.pi / 2))
        elif kind == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
            # a wheel: its outline from above, as a rectangle of its x and y radii
            s.update(kind="box", center=c[:2].copy(), half=m.geom_size[g, :2].copy(),
                     angle=float(np.arctan2(R[1, 0], R[0, 0])))
        elif kind in (int(mujoco.mjtGeom.mjGEOM_CYLINDER), int(mujoco.mjtGeom.mjGEOM_SPHERE)) or (
                kind == mujoco.mjtGeom.mjGEOM_CAPSULE and abs(R[2, 2]) > 0.5):      # a pillar: a circle
            s.update(kind="circle", center=c[:2].copy(), radius=float(m.geom_size[g, 0]))
        elif kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
            axis = R[:, 2] * m.geom_size[g, 1]
            s.update(kind="capsule", ends=np.array([(c - axis)[:2], (c + axis)[:2]]),
                     radius=float(m.geom_size[g, 0]))
        else:
            continue                      # planes and the like: not part of the picture
        out.append(s)
    return out
