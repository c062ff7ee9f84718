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

from __future__ import annotations

import copy
import ctypes
import math
import threading
from dataclasses import dataclass
from pathlib import Path

import llvmlite.binding as _llvm
import mujoco
import numpy as np
from numba import carray, njit, types
from numba.extending import intrinsic

from . import core
from .errors import ModelMapError
from .trajectory import PhysicsRecord, Trajectory

DISTMAX = 100.0       # distances are capped here; far larger than any scene


# ------------------------------------------------------------- the Scene ----
# A Scene is built from four parts, each found in the compiled model by one
# function: where the coordinates are (CoordinateMap), how the velocities are
# measured and driven (VelocityMap), which geom pairs are judged (Pair), and
# the bodies the robot holds (HeldBody).

# A free joint's qpos is (x, y, z, qw, qx, qy, qz), its qvel (vx, vy, vz, wx, wy, wz).
FREE_QPOS = {"x": 0, "y": 1, "yaw": 3}     # "yaw": read from the quaternion, which starts here
FREE_QVEL = {"x": 0, "y": 1, "yaw": 5}     # "yaw": the rate about z


@dataclass(frozen=True)
class CoordinateMap:
    """Where each coordinate q_i is in MuJoCo's state: a hinge or slide joint,
    or x, y or yaw of a free joint (its quaternion for yaw)."""

    joint: np.ndarray       # (nq,) joint ids
    component: tuple        # "" (a hinge or slide), "x", "y" or "yaw" of a free joint
    qadr: np.ndarray        # (nq,) qpos address (for yaw: the quaternion's)
    vadr: np.ndarray        # (nq,) qvel address
    yaw: np.ndarray         # (nq,) bool: read from a quaternion
    free_quat: np.ndarray   # qpos addresses of the quaternions of the free joints used

    def is_free(self):
        return len(self.free_quat) > 0


def coordinate_map(m, scenario, where) -> CoordinateMap:
    FREE = int(mujoco.mjtJoint.mjJNT_FREE)
    joints, comps = [], []
    for c in scenario.robot.coords:
        name, comp = scenario.physics.q.get(c, (c, ""))
        j = _id(m.joint, name, f"physics.q.{c}", "joint", where)
        if (int(m.jnt_type[j]) == FREE) != bool(comp):
            raise ModelMapError(f"physics.q.{c}", f"joint {name!r} needs "
                                f"{'a component :x, :y or :yaw' if comp == '' else 'to be a free joint'}")
        joints.append(j)
        comps.append(comp)
    qadr = [m.jnt_qposadr[j] + (FREE_QPOS[cp] if cp else 0) for j, cp in zip(joints, comps)]
    vadr = [m.jnt_dofadr[j] + (FREE_QVEL[cp] if cp else 0) for j, cp in zip(joints, comps)]
    quat = sorted({int(m.jnt_qposadr[j]) + FREE_QPOS["yaw"] for j, cp in zip(joints, comps) if cp})
    return CoordinateMap(np.array(joints, np.int64), tuple(comps), np.array(qadr, np.int64),
                         np.array(vadr, np.int64), np.array([cp == "yaw" for cp in comps], np.bool_),
                         np.array(quat, np.int64))


@dataclass(frozen=True)
class VelocityMap:
    """How each velocity v_i meets the model: measured, v_i = C_i qvel (scale
    times a joint's or a fixed tendon's rate), its actuator (an acceleration
    command) taking u_i / scale; or internal (kept by the controller). The
    coordinates no measured velocity drives, with a velocity servo named like
    their joint, follow A(q) v (the planar base); other hinges are passive
    (free wheels)."""

    C: np.ndarray           # (nv, model nv)
    measured: np.ndarray    # (nv,) bool
    scale: np.ndarray       # (nv,)
    meas_idx: np.ndarray    # indices of the measured velocities
    act_meas: np.ndarray    # their actuators
    actadr: np.ndarray      # their actuators' activation addresses
    servo: np.ndarray       # coordinates driven by velocity servos
    servo_act: np.ndarray   # those servos
    passive: tuple          # passive hinge joints

    @property
    def C_meas(self):
        """The measured velocities' rows of C (the loop reads these)."""
        return self._C_meas

    def __post_init__(self):
        object.__setattr__(self, "_C_meas", np.ascontiguousarray(self.C[self.measured]))


def velocity_map(m, scenario, coords: CoordinateMap, where) -> VelocityMap:
    robot, ph = scenario.robot, scenario.physics
    nv = len(robot.velocities)
    vmap = ph.v or {c: ("joint", robot.coords[i] if i < len(robot.coords) else c, 1.0)
                    for i, c in enumerate(robot.velocities)}
    C = np.zeros((nv, m.nv))
    measured = np.zeros(nv, bool)
    act = np.full(nv, -1)
    scale = np.ones(nv)
    driven = set()                                  # dofs a measured velocity owns
    for i, c in enumerate(robot.velocities):
        spec = vmap[c]
        if spec[0] == "internal":
            continue
        kind, name, s = spec
        field = f"physics.v.{c}" if ph.v else f"physics.v.{c} (default: joint {name!r})"
        if kind == "joint":
            C[i, m.jnt_dofadr[_id(m.joint, name, field, "joint", where)]] = s
        else:
            t = _id(m.tendon, name, field, "tendon", where)
            for w in range(m.tendon_adr[t], m.tendon_adr[t] + m.tendon_num[t]):
                if int(m.wrap_type[w]) != int(mujoco.mjtWrap.mjWRAP_JOINT):
                    raise ModelMapError(field, f"tendon {name!r} must be a fixed tendon")
                C[i, m.jnt_dofadr[m.wrap_objid[w]]] += s * m.wrap_prm[w]
        measured[i], scale[i] = True, s
        act[i] = _actuator(m, name, field, where, integrator=True)
        driven |= set(np.flatnonzero(C[i]))
    servo, servo_act = [], []
    for i, (j, cp) in enumerate(zip(coords.joint, coords.component)):
        if cp or m.jnt_dofadr[j] in driven:
            continue
        name = m.joint(j).name
        if _has(m.actuator, name):
            servo.append(i)
            servo_act.append(_actuator(m, name, f"physics.q.{robot.coords[i]}", where, integrator=False))
    if (~measured).any() and not servo:
        raise ModelMapError("physics.v", f"internal velocities need coordinates driven by velocity "
                                         f"servos (actuators named like their joints) in {where}")
    mapped = set(coords.joint.tolist()) | {int(m.dof_jntid[d]) for d in driven}
    passive = tuple(j for j in range(m.njnt) if j not in mapped
                    and int(m.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_HINGE))
    act_meas = act[measured]
    return VelocityMap(C=C, measured=measured, scale=scale, meas_idx=np.flatnonzero(measured).astype(np.int64),
                       act_meas=act_meas, actadr=np.array([m.actuator_actadr[a] for a in act_meas], np.int64),
                       servo=np.array(servo, np.int64), servo_act=np.array(servo_act, np.int64), passive=passive)


@dataclass(frozen=True)
class Pair:
    """A geom pair whose signed distance is judged, the robot's geom first."""

    geom1: int
    geom2: int
    name: str               # "geom1|geom2" by name
    intended: bool          # a contact the scenario means (the tip on the wall, the tips holding the bar)


def judged_pairs(m, intended_contacts=(), where="") -> list[Pair]:
    """Every pair of collision geoms (contype or conaffinity nonzero) of which
    one moves, but two geoms of one body or of a body and its parent (joined
    at their joint; MuJoCo never collides those either), unless the parent
    is the world.

    MuJoCo's contype/conaffinity filter is deliberately not applied: the
    verdict "contact-free" is about geometry, not about which contacts MuJoCo
    computes. A scene that switches a pair's contact off (to keep physics from
    pushing two bodies apart) still has those bodies judged when they pass
    through each other. (No built-in scene filters a pair.)"""
    geoms = {m.geom(g).name for g in range(m.ngeom)}
    for k, c in enumerate(intended_contacts):
        for g in c:
            if g not in geoms:
                raise ModelMapError(f"physics.intended_contacts[{k}]", f"no geom {g!r} in {where}")
    meant = {tuple(sorted(c)) for c in intended_contacts}
    coll = [g for g in range(m.ngeom) if m.geom_contype[g] or m.geom_conaffinity[g]]
    moving = [g for g in coll if m.body_weldid[m.geom_bodyid[g]] != 0]
    pairs, seen = [], set()
    for g1 in moving:
        for g2 in coll:
            b1, b2 = m.geom_bodyid[g1], m.geom_bodyid[g2]
            adjacent = (m.body_parentid[b1] == b2 and b2 != 0) or (m.body_parentid[b2] == b1 and b1 != 0)
            if b1 == b2 or adjacent or frozenset((g1, g2)) in seen:
                continue
            seen.add(frozenset((g1, g2)))
            n1, n2 = m.geom(g1).name, m.geom(g2).name
            pairs.append(Pair(g1, g2, f"{n1}|{n2}", tuple(sorted((n1, n2))) in meant))
    return pairs


@dataclass(frozen=True)
class HeldBody:
    """A body the robot holds (the bar of chapter 4), with the qpos addresses
    of its planar joints (slide x, slide y, hinge z) and its rest position, so
    that a kinematic trajectory can carry it where the thesis assumes."""

    hold: object            # the scenario's Hold
    qadr: np.ndarray        # (3,)
    rest: np.ndarray        # (2,) the body's position in its parent at qpos 0


def held_bodies(m, scenario, where) -> list[HeldBody]:
    out = []
    PLANAR = [int(mujoco.mjtJoint.mjJNT_SLIDE)] * 2 + [int(mujoco.mjtJoint.mjJNT_HINGE)]
    for k, h in enumerate(scenario.holds):
        b = _id(m.body, h.body, f"hold[{k}].body", "body", where)
        j0, nj = m.body_jntadr[b], m.body_jntnum[b]
        if [int(m.jnt_type[j]) for j in range(j0, j0 + nj)] != PLANAR:
            raise ModelMapError(f"hold[{k}].body", f"{h.body!r} needs joints slide x, slide y, hinge z")
        out.append(HeldBody(h, m.jnt_qposadr[j0:j0 + 3].copy(), m.body_pos[b, :2].copy()))
    return out


def _id(accessor, name, field, kind, where):
    try:
        return accessor(name).id
    except KeyError:
        raise ModelMapError(field, f"no {kind} {name!r} in {where}") from None


def _actuator(m, name, field, where, integrator):
    a = _id(m.actuator, name, field, "actuator", where)
    if (int(m.actuator_dyntype[a]) == int(mujoco.mjtDyn.mjDYN_INTEGRATOR)) != integrator:
        kind = "an acceleration command (dyntype integrator)" if integrator else "a velocity servo"
        raise ModelMapError(field, f"actuator {name!r} in {where} must be {kind}")
    return a


def actuate(m, velocities: VelocityMap, a):
    """The scenario's real actuation (``scenario.physics.actuation``) written
    into its compiled model; nothing changes for the ideal one. The gain and
    force limit apply to every actuator the loop drives (acceleration
    commands and the planar base's velocity servos: force = kv (act - rate))."""
    driven = [*velocities.act_meas, *velocities.servo_act]
    if a.timestep is not None:
        m.opt.timestep = a.timestep
    for i in driven:
        if a.servo_kv is not None:
            m.actuator_gainprm[i, 0], m.actuator_biasprm[i, 2] = a.servo_kv, -a.servo_kv
        if a.force_limit is not None:
            m.actuator_forcelimited[i] = 1
            m.actuator_forcerange[i] = (-a.force_limit, a.force_limit)
    if a.friction_scale != 1.0:
        m.geom_friction[:] *= a.friction_scale
    if a.mass_scale != 1.0:
        m.body_mass[1:] *= a.mass_scale
        m.body_inertia[1:] *= a.mass_scale
        mujoco.mj_setConst(m, mujoco.MjData(m))


def check_model(scenario):
    """Refuse (``ModelMapError``, naming the field) a scenario whose joints,
    actuators, tendons, geoms or held bodies its model lacks or has of the
    wrong kind: the checks of building its Scene."""
    Scene(scenario)


class _Prefixed:
    """A compiled model whose robot's names carry a prefix (dm_control's
    ``mjcf.attach`` puts the attached model's name and a slash before every
    name in it): the scenario's names are looked up with the prefix, then as
    the joint of the attachment frame (dm_control's convention moves a free
    joint there, and names it PREFIX NAME/), then as they are. Everything
    else is the model's."""

    NAMED = ("joint", "tendon", "actuator", "body", "site", "geom")

    def __init__(self, m, prefix):
        self._m, self._prefix = m, prefix

    def __getattr__(self, key):
        found = getattr(self._m, key)
        if key not in self.NAMED:
            return found

        def named(name):
            if isinstance(name, str) and not name.startswith(self._prefix):
                for full in (self._prefix + name, self._prefix + name + "/"):
                    try:
                        return found(full)
                    except KeyError:
                        pass
            return found(name)
        return named


class Scene:
    """A scenario's compiled MJCF and how the scenario meets it: ``coords``,
    ``velocities``, the judged ``pairs`` and the ``holds``, each built from the
    model by its own function above. Compiled once per run and passed on.

    ``model``: another compiled model to run the scenario's robot in (the
    robot's MJCF attached into a model of your own with dm_control's
    ``mjcf.attach``, ``Physics.model.ptr``), its names under ``prefix``
    ("car-wheeled/"); the scenario's actuation is written into it. There an
    intended contact with a geom the model lacks (the wall of the scene the
    robot came from) is not judged as intended."""

    def __init__(self, scenario, model: mujoco.MjModel | None = None, prefix: str = ""):
        self.scenario = scenario
        intended = scenario.physics.intended_contacts
        if model is None:
            try:
                self.model = mujoco.MjModel.from_xml_path(str(scenario.scene))
            except ValueError as e:
                # MuJoCo's own message, on one line
                said = "; ".join(ln.strip() for ln in str(e).splitlines() if ln.strip())
                raise ModelMapError("scene", f"MuJoCo refuses {str(scenario.scene)!r}: {said}") from None
            where = scenario.scene.name
        else:
            self.model, where = model, f"the model given (names under {prefix!r})"
            names = {model.geom(g).name for g in range(model.ngeom)}
            intended = [tuple(prefix + g for g in c) for c in intended]
            intended = [c for c in intended if set(c) <= names]
        m = _Prefixed(self.model, prefix) if prefix else self.model
        self.coords = coordinate_map(m, scenario, where)
        self.velocities = velocity_map(m, scenario, self.coords, where)
        self.actuation = scenario.physics.actuation
        actuate(self.model, self.velocities, self.actuation)
        self.pairs = judged_pairs(self.model, intended, where)
        self.holds = held_bodies(m, scenario, where)
        self.sites = np.array([m.site(p).id if _has(m.site, p) else -1 for p in scenario.robot.point_names])
        # equality rows (closed chains) read by the compiled loop after every step
        self.eq_rows, self.efc_offsets = _equality_rows(self.model, scenario, self)
        self._spares = threading.local()

    def __getstate__(self):                     # a Scene crosses processes (a run's result): its spares stay
        return {k: v for k, v in self.__dict__.items() if k != "_spares"}

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._spares = threading.local()

    def spare(self, purpose: str) -> mujoco.MjData:
        """An MjData of the model kept for ``purpose`` (a run, the clearance)
        and reused by the calls of one thread: making a fresh one zeroes the
        model's whole arena, a sizeable share of a short sweep run."""
        d = getattr(self._spares, purpose, None)
        if d is None:
            d = mujoco.MjData(self.model)
            setattr(self._spares, purpose, d)
        return d

    def rebound(self, scenario) -> "Scene":
        """This Scene for another scenario of the same model, names and
        physics settings (a sweep's next point: its gains, initial state or
        targets changed): the model is not compiled again. ValueError where
        the scenario differs in anything the Scene was built from."""
        old = self.scenario
        same = (scenario.scene == old.scene and scenario.physics == old.physics and scenario.holds == old.holds
                and scenario.robot.coords == old.robot.coords and scenario.robot.velocities == old.robot.velocities
                and scenario.robot.point_names == old.robot.point_names)
        if not same:
            raise ValueError("rebound: the scenario differs in its model, names or physics settings")
        new = copy.copy(self)
        new.scenario = scenario
        new._spares = self._spares                # (copy drops them, as pickling does): one model, one thread's
        return new

    @property
    def pair_names(self):
        return [p.name for p in self.pairs]

    @property
    def intended(self):
        return np.array([p.intended for p in self.pairs], dtype=bool)

    @property
    def pair_ids(self):
        return np.array([(p.geom1, p.geom2) for p in self.pairs], dtype=np.int32).reshape(-1, 2)

    @property
    def pair_bounds(self):
        """Per judged pair (how, a, b, counted): how its distance can be
        bounded from below -- BY_BOX (a is a box, b any finite geom),
        BY_SPHERES (a and b finite: their bounding spheres) or NOT_BOUNDED (a
        plane or a height field, or an intended contact, whose whole path is
        judged); counted: 1 where the pair is not an intended contact (its
        distance is a candidate for the least clearance)."""
        box = int(mujoco.mjtGeom.mjGEOM_BOX)
        infinite = (int(mujoco.mjtGeom.mjGEOM_PLANE), int(mujoco.mjtGeom.mjGEOM_HFIELD))   # no bounding sphere
        t = self.model.geom_type
        out = np.zeros((len(self.pairs), 4), np.int32)
        for j, p in enumerate(self.pairs):
            g1, g2 = p.geom1, p.geom2
            out[j, 3] = 0 if p.intended else 1
            if p.intended or t[g1] in infinite or t[g2] in infinite:
                continue
            if t[g2] == box:
                g1, g2 = g2, g1
            out[j, :3] = BY_BOX if t[g1] == box else BY_SPHERES, g1, g2
        return out

    def qpos_of(self, q):
        """Full MuJoCo qpos (N, nq) for robot coordinates q (N, ncoords): held
        bodies placed as the thesis assumes (rigidly at the first point plus half
        the offset, unrotated relative to the offset's direction); a free joint
        keeps its model height, level at the coordinates' yaw."""
        q = np.atleast_2d(q)
        cm = self.coords
        out = np.tile(self.model.qpos0, (len(q), 1))
        out[:, cm.qadr[~cm.yaw]] = q[:, ~cm.yaw]
        for i in np.flatnonzero(cm.yaw):                  # a level body turned by yaw about z
            a = cm.qadr[i]
            out[:, a:a + 4] = 0.0
            out[:, a] = np.cos(q[:, i] / 2)
            out[:, a + 3] = np.sin(q[:, i] / 2)
        if self.holds:
            pts = self.scenario.robot.positions(q)
            names = self.scenario.robot.point_names
            for hb in self.holds:
                off = np.asarray(hb.hold.offset)
                centre = pts[:, names.index(hb.hold.points[0])] + off / 2
                out[:, hb.qadr[0]] = centre[:, 0] - hb.rest[0]
                out[:, hb.qadr[1]] = centre[:, 1] - hb.rest[1]
                # the body's own x axis runs from the first point to the second
                out[:, hb.qadr[2]] = np.arctan2(off[1], off[0])
        return out

    def qpos_along(self, traj):
        """Full qpos of every sample of a trajectory: recorded by physics, built
        by ``qpos_of`` for the kinematic reference."""
        return traj.physics.qpos if traj.physics is not None else self.qpos_of(traj.q)

    def data_at(self, q, v=None, into: mujoco.MjData | None = None):
        """MjData at (q, v): every coordinate's joint moving at its rate A(q) v,
        measured velocities set on their joints, servos' references at the current
        rates, and passive hinges touching the ground rolling without slip.
        ``into``: an MjData of the model to reset and use (the same bits as a
        fresh one, which MuJoCo makes by the same reset)."""
        m = self.model
        if into is None:
            d = mujoco.MjData(m)
        else:
            d = into
            mujoco.mj_resetData(m, d)
        d.qpos[:] = self.qpos_of(q)[0]
        if v is not None:
            v = np.asarray(v, float)
            rates = (self.scenario.robot.A(np.asarray(q, float)[None]) @ v)[0]
            vm = self.velocities
            d.qvel[self.coords.vadr] = rates
            for Ci, vi in zip(vm.C_meas, v[vm.measured]):
                # least-norm change of qvel that gives C_i qvel = v_i
                d.qvel[:] += Ci * (vi - Ci @ d.qvel) / (Ci @ Ci)
            d.act[vm.actadr] = (vm.C_meas @ d.qvel) / vm.scale[vm.measured]
            mujoco.mj_forward(m, d)
            self._roll(d)
        mujoco.mj_forward(m, d)
        return d

    def _roll(self, d):
        """Passive hinges whose geoms touch a static geom (free wheels on the
        floor) get the rate that best removes the contact point's slip."""
        m = self.model
        jacp = np.zeros((3, m.nv))
        for j in self.velocities.passive:
            b, dof = m.jnt_bodyid[j], m.jnt_dofadr[j]
            for c in d.contact[:d.ncon]:
                b1, b2 = m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2]
                other = b2 if b1 == b else b1 if b2 == b else None
                if other is None or m.body_weldid[other] != 0:
                    continue
                mujoco.mj_jac(m, d, jacp, None, c.pos, b)
                col = jacp[:, dof]
                if col @ col > 0:
                    d.qvel[dof] -= col @ (jacp @ d.qvel) / (col @ col)


def _equality_rows(m, scenario, scene):
    """How many constraint rows the model's equalities make (MuJoCo puts them
    first among the constraint rows), and where mjData keeps the pointers to
    the per-step constraint arrays efc_pos and efc_force (they move within the
    arena as contacts come and go), so that the compiled loop can read the
    equality rows' violation and force after every step. Found by looking for
    the arrays' current addresses among mjData's words, and checked after a
    step; (0, None) where the model has no equality."""
    if not m.neq:
        return 0, None
    d = scene.data_at(scenario.q0, scenario.v0)
    EQ = int(mujoco.mjtConstraint.mjCNSTR_EQUALITY)
    rows = int(np.sum(d.efc_type[:d.nefc] == EQ))
    if not rows or not np.all(d.efc_type[:rows] == EQ):
        raise RuntimeError("scene: the equality constraints' rows are not the first constraint rows")
    want = {"efc_pos": d.efc_pos.ctypes.data, "efc_force": d.efc_force.ctypes.data}
    found = {}
    for off in range(0, 1 << 21, 8):          # mjData is ~200 kB; its pointers come last
        w = ctypes.c_uint64.from_address(d._address + off).value
        for k, a in want.items():
            if w == a and k not in found:
                found[k] = off
        if len(found) == 2:
            break
    else:
        raise RuntimeError("scene: the constraint arrays' pointers were not found in mjData")
    offsets = np.array([found["efc_pos"], found["efc_force"]], dtype=np.int64)
    mujoco.mj_step(m, d)
    for k, off in zip(("efc_pos", "efc_force"), offsets):
        if ctypes.c_uint64.from_address(d._address + int(off)).value != getattr(d, k).ctypes.data:
            raise RuntimeError(f"scene: mjData's {k} pointer is not where it was found")
    return rows, offsets


@intrinsic
def _f64_at(typingctx, addr):
    """The float64 array MuJoCo keeps at an address (an integer)."""
    def codegen(context, builder, sig, args):
        return builder.inttoptr(args[0], context.get_value_type(types.CPointer(types.float64)))
    return types.CPointer(types.float64)(types.intp), codegen


@intrinsic
def _i64_at(typingctx, addr):
    def codegen(context, builder, sig, args):
        return builder.inttoptr(args[0], context.get_value_type(types.CPointer(types.int64)))
    return types.CPointer(types.int64)(types.intp), codegen


@njit(cache=True, error_model="numpy")
def _equality(daddr, offsets, rows):
    """(largest |violation|, norm of the force) of the first ``rows`` constraint rows."""
    pos = carray(_f64_at(carray(_i64_at(daddr + offsets[0]), 1)[0]), rows)
    frc = carray(_f64_at(carray(_i64_at(daddr + offsets[1]), 1)[0]), rows)
    viol, f2 = 0.0, 0.0
    for i in range(rows):
        viol = max(viol, abs(pos[i]))
        f2 += frc[i] * frc[i]
    return viol, math.sqrt(f2)


def _has(accessor, name):
    try:
        accessor(name)
        return True
    except KeyError:
        return False


def _warnings(d):
    return int(d.warning.number.sum())


# ------------------------------------------------------- the closed loop ----
# The loop runs compiled: numba calls MuJoCo's own mj_step (the C function of
# the library the Python bindings loaded, by its symbol), so a step of the
# closed loop costs the physics, the controller and a few array copies, with
# no Python in between. ``Loop`` (the dm_control environment's path) calls
# the same compiled read and apply, so both are the same loop, state for state.

def _mujoco_library():
    here = Path(mujoco.__file__).parent
    for pattern in ("libmujoco.so*", "libmujoco*.dylib", "mujoco*.dll"):
        found = sorted(here.glob(pattern))
        if found:
            return ctypes.CDLL(str(found[-1]))
    raise ImportError(f"the MuJoCo library is not beside {mujoco.__file__}")


_LIB = _mujoco_library()
for _name in ("mj_step", "mj_kinematics", "mj_geomDistance"):
    _llvm.add_symbol(_name, ctypes.cast(getattr(_LIB, _name), ctypes.c_void_p).value)
# pointers travel as integers (the addresses the bindings give)
_mj_step = types.ExternalFunction("mj_step", types.void(types.intp, types.intp))
_mj_kinematics = types.ExternalFunction("mj_kinematics", types.void(types.intp, types.intp))
_mj_geomDistance = types.ExternalFunction(
    "mj_geomDistance", types.float64(types.intp, types.intp, types.int32, types.int32, types.float64, types.intp))


@njit(cache=True, error_model="numpy", inline="always")
def _read(qpos, qvel, qadr, yaw, meas, Cm, v_int, prev, have_prev, q, v):
    """(q, v) the controller sees: coordinates from qpos (a free joint's yaw
    from its quaternion, on the branch nearest ``prev``), measured velocities
    C qvel, the others the loop's own."""
    for i in range(len(qadr)):
        if yaw[i]:                          # qadr: the quaternion (w, x, y, z)
            a = qadr[i]
            w, x, y, z = qpos[a], qpos[a + 1], qpos[a + 2], qpos[a + 3]
            qi = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
            if have_prev:
                d = qi - prev[i]
                qi = prev[i] + (d - 2 * math.pi * round(d / (2 * math.pi)))
            q[i] = qi
        else:
            q[i] = qpos[qadr[i]]
    v[:] = v_int
    for r in range(len(meas)):
        acc = 0.0
        for j in range(len(qvel)):
            acc += Cm[r, j] * qvel[j]
        v[meas[r]] = acc


@njit(cache=True, error_model="numpy", inline="always")
def _apply(F, I, t, q, v, u, dt, ctrl, meas, act, scale, servo, servo_act, v_int, A, An, qn):
    """u to the actuators: acceleration commands to the measured velocities'
    servos; the planar base's servos get the rates the kinematic model gives at
    the end of this step (the velocity implicit integration moves them with);
    the internal velocities integrate u."""
    for r in range(len(meas)):
        ctrl[act[r]] = u[meas[r]] / scale[meas[r]]
    if len(servo):
        core.A_of(F, I, t, q, A)
        for i in range(t.nq):
            acc = 0.0
            for c in range(t.nv):
                acc += A[i, c] * v[c]
            qn[i] = q[i] + dt * acc
        core.A_of(F, I, t, qn, An)
        for r in range(len(servo)):
            acc = 0.0
            for c in range(t.nv):
                acc += An[servo[r], c] * (v[c] + dt * u[c])
            ctrl[servo_act[r]] = acc
    for c in range(t.nv):
        v_int[c] += dt * u[c]


_CAPSULE, _SPHERE = int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_SPHERE)
# A bound is kept only where it lies this far above the least distance
# measured (and 0): the bound and MuJoCo's distance round differently (a
# face-plane bound is MuJoCo's distance where a face is nearest), and the
# true distance behind a kept bound must lie above the least for certain.
BOUND_SLACK = 1e-9
NOT_BOUNDED, BY_BOX, BY_SPHERES = 0, 1, 2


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


# how the compiled loop stopped (0: it goes on)
DONE, NONFINITE, LEFT, WARNED = 1, 2, 3, 4


@njit(cache=True, error_model="numpy")
def _scratch(t):
    """The per-sample scratch of ``_sample``: ``core.work``'s, then A and q at
    the step's end (the base's servos), u at the true state, q, v and W as seen."""
    _, gP, A, pos, cs, E, gS = core.work(t)
    return (gP, A, pos, cs, E, gS, np.empty((t.nq, t.nv)), np.empty(t.nq), np.empty(t.nv),
            np.empty(t.nq), np.empty(t.nv), np.empty(t.m))


@njit(cache=True, error_model="numpy", inline="always")
def chassis_tilt(qpos, free):
    """The largest tilt (rad) from the vertical of the z axis of a free
    chassis whose quaternion (w, x, y, z) starts at each qpos address in
    ``free``; 0 with none. The closed loop records it at every sample."""
    tl = 0.0
    for a in free:
        x, y = qpos[a + 1], qpos[a + 2]
        tl = max(tl, math.acos(max(-1.0, min(1.0, 1 - 2 * (x * x + y * y)))))
    return tl


# inlined where it is called: a call would cost a reference count on every
# array it is given, each step (and numba inlines at most 32 arguments, so
# the maps and the records come as tuples)
@njit(cache=True, error_model="numpy", inline="always")
def _sample(F, I, t, wk, k, n, time, dt, qpos, qvel, ctrl, maps, v_int, prev, u_cmd, period, sigma, noise, rec):
    """Sample k of a closed loop: read and record it, judge it and, where the
    run goes on (0 returned; else how it stopped), send u to the actuators.
    ``maps``: the scene's (qadr, yaw, meas, Cm, act, scale, servo, servo_act,
    free, vadr); ``rec``: the run's records (T, Q, V, U, V, W, qpos, qdot, tilt).
    u is computed every ``period`` samples and held in ``u_cmd`` between,
    from q and v seen through Gaussian noise (``sigma`` times the row
    ``k // period`` of the run's draws ``noise``); V and the margins, which
    the verdicts judge, are always the true state's."""
    gP, A, pos, cs, E, gS, An, qn, u_true, q_seen, v_seen, W_seen = wk
    qadr, yaw, meas, Cm, act, scale, servo, servo_act, free, vadr = maps
    T, Q, Vl, U, Vv, W, QP, QD, tilt = rec
    nv, nq = t.nv, t.nq
    q, v = Q[k], Vl[k]
    _read(qpos, qvel, qadr, yaw, meas, Cm, v_int, prev, k > 0, q, v)
    prev[:] = q
    T[k] = time
    QP[k] = qpos
    for i in range(nq):
        QD[k, i] = qvel[vadr[i]]
    tilt[k] = chassis_tilt(qpos, free)
    Vv[k], _ = core.control(F, I, t, q, v, u_true, W[k], gP, A, pos, cs, E, gS)
    if k % period == 0:
        if sigma > 0:
            j = k // period
            for i in range(nq):
                q_seen[i] = q[i] + sigma * noise[j, i]
            for c in range(nv):
                v_seen[c] = v[c] + sigma * noise[j, nq + c]
            core.control(F, I, t, q_seen, v_seen, u_cmd, W_seen, gP, A, pos, cs, E, gS)
        else:
            u_cmd[:] = u_true
    U[k] = u_cmd
    # a non-finite state makes V non-finite, so two checks cover it
    usum = 0.0
    for c in range(nv):
        usum += U[k, c]
    if not (math.isfinite(Vv[k]) and math.isfinite(usum)):
        return NONFINITE
    for i in range(t.m):
        if W[k, i] <= 0:
            return LEFT
    if k == n:
        return DONE
    _apply(F, I, t, q, v, U[k], dt, ctrl, meas, act, scale, servo, servo_act, v_int, A, An, qn)
    return 0


@njit(cache=True, error_model="numpy", inline="always")
def _stepped(k, dt, qvel, act_force, meas, Cm, act, scale, v, a_real, f_act):
    """After sample k's step: the accelerations the measured velocities got
    and their actuators' forces."""
    for r in range(len(meas)):
        acc = 0.0
        for j in range(len(qvel)):
            acc += Cm[r, j] * qvel[j]
        a_real[k, meas[r]] = (acc - v[meas[r]]) / dt
        f_act[k, meas[r]] = act_force[act[r]] / scale[meas[r]]


@njit(cache=True, error_model="numpy")
def _run(F, I, maddr, daddr, qpos, qvel, ctrl, act_force, warn, warn0, dt, time,
         qadr, yaw, meas, Cm, act, scale, servo, servo_act, free, vadr,
         v_int, prev, n, eq_rows, efc_offsets, period, sigma, noise, pairs, judge_in_step, bounds, geoms,
         T, Q, Vl, U, Vv, W, QP, QD, tilt, a_real, f_act, eq_viol, eq_force, CL):
    """The closed loop's samples 0 .. n, each read, judged and (but the last)
    stepped; returns (k, status, time) with k the last sample. With
    ``judge_in_step``, every stepped sample's clearance (the judged ``pairs``)
    is taken from the kinematics its own step computed (mj_step's forward pass
    at that state, which the integrator does not touch); the caller judges the
    last sample. ``bounds`` (``Scene.pair_bounds``, or none): a pair that
    can be bounded is measured only where its bound is not above 0 and every
    distance measured so far of a pair not intended; else the bound is kept
    (``simulate``'s ``bounded_clearance``). ``geoms``: the geoms' (xpos,
    xmat, size, type, rbound)."""
    t = core.unpack(I)
    wk = _scratch(t)
    u_cmd = np.zeros(t.nv)
    maps = (qadr, yaw, meas, Cm, act, scale, servo, servo_act, free, vadr)
    rec = (T, Q, Vl, U, Vv, W, QP, QD, tilt)
    least = np.inf                           # the least distance measured of a pair that is not intended
    for k in range(n + 1):
        status = _sample(F, I, t, wk, k, n, time, dt, qpos, qvel, ctrl, maps, v_int, prev, u_cmd, period, sigma,
                         noise, rec)
        if status:
            return k, status, time
        _mj_step(maddr, daddr)
        time += dt
        w = 0
        for i in range(len(warn)):
            w += warn[i]
        if w != warn0:
            # MuJoCo has reset the state it found unstable: the run ends at
            # the last good sample
            return k, WARNED, time
        _stepped(k, dt, qvel, act_force, meas, Cm, act, scale, Vl[k], a_real, f_act)
        if eq_rows:
            eq_viol[k], eq_force[k] = _equality(daddr, efc_offsets, eq_rows)
        if judge_in_step:
            for j in range(pairs.shape[0]):
                how = bounds[j, 0] if len(bounds) else NOT_BOUNDED
                if how != NOT_BOUNDED:
                    a, b = bounds[j, 1], bounds[j, 2]
                    lb = _box_bound(geoms[0], geoms[1], geoms[2], geoms[3], geoms[4], a, b) if how == BY_BOX \
                        else _sphere_bound(geoms[0], geoms[4], a, b)
                    if lb > max(least, 0.0) + BOUND_SLACK:
                        CL[k, j] = lb
                        continue
                CL[k, j] = _mj_geomDistance(maddr, daddr, pairs[j, 0], pairs[j, 1], DISTMAX, 0)
                if len(bounds) and bounds[j, 3]:
                    least = min(least, CL[k, j])
    return n, DONE, time


class Loop:
    """A closed loop's interface to one MjData: ``read`` gives the (q, v) the
    controller sees; ``apply`` sends its u (acceleration commands to the
    measured velocities' servos, the internal velocities' own integration, the
    planar base's servo references). The dm_control environment (lyapmj.env)
    steps through it; ``simulate`` runs the same compiled read and apply."""

    def __init__(self, scene: Scene, v0):
        self.scene, self.robot = scene, scene.scenario.robot
        self.dt = scene.model.opt.timestep
        self.v_int = np.asarray(v0, float).copy()    # the internal velocities' own state
        self.q = None
        self.last = None
        tab = scene.scenario.controller.tables
        self._tab, self._t = tab, core.unpack(tab.I)
        self._A, self._An, self._qn = np.empty((tab.nq, tab.nv)), np.empty((tab.nq, tab.nv)), np.empty(tab.nq)

    def read(self, d):
        """(q, v) at d's state; call once per step (a free joint's yaw is
        unwrapped against the previous reading)."""
        sc = self.scene
        cm, vm = sc.coords, sc.velocities
        q, v = np.empty(len(cm.qadr)), np.empty(len(self.v_int))
        prev = self.q if self.q is not None else q
        _read(d.qpos, d.qvel, cm.qadr, cm.yaw, vm.meas_idx, vm.C_meas, self.v_int, prev,
              self.q is not None, q, v)
        self.q = q
        self.last = (q, v)
        return q, v

    def apply(self, d, q, v, u):
        vm = self.scene.velocities
        _apply(self._tab.F, self._tab.I, self._t, np.ascontiguousarray(q, float), np.ascontiguousarray(v, float),
               np.ascontiguousarray(u, float), self.dt, d.ctrl, vm.meas_idx, vm.act_meas, vm.scale, vm.servo,
               vm.servo_act, self.v_int, self._A, self._An, self._qn)


def _records(runs, n, scene):
    """What ``runs`` runs of a scene record at their samples 0 .. n (a leading axis of runs)."""
    s, m = scene.scenario, scene.model
    nq, nv, nm = len(s.q0), len(s.v0), len(s.potential.names)
    return dict(t=np.empty((runs, n + 1)), q=np.empty((runs, n + 1, nq)), v=np.empty((runs, n + 1, nv)),
                u=np.zeros((runs, n + 1, nv)), V=np.empty((runs, n + 1)), W=np.empty((runs, n + 1, nm)),
                qpos=np.empty((runs, n + 1, m.nq)),
                qdot=np.empty((runs, n + 1, nq)),            # the coordinates' rates as MuJoCo moves them
                tilt=np.zeros((runs, n + 1)),
                a_real=np.full((runs, n + 1, nv), np.nan),   # internal velocities have none
                act_force=np.zeros((runs, n + 1, nv)),
                eq_viol=np.zeros((runs, n + 1)),   # largest |violation| of an equality row (closed chains)
                eq_force=np.zeros((runs, n + 1)),  # norm of the equality constraint forces
                CL=np.empty((runs, n + 1, len(scene.pairs))))


def _noise(scene, n):
    """The observation noise's standard normal draws of a run of n steps, a
    row (q then v) per computation of u; none without noise. From numpy's
    generator seeded by the run's seed: a run and a batch read the same draws."""
    act, s = scene.actuation, scene.scenario
    if not act.obs_noise > 0:
        return np.empty((0, len(s.q0) + len(s.v0)))     # (a generator costs more than a short run's step)
    rows = n // act.control_period + 1
    return np.random.default_rng(act.noise_seed).standard_normal((rows, len(s.q0) + len(s.v0)))


def _judged_in_step(m):
    # Runge-Kutta evaluates the forward pass at other states: there the pairs are judged afterwards
    return int(m.opt.integrator) != int(mujoco.mjtIntegrator.mjINT_RK4)


def _trajectory(scene, rec, k, status, warned, said):
    """The Trajectory of a run that stopped at sample k with ``status`` (its
    records ``rec``; ``warned``: the kinds of MuJoCo warning it raised,
    ``said``: their text)."""
    m, names = scene.model, scene.scenario.potential.names
    t, W = rec["t"], rec["W"]
    dt = m.opt.timestep
    left = diverged = None
    if status == NONFINITE:
        diverged = {"time": float(t[k]), "reason": "non-finite state, V or u"}
    elif status == LEFT:
        i = int(np.argmin(W[k]))
        where = "initial state outside D(V)" if k == 0 else "the physics state left D(V)"
        left = {"term": names[i], "time": float(t[k]), "reason": f"{where}: {names[i]} = {W[k, i]:.6g} <= 0"}
    elif status == WARNED:
        diverged = {"time": float(t[k] + dt), "reason": f"MuJoCo warning {', '.join(warned)}"
                    + (f": {said[0]}" if said else "")}
    end = k + 1
    CL = rec["CL"]
    if _judged_in_step(m):                       # the last sample was not stepped: judged here
        CL[k] = clearance(scene, rec["qpos"][k:end])[0]
    else:
        CL = clearance(scene, rec["qpos"][:end])
    r = {key: a[:end] for key, a in rec.items()}
    return Trajectory(
        engine="physics", t=r["t"], q=r["q"], v=r["v"], u=r["u"], V=r["V"], W=r["W"],
        left_domain=left, diverged=diverged, clearance=CL[:end],
        physics=PhysicsRecord(a_real=r["a_real"], qpos=r["qpos"], qdot=r["qdot"], platform_tilt=r["tilt"],
                              actuator_force=r["act_force"], equality_violation=r["eq_viol"],
                              equality_force=r["eq_force"], timestep=dt,
                              integrator=mujoco.mjtIntegrator(m.opt.integrator).name))


class _Warnings:
    """MuJoCo's warnings, while a loop runs, as text for the verdict's reason
    instead of lines on stderr; the user's handler is put back after."""

    def __enter__(self):
        self.said, self._previous = [], mujoco.get_mju_user_warning()
        mujoco.set_mju_user_warning(self.said.append)
        return self.said

    def __exit__(self, *exc):
        mujoco.set_mju_user_warning(self._previous)


def simulate(scenario, duration, scene: Scene | None = None, data: mujoco.MjData | None = None,
             bounded_clearance: bool = False) -> Trajectory:
    """The closed loop from the scenario's initial state for ``duration``.
    ``data``: an MjData of the scene to run in (set to the initial state
    first); after the run it holds the state where the run ended.
    ``bounded_clearance``: a pair bounded (by a box's face planes or the
    bounding spheres) above 0 and above the least distance measured so far
    keeps its bound, not its distance, at that sample: every pair's
    contacts, the least clearance and its pair are those of the measured
    run, but other pairs' minima are bounds from below (a sweep's row, which
    reads no more)."""
    scene = scene or Scene(scenario)
    m, tab = scene.model, scenario.controller.tables
    d = scene.data_at(scenario.q0, scenario.v0, into=scene.spare("run") if data is None else data)
    dt = m.opt.timestep
    n = int(round(duration / dt))
    rec = {key: a[0] for key, a in _records(1, n, scene).items()}
    v_int = np.asarray(scenario.v0, float).copy()     # the internal velocities' own state
    offsets = scene.efc_offsets if scene.eq_rows else np.zeros(2, np.int64)
    cm, vm, act = scene.coords, scene.velocities, scene.actuation
    with _Warnings() as said:
        k, status, _ = _run(tab.F, tab.I, m._address, d._address, d.qpos, d.qvel, d.ctrl, d.actuator_force,
                            d.warning.number, _warnings(d), dt, float(d.time), cm.qadr, cm.yaw, vm.meas_idx,
                            vm.C_meas, vm.act_meas, vm.scale, vm.servo, vm.servo_act, cm.free_quat, cm.vadr,
                            v_int, np.zeros(len(cm.qadr)), n, scene.eq_rows, offsets, act.control_period,
                            act.obs_noise, _noise(scene, n), scene.pair_ids, _judged_in_step(m),
                            scene.pair_bounds if bounded_clearance else np.zeros((0, 4), np.int32),
                            (d.geom_xpos, d.geom_xmat, m.geom_size, m.geom_type, m.geom_rbound),
                            rec["t"], rec["q"], rec["v"], rec["u"], rec["V"], rec["W"], rec["qpos"], rec["qdot"],
                            rec["tilt"], rec["a_real"], rec["act_force"], rec["eq_viol"], rec["eq_force"],
                            rec["CL"])
    warned = [mujoco.mjtWarning(i).name for i in np.flatnonzero(d.warning.number)]
    return _trajectory(scene, rec, k, status, warned, said)


# ------------------------------------------------------ the batched loop ----
# A sweep's runs of one model can step together in one mujoco.batch.Batch:
# the compiled ``_tick`` reads every run's state from the batch's live
# arrays, records and judges it (the same ``_sample`` and ``_stepped`` as
# ``_run``) and writes its controls; the batch then steps the runs still
# going. Each run keeps its own model (its actuation), so a run in a batch is
# the run alone, state for state.

@njit(cache=True, error_model="numpy")
def _tick(k, F, I, maddr, sdaddr, sxpos, sxmat, qpos, qvel, ctrl, act_force, gxpos, gxmat, warn, warn0,
          dt, time, n, status, end, qadr, yaw, meas, Cm, act, scale, servo, servo_act, free, vadr,
          v_int, prev, u_cmd, period, sigma, noise, pairs,
          T, Q, Vl, U, Vv, W, QP, QD, tilt, a_real, f_act, CL):
    """Step k of a batch: for every run still going, the end of its step
    k - 1 (its warnings, its accelerations and forces, its clearance from the
    kinematics that step computed, judged in the scratch MjData ``sdaddr``),
    then its sample k. Returns the runs to step now."""
    t = core.unpack(I)
    wk = _scratch(t)
    maps = (qadr, yaw, meas, Cm, act, scale, servo, servo_act, free, vadr)
    go = np.empty(len(status), np.int64)
    ng = 0
    for b in range(len(status)):
        if status[b]:
            continue
        if k > 0:
            time[b] += dt[b]
            w = 0
            for i in range(warn.shape[1]):
                w += warn[b, i]
            if w != warn0[b]:
                status[b], end[b] = WARNED, k - 1
                continue
            _stepped(k - 1, dt[b], qvel[b], act_force[b], meas, Cm, act, scale, Vl[b, k - 1], a_real[b], f_act[b])
            for j in range(pairs.shape[0]):
                for g in (pairs[j, 0], pairs[j, 1]):
                    sxpos[g] = gxpos[b, g]
                    sxmat[g] = gxmat[b, g]
                CL[b, k - 1, j] = _mj_geomDistance(maddr[b], sdaddr, pairs[j, 0], pairs[j, 1], DISTMAX, 0)
        st = _sample(F[b], I, t, wk, k, n[b], time[b], dt[b], qpos[b], qvel[b], ctrl[b], maps, v_int[b], prev[b],
                     u_cmd[b], period[b], sigma[b], noise[b],
                     (T[b], Q[b], Vl[b], U[b], Vv[b], W[b], QP[b], QD[b], tilt[b]))
        if st:
            status[b], end[b] = st, k
        else:
            go[ng] = b
            ng += 1
    return go[:ng]


def _batch_key(scene):
    """What the runs of one batch share: the model's layout and names, how
    the scenario meets it and the controller's structure (its integer table);
    each run may differ in its numbers (gains, targets, initial state,
    actuation). None where a run cannot join a batch: closed chains (the
    batch does not give the equality rows' forces) and Runge-Kutta (whose
    forward passes are at other states than the samples)."""
    m, s = scene.model, scene.scenario
    if scene.eq_rows or not _judged_in_step(m):
        return None
    cm, vm = scene.coords, scene.velocities
    parts = (cm.qadr, cm.yaw, cm.free_quat, cm.vadr, vm.meas_idx, vm.C_meas, vm.act_meas, vm.scale, vm.servo,
             vm.servo_act, scene.pair_ids, s.controller.tables.I)
    return (str(s.scene), m.nq, m.nv, m.na, m.nu, m.ngeom, len(s.controller.tables.F),
            tuple(np.ascontiguousarray(a).tobytes() for a in parts))


def simulate_batch(scenarios, duration, scenes=None, threads=1) -> list[Trajectory]:
    """``simulate`` for each scenario: the runs that share a model and a
    controller structure (``_batch_key``) step together in one
    mujoco.batch.Batch on ``threads`` threads, the others alone. Each
    Trajectory equals the one ``simulate`` gives, state for state.
    ``duration`` None: each scenario's own."""
    scenes = list(scenes) if scenes is not None else [Scene(s) for s in scenarios]
    out = [None] * len(scenes)
    groups = {}
    for i, sc in enumerate(scenes):
        groups.setdefault(_batch_key(sc), []).append(i)
    for key, ids in groups.items():
        if key is None or len(ids) == 1:
            for i in ids:
                sc = scenes[i]
                out[i] = simulate(sc.scenario, sc.scenario.duration if duration is None else duration, sc)
        else:
            for i, tr in zip(ids, _simulate_together([scenes[i] for i in ids], duration, threads)):
                out[i] = tr
    return out


def _simulate_together(scenes, duration, threads):
    from mujoco.batch import Batch, SimulationError
    B = len(scenes)
    first = scenes[0]
    ns = np.array([int(round((sc.scenario.duration if duration is None else duration) / sc.model.opt.timestep))
                   for sc in scenes], np.int64)
    N = int(ns.max())
    rec = _records(B, N, first)
    b = Batch(first.model, B, nthread=threads)
    b.set_models([sc.model for sc in scenes])
    qpos, qvel, act_state = b.bind("qpos"), b.bind("qvel"), b.bind("act")
    for i, sc in enumerate(scenes):
        d = sc.data_at(sc.scenario.q0, sc.scenario.v0, into=sc.spare("run"))
        qpos[i], qvel[i], act_state[i] = d.qpos, d.qvel, d.act
    ctrl, act_force = b.bind("ctrl"), b.bind("actuator_force")
    gxpos, gxmat = b.bind("geom_xpos"), b.bind("geom_xmat")
    number = b.warning[:, :, 1]                   # mjWarningStat: (lastinfo, number)
    warn0 = number.sum(axis=1).astype(np.int64)
    scratch = first.spare("clearance")
    draws = [_noise(sc, int(n)) for sc, n in zip(scenes, ns)]
    noise = np.zeros((B, max(len(x) for x in draws), len(first.scenario.q0) + len(first.scenario.v0)))
    for i, x in enumerate(draws):
        noise[i, :len(x)] = x
    F = np.stack([sc.scenario.controller.tables.F for sc in scenes])
    cm, vm = first.coords, first.velocities
    status, end = np.zeros(B, np.int64), np.zeros(B, np.int64)
    args = (F, first.scenario.controller.tables.I, np.array([sc.model._address for sc in scenes], np.int64),
            scratch._address, scratch.geom_xpos, scratch.geom_xmat, qpos, qvel, ctrl, act_force, gxpos, gxmat)
    run_args = (np.array([sc.model.opt.timestep for sc in scenes]), np.zeros(B), ns, status, end,
                cm.qadr, cm.yaw, vm.meas_idx, vm.C_meas, vm.act_meas, vm.scale, vm.servo, vm.servo_act,
                cm.free_quat, cm.vadr, np.stack([np.asarray(sc.scenario.v0, float) for sc in scenes]),
                np.zeros((B, len(cm.qadr))), np.zeros((B, len(first.scenario.v0))),
                np.array([sc.actuation.control_period for sc in scenes], np.int64),
                np.array([sc.actuation.obs_noise for sc in scenes]), noise, first.pair_ids,
                rec["t"], rec["q"], rec["v"], rec["u"], rec["V"], rec["W"], rec["qpos"], rec["qdot"],
                rec["tilt"], rec["a_real"], rec["act_force"], rec["CL"])
    said_by = [[] for _ in range(B)]
    with _Warnings() as said:
        for k in range(N + 1):
            go = _tick(k, *args, number, warn0, *run_args)
            if said:
                # MuJoCo's text names no run: it is a run's where that run
                # alone warned, or where every run that warned was told the same
                warned = np.flatnonzero((status == WARNED) & (end == k - 1))
                if len(warned) == 1 or len(set(said)) == 1:
                    for i in warned:
                        said_by[i] += said[:1] if len(warned) > 1 else said
                said.clear()
            if not len(go):
                break
            try:
                b.step(go)
            except SimulationError as e:
                # an error of MuJoCo's own ends those runs where their last step began
                for i in e.ids:
                    status[i], end[i] = WARNED, k
                    said_by[i].append(b.error(int(i)))
    out = []
    for i, sc in enumerate(scenes):
        warned = [mujoco.mjtWarning(w).name for w in np.flatnonzero(number[i])]
        out.append(_trajectory(sc, {key: a[i] for key, a in rec.items()}, int(end[i]), int(status[i]),
                               warned, said_by[i]))
    return out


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
