"""A scenario's compiled MJCF and how the scenario meets it."""

from __future__ import annotations

import copy
import ctypes
import threading
from collections import namedtuple
from dataclasses import dataclass, replace

import mujoco
import numpy as np

from lyapmj.errors import ModelMapError, ScenarioError
from lyapmj.physics import drive
from lyapmj.physics.mjc import check_layout, field_offset
from lyapmj.scenarios import scenario as scenario_file

# How a judged pair's distance is bounded from below where it is far (Scene.bounds;
# lyapmj.physics.distance computes the bounds)
NOT_BOUNDED, BY_BOX, BY_SPHERES = 0, 1, 2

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
    """The scenario's actuation (``scenario.physics.actuation``) written into
    its compiled model: the time step, friction and masses (the drives are
    lyapmj.physics.drive's)."""
    if a.timestep is not None:
        m.opt.timestep = a.timestep
    if a.friction_scale != 1.0:
        m.geom_friction[:] *= a.friction_scale
    if a.mass_scale != 1.0:
        m.body_mass[1:] *= a.mass_scale
        m.body_inertia[1:] *= a.mass_scale
        mujoco.mj_setConst(m, mujoco.MjData(m))


def load(path_or_name, variant: str | None = None, *, changes: dict | None = None):
    """A scenario (``lyapmj.scenarios.scenario.load``: a built-in by name or
    a TOML file by path, in one of its variants, with ``changes``) whose
    every name for its MuJoCo model (joints, actuators, tendons, geoms,
    held bodies) is checked, so that a mistake is refused here, before
    anything runs (``ModelMapError``, naming the field)."""
    s = scenario_file.load(path_or_name, variant, changes=changes)
    check_model(s)
    return s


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
        if drive.reshapes(scenario):
            if model is not None:
                raise ScenarioError("physics.drive", "computed torque and a delay rebuild the model's actuators "
                                                     "from the scene's file: give the scenario's own scene")
            self.model = m = drive.reshaped(self, scenario.scene)
            self.velocities = replace(self.velocities, actadr=np.array(
                [m.actuator_actadr[a] for a in self.velocities.act_meas], np.int64))
        self.actuation = scenario.physics.actuation
        actuate(self.model, self.velocities, self.actuation)
        self.pairs = judged_pairs(self.model, intended, where)
        self.holds = held_bodies(m, scenario, where)
        # the bodies the scenario's pushes act on, in their order
        self.pushed = np.array([_id(m.body, d.body, f"disturbance[{i}].body", "body", where)
                                for i, d in enumerate(scenario.disturbances) if d.on == "push"], np.int64)
        self.sites = np.array([m.site(p).id if _has(m.site, p) else -1 for p in scenario.robot.point_names])
        # equality rows (closed chains) read by the compiled loop after every step
        self.chain = _chain(self.model, scenario, self)
        self._spares = threading.local()
        drive.apply(self)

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
                and [d.body for d in scenario.disturbances] == [d.body for d in old.disturbances]
                and scenario.robot.coords == old.robot.coords and scenario.robot.velocities == old.robot.velocities
                and scenario.robot.point_names == old.robot.point_names
                and not (drive.reads_initial_state(old) and not (np.array_equal(scenario.q0, old.q0)
                                                                  and np.array_equal(scenario.v0, old.v0))))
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
            held = vm.actadr >= 0                  # (a motor has no set point)
            d.act[vm.actadr[held]] = ((vm.C_meas @ d.qvel) / vm.scale[vm.measured])[held]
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


# a closed chain's connect equalities, as the loop measures them: per
# equality its two ends' site (-1: a body's anchor), body and anchor in that
# body's frame; the constraint rows they make (MuJoCo puts them first) and
# where mjData keeps its pointer to the constraint forces
Chain = namedtuple("Chain", "site body anchor rows force_at")


def chain_of(m, where: str) -> Chain:
    """The model's equalities as a Chain; ScenarioError naming one the loop
    cannot measure (not a connect, or not active from the start)."""
    CONNECT, SITE = int(mujoco.mjtEq.mjEQ_CONNECT), int(mujoco.mjtObj.mjOBJ_SITE)
    for i in range(m.neq):
        if m.eq_type[i] != CONNECT or not m.eq_active0[i]:
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_EQUALITY, i) or f"#{i}"
            raise ScenarioError(f"{where}: equality {name!r} is not an active connect; the closed loop "
                                "measures the violation and force of connect equalities only")
    if m.neq and m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_EQUALITY:
        raise ScenarioError(f"{where}: the model's equalities are disabled (<flag equality=\"disable\"/>); "
                            "a closed chain the engine does not close is not one the loop can measure")
    ends = np.stack([m.eq_obj1id, m.eq_obj2id], axis=1).astype(np.int64)
    by_site = m.eq_objtype == SITE
    site, body = np.full_like(ends, -1), ends.copy()
    site[by_site], body[by_site] = ends[by_site], m.site_bodyid[ends[by_site]]
    return Chain(site=site, body=body, anchor=np.ascontiguousarray(m.eq_data[:, :6].reshape(m.neq, 2, 3)),
                 rows=3 * m.neq, force_at=field_offset("efc_force"))


def _chain(m, scenario, scene) -> Chain:
    """chain_of the scene's model, its rows checked where MuJoCo puts them
    and mjData's layout against the bindings."""
    chain = chain_of(m, scenario.scene.name)
    if chain.rows:
        d = scene.data_at(scenario.q0, scenario.v0)
        check_layout(d)
        EQ = int(mujoco.mjtConstraint.mjCNSTR_EQUALITY)
        for _ in range(2):                      # (the forces' array moves within the arena: checked after a step)
            if not np.all(d.efc_type[:chain.rows] == EQ) or np.sum(d.efc_type[:d.nefc] == EQ) != chain.rows:
                raise RuntimeError("scene: the equality constraints' rows are not the first constraint rows")
            if ctypes.c_void_p.from_address(d._address + chain.force_at).value != d.efc_force.ctypes.data:
                raise RuntimeError("scene: mjData's efc_force is not at the offset MuJoCo's headers give")
            mujoco.mj_step(m, d)
    return chain


def _has(accessor, name):
    try:
        accessor(name)
        return True
    except KeyError:
        return False


