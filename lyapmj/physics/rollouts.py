"""Runs of one model stepped together in one mujoco.batch.Batch (a sweep's chunk)."""

from __future__ import annotations

from collections import namedtuple

import mujoco
import numpy as np
from numba import njit

from lyapmj import core
from lyapmj.physics import drive
from lyapmj.physics.loop import (FALLBACKS, WARNED, Mj, Rec, Run, State, row_of, _judged_in_step, _noise, _records,
                                 _sample, _scratch, _stepped, _trajectory, _Warnings, maps_of, run_steps, signals_of,
                                 simulate)
from lyapmj.physics.mjc import DISTMAX, _mj_geomDistance
from lyapmj.scenarios.trajectory import Trajectory
from lyapmj.physics.scene import Scene

# A sweep's runs of one model can step together in one mujoco.batch.Batch:
# the compiled ``_tick`` reads every run's state from the batch's live
# arrays, records and judges it (the same ``_sample`` and ``_stepped`` as
# ``_run``) and writes its controls; the batch then steps the runs still
# going. Each run keeps its own model (its actuation), so a run in a batch is
# the run alone, state for state.

# the batch's side of MuJoCo: each run's model, the scratch MjData where a
# run's pairs are judged (its geoms' frames copied in), each run's geom
# frames and warning counters, and the pairs judged
Together = namedtuple("Together", "models scratch sxpos sxmat gxpos gxmat warn warn0 pairs")
# where each run is: its time, how it stopped (0: going on) and its last sample
Progress = namedtuple("Progress", "time status end")


# run b's records, live arrays, run and loop state: every field's [b]
_rec_of, _mj_of, _run_of, _state_of = row_of(Rec), row_of(Mj), row_of(Run), row_of(State)


@njit(cache=True, error_model="numpy", inline="always")
def _end_of_step(k, b, tog, mj_b, maps, rec_b, dt):
    """Run b's step k - 1 as it ended: False where MuJoCo warned; else its
    accelerations and forces, and its pairs' clearance from the kinematics
    that step computed."""
    w = 0
    for i in range(tog.warn.shape[1]):
        w += tog.warn[b, i]
    if w != tog.warn0[b]:
        return False
    _stepped(k - 1, dt, mj_b, maps, rec_b.v[k - 1], rec_b)
    pairs = tog.pairs
    for j in range(pairs.shape[0]):
        for g in (pairs[j, 0], pairs[j, 1]):
            tog.sxpos[g] = tog.gxpos[b, g]
            tog.sxmat[g] = tog.gxmat[b, g]
        rec_b.CL[k - 1, j] = _mj_geomDistance(tog.models[b], tog.scratch, pairs[j, 0], pairs[j, 1], DISTMAX, 0)
    return True


@njit(cache=True, error_model="numpy")
def _tick(k, F, I, tog, mj, maps, run, state, rec, prog):
    """Step k of a batch (every record with a leading axis of runs, F one
    row per run): for every run still going, the end of its step k - 1, then
    its sample k. Returns the runs to step now."""
    t = core.unpack(I)
    wk = _scratch(t)
    go = np.empty(len(prog.status), np.int64)
    ng = 0
    for b in range(len(prog.status)):
        if prog.status[b]:
            continue
        mj_b = _mj_of(mj, b)
        rec_b = _rec_of(rec, b)
        if k > 0:
            prog.time[b] += run.dt[b]
            if not _end_of_step(k, b, tog, mj_b, maps, rec_b, run.dt[b]):
                prog.status[b], prog.end[b] = WARNED, k - 1
                continue
        rec_b.t[k] = prog.time[b]
        st = _sample(F[b], I, t, wk, k, _run_of(run, b), mj_b, maps, _state_of(state, b), rec_b)
        if st:
            prog.status[b], prog.end[b] = st, k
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
    forward passes are at other states than the samples), a law in Python,
    a computed-torque drive (its force is set inside the step) and an
    actuator delay (its input history is state the batch does not carry)."""
    m, s = scene.model, scene.scenario
    if scene.chain.rows or not _judged_in_step(m) or not s.controller.compiled or len(drive.computed(scene)[0]) \
            or m.nhistory:
        return None
    cm, vm = scene.coords, scene.velocities
    parts = (cm.qadr, cm.yaw, cm.free_quat, cm.vadr, vm.meas_idx, vm.C_meas, vm.act_meas, vm.scale, vm.servo,
             vm.servo_act, scene.pair_ids, s.controller.tables.I)
    # the kinds of disturbance and the pushed bodies: a run without one adds nothing, not a zero
    kinds = tuple(sorted({d.on for d in s.disturbances})), scene.pushed.tobytes()
    return (str(s.scene), m.nq, m.nv, m.na, m.nu, m.ngeom, len(s.controller.tables.F), kinds,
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
    from mujoco.batch import Batch
    first = scenes[0]
    ns = np.array([run_steps(sc, sc.scenario.duration if duration is None else duration) for sc in scenes], np.int64)
    rec = _records(len(scenes), int(ns.max()), first)
    b = Batch(first.model, len(scenes), nthread=threads)
    b.set_models([sc.model for sc in scenes])
    qpos, qvel, act_state = b.bind("qpos"), b.bind("qvel"), b.bind("act")
    for i, sc in enumerate(scenes):
        d = sc.data_at(sc.scenario.q0, sc.scenario.v0, into=sc.spare("run"))
        qpos[i], qvel[i], act_state[i] = d.qpos, d.qvel, d.act
    number = b.warning[:, :, 1]                   # mjWarningStat: (lastinfo, number)
    mj = Mj(qpos, qvel, *(b.bind(f) for f in ("ctrl", "actuator_force", "qfrc_applied", "xfrc_applied", "xpos", "xmat",
                                             "xipos")))
    sigs = [signals_of(sc, int(n)) for sc, n in zip(scenes, ns)]
    args = _tick_records(b, scenes, ns, rec, mj, number, sigs)
    said_by = _step_together(b, args, int(ns.max()))
    prog, state = args[-1], args[6]
    return [_trajectory(sc, {key: a[i] for key, a in rec.items()}, int(prog.end[i]), int(prog.status[i]),
                        [mujoco.mjtWarning(w).name for w in np.flatnonzero(number[i])], said_by[i], sigs[i],
                        exit_k=int(state.exit[i, 0]))
            for i, sc in enumerate(scenes)]


def _stacked(arrays, rows):
    """Per-run arrays of one kind with a leading axis of runs, each padded to
    ``rows`` rows; none with rows where no run has any."""
    if not any(len(a) for a in arrays):
        return np.zeros((len(arrays), 0, *arrays[0].shape[1:]))
    out = np.zeros((len(arrays), rows, *arrays[0].shape[1:]))
    for i, a in enumerate(arrays):
        out[i, :len(a)] = a
    return out


def _signals_together(sigs, rows):
    """The runs' disturbances as the batch's Run fields (their kinds and pushed
    bodies are the same in one batch: ``_batch_key``)."""
    return (_stacked([s.obs for s in sigs], rows), _stacked([s.act for s in sigs], rows),
            _stacked([s.qfrc for s in sigs], rows), _stacked([s.push for s in sigs], rows),
            np.stack([s.bodies for s in sigs]), np.stack([s.points for s in sigs]), np.stack([s.at_com for s in sigs]))


def _tick_records(b, scenes, ns, rec, mj, number, sigs):
    """The arguments of ``_tick`` after the sample index: the runs' controller
    tables and the records of the batch, the MuJoCo arrays, the maps, the
    runs, their state, the recorder and the progress."""
    first = scenes[0]
    B, nq, nv = len(scenes), len(first.scenario.q0), len(first.scenario.v0)
    scratch = first.spare("clearance")
    draws = [_noise(sc, int(n)) for sc, n in zip(scenes, ns)]
    noise = np.zeros((B, max(len(x) for x in draws), nq + nv))
    for i, x in enumerate(draws):
        noise[i, :len(x)] = x
    tog = Together(np.array([sc.model._address for sc in scenes], np.int64), scratch._address, scratch.geom_xpos,
                   scratch.geom_xmat, b.bind("geom_xpos"), b.bind("geom_xmat"), number,
                   number.sum(axis=1).astype(np.int64), first.pair_ids)
    act = [sc.actuation for sc in scenes]
    obs_delay = np.array([a.obs_delay for a in act], np.int64)
    act_delay = np.array([a.act_delay for a in act], np.int64)
    d_obs, d_act, d_qfrc, d_push, push_body, push_point, push_com = _signals_together(sigs, int(ns.max()) + 1)
    run = Run(n=ns, dt=np.array([sc.model.opt.timestep for sc in scenes]),
              period=np.array([a.control_period for a in act], np.int64), sigma=np.array([a.obs_noise for a in act]),
              noise=noise, obs_delay=obs_delay, act_delay=act_delay, d_obs=d_obs, d_act=d_act, d_qfrc=d_qfrc,
              d_push=d_push, push_body=push_body, push_point=push_point, push_com=push_com,
              fallback=np.array([FALLBACKS[a.outside_domain] for a in act], np.int64),
              alpha=np.stack([np.asarray(sc.scenario.controller.alpha, float) for sc in scenes]))
    state = State(v_int=np.stack([np.asarray(sc.scenario.v0, float) for sc in scenes]), prev=np.zeros((B, nq)),
                  u_cmd=np.zeros((B, nv)), obs_line=np.zeros((B, obs_delay.max() + 1, nq + nv)),
                  act_line=np.zeros((B, act_delay.max() + 1, nv)), exit=np.full((B, 1), -1, np.int64))
    return (np.stack([sc.scenario.controller.tables.F for sc in scenes]), first.scenario.controller.tables.I, tog,
            mj, maps_of(first), run, state, Rec(**rec), Progress(np.zeros(B), np.zeros(B, np.int64),
                                                              np.zeros(B, np.int64)))


def _step_together(b, args, N):
    """Sample and step every run still going until none is; what MuJoCo said to each."""
    from mujoco.batch import SimulationError
    prog = args[-1]
    said_by = [[] for _ in prog.status]
    with _Warnings() as said:
        for k in range(N + 1):
            go = _tick(k, *args)
            if said:
                # MuJoCo's text names no run: it is a run's where that run
                # alone warned, or where every run that warned was told the same
                warned = np.flatnonzero((prog.status == WARNED) & (prog.end == k - 1))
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
                    prog.status[i], prog.end[i] = WARNED, k
                    said_by[i].append(b.error(int(i)))
    return said_by


