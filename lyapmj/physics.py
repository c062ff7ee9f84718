"""The one place that touches MuJoCo.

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
  constraints (closed chains).
* ``clearance``: the signed distance of every judged geom pair along any
  trajectory (physics or kinematic), by setting qpos and asking MuJoCo, so
  both engines are judged by one geometry.

The robot's velocity coordinates are the joint rates here (A(q) = I for every
robot that has a MuJoCo model so far); coordinate i is joint ``coords[i]`` and
actuator ``coords[i]``.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from .trajectory import Trajectory

DISTMAX = 100.0       # distances are capped here; far larger than any scene


class Scene:
    def __init__(self, scenario):
        self.scenario = scenario
        try:
            self.model = mujoco.MjModel.from_xml_path(str(scenario.scene))
        except ValueError as e:
            raise ValueError(f"scene: {scenario.scene.name} does not compile: {e}") from None
        m = self.model
        coords = scenario.robot.coords
        try:
            jids = [m.joint(c).id for c in coords]
            self.act = np.array([m.actuator(c).id for c in coords])
        except KeyError as e:
            raise ValueError(f"scene: {scenario.scene.name} lacks a joint or actuator named after "
                             f"every coordinate {list(coords)}: {e}") from None
        self.qadr = np.array([m.jnt_qposadr[j] for j in jids])
        self.vadr = np.array([m.jnt_dofadr[j] for j in jids])
        self.actadr = np.array([m.actuator_actadr[a] for a in self.act])
        self.sites = np.array([m.site(p).id if _has(m.site, p) else -1
                               for p in scenario.robot.point_names])
        self.pairs, self.pair_names = judged_pairs(m)
        names = {tuple(sorted(c)) for c in scenario.physics.intended_contacts}
        geoms = {m.geom(g).name for g in range(m.ngeom)}
        for c in scenario.physics.intended_contacts:
            for g in c:
                if g not in geoms:
                    raise ValueError(f"physics.intended_contacts: no geom {g!r} in {scenario.scene.name}")
        self.intended = np.array([tuple(sorted(n.split("|"))) in names for n in self.pair_names], dtype=bool)
        # Bodies the robot holds (the bar of chapter 4): their planar joints, so
        # that a kinematic trajectory can carry them where the thesis assumes.
        self.holds = []
        for h in scenario.holds:
            try:
                b = m.body(h.body).id
            except KeyError:
                raise ValueError(f"hold.body: no body {h.body!r} in {scenario.scene.name}") from None
            j0, nj = m.body_jntadr[b], m.body_jntnum[b]
            kinds = [int(m.jnt_type[j]) for j in range(j0, j0 + nj)]
            if kinds != [int(mujoco.mjtJoint.mjJNT_SLIDE)] * 2 + [int(mujoco.mjtJoint.mjJNT_HINGE)]:
                raise ValueError(f"hold.body: {h.body!r} needs joints slide x, slide y, hinge z")
            self.holds.append((h, m.jnt_qposadr[j0:j0 + 3].copy(), m.body_pos[b, :2].copy()))

    def qpos_of(self, q):
        """Full MuJoCo qpos (N, nq) for robot coordinates q (N, ncoords): held
        bodies placed as the thesis assumes (rigidly at the first point plus half
        the offset, unrotated relative to the offset's direction)."""
        q = np.atleast_2d(q)
        out = np.tile(self.model.qpos0, (len(q), 1))
        out[:, self.qadr] = q
        if self.holds:
            pts = self.scenario.robot.points(q)[0]
            names = self.scenario.robot.point_names
            for h, adr, rest in self.holds:
                off = np.asarray(h.offset)
                centre = pts[:, names.index(h.points[0])] + off / 2
                out[:, adr[0]] = centre[:, 0] - rest[0]
                out[:, adr[1]] = centre[:, 1] - rest[1]
                # the body's own x axis runs from the first point to the second
                out[:, adr[2]] = np.arctan2(off[1], off[0])
        return out

    def qpos_along(self, traj):
        """Full qpos of every sample of a trajectory: recorded by physics, built
        by ``qpos_of`` for the kinematic reference."""
        return traj.extra["qpos"] if "qpos" in traj.extra else self.qpos_of(traj.q)

    def data_at(self, q, v=None):
        d = mujoco.MjData(self.model)
        d.qpos[self.qadr] = q
        if v is not None:
            d.qvel[self.vadr] = v
            d.act[self.actadr] = v       # the servo's reference starts at the current rate
        mujoco.mj_forward(self.model, d)
        return d


def _has(accessor, name):
    try:
        accessor(name)
        return True
    except KeyError:
        return False


def judged_pairs(m):
    """Every (moving geom, other geom) pair that can collide, robot geom first.

    Collision geoms are those with a nonzero contype or conaffinity. Pairs in one
    body, or in a parent and its child (joined at their joint), are not judged:
    MuJoCo does not collide them either -- unless the parent is the world.
    """
    coll = [g for g in range(m.ngeom) if m.geom_contype[g] or m.geom_conaffinity[g]]
    moving = [g for g in coll if m.body_weldid[m.geom_bodyid[g]] != 0]
    pairs, seen = [], set()
    for g1 in moving:
        for g2 in coll:
            b1, b2 = m.geom_bodyid[g1], m.geom_bodyid[g2]
            adjacent = (m.body_parentid[b1] == b2 and b2 != 0) or (m.body_parentid[b2] == b1 and b1 != 0)
            if b1 == b2 or adjacent:
                continue
            key = frozenset((g1, g2))
            if key in seen:
                continue
            seen.add(key)
            pairs.append((g1, g2))
    names = [f"{m.geom(a).name}|{m.geom(b).name}" for a, b in pairs]
    return np.array(pairs, dtype=int).reshape(-1, 2), names


def _warnings(d):
    return int(d.warning.number.sum())


def simulate(scenario, duration, scene: Scene | None = None) -> Trajectory:
    scene = scene or Scene(scenario)
    m, ctrl = scene.model, scenario.controller
    d = scene.data_at(scenario.q0, scenario.v0)
    dt = m.opt.timestep
    n = int(round(duration / dt))
    nq, nv, nm = len(scenario.q0), len(scenario.v0), len(scenario.potential.names)
    t = np.empty(n + 1)
    q = np.empty((n + 1, nq))
    v = np.empty((n + 1, nv))
    u = np.zeros((n + 1, nv))
    a_real = np.full((n + 1, nv), np.nan)
    qpos = np.empty((n + 1, m.nq))
    eq_viol = np.zeros(n + 1)          # largest |violation| of an equality row (closed chains)
    eq_force = np.zeros(n + 1)         # norm of the equality constraint forces
    act_force = np.zeros((n + 1, len(scene.act)))
    EQ = int(mujoco.mjtConstraint.mjCNSTR_EQUALITY)
    V = np.empty(n + 1)
    W = np.empty((n + 1, nm))
    left, diverged = None, None
    warn0 = _warnings(d)
    names = scenario.potential.names
    k = 0
    for k in range(n + 1):
        qk, vk = d.qpos[scene.qadr], d.qvel[scene.vadr]
        t[k], q[k], v[k], qpos[k] = d.time, qk, vk, d.qpos
        ev = ctrl.evaluate(qk[None], vk[None])
        V[k], W[k], u[k] = ev["V"][0], ev["W"][0], ev["u"][0]
        # A non-finite state makes V non-finite, so two scalar checks cover it.
        if not (math.isfinite(V[k]) and math.isfinite(u[k].sum())):
            diverged = {"time": float(d.time), "reason": "non-finite state, V or u"}
            break
        if nm and W[k].min() <= 0:
            i = int(np.argmin(W[k]))
            where = "initial state outside D(V)" if k == 0 else "the physics state left D(V)"
            left = {"term": names[i], "time": float(d.time),
                    "reason": f"{where}: {names[i]} = {W[k, i]:.6g} <= 0"}
            break
        if k == n:
            break
        d.ctrl[scene.act] = u[k]
        mujoco.mj_step(m, d)
        a_real[k] = (d.qvel[scene.vadr] - vk) / dt
        act_force[k] = d.actuator_force[scene.act]
        if m.neq:
            rows = d.efc_type[:d.nefc] == EQ
            if rows.any():
                eq_viol[k] = np.abs(d.efc_pos[:d.nefc][rows]).max()
                eq_force[k] = np.linalg.norm(d.efc_force[:d.nefc][rows])
        if _warnings(d) != warn0:
            kinds = [mujoco.mjtWarning(i).name for i, w in enumerate(d.warning) if w.number]
            diverged = {"time": float(d.time), "reason": f"MuJoCo warning {', '.join(kinds)}"}
            k += 1
            t[k], q[k], v[k], qpos[k] = d.time, d.qpos[scene.qadr], d.qvel[scene.vadr], d.qpos
            V[k], W[k] = np.nan, np.nan
            break
    end = k + 1
    return Trajectory(
        engine="physics", t=t[:end], q=q[:end], v=v[:end], u=u[:end], V=V[:end], W=W[:end],
        left_domain=left, diverged=diverged,
        extra={"a_real": a_real[:end], "qpos": qpos[:end], "actuator_force": act_force[:end],
               "equality_violation": eq_viol[:end], "equality_force": eq_force[:end],
               "timestep": dt, "integrator": mujoco.mjtIntegrator(m.opt.integrator).name})


def clearance(scene: Scene, qpos) -> np.ndarray:
    """Signed distance (N, n_pairs) of every judged pair at each full qpos (N, nq)."""
    m = scene.model
    d = mujoco.MjData(m)
    out = np.empty((len(qpos), len(scene.pairs)))
    for i, qi in enumerate(qpos):
        d.qpos[:] = qi
        mujoco.mj_kinematics(m, d)
        for j, (g1, g2) in enumerate(scene.pairs):
            out[i, j] = mujoco.mj_geomDistance(m, d, g1, g2, DISTMAX, None)
    return out


def site_positions(scene: Scene, q):
    """MuJoCo's (x, y) of every robot point that has a site of its name, (N, n_points, 2)."""
    d = mujoco.MjData(scene.model)
    out = np.full((len(q), len(scene.sites), 2), np.nan)
    for i, qi in enumerate(q):
        d.qpos[scene.qadr] = qi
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
        elif kind in (int(mujoco.mjtGeom.mjGEOM_CYLINDER), int(mujoco.mjtGeom.mjGEOM_SPHERE)):
            s.update(kind="circle", center=c[:2].copy(), radius=float(m.geom_size[g, 0]))
        elif kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
            axis = R[:, 2] * m.geom_size[g, 1]
            s.update(kind="capsule", ends=np.array([(c - axis)[:2], (c + axis)[:2]]),
                     radius=float(m.geom_size[g, 0]))
        else:
            continue                      # planes and the like: not part of the picture
        out.append(s)
    return out
