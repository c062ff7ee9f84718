"""The drives: how each actuator the loop drives realises its command
(``[physics.drive]``, lyapmj.scenarios.scenario.DriveSpec; docs/drives.md).

An acceleration command is an integrator actuator: its activation integrates
u into a velocity set point, and a velocity servo of gain kv pushes the
joint's rate towards it, force = kv (set point - rate). The ideal drive is
the MJCF's servo (kv = 1e8 on the arms): it realises u within a step, with
whatever force that takes. A servo drive gives that servo a finite gain,
from a bandwidth f on the joint's reflected inertia I (kv = 2 pi f I: on a
joint decoupled from the others the rate follows its set point with the time
constant I / kv = 1 / (2 pi f)),
and the limits a real drive has: its force, its speed, the joint's armature,
damping and dry friction. The planar base's velocity servos (internal
velocities) take the table's common drive.

This module writes those values into a compiled model; what the run asked
of its drives is read by lyapmj.judge.metrics (``drive``).
"""

from __future__ import annotations

import math
from collections import namedtuple

import mujoco
import numpy as np

from lyapmj.claims.registry import AT_LIMIT, at_limit
from lyapmj.errors import ScenarioError
from lyapmj.scenarios.scenario import DriveSpec


def driven(scene) -> list[tuple[int, str | None]]:
    """Every actuator the loop drives, with the measured velocity it drives
    (None for the planar base's servos)."""
    v = scene.velocities
    names = [scene.scenario.robot.velocities[i] for i in v.meas_idx]
    return [(int(a), n) for a, n in zip(v.act_meas, names)] + [(int(a), None) for a in v.servo_act]


def reshapes(scenario) -> bool:
    """Whether the drive rebuilds actuators of the model: computed torque (a
    motor in place of the acceleration command), a transport delay (MuJoCo
    keeps an actuator's input history from compilation on)."""
    d = scenario.physics.drive
    return any(spec.kind in COMPUTED or spec.delay is not None for spec in (d.common, *(x for _, x, _ in d.own)))


# the kinds whose force the loop computes inside the step (computed torque; a dcmotor's voltage from it)
COMPUTED = ("torque", "dcmotor")


def motor_constants(spec: DriveSpec) -> tuple[float, float]:
    """A dcmotor's (K, R): the torque and back-EMF constant K (V s/rad = N m/A,
    motor side) and the resistance R that give, through ``spec.gear`` on
    ``spec.supply``, the stall torque ``torque_limit`` and the no-load speed
    ``speed_limit`` at the joint: no-load, K g w_nl = V; stalled, g K V / R =
    tau_stall."""
    g, V = spec.gear, spec.supply
    K = V / (g * spec.speed_limit)
    return K, g * K * V / spec.torque_limit


def reshaped(scene, path) -> mujoco.MjModel:
    """The scene's model compiled again from its file ``path``: each
    computed-torque actuator a motor (force = gear ctrl, MuJoCo's
    set_to_motor), each delayed one with MuJoCo's own delay (a zero-order
    hold of its input, ``nsample`` covering the delay at the run's time
    step); refused where computed torque cannot realise u."""
    m, drive = scene.model, scene.scenario.physics.drive
    torque = [(a, name) for a, name in driven(scene) if drive.of(name).kind in COMPUTED]
    _computable(scene, torque)
    spec = mujoco.MjSpec.from_file(str(path))
    dt = scene.scenario.physics.actuation.timestep or spec.option.timestep
    for a, name in torque:
        act, ds = spec.actuator(m.actuator(a).name), drive.of(name)
        if ds.kind == "torque":
            act.set_to_motor()
        else:
            if act.gear[0] != 1.0:
                raise ScenarioError(drive.key(name, "kind"), f"a dcmotor takes its gear from the drive: "
                                    f"{m.actuator(a).name}'s gear in the model is {act.gear[0]:g}, not 1")
            K, R = motor_constants(ds)
            act.set_to_dcmotor(motorconst=[K, K], resistance=R)
            act.gear[0] = ds.gear
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE     # (a range of u's units is none of a force's)
    for a, name in driven(scene):
        delay = drive.of(name).delay
        if delay is not None:
            act = spec.actuator(m.actuator(a).name)
            act.delay, act.nsample, act.interp = delay, int(math.ceil(delay / dt - 1e-9)) + 2, 0
    return spec.compile()


def _computable(scene, torque) -> None:
    """Computed torque gives M u + bias on the joints u names: refused where
    the loop's actuator is no joint's (a tendon: the car's differential, a
    planar base's servo), or where a dof of the model is no measured
    velocity's joint (a free chassis driven through its wheels' contacts, the
    bar of a closed chain, a passive wheel), whose acceleration u does not
    give."""
    m, vm, drive = scene.model, scene.velocities, scene.scenario.physics.drive
    if torque and int(m.opt.integrator) == int(mujoco.mjtIntegrator.mjINT_RK4):
        raise ScenarioError(drive.key(torque[0][1], "kind"), "computed torque is set between mj_step1 and "
                                                              "mj_step2, which the RK4 integrator does not have")
    for a, name in torque:
        key = drive.key(name, "kind")
        if name is None:
            raise ScenarioError(key, "computed torque drives the measured velocities' joints: the planar base's "
                                     "servos follow rates, not accelerations; give them another kind")
        if int(m.actuator_trntype[a]) != int(mujoco.mjtTrn.mjTRN_JOINT):
            raise ScenarioError(key, f"computed torque needs a joint's actuator: {name}'s is a tendon's")
    owned = set(_row_dofs(vm).tolist())
    free = [j for j in range(m.nv) if j not in owned]
    if free:
        joint = m.joint(int(m.dof_jntid[free[0]])).name
        raise ScenarioError(drive.key(torque[0][1], "kind"),
                            f"computed torque needs u for every dof of the model; joint {joint!r}'s is no measured "
                            f"velocity's ({len(free)} of {m.nv} dofs are not: a free body, a closed chain's link, "
                            "a passive wheel)")


def computed(scene) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(the rows of the measured velocities whose force the loop computes,
    every measured velocity's dof, its actuator's gear, and per measured
    velocity (K, R, supply) of its dcmotor, R = 0 for computed torque into
    a motor): empty rows where there is none."""
    m, vm, drive = scene.model, scene.velocities, scene.scenario.physics.drive
    names = [scene.scenario.robot.velocities[i] for i in vm.meas_idx]
    rows = np.array([r for r, n in enumerate(names) if drive.of(n).kind in COMPUTED], np.int64)
    if not len(rows):
        return rows, np.zeros(0, np.int64), np.zeros(0), np.zeros((0, 3))
    dof = _row_dofs(vm)
    gear = np.array([float(m.actuator_gear[a, 0]) for a in vm.act_meas])
    motor = np.zeros((len(names), 3))
    for r, n in enumerate(names):
        if drive.of(n).kind == "dcmotor":
            motor[r] = (*motor_constants(drive.of(n)), drive.of(n).supply)
    return rows, dof, gear, motor


def apply(scene) -> None:
    """The scenario's drive written into ``scene.model``; a bandwidth reads
    the reflected inertia at the scenario's initial state. The ideal drive
    changes nothing."""
    m, drive = scene.model, scene.scenario.physics.drive
    acts = [(a, name, drive.of(name)) for a, name in driven(scene)]
    nyquist = 1.0 / (2.0 * m.opt.timestep)
    for a, name, spec in acts:
        if spec.kind != "ideal":
            _joint_terms(m, a, spec)
        if spec.bandwidth is not None and spec.bandwidth > nyquist:
            raise ScenarioError(drive.key(name, "bandwidth"), f"{spec.bandwidth:g} Hz is above the Nyquist "
                                f"frequency 1 / (2 dt) = {nyquist:g} Hz of the time step {m.opt.timestep:g}")
    if any(spec.kind != "ideal" and (spec.armature is not None or spec.damping is not None)
           for _, _, spec in acts):
        mujoco.mj_setConst(m, mujoco.MjData(m))  # (the constraints' weights read the dofs' inertia)
    data = scene.data_at(scene.scenario.q0, scene.scenario.v0) if reads_initial_state(scene.scenario) else None
    for a, name, spec in acts:                   # (the reflected inertia with the armature just set)
        if spec.kind == "ideal":                 # (its limits, a catalogue model's, are only judged against)
            continue
        if spec.kind == "torque":                # (no set point: its speed limit is judged, not enforced)
            _force_limit(m, a, spec)
            continue
        if spec.kind == "dcmotor":               # (its limit is its torque-speed curve, on its supply)
            continue
        kv = spec.kv if spec.bandwidth is None else 2.0 * math.pi * spec.bandwidth * reflected_inertia(m, data, a)
        _servo(m, a, spec, kv)


def reads_initial_state(scenario) -> bool:
    """Whether the drive's gains depend on the scenario's initial state (a bandwidth)."""
    d = scenario.physics.drive
    return any(spec.bandwidth is not None for spec in (d.common, *(x for _, x, _ in d.own)))


def reflected_inertia(m, d, a) -> float:
    """The inertia actuator a sees at the state of d: 1 / (J M^-1 J^T), J its
    moment row (a joint's unit row times the gear, a tendon's coefficients)."""
    J = np.zeros((m.nu, m.nv))
    mujoco.mju_sparse2dense(J, d.actuator_moment, d.moment_rownnz, d.moment_rowadr, d.moment_colind)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    return float(1.0 / (J[a] @ np.linalg.solve(M, J[a])))


def _dofs(m, a) -> list[int]:
    """The dofs actuator a moves: its joint's, or its fixed tendon's joints'."""
    trn, obj = int(m.actuator_trntype[a]), int(m.actuator_trnid[a, 0])
    if trn == int(mujoco.mjtTrn.mjTRN_JOINT):
        return [int(m.jnt_dofadr[obj])]
    if trn == int(mujoco.mjtTrn.mjTRN_TENDON):
        return [int(m.jnt_dofadr[m.wrap_objid[w]]) for w in range(m.tendon_adr[obj], m.tendon_adr[obj] + m.tendon_num[obj])]
    return []


def _joint_terms(m, a, spec: DriveSpec) -> None:
    for dof in _dofs(m, a):
        if spec.armature is not None:
            m.dof_armature[dof] = spec.armature
        if spec.damping is not None:
            m.dof_damping[dof] = spec.damping
        if spec.friction_loss is not None:
            m.dof_frictionloss[dof] = spec.friction_loss


def _force_limit(m, a, spec: DriveSpec) -> None:
    if spec.torque_limit is not None:
        m.actuator_forcelimited[a] = 1
        m.actuator_forcerange[a] = (-spec.torque_limit, spec.torque_limit)


def _servo(m, a, spec: DriveSpec, kv) -> None:
    """Gain and limits of actuator a: force = kv (set point - rate), the set
    point (an integrator's activation, or a servo's control) within the
    speed limit."""
    if kv is not None:
        m.actuator_gainprm[a, 0], m.actuator_biasprm[a, 2] = kv, -kv
    _force_limit(m, a, spec)
    if spec.speed_limit is not None:
        if int(m.actuator_dyntype[a]) == int(mujoco.mjtDyn.mjDYN_INTEGRATOR):
            m.actuator_actlimited[a] = 1
            m.actuator_actrange[a] = (-spec.speed_limit, spec.speed_limit)
        else:
            m.actuator_ctrllimited[a] = 1
            m.actuator_ctrlrange[a] = (-spec.speed_limit, spec.speed_limit)


def _row_dofs(vm) -> np.ndarray:
    """Each measured velocity's dof where it is one joint's rate; -1 where it
    is not (a tendon's)."""
    return np.array([int(np.flatnonzero(row)[0]) if np.count_nonzero(row) == 1 else -1 for row in vm.C_meas],
                    np.int64)


def owned_dofs(scene) -> np.ndarray | None:
    """Each measured velocity's dof, where u names every dof of the model
    (each measured velocity one joint's rate, every dof one's); else None."""
    dof = _row_dofs(scene.velocities)
    return dof if sorted(dof.tolist()) == list(range(scene.model.nv)) else None


def needed_forces(scene, traj, steps) -> np.ndarray | None:
    """(len(steps), measured velocities): the joint force each measured
    velocity's joint needed at the given steps of a run for u, M u + bias -
    passive at the step's start (the run's recorded qpos and its v); None
    where u does not name every dof (owned_dofs)."""
    dof = owned_dofs(scene)
    if dof is None:
        return None
    m, vm, drive = scene.model, scene.velocities, scene.scenario.physics.drive
    applied = [applied_u(traj, i, drive.of(scene.scenario.robot.velocities[i])) for i in vm.meas_idx]
    d = mujoco.MjData(m)
    out = np.empty((len(steps), len(dof)))
    qacc, Mu = np.zeros(m.nv), np.zeros(m.nv)
    for n, k in enumerate(steps):
        scene.data_at(traj.q[k], traj.v[k], into=d)
        d.qpos[:] = traj.physics.qpos[k]
        mujoco.mj_fwdPosition(m, d)
        mujoco.mj_fwdVelocity(m, d)
        qacc[dof] = [applied[r][k] for r in range(len(dof))] / vm.scale[vm.meas_idx]
        mujoco.mj_mulM(m, d, Mu, qacc)
        out[n] = (Mu + d.qfrc_bias - d.qfrc_passive)[dof]
    return out


# What the drives did over a physics run's steps k (samples k to k + 1), a
# row per measured velocity in the scene's order, (velocities, N - 1) each
# (``delivered_forces``):
# the force its joint got, its set point and its joint's rate after the step,
# whether the force was at its limit, and at a step where any was, the joint
# force u needed there (``needed_forces``; NaN at other steps; None where no
# step was or u does not name every dof)
DriveRecord = namedtuple("DriveRecord", "tau act rate clamped needed")


def record(scene, traj) -> DriveRecord:
    """The DriveRecord of a physics run of the scene."""
    m, s, vm = scene.model, scene.scenario, scene.velocities
    cols = [delivered_forces(m, a, traj, i, vm.scale[i], s.physics.drive.of(s.robot.velocities[i]))
            for i, a in zip(vm.meas_idx, vm.act_meas)]
    tau, act, rate, clamped = (np.stack([c[j] for c in cols]).reshape(len(cols), len(traj.t) - 1)
                               for j in range(4))
    steps, needed = np.flatnonzero(clamped.any(axis=0)), None
    if len(steps):
        forces = needed_forces(scene, traj, steps)
        if forces is not None:
            needed = np.full(tau.shape, np.nan)
            needed[:, steps] = forces.T
    return DriveRecord(tau, act, rate, clamped, needed)


def delivered_forces(m, a, traj, i, scale, spec=None):
    """Over each physics step k (samples k to k + 1) of measured velocity i's
    acceleration command a: the force the joint got, its set point after the
    step, the joint's rate after it, and whether the force was at its limit.
    The servo's force is g act + b qdot (gain g = kv, bias b = -kv); under
    the implicit integrators the joint gets it at the step's end, g act_{k+1}
    + b qdot_{k+1}, not the explicit g act_{k+1} + b qdot_k the engine
    records (kv dt u larger: 1e5 ``|u|`` on the ideal arms). Where that explicit
    force met the force limit, the limit is what the joint got. The set point
    integrates u (act_{k+1} = act_k + dt u_k / scale, within its range), from
    the rate the run started with."""
    ph, dt = traj.physics, traj.physics.timestep
    if spec is not None and spec.kind in COMPUTED:    # (the engine's force, through its gear, is the joint's)
        gear = float(m.actuator_gear[a, 0])
        tau, rate = ph.actuator_force[:-1, i] * scale * gear, traj.v[1:, i] / scale
        clamped = np.zeros(len(tau), bool)
        if spec.kind == "torque" and m.actuator_forcelimited[a] == 1:
            clamped = at_limit(tau / gear, m.actuator_forcerange[a])
        elif spec.kind == "dcmotor":              # (its voltage at either supply: tau on that edge of its curve)
            w = traj.v[:-1, i] / scale
            for side in (1.0, -1.0):
                edge = spec.torque_limit * (side - w / spec.speed_limit)
                clamped |= np.abs(tau - edge) <= AT_LIMIT * spec.torque_limit
        return tau, rate, rate, clamped
    u = applied_u(traj, i, spec)[:-1] / scale
    level = traj.v[0, i] / scale
    if m.actuator_actlimited[a] == 1:
        lo, hi = m.actuator_actrange[a]
        act = np.empty(len(u))
        for k in range(len(u)):                   # (a clipped running sum: no closed form)
            level = min(max(level + dt * u[k], lo), hi)
            act[k] = level
    else:
        act = level + np.cumsum(dt * u)
    rate = traj.v[1:, i] / scale
    g, b = m.actuator_gainprm[a, 0], m.actuator_biasprm[a, 2]
    tau = g * act + b * rate
    explicit = ph.actuator_force[:-1, i] * scale
    clamped = np.zeros(len(u), bool)
    if m.actuator_forcelimited[a] == 1:
        f_lo, f_hi = m.actuator_forcerange[a]
        clamped = (explicit <= f_lo + AT_LIMIT * abs(f_lo)) | (explicit >= f_hi - AT_LIMIT * abs(f_hi))
        tau = np.where(clamped, explicit, np.clip(tau, f_lo, f_hi))
    return tau, act, rate, clamped


def applied_u(traj, i, spec=None) -> np.ndarray:
    """Velocity i's u as its actuator got it: the loop's record, held back by
    the drive's own delay (MuJoCo's, k = delay / dt whole steps: u_{j-k},
    0 before)."""
    u = traj.u[:, i]
    if spec is None or spec.delay is None:
        return u
    k = int(round(spec.delay / traj.physics.timestep))
    return np.concatenate([np.zeros(min(k, len(u))), u[:max(len(u) - k, 0)]])
