"""The compiled closed loop: at every step the controller reads q, v, its u
goes to the actuators, MuJoCo steps; ``simulate`` runs it, ``Loop`` gives the
dm_control environment the same compiled read and apply, so both are the same
loop, state for state."""

from __future__ import annotations

import contextlib
import ctypes
import math
import signal
import threading
from collections import namedtuple

import mujoco
import numpy as np
from numba import njit

from lyapmj import core
from lyapmj.scenarios import disturbance
from lyapmj.physics import drive
from lyapmj.scenarios.trajectory import PhysicsRecord, Trajectory
from lyapmj.physics.distance import BOUND_SLACK, _box_bound, _sphere_bound, clearance
from lyapmj.physics.mjc import DISTMAX, _call_at, _equality, _mj_geomDistance, _mj_mulM, _mj_step, _mj_step1, _mj_step2
from lyapmj.physics.scene import BY_BOX, NOT_BOUNDED, Scene

# The compiled loop's records: each stage of the loop reads the few it needs.
# MuJoCo's model and data by address, its warning counters, the closed
# chain's equalities (``Scene.chain``; no rows: none), the sites' world
# positions (their ends), and its computed-torque drive (``ct``, a ``Torque``)
Native = namedtuple("Native", "model data warn warn0 chain site_xpos ct")
# a computed-torque drive (lyapmj.physics.drive): its actuators' rows among
# the measured velocities, every measured velocity's dof, its actuator's
# gear and its dcmotor's (K, R, supply) (R = 0: a motor), scratch for the
# joints' accelerations and M times them, and the run's qfrc_bias,
# qfrc_passive and qvel (no rows: no such drive)
Torque = namedtuple("Torque", "rows dof gear motor qacc Mu bias passive qvel")
# MuJoCo's live arrays of one run: the state, the actuators, the applied
# forces, the bodies' poses and centres of mass (a push's point)
Mj = namedtuple("Mj", "qpos qvel ctrl act_force qfrc xfrc xpos xmat xipos")
# how the robot meets the model (``Scene.maps``): its coordinates' qpos
# addresses (and which are a free joint's yaw), the measured velocities, their
# actuators and scales, the servoed coordinates, the free chassis, qvel addresses
Maps = namedtuple("Maps", "qadr yaw meas Cm act scale servo servo_act free vadr")
# the run as asked for: its last sample n, the timestep, u computed every
# ``period`` steps from q and v seen through noise (sigma times the draws)
# as measured ``obs_delay`` steps before, and sent ``act_delay`` steps later;
# its disturbances (lyapmj.scenarios.disturbance.Signals), a row per step; what the
# robot does once its controller's formula is not defined (``fallback``: STOP,
# BRAKE with u = -alpha v, HOLD with u = 0)
Run = namedtuple("Run", "n dt period sigma noise obs_delay act_delay d_obs d_act d_qfrc d_push push_body "
                        "push_point push_com fallback alpha")
# the loop's own state: the internal velocities, the last q read (a yaw's
# branch), the u held between computations, the delay lines (ring buffers of
# the measured (q, v) and of the computed u, a row per step), and the sample
# at which the fallback took over (``exit[0]``, -1 while the controller acts)
State = namedtuple("State", "v_int prev u_cmd obs_line act_line exit")
# the geom pairs judged as the run steps, and the bounds that skip far ones
Judge = namedtuple("Judge", "pairs in_step bounds geoms")
# what a run is given: the controller's tables (F, I), its start time and the
# records above
Inputs = namedtuple("Inputs", "F I time native mj maps run state judge")
# what a run records at its samples 0 .. n (``_records``)
Rec = namedtuple("Rec", "t q v u u_cmd V W qpos qdot tilt a_real act_force eq_viol eq_force CL")
# a sample's scratch: ``core.work``'s, then A and q at the step's end (the
# base's servos), u at the true state, q, v and W as seen
Scratch = namedtuple("Scratch", "work An qn u_true q_seen v_seen W_seen")


def row_of(kind):
    """A compiled function ``row(r, b)`` that gives run b's record of a
    record ``kind`` whose every field has a leading axis of runs: each
    field's [b], in the record's order (lyapmj.physics.rollouts, a batch
    run by run). Written from the record's fields: a field added to the
    record is sliced with the others."""
    ns = {"kind": kind}
    exec(f"def row(r, b):\n    return kind({', '.join(f'r.{f}[b]' for f in kind._fields)})\n", ns)
    return njit(inline="always")(ns["row"])


@njit(cache=True, error_model="numpy", inline="always")
def _read(qpos, qvel, maps, v_int, prev, have_prev, q, v):
    """(q, v) the controller sees: coordinates from qpos (a free joint's yaw
    from its quaternion, on the branch nearest ``prev``), measured velocities
    C qvel, the others the loop's own."""
    qadr, meas, Cm = maps.qadr, maps.meas, maps.Cm
    for i in range(len(qadr)):
        if maps.yaw[i]:                     # qadr: the quaternion (w, x, y, z)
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
def _apply(F, I, t, q, v, u, dt, ctrl, maps, wk):
    """u to the actuators: acceleration commands to the measured velocities'
    servos; the planar base's servos get the rates the kinematic model gives at
    the end of this step (the velocity implicit integration moves them with).
    wk: ``_scratch``'s."""
    meas, scale, servo = maps.meas, maps.scale, maps.servo
    A, An, qn = wk.work.A, wk.An, wk.qn
    for r in range(len(meas)):
        ctrl[maps.act[r]] = u[meas[r]] / scale[meas[r]]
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
            ctrl[maps.servo_act[r]] = acc


@njit(cache=True, error_model="numpy", inline="always")
def _integrated(v_int, u, dt):
    """The internal velocities (the controller's own, which no joint has) integrate u."""
    for c in range(len(v_int)):
        v_int[c] += dt * u[c]


# how the compiled loop stopped (0: it goes on)
DONE, NONFINITE, LEFT, WARNED = 1, 2, 3, 4
# physics.outside_domain: what the robot does once its controller's formula is not defined
STOP, BRAKE, HOLD = 0, 1, 2
FALLBACKS = {"stop": STOP, "brake": BRAKE, "hold": HOLD}


@njit(cache=True, error_model="numpy")
def _scratch(t):
    """A ``Scratch`` for the tables' sizes."""
    return Scratch(core.work(t), np.empty((t.nq, t.nv)), np.empty(t.nq), np.empty(t.nv),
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


def measured(scene, traj):
    """traj with what the engine measures for the judge from a run's record,
    where not measured yet: its judged pairs' clearance at its full states
    (``Trajectory.clearance``; a physics run measures it as it steps, the
    kinematic reference does not) and what a physics run's drives did
    (``PhysicsRecord.drive``, from the record as it stands: a record changed
    afterwards needs ``drive = None`` and this again). The same traj."""
    if traj.clearance is None:
        traj.clearance = clearance(scene, scene.qpos_along(traj))
    if traj.physics is not None and traj.physics.drive is None:
        traj.physics.drive = drive.record(scene, traj)
    return traj


def tilt_of(scene, qpos) -> np.ndarray:
    """(N,): per full state (N, model nq), the largest tilt (rad) of a free
    chassis's z axis from the vertical, as the closed loop records it
    (``platform_tilt``)."""
    qpos = np.ascontiguousarray(np.atleast_2d(qpos), dtype=float)
    return np.array([chassis_tilt(row, scene.coords.free_quat) for row in qpos])


@njit(cache=True, error_model="numpy", inline="always")
def _measured(k, q, v, run, line):
    """Sample k's (q, v) joins the observation's delay line; returns the row
    measured ``run.obs_delay`` samples before (the first, until then)."""
    d, nq = run.obs_delay, len(q)
    r = k % (d + 1)
    for i in range(nq):
        line[r, i] = q[i]
    for c in range(len(v)):
        line[r, nq + c] = v[c]
    if len(run.d_obs):                          # the observation's disturbance, as it is measured
        for i in range(nq + len(v)):
            line[r, i] += run.d_obs[k, i]
    return line[max(k - d, 0) % (d + 1)]


@njit(cache=True, error_model="numpy", inline="always")
def _seen(z, run, j, q_seen, v_seen):
    """The measured z = (q, v) as the controller sees it at its j-th
    computation: through Gaussian noise, ``sigma`` times the run's draws' row j
    (a run without noise has no draws)."""
    nq, nv = len(q_seen), len(v_seen)
    q_seen[:] = z[:nq]
    v_seen[:] = z[nq:nq + nv]
    if run.sigma > 0:
        for i in range(nq):
            q_seen[i] += run.sigma * run.noise[j, i]
        for c in range(nv):
            v_seen[c] += run.sigma * run.noise[j, nq + c]


@njit(cache=True, error_model="numpy", inline="always")
def _sent(k, u_cmd, run, line, u):
    """The u the actuators get at sample k: the command computed
    ``run.act_delay`` samples before (none, u = 0, until then)."""
    d = run.act_delay
    if d == 0:
        u[:] = u_cmd
    else:
        line[k % (d + 1)] = u_cmd
        if k >= d:
            u[:] = line[(k - d) % (d + 1)]
        else:
            u[:] = 0.0
    if len(run.d_act):                          # the action's disturbance, at the actuators
        for c in range(len(u)):
            u[c] += run.d_act[k, c]


@njit(cache=True, error_model="numpy", inline="always")
def _pushed(k, run, mj):
    """Sample k's generalized forces and pushes into qfrc_applied and
    xfrc_applied. A push at a point acts at the body's centre of mass with
    the torque of its lever arm, the point placed by the last forward pass
    (the pose at the previous sample)."""
    if len(run.d_qfrc):
        mj.qfrc[:] = run.d_qfrc[k]
    for p in range(len(run.push_body)):
        mj.xfrc[run.push_body[p]] = 0.0
    for p in range(len(run.push_body)):
        b, w = run.push_body[p], run.d_push[k, p]
        f, xfrc = w[:3], mj.xfrc[b]
        for i in range(6):
            xfrc[i] += w[i]
        if not run.push_com[p]:
            pt, R, x, c = run.push_point[p], mj.xmat[b], mj.xpos[b], mj.xipos[b]
            r0 = x[0] - c[0] + R[0] * pt[0] + R[1] * pt[1] + R[2] * pt[2]     # the lever arm, world frame
            r1 = x[1] - c[1] + R[3] * pt[0] + R[4] * pt[1] + R[5] * pt[2]
            r2 = x[2] - c[2] + R[6] * pt[0] + R[7] * pt[1] + R[8] * pt[2]
            xfrc[3] += r1 * f[2] - r2 * f[1]
            xfrc[4] += r2 * f[0] - r0 * f[2]
            xfrc[5] += r0 * f[1] - r1 * f[0]


@njit(cache=True, error_model="numpy", inline="always")
def _record(k, mj, maps, rec):
    """Sample k's full qpos, the coordinates' rates and the chassis's tilt."""
    rec.qpos[k] = mj.qpos
    for i in range(len(maps.vadr)):
        rec.qdot[k, i] = mj.qvel[maps.vadr[i]]
    rec.tilt[k] = chassis_tilt(mj.qpos, maps.free)


@njit(cache=True, error_model="numpy", inline="always")
def _judged(t, k, rec, exited):
    """How sample k ends the run, if it does (0: it goes on): a non-finite
    state makes V non-finite, so V and u cover it; a margin at or below 0
    leaves D(V); the last sample is done. Once the fallback acts
    (``exited``), V and the margins no longer end it: a non-finite state or
    u does."""
    if exited:
        return 0 if _finite(rec.u[k]) and _finite(rec.q[k]) and _finite(rec.v[k]) else NONFINITE
    if not (math.isfinite(rec.V[k]) and _finite(rec.u[k])):
        return NONFINITE
    for i in range(t.m):
        if rec.W[k, i] <= 0:
            return LEFT
    return 0


@njit(cache=True, error_model="numpy", inline="always")
def _finite(x):
    """Every element of x is finite."""
    acc = 0.0
    for i in range(len(x)):
        acc += x[i]
    return math.isfinite(acc)


@njit(cache=True, error_model="numpy", inline="always")
def _fallen_back(t, k, run, state, rec):
    """Whether the fallback acts at sample k: it took over before, or it
    takes over now (``state.exit``), where the true state left D(V) or the
    law's u is not a number at a finite state. Never under STOP."""
    if run.fallback == STOP:
        return False
    if state.exit[0] < 0 and _finite(rec.q[k]) and _finite(rec.v[k]):
        outside = not math.isfinite(rec.V[k]) or not _finite(state.u_cmd)
        for i in range(t.m):
            outside = outside or rec.W[k, i] <= 0
        if outside:
            state.exit[0] = k
    return state.exit[0] >= 0


@njit(cache=True, error_model="numpy", inline="always")
def _fallback_u(run, v, u_cmd):
    """The fallback's u from the velocities v the controller sees: -alpha v
    (BRAKE) or 0 (HOLD)."""
    for c in range(len(u_cmd)):
        u_cmd[c] = -run.alpha[c] * v[c] if run.fallback == BRAKE else 0.0


# _observed and _acted are _sample's two halves, for a law in Python that
# computes u between them (``_run_python_law``). The compiled loop keeps
# _sample whole: split into these, it measured slower.
@njit(cache=True, error_model="numpy", inline="always")
def _observed(F, I, t, wk, k, run, mj, maps, state, rec):
    """Sample k read, recorded, its true V and margins taken; whether u is
    computed at it (every ``run.period`` samples). Where the controller sees
    another state than the true one (``_sees_other``), that is then in
    ``wk.q_seen``, ``wk.v_seen``: from the measurement ``run.obs_delay``
    samples before, through noise (``_seen``). The true state's u is in
    ``wk.u_true``."""
    q, v = rec.q[k], rec.v[k]
    _read(mj.qpos, mj.qvel, maps, state.v_int, state.prev, k > 0, q, v)
    state.prev[:] = q
    _record(k, mj, maps, rec)
    rec.V[k], _ = core.control(F, I, t, q, v, wk.u_true, rec.W[k], wk.work)
    due = k % run.period == 0
    if _sees_other(run):
        z = _measured(k, q, v, run, state.obs_line)
        if due:
            _seen(z, run, k // run.period, wk.q_seen, wk.v_seen)
    if _fallen_back(t, k, run, state, rec):     # the law in Python is not asked again
        if due or state.exit[0] == k:
            _fallback_u(run, wk.v_seen if _sees_other(run) else v, state.u_cmd)
        return False
    return due


@njit(cache=True, error_model="numpy", inline="always")
def _sees_other(run):
    """Whether the controller sees another state than the true one."""
    return run.sigma > 0 or run.obs_delay > 0 or len(run.d_obs) > 0


@njit(cache=True, error_model="numpy", inline="always")
def _acted(F, I, t, wk, k, run, mj, maps, state, rec):
    """Sample k's computed u (``state.u_cmd``) recorded and sent ``run.act_delay``
    samples later (``_sent``); the sample judged and, where the run goes on
    (0 returned; else how it stopped), u applied to the actuators. A u that
    is not a number hands over to the fallback, where there is one."""
    if state.exit[0] < 0 and _fallen_back(t, k, run, state, rec):
        _fallback_u(run, wk.v_seen, state.u_cmd)
    rec.u_cmd[k] = state.u_cmd
    _sent(k, state.u_cmd, run, state.act_line, rec.u[k])
    status = _judged(t, k, rec, state.exit[0] >= 0)
    if status:
        return status
    if k == run.n:
        return DONE
    _apply(F, I, t, rec.q[k], rec.v[k], rec.u[k], run.dt, mj.ctrl, maps, wk)
    _integrated(state.v_int, rec.u[k], run.dt)
    _pushed(k, run, mj)
    return 0


# inlined where it is called: a call would cost a reference count on every
# array it is given, each step
@njit(cache=True, error_model="numpy", inline="always")
def _sample(F, I, t, wk, k, run, mj, maps, state, rec):
    """Sample k of a closed loop (its time recorded by the caller): read and
    record it, judge it and, where the run goes on (0 returned; else how it
    stopped), send u to the actuators.
    u is computed every ``run.period`` samples and held in ``state.u_cmd``
    between, from q and v as seen (``_seen``) of the measurement
    ``run.obs_delay`` samples before, and sent ``run.act_delay`` samples
    later (``_sent``); V and the margins, which the verdicts judge, are always
    the true state's. Once the state leaves D(V) or u is not a number, a
    fallback (``run.fallback``: BRAKE, HOLD) computes u from then on."""
    q, v, u_cmd = rec.q[k], rec.v[k], state.u_cmd
    _read(mj.qpos, mj.qvel, maps, state.v_int, state.prev, k > 0, q, v)
    state.prev[:] = q
    _record(k, mj, maps, rec)
    rec.V[k], _ = core.control(F, I, t, q, v, wk.u_true, rec.W[k], wk.work)
    due, seen = k % run.period == 0, _sees_other(run)
    if seen:
        z = _measured(k, q, v, run, state.obs_line)
        if due:
            _seen(z, run, k // run.period, wk.q_seen, wk.v_seen)
            core.control(F, I, t, wk.q_seen, wk.v_seen, u_cmd, wk.W_seen, wk.work)
    elif due:
        u_cmd[:] = wk.u_true
    if _fallen_back(t, k, run, state, rec) and (due or state.exit[0] == k):
        _fallback_u(run, wk.v_seen if seen else v, u_cmd)
    rec.u_cmd[k] = u_cmd
    _sent(k, u_cmd, run, state.act_line, rec.u[k])
    status = _judged(t, k, rec, state.exit[0] >= 0)
    if status:
        return status
    if k == run.n:
        return DONE
    _apply(F, I, t, q, v, rec.u[k], run.dt, mj.ctrl, maps, wk)
    _integrated(state.v_int, rec.u[k], run.dt)
    _pushed(k, run, mj)
    return 0


@njit(cache=True, error_model="numpy", inline="always")
def _stepped(k, dt, mj, maps, v, rec):
    """After sample k's step: the accelerations the measured velocities got
    and their actuators' forces."""
    meas, Cm, qvel = maps.meas, maps.Cm, mj.qvel
    for r in range(len(meas)):
        acc = 0.0
        for j in range(len(qvel)):
            acc += Cm[r, j] * qvel[j]
        rec.a_real[k, meas[r]] = (acc - v[meas[r]]) / dt
        rec.act_force[k, meas[r]] = mj.act_force[maps.act[r]] / maps.scale[meas[r]]


@njit(cache=True, error_model="numpy", inline="always")
def _warned(native):
    """MuJoCo has counted a warning since the run began (it resets a state it finds unstable)."""
    w = 0
    for i in range(len(native.warn)):
        w += native.warn[i]
    return w != native.warn0


@njit(cache=True, error_model="numpy", inline="always")
def _clearances(native, judge, k, least, CL):
    """Sample k's clearance of every judged pair, from the kinematics its own
    step computed (mj_step's forward pass at that state, which the integrator
    does not touch); a pair whose bound is above 0 and above the least
    distance measured so far of a pair not intended keeps its bound. Returns
    the new least."""
    bounds, geoms = judge.bounds, judge.geoms
    for j in range(judge.pairs.shape[0]):
        how = bounds[j, 0] if len(bounds) else NOT_BOUNDED
        if how != NOT_BOUNDED:
            a, b = bounds[j, 1], bounds[j, 2]
            lb = _box_bound(geoms[0], geoms[1], geoms[2], geoms[3], geoms[4], a, b) if how == BY_BOX \
                else _sphere_bound(geoms[0], geoms[4], a, b)
            if lb > max(least, 0.0) + BOUND_SLACK:
                CL[k, j] = lb
                continue
        CL[k, j] = _mj_geomDistance(native.model, native.data, judge.pairs[j, 0], judge.pairs[j, 1], DISTMAX, 0)
        if len(bounds) and bounds[j, 3]:
            least = min(least, CL[k, j])
    return least


@njit(cache=True, error_model="numpy", inline="always")
def _advance(native, maps, ctrl, u):
    """One MuJoCo step; under a computed-torque drive its force is set
    between mj_step1 (positions and velocities) and mj_step2."""
    if len(native.ct.rows) == 0:
        _mj_step(native.model, native.data)
        return
    _mj_step1(native.model, native.data)
    _computed_torque(native.model, native.data, maps, native.ct, ctrl, u)
    _mj_step2(native.model, native.data)


@njit(cache=True, error_model="numpy", inline="always")
def _computed_torque(maddr, daddr, maps, ct, ctrl, u):
    """The computed-torque actuators' ctrl: tau = M qacc + bias - passive at
    the data's positions and velocities (mj_step1 has computed M, the bias
    and the passive forces), qacc the joints' accelerations u asks (u_i /
    scale_i on measured velocity i's dof; every dof is one's), over the
    gear; a dcmotor's voltage, by its own law, that gives it."""
    for r in range(len(maps.meas)):
        ct.qacc[ct.dof[r]] = u[maps.meas[r]] / maps.scale[maps.meas[r]]
    _mj_mulM(maddr, daddr, ct.Mu.ctypes.data, ct.qacc.ctypes.data)
    for i in range(len(ct.rows)):
        r = ct.rows[i]
        j = ct.dof[r]
        tau = (ct.Mu[j] + ct.bias[j] - ct.passive[j]) / ct.gear[r]          # (the actuator's own force)
        K, R, supply = ct.motor[r, 0], ct.motor[r, 1], ct.motor[r, 2]
        if R == 0.0:
            ctrl[maps.act[r]] = tau
        else:                                 # the dcmotor's voltage for it: tau = K (V - K w) / R, within its supply
            ctrl[maps.act[r]] = min(max(R * tau / K + K * ct.gear[r] * ct.qvel[j], -supply), supply)


@njit(cache=True, error_model="numpy")
def _computed_torque_now(maddr, daddr, maps, ct, ctrl, u):
    """``_computed_torque`` called from Python (the environment's step)."""
    _computed_torque(maddr, daddr, maps, ct, ctrl, u)


@njit(cache=True, error_model="numpy", inline="always")
def _step(native, mj, maps, run, judge, rec, k, least):
    """MuJoCo steps sample k; (WARNED or 0, the new least distance measured)."""
    _advance(native, maps, mj.ctrl, rec.u[k])
    if _warned(native):
        return WARNED, least                 # the run ends at the last good sample
    _stepped(k, run.dt, mj, maps, rec.v[k], rec)
    if native.chain.rows:
        rec.eq_viol[k], rec.eq_force[k] = _equality(native.data, native.chain, native.site_xpos, mj.xpos, mj.xmat)
    if judge.in_step:
        least = _clearances(native, judge, k, least, rec.CL)
    return 0, least


@njit(cache=True, error_model="numpy")
def _run(a, rec):
    """The closed loop's samples 0 .. run.n of the run ``a`` (``Inputs``),
    each read, judged and (but the last) stepped; returns (k, status) with k
    the last sample. With ``judge.in_step``, every stepped sample's
    clearance is taken as it steps (``_clearances``); the caller judges the
    last sample. ``judge.bounds`` (``Scene.pair_bounds``, or none): which
    pairs may keep a bound (``simulate``'s ``bounded_clearance``).
    ``judge.geoms``: the geoms' (xpos, xmat, size, type, rbound)."""
    F, I, time, native, mj, maps, run, state, judge = a
    t = core.unpack(I)
    wk = _scratch(t)
    least = np.inf                           # the least distance measured of a pair that is not intended
    for k in range(run.n + 1):
        rec.t[k] = time
        status = _sample(F, I, t, wk, k, run, mj, maps, state, rec)
        if status:
            return k, status
        # _step's stages written out: called through _step (as the law in
        # Python's loop does) this loop measured slower
        _advance(native, maps, mj.ctrl, rec.u[k])
        time += run.dt
        if _warned(native):
            return k, WARNED                 # the run ends at the last good sample
        _stepped(k, run.dt, mj, maps, rec.v[k], rec)
        if native.chain.rows:
            rec.eq_viol[k], rec.eq_force[k] = _equality(native.data, native.chain, native.site_xpos, mj.xpos, mj.xmat)
        if judge.in_step:
            least = _clearances(native, judge, k, least, rec.CL)
    return run.n, DONE


# a law in Python behind a C callback: int64 law(double t), its u into the
# loop's own u_cmd from q_seen and v_seen (``_python_law``). A callback
# cannot raise: a signal's exception at its entry (Ctrl-C while the compiled
# part ran) is printed and dropped by ctypes, its return value undefined. So
# the loop sets ``pending`` before each call and the callback clears it as
# its last act: a call that left it set was interrupted (INTERRUPTED), and
# the caller raises what interrupted it
_LAW_CALLBACK = ctypes.CFUNCTYPE(ctypes.c_int64, ctypes.c_double)
INTERRUPTED = 5


# the law in Python's side of its loop: the loop's scratch (the law reads
# its q_seen and v_seen), its callback's address and its flags (2,): the
# call pending, and 1 + the first sample whose u was not finite (0: none;
# the loop checks u here rather than the callback, where numpy's check
# costs more than the rest of the call's checks)
Law = namedtuple("Law", "wk address pending")


@njit(cache=True, error_model="numpy")
def _run_python_law(a, rec, law):
    """``_run`` for a law in Python: at every sample whose u is due, the law
    is called through its C callback at ``law.address``, with q and v as
    the controller sees them in ``law.wk``'s q_seen and v_seen, its u into
    ``state.u_cmd``; the rest of the sample is the compiled law's. Returns
    (k, status): INTERRUPTED where a call left ``law.pending`` set."""
    t = core.unpack(a.I)
    wk, time = law.wk, a.time
    least = np.inf
    for k in range(a.run.n + 1):
        rec.t[k] = time
        if _observed(a.F, a.I, t, wk, k, a.run, a.mj, a.maps, a.state, rec):
            if not _sees_other(a.run):
                wk.q_seen[:] = rec.q[k]
                wk.v_seen[:] = rec.v[k]
            law.pending[0] = 1
            _call_at(law.address, rec.t[k])
            if law.pending[0]:
                return k, INTERRUPTED
            if law.pending[1] == 0 and not _finite(a.state.u_cmd):     # (as the judge reads u)
                law.pending[1] = k + 1
        status = _acted(a.F, a.I, t, wk, k, a.run, a.mj, a.maps, a.state, rec)
        if status:
            return k, status
        status, least = _step(a.native, a.mj, a.maps, a.run, a.judge, rec, k, least)
        time += a.run.dt
        if status:
            return k, status
    return a.run.n, DONE


@njit(cache=True, error_model="numpy")
def _fresh_scratch(I):
    return _scratch(core.unpack(I))


def _python_law(controller, args, rec):
    """The loop of a law in Python (``controller.u``), through
    ``_run_python_law``; (k, status, why, traceback): a u that is not (nv,)
    numbers, or a controller that raised (``controller.guarded_u``), or a
    u that is not finite (checked in the compiled loop), ends the run
    (NONFINITE) with ``why``, the first of them, or hands it to the fallback.
    Raises what interrupted the run (Ctrl-C, another signal's exception)."""
    from lyapmj.scenarios.controller import guarded_u
    state, wk = args.state, _fresh_scratch(args.I)
    pending = np.zeros(2, np.int64)
    said = {"why": None, "tb": None, "at": None, "raised": None}

    def law(t):
        try:
            if said["raised"] is not None:
                return 0                  # (pending left set: the loop stops)
            u, why, tb = guarded_u(controller, t, wk.q_seen, wk.v_seen, finite=False)   # (the loop checks it)
            if why:
                state.u_cmd[:] = np.nan
                if said["why"] is None:
                    said["why"], said["tb"], said["at"] = why, tb, t
            else:
                state.u_cmd[:] = u
            pending[0] = 0
        except BaseException as e:       # noqa: BLE001 (Ctrl-C in the law: a callback cannot raise; the caller does)
            said["raised"] = e
        return 0

    callback = _LAW_CALLBACK(law)             # (kept alive here while the loop runs)
    with _interrupts_kept(said):
        k, status = _run_python_law(args, Rec(**rec), Law(wk, ctypes.cast(callback, ctypes.c_void_p).value, pending))
    if status == INTERRUPTED:
        raise said["raised"] if said["raised"] is not None else KeyboardInterrupt()
    why, tb, first = said["why"], said["tb"], int(pending[1]) - 1
    if first >= 0 and said["at"] != rec["t"][first]:      # the first bad u was numbers, not finite
        why, tb = "the controller gave a non-finite u", None
    return k, status, why, tb


@contextlib.contextmanager
def _interrupts_kept(said):
    """On the main thread, Ctrl-C while the compiled loop runs kept in
    ``said["raised"]`` (the handler's exception, where it raises one), for
    the law's next call to stop the loop; the handler as it was afterwards."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.getsignal(signal.SIGINT)

    def keep(sig, frame):
        if callable(old):
            try:
                old(sig, frame)
            except BaseException as e:   # noqa: BLE001 (kept, and raised once the loop stops)
                said["raised"] = e
        elif old != signal.SIG_IGN:
            said["raised"] = KeyboardInterrupt()

    signal.signal(signal.SIGINT, keep)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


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
        self._maps, self._wk = maps_of(scene), _scratch(self._t)
        self._ct = True if len(drive.computed(scene)[0]) else None

    def read(self, d):
        """(q, v) at d's state; call once per step (a free joint's yaw is
        unwrapped against the previous reading)."""
        q, v = np.empty(len(self._maps.qadr)), np.empty(len(self.v_int))
        prev = self.q if self.q is not None else q
        _read(d.qpos, d.qvel, self._maps, self.v_int, prev, self.q is not None, q, v)
        self.q = q
        self.last = (q, v)
        return q, v

    def apply(self, d, q, v, u):
        u = np.ascontiguousarray(u, float)
        _apply_one(self._tab.F, self._tab.I, self._t, np.ascontiguousarray(q, float), np.ascontiguousarray(v, float),
                   u, self.dt, d.ctrl, self._maps, (self.v_int, self._wk))
        if self._ct is not None:            # the force mj_step1 would compute it from: this state's M and bias
            m = self.scene.model
            mujoco.mj_fwdPosition(m, d)
            mujoco.mj_fwdVelocity(m, d)
            ct = torque_of(self.scene, d)
            _computed_torque_now(m._address, d._address, self._maps, ct, d.ctrl, u)


@njit(cache=True, error_model="numpy")
def _pushed_one(k, run, mj):
    """``_pushed`` called alone from Python (its test against MuJoCo's mj_applyFT)."""
    _pushed(k, run, mj)


@njit(cache=True, error_model="numpy")
def _apply_one(F, I, t, q, v, u, dt, ctrl, maps, own):
    """``_apply`` and ``_integrated`` called from Python (own: the internal
    velocities and the scratch)."""
    v_int, wk = own
    _apply(F, I, t, q, v, u, dt, ctrl, maps, wk)
    _integrated(v_int, u, dt)


def mj_of(d) -> Mj:
    """An MjData's live arrays, as the compiled loop reads and writes them."""
    return Mj(d.qpos, d.qvel, d.ctrl, d.actuator_force, d.qfrc_applied, d.xfrc_applied, d.xpos, d.xmat, d.xipos)


def signals_of(scene, n) -> disturbance.Signals:
    """The scene's disturbances over a run of n steps (seeded by the run's noise seed)."""
    s, m = scene.scenario, scene.model
    return disturbance.signals(s.disturbances, n, m.opt.timestep, len(s.q0), len(s.v0), scene.coords.vadr, m.nv,
                               scene.pushed, scene.actuation.noise_seed)


def torque_of(scene, d) -> Torque:
    """The scene's computed-torque drive as the loop reads it, on MjData d."""
    rows, dof, gear, motor = drive.computed(scene)
    nv = scene.model.nv
    return Torque(rows, dof, gear, motor, np.zeros(nv), np.zeros(nv), d.qfrc_bias, d.qfrc_passive, d.qvel)


def maps_of(scene) -> Maps:
    """How the scene's robot meets its model, as the compiled loop reads it."""
    cm, vm = scene.coords, scene.velocities
    return Maps(cm.qadr, cm.yaw, vm.meas_idx, vm.C_meas, vm.act_meas, vm.scale, vm.servo, vm.servo_act,
                cm.free_quat, cm.vadr)


def _records(runs, n, scene):
    """What ``runs`` runs of a scene record at their samples 0 .. n (a leading axis of runs)."""
    s, m = scene.scenario, scene.model
    nq, nv, nm = len(s.q0), len(s.v0), len(s.potential.names)
    return dict(t=np.empty((runs, n + 1)), q=np.empty((runs, n + 1, nq)), v=np.empty((runs, n + 1, nv)),
                u=np.zeros((runs, n + 1, nv)), u_cmd=np.zeros((runs, n + 1, nv)), V=np.empty((runs, n + 1)),
                W=np.empty((runs, n + 1, nm)),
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


def _trajectory(scene, rec, k, status, warned, said, sig, why=None, exit_k=-1):
    """The Trajectory of a run that stopped at sample k with ``status`` (its
    records ``rec``; ``warned``: the kinds of MuJoCo warning it raised,
    ``said``: their text; ``sig``: its disturbances; ``why``: why u was not a
    number, where the loop knows; ``exit_k``: the sample at which the
    fallback took over, -1 for none)."""
    m, names = scene.model, scene.scenario.potential.names
    t, W = rec["t"], rec["W"]
    dt = m.opt.timestep
    left = diverged = fallback = None
    if exit_k >= 0:
        left, fallback = _fallback_took_over(scene, rec, exit_k, why)
        why = None
    if status == NONFINITE:
        why = why or scene.scenario.controller.why_undefined(rec["q"][k], rec["v"][k])
        diverged = {"time": float(t[k]), "reason": why or "non-finite state, V or u"} | ({"undefined": True} if why
                                                                                         else {})
    elif status == LEFT:                         # (never once the fallback acts)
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
        left_domain=left, diverged=diverged, clearance=CL[:end], fallback=fallback,
        disturbed=None if not scene.scenario.disturbances else {"seeds": sig.seeds, "last_end": sig.last_end},
        physics=PhysicsRecord(a_real=r["a_real"], qpos=r["qpos"], qdot=r["qdot"], platform_tilt=r["tilt"],
                              actuator_force=r["act_force"], equality_violation=r["eq_viol"],
                              equality_force=r["eq_force"], computed_u=r["u_cmd"], timestep=dt,
                              integrator=mujoco.mjtIntegrator(m.opt.integrator).name))


def _fallback_took_over(scene, rec, k, why):
    """(left_domain, fallback) where the fallback took over at sample k: the
    state left D(V) there (its least margin), or the law gave no usable u
    (``why``, or the controller's own reason)."""
    s, t, W = scene.scenario, rec["t"], rec["W"]
    kind = scene.actuation.outside_domain
    if np.all(W[k] > 0):
        why = why or s.controller.why_undefined(rec["q"][k], rec["v"][k]) or "u or V is not a number"
        return None, {"kind": kind, "time": float(t[k]), "why": f"no usable u: {why}", "left": False}
    i = int(np.argmin(W[k]))
    where = "initial state outside D(V)" if k == 0 else "the physics state left D(V)"
    left = {"term": s.potential.names[i], "time": float(t[k]),
            "reason": f"{where}: {s.potential.names[i]} = {W[k, i]:.6g} <= 0; the {kind} fallback from then on"}
    return left, {"kind": kind, "time": float(t[k]), "why": f"left D(V), {left['term']}", "left": True}


class _Warnings:
    """MuJoCo's warnings, while a loop runs, as text for the verdict's reason
    instead of lines on stderr; the user's handler is put back after."""

    def __enter__(self):
        self.said, self._previous = [], mujoco.get_mju_user_warning()
        mujoco.set_mju_user_warning(self.said.append)
        return self.said

    def __exit__(self, *exc):
        mujoco.set_mju_user_warning(self._previous)


def run_steps(scene, duration) -> int:
    """The physics steps of a run of ``duration``; a ScenarioError naming
    the key where a delay is longer than the run (its controller would only
    ever see the first state, or its actuators get no command)."""
    from lyapmj.errors import ScenarioError
    dt = scene.model.opt.timestep
    n = int(round(duration / dt))
    for key in ("obs_delay", "act_delay"):
        d = getattr(scene.actuation, key)
        if d > n:
            raise ScenarioError(f"physics.{key}", f"{d} steps is longer than the run: {n} steps of {dt:g} s "
                                                  f"in its duration {duration:g}")
    return n


def inputs(scenario, scene: Scene, d: mujoco.MjData, n: int, bounded_clearance: bool = False):
    """What ``_run`` is given for n steps of ``scenario`` in ``scene`` from
    the state in ``d``: (Inputs, the records (a dict of arrays, N = n + 1
    rows), the run's disturbance signals)."""
    m = scene.model
    tab, act = scenario.controller.tables, scene.actuation
    rec = {key: a[0] for key, a in _records(1, n, scene).items()}
    nq, nv = len(scenario.q0), len(scenario.v0)
    state = State(v_int=np.asarray(scenario.v0, float).copy(), prev=np.zeros(nq), u_cmd=np.zeros(nv),
                  obs_line=np.zeros((act.obs_delay + 1, nq + nv)), act_line=np.zeros((act.act_delay + 1, nv)),
                  exit=np.full(1, -1, np.int64))
    native = Native(m._address, d._address, d.warning.number, _warnings(d), scene.chain, d.site_xpos,
                    torque_of(scene, d))
    sig = signals_of(scene, n)
    run = Run(n=n, dt=m.opt.timestep, period=act.control_period, sigma=act.obs_noise, noise=_noise(scene, n),
              obs_delay=act.obs_delay, act_delay=act.act_delay, d_obs=sig.obs, d_act=sig.act, d_qfrc=sig.qfrc,
              d_push=sig.push, push_body=sig.bodies, push_point=sig.points, push_com=sig.at_com,
              fallback=FALLBACKS[act.outside_domain], alpha=np.asarray(scenario.controller.alpha, float))
    judge = Judge(scene.pair_ids, _judged_in_step(m),
                  scene.pair_bounds if bounded_clearance else np.zeros((0, 4), np.int32),
                  (d.geom_xpos, d.geom_xmat, m.geom_size, m.geom_type, m.geom_rbound))
    return Inputs(F=tab.F, I=tab.I, time=float(d.time), native=native, mj=mj_of(d), maps=maps_of(scene), run=run,
                  state=state, judge=judge), rec, sig


def simulate(scenario, duration, scene: Scene | None = None, data: mujoco.MjData | None = None,
             bounded_clearance: bool = False) -> Trajectory:
    """The closed loop from the scenario's initial state for ``duration``.

    Args:
        scenario: the Scenario (lyapmj.scenarios.scenario), its controller
            compiled or a law in Python.
        duration: the time to run (s); its N = duration / timestep + 1
            samples, fewer where the run ends early (a verdict: it left
            D(V), diverged, or MuJoCo warned).
        scene: the scenario's Scene, if one is at hand (else compiled here).
        data: an MjData of the scene to run in (set to the initial state
            first); after the run it holds the state where the run ended.
        bounded_clearance: a pair bounded (by a box's face planes or the
            bounding spheres) above 0 and above the least distance measured
            so far keeps its bound, not its distance, at that sample: every
            pair's contacts, the least clearance and its pair are those of
            the measured run, but other pairs' minima are bounds from below
            (a sweep's row, which reads no more).

    Returns:
        The Trajectory: t (N,), q (N, nq), v (N, nv), u (N, nv), V (N,),
        W (N, m), the judged pairs' clearance (N, pairs), and its
        PhysicsRecord (qpos (N, model nq), actuator forces (N, nv), ...).
    """
    scene = scene or Scene(scenario)
    n = run_steps(scene, duration)
    d = scene.data_at(scenario.q0, scenario.v0, into=scene.spare("run") if data is None else data)
    args, rec, sig = inputs(scenario, scene, d, n, bounded_clearance)
    state = args.state
    c, why, tb = scenario.controller, None, None
    with _Warnings() as said:
        if c.compiled:
            k, status = _run(args, Rec(**rec))
        else:
            k, status, why, tb = _python_law(c, args, rec)
            rec["V"][:k + 1] = c.V_along(rec["q"][:k + 1], rec["v"][:k + 1])   # its own V
    warned = [mujoco.mjtWarning(i).name for i in np.flatnonzero(d.warning.number)]
    tr = _trajectory(scene, rec, k, status, warned, said, sig, why, int(state.exit[0]))
    tr.error = tb
    return tr



def _warnings(d):
    return int(d.warning.number.sum())




def bare_cost(scene, tr, every=4) -> float:
    """Seconds per bare mj_step from the states a physics run went through
    (every ``every``-th sample, each stepped once, through MuJoCo's Python
    binding): the physics' own cost along that motion, which a controller's
    cost per step is set against (contacts cost MuJoCo more, so each
    controller's own motion). The velocities are the record's where it
    holds the model's whole qvel, else 0."""
    import time
    m = scene.model
    d = scene.data_at(scene.scenario.q0, scene.scenario.v0, into=scene.spare("bare"))
    qpos, qvel = tr.physics.qpos[::every], tr.physics.qdot[::every]
    if qvel.shape[1] != m.nv:
        qvel = np.zeros((len(qpos), m.nv))
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        for a, b in zip(qpos, qvel):
            d.qpos[:], d.qvel[:] = a, b
            mujoco.mj_step(m, d)
        best = min(best, time.perf_counter() - t0)
    return best / len(qpos)
