"""Speed of lyapmj, measured as ratios in one run (not a test).

    python benchmarks/bench.py [--validate | --closed-loop | --loop-parts | --drives | --claims | --figures]

1. closed-loop physics (controller + step) against a bare ``mj_step`` of the
   same model from the same state, per step, on every kind of built-in scene,
   undisturbed and with a push on a body and white noise on what the
   controller reads; and each controller (lbcs, apf, cbf-qp) against a bare
   ``mj_step`` from the states of its own motion (``--closed-loop``: this
   section alone);
   and each drive (ideal, servo, computed torque, dcmotor) against a bare
   ``mj_step`` of its own model along its own motion, against the ideal
   drive's ratio (``--drives``: this section alone);
2. the controller u for one state on every built-in, and per state for a
   batch of 1024 (no command batches u: the physics loop and the reference
   call it state by state);
3. the kinematic reference against a naive baseline written here in plain
   numpy, independent of lyapmj's classes: P of Table 3.2 as one function of
   (q, c), its gradient by central differences, scipy's LSODA at the
   reference's tolerances, on arm-moving-obstacle over 20 units;
4. the cost of a default video against the physics run it shows;
5. a physics sweep (``lyapmj sweep``, verdicts included, the whole command)
   of 2048 arm-wall runs over 2 time units against open-loop stepping of the
   same model from the same state with ``mujoco.batch.Batch`` on the same
   threads, its runs stepped alone and stepped together in one Batch per
   chunk (``--batch``); and runs per second per core of a sweep on every
   kind of scene;
6. ``--claims`` alone: a user's STL claim over a 20-unit physics run, by
   rtamt's own interpreter and by lyapmj's evaluator, against the run;
7. with ``--validate``: ``lyapmj validate`` (every scenario and variant, both
   engines, figures and searches, no video), first with an empty compilation
   cache, then with the cache the first run left;
8. ``--loop-parts`` alone: the compiled loop's own sample with its parts
   left out in turn (the pairs' clearance, the step's records, MuJoCo's
   step), compiled here from the loop's own stages, against the whole;
9. the figures of every built-in's run (0.3 units), each drawn and written
   as lyapmj does, against the same figures written by matplotlib's
   ``savefig`` with a tight box, and against the runs themselves
   (``--figures``: this section alone).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np
from scipy.integrate import solve_ivp

from numba import njit

from lyapmj import Controller, core, physics
from lyapmj.physics import loop as _loop
from lyapmj.physics.mjc import _mj_step
from lyapmj.reference import integrate as kinematic
from lyapmj.scenarios import scenario
from lyapmj.scenarios.controller import LyapunovController


class InPython(Controller):
    """The thesis's law called through the protocol's Python path (its u the compiled one's)."""

    def __init__(self, potential, alpha):
        super().__init__(potential, alpha)
        self.law = LyapunovController(potential, alpha)

    def u(self, t, q, v):
        return self.law.u_one(q, v)


def best_of(fn, repeat=3):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def bare_step(scene, n):
    m = scene.model
    d = scene.data_at(scene.scenario.q0, scene.scenario.v0)
    t, _ = best_of(lambda: [mujoco.mj_step(m, d) for _ in range(n)])
    return t / n


def closed_loop(s, scene, T):
    t, tr = best_of(lambda: physics.simulate(s, T, scene))
    return t / max(len(tr.t) - 1, 1), tr


def bare_along(scene, tr, every=4):
    """A bare mj_step from the states a run went through (every ``every``-th
    sample, each stepped once): the physics' own cost along that motion, for
    a controller whose motion differs (contacts cost MuJoCo more). The
    velocities are the record's where it holds the model's whole qvel, else 0."""
    m, d = scene.model, scene.data_at(scene.scenario.q0, scene.scenario.v0)
    qpos, qvel = tr.physics.qpos[::every], tr.physics.qdot[::every]
    if qvel.shape[1] != m.nv:
        qvel = np.zeros((len(qpos), m.nv))

    def go():
        for a, b in zip(qpos, qvel):
            d.qpos[:], d.qvel[:] = a, b
            mujoco.mj_step(m, d)
    t, _ = best_of(go)
    return t / len(qpos)


def _steps_along(maddr, daddr, dqpos, dqvel, qpos, qvel):
    """MuJoCo's mj_step from each recorded state in turn, from compiled
    code as the loop calls it (no Python between steps)."""
    for i in range(qpos.shape[0]):
        dqpos[:] = qpos[i]
        dqvel[:] = qvel[i]
        _mj_step(maddr, daddr)


def where_it_goes(s, scene, tr, loop, bare):
    """The closed loop's step split into what exact verdicts cannot do
    without: MuJoCo's step along the run's own motion (from each recorded
    state, stepped from compiled code as the loop steps), the law's u, V and
    W at the run's states (the one-state kernel in a compiled loop over them)
    and the exact clearance of every judged pair there (MuJoCo's
    mj_geomDistance per pair, the kinematics pass it needs taken out: the
    loop reads the step's own); the rest is the loop's own (its records, the
    maps, the copies). Their sum is the floor that an exact clearance of
    every pair at every step sets, against ``bare``, the bare step of the
    headline ratio; then the loop as a sweep's row runs it
    (``bounded_clearance``: a pair a bound proves far keeps its bound, every
    verdict's number the same)."""
    from lyapmj.physics.distance import _clearance
    n, m, d = len(tr.t), scene.model, scene.spare("bench")
    qpos = np.ascontiguousarray(tr.physics.qpos)
    # the record's rates are the model's qvel only where its coordinates are the model's dofs in order
    whole = tr.physics.qdot.shape[1] == m.nv and np.array_equal(scene.coords.vadr, np.arange(m.nv))
    qvel = np.ascontiguousarray(tr.physics.qdot) if whole else None
    out = np.empty((n, len(scene.pairs)))
    along = njit(_steps_along)

    def pairs_at(ids):
        return best_of(lambda: _clearance(m._address, d._address, d.qpos, qpos, ids, out))[0] / n
    # (else the bare step of the headline ratio, from the start along its own motion)
    step = best_of(lambda: along(m._address, d._address, d.qpos, d.qvel, qpos, qvel))[0] / n if whole else bare
    law = best_of(lambda: s.controller.evaluate(tr.q, tr.v))[0] / n
    pairs = pairs_at(scene.pair_ids) - pairs_at(scene.pair_ids[:0])
    rest = loop - step - law - pairs
    bounded = best_of(lambda: physics.simulate(s, tr.t[-1] - tr.t[0], scene, bounded_clearance=True))[0] / (n - 1)
    print(f"  {'':26s} where it goes: the step {'along the motion' if whole else '(bare)'} {step * 1e6:6.2f} us, "
          f"u/V/W {law * 1e6:5.2f} us, "
          f"{len(scene.pairs)} pairs' clearance {pairs * 1e6:6.2f} us, the loop's own {rest * 1e6:5.2f} us: "
          f"floor {(step + law + pairs) / bare:5.2f} x the bare step; bounded as a sweep's row "
          f"{bounded * 1e6:6.2f} us: {bounded / bare:5.2f} x")


@njit(error_model="numpy")                  # (as physics.loop._run is compiled)
def _run_parts(a, rec, parts):
    """physics.loop._run with its step (MuJoCo's), its clearance stage and
    its step's records each left out where its flag in ``parts`` (step,
    judged, stepped) is False."""
    step, judged, stepped = parts
    t = core.unpack(a.I)
    wk = _loop._scratch(t)
    time, least, native, mj, judge = a.time, np.inf, a.native, a.mj, a.judge
    for k in range(a.run.n + 1):
        rec.t[k] = time
        status = _loop._sample(a.F, a.I, t, wk, k, a.run, mj, a.maps, a.state, rec)
        if status:
            return k
        if step:
            _loop._advance(native, a.maps, mj.ctrl, rec.u[k])
        time += a.run.dt
        if _loop._warned(native):
            return k
        if stepped:
            _loop._stepped(k, a.run.dt, mj, a.maps, rec.v[k], rec)
        if native.chain.rows:
            rec.eq_viol[k], rec.eq_force[k] = _loop._equality(native.data, native.chain, native.site_xpos,
                                                               mj.xpos, mj.xmat)
        if judged and judge.in_step:
            least = _loop._clearances(native, judge, k, least, rec.CL)
    return a.run.n


def _loop_args(s, T):
    """simulate's own records and arguments for the loop of scenario s over T."""
    sc = physics.Scene(s)
    d = sc.data_at(s.q0, s.v0, into=sc.spare("run"))
    args, rec, _ = _loop.inputs(s, sc, d, _loop.run_steps(sc, T))
    return args, _loop.Rec(**rec)


def loop_parts():
    """The compiled loop's sample with its parts left out in turn: what each
    costs inside the loop (not alone, as ``where_it_goes`` times them), and
    against a bare step in the same run. Without MuJoCo's step the state
    stays at the start: the law, the pairs and the books are then timed at
    one state, so the parts need not add up to the whole."""
    print("\nthe compiled loop's own sample, its parts left out in turn (us a sample, 4 units):")
    for name, variant in (("arm-wall", None), ("diffdrive-1", None), ("arm-rectangle", "whole-body"),
                          ("carlike-1", "wheeled")):
        s = scenario.load(name, variant)
        got = {}
        for label, flags in (("whole", (True, True, True)), ("no clearance", (True, False, True)),
                             ("no step records", (True, True, False)), ("no MuJoCo step", (False, True, True)),
                             ("no step, no clearance", (False, False, True))):
            def go():
                args, rec = _loop_args(s, 4.0)
                t0 = time.perf_counter()
                k = _run_parts(args, rec, flags)
                return (time.perf_counter() - t0) / max(k, 1), k
            got[label], n = min(go() for _ in range(4))
        bare = bare_step(physics.Scene(s), n)
        law = best_of(lambda: s.controller.evaluate(np.repeat(s.q0[None], 1024, 0), np.repeat(s.v0[None], 1024, 0)))[0] / 1024
        books = got["no step, no clearance"] - law
        print(f"  {name + '/' + s.variant:26s} bare step {bare * 1e6:5.2f}; " + ", ".join(f"{k} {v * 1e6:5.2f}" for k, v in got.items())
              + f"; so the pairs {(got['whole'] - got['no clearance']) * 1e6:5.2f}, MuJoCo's step "
              f"{(got['whole'] - got['no MuJoCo step']) * 1e6:5.2f}, the law {law * 1e6:5.2f}, the books {books * 1e6:5.2f}: "
              f"the whole {got['whole'] / bare:4.2f} x the bare step, without the books {(got['whole'] - books) / bare:4.2f} x")


# --------------------------------------------------- the naive baseline ----
# Table 3.2 written out by hand: links 3, 2.5, 2; walls a = 4.5, b = 6; the
# circle of radius 1 at (c1, c2) driven to (2, 4.3); the tip to (2.5, 5).
_BETA = np.array([0.01, 0.01, 0.01, 0.01, 0.1, 10, 10, 1, 1, 1, 0.5, 0.05, 1, 0.01, 2, 0.01, 1e-5])
_ALPHA = np.array([100.0, 200, 300, 30, 300])


def naive_P(y):
    th1, th2, th3, c1, c2 = y
    e1 = np.array([3 * np.cos(th1), 3 * np.sin(th1)])
    e2 = e1 + 2.5 * np.array([np.cos(th1 + th2), np.sin(th1 + th2)])
    x = e2 + 2 * np.array([np.cos(th1 + th2 + th3), np.sin(th1 + th2 + th3)])
    F = 0.5 * ((x[0] - 2.5) ** 2 + (x[1] - 5) ** 2 + (c1 - 2) ** 2 + (c2 - 4.3) ** 2)
    W = np.array([abs(th2), np.pi - abs(th2), abs(th3), np.pi - abs(th3), x[0], 4.5 - x[0], x[1], 6 - x[1],
                  th1, np.pi / 2 - th1, 6 - e1[1], 4.5 - e1[0], 6 - e2[1], 4.5 - e2[0], e2[1], e2[0],
                  0.5 * ((x[0] - c1) ** 2 + (x[1] - c2) ** 2 - 1)])
    return F * (1 + np.sum(_BETA / W))


def naive_reference(y0, T, rtol, atol, h=1e-6):
    def f(t, y):
        q, v = y[:5], y[5:]
        g = np.empty(5)
        for i in range(5):
            e = np.zeros(5)
            e[i] = h
            g[i] = (naive_P(q + e) - naive_P(q - e)) / (2 * h)
        return np.concatenate([v, -_ALPHA * v - g])

    return solve_ivp(f, (0, T), y0, method="LSODA", rtol=rtol, atol=atol)


def render_cost(name="arm-wall"):
    """A default video (640x480, 15 fps, the run's time scale) against the
    physics run it shows."""
    from lyapmj.studies import experiment
    from lyapmj.output import render
    s = scenario.load(name)
    scene = physics.Scene(s)
    t_phys, ph = best_of(lambda: physics.simulate(s, s.duration, scene), repeat=1)
    res = experiment.Result(scene, {"physics": ph, "kinematic": kinematic.integrate(s.controller, s.q0, s.v0,
                                                                               s.duration)}, {})
    with tempfile.TemporaryDirectory() as tmp:
        t_vid, info = best_of(lambda: render.video(res, Path(tmp) / "v.mp4"), repeat=1)
    return t_phys, t_vid, info


def sweep_rate(name, variant, axis, runs, T, jobs, batch=False):
    """(runs per second, physics steps per second) of a physics sweep: the
    whole of ``sweep.run``, with the command's default chunk size. Steps are
    counted from each row's end time, so runs that end early (a verdict) do
    not flatter the rate. ``batch``: each chunk's runs stepped together in
    mujoco.batch.Batch."""
    import pyarrow.parquet as pq
    from lyapmj.studies import sweep
    spec = sweep.Spec(name, variant, vary=(sweep.parse_axis(f"{axis}:{runs}", "--vary"),), duration=T)
    dt = physics.Scene(scenario.load(name, variant)).model.opt.timestep
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        table = sweep.run(spec, Path(tmp) / "sweep", jobs=jobs, batch=batch)
        wall = time.perf_counter() - t0
        steps = sum(round(t / dt) for t in pq.read_table(table)["time_end"].to_pylist())
    return runs / wall, steps / wall


def batch_open_loop(name, runs, T, threads):
    """(runs per second, steps per second) of open-loop stepping with
    mujoco.batch.Batch from the scenario's initial state (no controller, no
    verdicts)."""
    from mujoco.batch import Batch
    s = scenario.load(name)
    scene = physics.Scene(s)
    d = scene.data_at(s.q0, s.v0)
    b = Batch(scene.model, runs, nthread=threads)
    for f in ("qpos", "qvel", "act"):
        b.bind(f)[:] = getattr(d, f)
    n = int(round(T / scene.model.opt.timestep))
    t0 = time.perf_counter()
    b.step(nstep=n)
    wall = time.perf_counter() - t0
    return runs / wall, runs * n / wall


def validate_times():
    """``lyapmj validate`` twice in a fresh process: with an empty compilation
    cache (compilation included), then with the cache it left."""
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=str(Path(tmp) / "cache"))
        for _ in range(2):
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-P", "-m", "lyapmj.cli", "validate", "--out", str(Path(tmp) / "out"),
                            "--quiet"], env=env, check=True, stdout=subprocess.DEVNULL)
            out.append(time.perf_counter() - t0)
    return out


DRIVES = {"ideal": {"kind": "ideal"},
          "servo (10 Hz, UR10e limits)": {"kind": "servo", "model": "ur10e-size4", "bandwidth": 10.0},
          "computed torque (UR10e limits)": {"kind": "torque", "model": "ur10e-size4"},
          "dcmotor (XM430-W210)": {"kind": "dcmotor", "model": "xm430-w210"}}


def drives():
    """Each drive's closed-loop step against a bare mj_step of its own model
    along its own motion, and that ratio against the ideal drive's (target:
    <= 1.1 x): the computed torque's inverse dynamics counted."""
    print("\nclosed loop per drive, against a bare mj_step along its own motion (target: <= 1.1 x the ideal's ratio):")
    # (a run that ends early spreads the loop's setup over fewer steps: these runs go their whole span on every drive)
    for name, variant, T in (("arm-rectangle", "whole-body", 4.0),):
        ideal = None
        for label, drive in DRIVES.items():
            s = scenario.load(name, variant, changes={"physics.drive": drive})
            sc = physics.Scene(s)
            loop, tr = closed_loop(s, sc, T)
            if tr.t[-1] < T - 1e-9:
                print(f"  {name + '/' + s.variant:26s} {label:32s} ends at t = {tr.t[-1]:.3g}: not compared")
                continue
            ratio = loop / bare_along(sc, tr, every=1)
            if drive["kind"] == "ideal":
                ideal = ratio
            against = f", {ratio / ideal:5.2f} x the ideal drive's" if ideal else " (the ideal run: not compared)"
            print(f"  {name + '/' + s.variant:26s} {label:32s} {loop * 1e6:7.2f} us a step ({len(tr.t) - 1} steps): "
                  f"{ratio:5.2f} x a bare step{against}")


# each a template, its windows in samples ({n} as many samples, for rtamt at a 1 s period) or in time
CLAIMS = {"always (clearance >= 0)": "always",
          "eventually[0:{n5000}] (always (error < 0.05))": "eventually of always",
          "(least_margin > 0.01) until[0:{n10}] (error < 0.5)": "bounded until"}


def claims_cost(name="arm-wall", T=20.0):
    """A user's STL claim on one physics run of T units: rtamt's own offline
    interpreter and lyapmj's evaluator of the compiled formula, against the
    physics run itself (the closed loop, its judging included), in one run
    (the evaluator is used where rtamt costs more than a tenth of the run).
    rtamt's windows are O(N W), its bounded until O(N W^2): the windows here
    are 5000 and 10 samples."""
    import rtamt

    from lyapmj.judge import signals
    from lyapmj.claims import stl
    s = scenario.load(name)
    sc = physics.Scene(s)
    t0 = time.perf_counter()
    tr = physics.simulate(s, T, sc)
    run = time.perf_counter() - t0
    dt = float(tr.t[1] - tr.t[0])
    sig = signals.of_run(sc, tr)
    print(f"\na user's STL claim on {name}, {T:g} units of physics ({len(tr.t)} samples, the run {run:.3g} s):")
    for template, what in CLAIMS.items():
        samples = template.format(n5000=5000, n10=10)
        f = stl.compile(template.format(n5000=f"{5000 * dt:.6g}", n10=f"{10 * dt:.6g}"))
        data = {"time": list(range(len(tr.t)))} | {n: list(sig[n]) for n in f.signals}
        spec = rtamt.StlDiscreteTimeOfflineSpecification()
        for n in f.signals:
            spec.declare_var(n, "float")
        spec.spec = samples
        spec.parse()
        ours, got = best_of(lambda: stl.evaluate(f, sig))
        theirs, want = best_of(lambda: spec.evaluate(data), repeat=1)
        same = np.allclose(got.rho, [r for _, r in want], rtol=1e-12, atol=1e-12)
        print(f"  {what:22s} rtamt {theirs:7.3f} s ({theirs / run:6.2f} x the run), lyapmj's evaluator "
              f"{ours * 1e3:7.2f} ms ({ours / run:7.4f} x the run; {theirs / ours:5.0f} x faster); "
              f"the same robustness: {same}")


def closed_loop_case(name, variant, T):
    """One scene's closed loop against a bare step, where its step goes, pushed
    and noisy, each controller along its own motion, and the thesis's law in
    Python."""
    s = scenario.load(name, variant)
    scene = physics.Scene(s)
    loop, tr = closed_loop(s, scene, T)
    bare = bare_step(scene, len(tr.t) - 1)
    kind = f"{name}/{s.variant}"
    print(f"  {kind:26s} bare {bare * 1e6:7.2f} us, closed loop {loop * 1e6:7.2f} us "
          f"({len(tr.t) - 1} steps): {loop / bare:5.2f} x")
    where_it_goes(s, scene, tr, loop, bare)
    # the same with a push on a link at a point and white noise on what the controller reads
    site = scene.sites[s.robot.point_names.index(s.controlled_point)]        # the end effector's body
    body = scene.model.body(int(scene.model.site_bodyid[site])).name
    dist = [{"on": "push", "shape": "impulse", "body": body, "force": [2.0, 0, 0], "start": 0.5, "duration": 0.1,
             "point": [0.1, 0, 0]}, {"on": "observation", "shape": "white_noise", "amplitude": 1e-4}]
    sd = scenario.from_dict(scenario.read_dict(name, variant) | {"disturbance": dist}, scenario.origin(name))
    loop_d, tr_d = closed_loop(sd, physics.Scene(sd), T)
    print(f"  {'':26s} with a push and white noise {loop_d * 1e6:7.2f} us ({len(tr_d.t) - 1} steps): "
          f"{loop_d / bare:5.2f} x, {loop_d / loop:5.2f} x the undisturbed loop")
    # every controller against a bare step along its own motion (targets: apf <= the thesis's
    # ratio, cbf-qp <= 5 x)
    print(f"  {'':26s} against a bare step along each controller's own motion:")
    compiled = None                       # the compiled thesis's law's loop along its own motion
    for other in ("lbcs", "apf", "cbf-qp"):
        so = scenario.from_dict(scenario.read_dict(name, variant) | {"controller": {"kind": other}},
                                scenario.origin(name))
        sc = physics.Scene(so)
        loop_o, tr_o = closed_loop(so, sc, T)
        if len(tr_o.t) < 100:
            print(f"  {'':28s}{other:7s} ends after {len(tr_o.t) - 1} steps: "
                  f"{(tr_o.diverged or tr_o.left_domain or {}).get('reason')}")
            continue
        bare_o = bare_along(sc, tr_o)
        compiled = loop_o if other == "lbcs" else compiled
        print(f"  {'':28s}{other:7s} bare {bare_o * 1e6:7.2f} us, closed loop {loop_o * 1e6:7.2f} us "
              f"({len(tr_o.t) - 1} steps): {loop_o / bare_o:5.2f} x")
    # the thesis's law as a user's class: what the protocol's Python path costs beside the compiled one
    sp = scenario.from_dict(scenario.read_dict(name, variant) | {"controller": {"kind": f"{__file__}:InPython"}},
                            scenario.origin(name))
    scp = physics.Scene(sp)
    loop_p, tr_p = closed_loop(sp, scp, T)
    # the law's own time: its u at the states of its run, called as the loop calls it
    states = list(zip(tr_p.t, tr_p.q, tr_p.v))
    law = best_of(lambda: [sp.controller.u(t, q, v) for t, q, v in states])[0] / len(states)
    print(f"  {'':26s} the thesis's law (K = |v|^2/2) in Python, lyapmj.Controller: {loop_p * 1e6:7.2f} us "
          f"({len(tr_p.t) - 1} steps): {loop_p / bare_along(scp, tr_p):5.2f} x a bare step along its motion")
    if compiled is not None:
        print(f"  {'':26s}   the law's own u {law * 1e6:5.2f} us: {loop_p / (compiled + law):5.2f} x the compiled "
              f"law's loop plus it (target <= 2 x)")


def controller_cost():
    print("\nthe controller u (target: <= 3 us for one state; a batch is the one-state kernel in a compiled loop):")
    rng = np.random.default_rng(0)
    for name in scenario.builtin_names():
        for variant in scenario.variant_names(name):
            s = scenario.load(name, variant)
            c = s.controller
            n = 20000
            t1, _ = best_of(lambda: [c.u_one(s.q0, s.v0) for _ in range(n)])
            B = 1024
            q = s.q0 + 1e-3 * rng.standard_normal((B, len(s.q0)))
            v = s.v0 + 1e-3 * rng.standard_normal((B, len(s.v0)))
            tb, _ = best_of(lambda: [c.evaluate(q, v) for _ in range(20)])
            print(f"  {name + '/' + variant:32s} {len(s.potential.names):3d} margins: one state "
                  f"{t1 / n * 1e6:6.2f} us, batch of {B} {tb / 20 / B * 1e6:6.3f} us/state")


def reference_cost():
    print("\nthe kinematic reference against the naive baseline (plain numpy P of Table 3.2, central "
          "differences, LSODA):")
    s = scenario.load("arm-moving-obstacle")
    T, rtol, atol = 20.0, kinematic.RTOL, kinematic.ATOL
    kinematic.integrate(s.controller, s.q0, s.v0, 0.01)
    t_ref, ref = best_of(lambda: kinematic.integrate(s.controller, s.q0, s.v0, T))
    y0 = np.concatenate([s.q0, s.v0])
    t_naive, nv = best_of(lambda: naive_reference(y0, T, rtol, atol), repeat=1)
    gap = np.max(np.abs(nv.y[:, -1] - np.concatenate([ref.q[-1], ref.v[-1]])))
    print(f"  arm-moving-obstacle, {T:g} units, rtol {rtol:g}, atol {atol:g}: reference {t_ref:.3f} s "
          f"({ref.integrator['steps']} steps, {ref.integrator['rhs_evaluations']} evaluations), naive {t_naive:.2f} s "
          f"({nv.nfev} evaluations): {t_naive / t_ref:6.1f} x (target >= 50); final states differ by {gap:.1e}")


def sweeps_cost():
    jobs = os.cpu_count() or 1
    for batch in (False, True):                                                  # compile in this process
        sweep_rate("arm-wall", None, "gains.alpha.theta1_dot=60:120", 8, 0.1, 1, batch)
    # the machine's speed drifts by tens of per cent within a minute: the
    # sweep and the open loop are measured in turns, three times, and each
    # turn's ratio is given with their median
    axis = "gains.alpha.theta1_dot=60:120"
    turns = []
    for _ in range(3):
        rate, steps = sweep_rate("arm-wall", None, axis, 2048, 2.0, jobs)
        _, open_steps = batch_open_loop("arm-wall", 2048, 2.0, jobs)
        turns.append((rate, steps, open_steps))
    rate, steps, open_steps = sorted(turns, key=lambda r: r[1] / r[2])[1]
    _, b_steps = sweep_rate("arm-wall", None, axis, 2048, 2.0, jobs, batch=True)
    _, b_open = batch_open_loop("arm-wall", 2048, 2.0, jobs)
    print(f"\na physics sweep of 2048 arm-wall runs over 2 units (alpha_1 from 60 to 120), {jobs} processes, "
          f"against open-loop mujoco.batch.Batch of the same model and state on {jobs} threads, three turns: "
          + ", ".join(f"{s_ / 1e6:.3f} against {o / 1e6:.3f} M steps/s ({s_ / o:.0%})" for _, s_, o in turns))
    print(f"  median: {rate:.1f} runs/s, {steps / 1e6:.3f} M steps/s, {steps / open_steps:.0%} of open loop "
          f"(target >= 50 %)")
    print(f"  the same sweep with each chunk's runs stepped together in mujoco.batch.Batch (--batch): "
          f"{b_steps / 1e6:.3f} M steps/s against {b_open / 1e6:.3f}: {b_steps / b_open:.0%} of open loop")
    print("physics sweeps, one process (64 runs over 2 units): runs and steps per second per core")
    for name, variant, axis in (("arm-wall", None, "gains.alpha.theta1_dot=60:120"),
                                ("dual-arm-bar", "cooperative", "gains.alpha.arm1_theta1_dot=80:120"),
                                ("diffdrive-1", "thesis", "gains.alpha.theta1_dot=30:60"),
                                ("carlike-1", "wheeled", "gains.alpha.theta1_dot=50:100")):
        r, st = sweep_rate(name, variant, axis, 64, 2.0, 1)
        print(f"  {name + '/' + (variant or 'thesis'):26s} {r:7.1f} runs/s, {st / 1e3:7.1f} k steps/s")


def figures_cost():
    """Every built-in case's figures, in turns: lyapmj's (one draw, the canvas
    cut to its ink) and the same figures by ``savefig(bbox_inches="tight")``
    written here; CPU time of this process, the best of three turns."""
    from lyapmj.output import figures
    from lyapmj.studies import experiment
    runs = [(n, v) for n in scenario.builtin_names() for v in scenario.variant_names(n)]
    t0 = time.process_time()
    res = [experiment.run(n, duration=0.3, search=False, variant=v) for n, v in runs]
    t_runs = time.process_time() - t0
    own = figures._save

    def tight(fig, out, name, kinds=figures.PNG):
        out.mkdir(parents=True, exist_ok=True)
        paths = [out / f"{name}.{k}" for k in kinds]
        for p in paths:
            fig.savefig(p, dpi=figures.DPI, bbox_inches="tight", pad_inches=figures.PAD)
        figures.plt.close(fig)
        return paths
    best = {"lyapmj": np.inf, "savefig": np.inf}
    with tempfile.TemporaryDirectory() as tmp:
        figures.write_all(res[0], Path(tmp) / "warm")
        for turn in range(3):
            for label, save in (("lyapmj", own), ("savefig", tight)):
                figures._save = save
                try:
                    t0 = time.process_time()
                    n = sum(len(figures.write_all(r, Path(tmp) / label / str(i))) for i, r in enumerate(res))
                    best[label] = min(best[label], time.process_time() - t0)
                finally:
                    figures._save = own
    print(f"\nthe figures of every built-in's run ({len(res)} runs of 0.3 units, {n} figures), CPU s, best of 3: "
          f"lyapmj {best['lyapmj']:.1f} s ({best['lyapmj'] / n * 1e3:.0f} ms a figure), savefig with a tight box "
          f"{best['savefig']:.1f} s: {best['lyapmj'] / best['savefig']:.2f} x; the runs themselves {t_runs:.1f} s")


def main():
    print(f"mujoco {mujoco.__version__}, numpy {np.__version__}")
    if "--drives" in sys.argv:
        drives()
        return
    if "--loop-parts" in sys.argv:
        loop_parts()
        return
    if "--claims" in sys.argv:
        claims_cost()
        return
    if "--figures" in sys.argv:
        figures_cost()
        return
    print("\nclosed-loop physics against a bare mj_step of the same model, per step (target <= 1.5 x):")
    for name, variant, T in (("arm-wall", None, 4.0), ("arm-rectangle", "whole-body", 4.0),
                             ("arm-moving-obstacle", "whole-body", 4.0), ("dual-arm-bar", "whole-body", 2.0),
                             ("diffdrive-1", None, 4.0), ("carlike-1", "wheeled", 4.0)):
        closed_loop_case(name, variant, T)

    drives()
    if "--closed-loop" in sys.argv or "--drives" in sys.argv:
        return
    controller_cost()
    reference_cost()
    t_phys, t_vid, info = render_cost()
    print(f"\nvideo of arm-wall ({info['frames']} frames, {info['width']}x{info['height']}, {info['fps']} fps, "
          f"{info['backend']}): {t_vid:.2f} s against its physics run {t_phys:.2f} s = {t_vid / t_phys:.2f} x")
    sweeps_cost()
    figures_cost()
    if "--validate" in sys.argv:
        first, second = validate_times()
        print(f"\nlyapmj validate: {first:.1f} s with an empty compilation cache, {second:.1f} s with it "
              f"(target <= 30 s)")


if __name__ == "__main__":
    main()
