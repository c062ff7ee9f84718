"""Speed of lyapmj, measured as ratios in one run (not a test).

    python benchmarks/bench.py

1. bare ``mj_step`` of the arm model, per step;
2. closed-loop physics (controller + step), per step, and its ratio to 1;
3. the controller alone for a batch of B states, per state;
4. the kinematic reference against a naive baseline (scipy LSODA with a
   central finite-difference gradient of P) at the same tolerance.
"""

from __future__ import annotations

import time

import mujoco
import numpy as np
from scipy.integrate import solve_ivp

from lyapmj import kinematic, physics, scenario


def best_of(fn, repeat=3):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def bare_step(scene, n=20000):
    m = scene.model
    d = scene.data_at(scene.scenario.q0, scene.scenario.v0)
    t, _ = best_of(lambda: [mujoco.mj_step(m, d) for _ in range(n)])
    return t / n


def closed_loop(s, scene, T):
    t, tr = best_of(lambda: physics.simulate(s, T, scene))
    return t / (len(tr.t) - 1), tr


def batched_closed_loop(s, scene, N, nstep=500):
    """N copies of the closed loop stepped together: one batched controller call
    and one multi-threaded ``mujoco.rollout`` step per time step. What the batch
    axis buys; not the judged single runs."""
    from mujoco import rollout
    m = scene.model
    # the batched loop reads v straight from qvel: an arm, whose v are its joint rates
    assert scene.measured.all() and np.all(scene.scale == 1), "the batched benchmark drives an arm"
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    d0 = scene.data_at(s.q0, s.v0)
    st = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d0, st, spec)
    rng = np.random.default_rng(0)
    S = np.tile(st, (N, 1))
    S[:, 1 + scene.qadr] += 1e-3 * rng.standard_normal((N, len(scene.qadr)))  # distinct states
    qcol, vcol = 1 + scene.qadr, 1 + m.nq + scene.vadr                    # [time, qpos, qvel, act]
    U = np.zeros((N, 1, m.nu))
    datas = [mujoco.MjData(m) for _ in range(2)]
    with rollout.Rollout(nthread=2) as ro:
        t0 = time.perf_counter()
        for _ in range(nstep):
            U[:, 0, scene.act_meas] = s.controller.u(S[:, qcol], S[:, vcol])
            S = ro.rollout(m, datas, S, U, nstep=1)[0][:, 0]
        return (time.perf_counter() - t0) / (nstep * N)


def naive_reference(s, T, rtol, atol):
    """LSODA on dq/dt = v, dv/dt = -alpha v - grad P, grad P by central differences."""
    pot, alpha, nq = s.potential, s.controller.alpha, len(s.q0)
    h = 1e-7

    def P(q):
        return pot.evaluate(q[None])[0][0]

    def f(t, y):
        q, v = y[:nq], y[nq:]
        g = np.empty(nq)
        for i in range(nq):
            e = np.zeros(nq)
            e[i] = h
            g[i] = (P(q + e) - P(q - e)) / (2 * h)
        return np.concatenate([v, -alpha * v - g])      # A = I and quadratic K on these arms

    return solve_ivp(f, (0, T), np.concatenate([s.q0, s.v0]), method="LSODA", rtol=rtol, atol=atol)


def lsoda_analytic(s, T, rtol, atol):
    """The same LSODA with the analytic right-hand side: separates what the
    analytic gradient buys from what the integrator buys."""
    nq, c = len(s.q0), s.controller

    def f(t, y):
        return np.concatenate([y[nq:], c.u(y[None, :nq], y[None, nq:])[0]])

    return solve_ivp(f, (0, T), np.concatenate([s.q0, s.v0]), method="LSODA", rtol=rtol, atol=atol)


def render_cost(name="arm-wall"):
    """A default video (640x480, 15 fps, the run's time scale) against the
    physics run it shows."""
    import tempfile
    from pathlib import Path

    from lyapmj import experiment, render
    s = scenario.load(name)
    scene = physics.Scene(s)
    t_phys, ph = best_of(lambda: physics.simulate(s, s.duration, scene), repeat=1)
    res = experiment.Result(s, {"physics": ph, "kinematic": kinematic.integrate(s.controller, s.q0, s.v0,
                                                                               s.duration)}, {})
    with tempfile.TemporaryDirectory() as tmp:
        t_vid, info = best_of(lambda: render.video(res, Path(tmp) / "v.mp4"), repeat=1)
    return t_phys, t_vid, info


def main():
    print(f"mujoco {mujoco.__version__}, numpy {np.__version__}")
    s = scenario.load("arm-wall")                  # the arm model; runs ~5 units in physics
    scene = physics.Scene(s)
    bare = bare_step(scene)
    loop, tr = closed_loop(s, scene, 4.0)
    print(f"bare mj_step (arm, {mujoco.mjtIntegrator(scene.model.opt.integrator).name}): {bare * 1e6:8.2f} us/step")
    print(f"closed loop (controller + step):            {loop * 1e6:8.2f} us/step over {len(tr.t) - 1} steps")
    print(f"ratio closed loop / bare mj_step:           {loop / bare:8.1f} x   (target <= 3)")

    for N in (64, 256, 1024):
        per = batched_closed_loop(s, scene, N)
        print(f"closed loop, {N:5d} states stepped together:  {per * 1e6:8.2f} us per state-step "
              f"= {per / bare:5.2f} x bare mj_step")

    c = scenario.load("arm-rectangle").controller
    rng = np.random.default_rng(0)
    for B in (1, 64, 1024):
        q = np.array([np.pi / 3, -2 * np.pi / 3, 2 * np.pi / 3]) + 0.05 * rng.standard_normal((B, 3))
        v = 0.01 * rng.standard_normal((B, 3))
        n = max(1, 2000 // B)
        t, _ = best_of(lambda: [c.evaluate(q, v) for _ in range(n)])
        print(f"controller, batch of {B:5d} states:           {t / n / B * 1e6:8.2f} us/state")

    # whole-body avoidance: the cost of margins on every link, same run, same machine
    for name, base in (("arm-rectangle", "thesis"), ("dual-arm-bar", "cooperative")):
        cs = {v: scenario.load(name, v) for v in (base, "whole-body")}
        for B in (1, 1024):
            per = {}
            for v, sv in cs.items():
                q, v0 = np.tile(sv.q0, (B, 1)), np.tile(sv.v0, (B, 1))
                n = max(1, 2000 // B)
                t, _ = best_of(lambda: [sv.controller.evaluate(q, v0) for _ in range(n)])
                per[v] = t / n / B
            print(f"controller, {name} whole-body ({len(cs['whole-body'].potential.names)} margins) against "
                  f"{base} ({len(cs[base].potential.names)}), batch {B:4d}: {per['whole-body'] * 1e6:7.2f} against "
                  f"{per[base] * 1e6:7.2f} us/state = {per['whole-body'] / per[base]:4.2f} x")
    cs = {v: scenario.load("dual-arm-bar", v) for v in ("cooperative", "whole-body")}
    loops = {v: closed_loop(sv, physics.Scene(sv), 2.0)[0] for v, sv in cs.items()}
    print(f"closed loop, dual-arm-bar whole-body against cooperative: {loops['whole-body'] * 1e6:7.1f} against "
          f"{loops['cooperative'] * 1e6:7.1f} us/step = {loops['whole-body'] / loops['cooperative']:4.2f} x")

    t_phys, t_vid, info = render_cost()
    print(f"video of arm-wall ({info['frames']} frames, {info['width']}x{info['height']}, {info['fps']} fps, "
          f"{info['backend']}): {t_vid:.2f} s against its physics run {t_phys:.2f} s = "
          f"{t_vid / t_phys:.2f} x   (target <= 2)")

    print()
    rtol, atol = kinematic.RTOL, kinematic.ATOL
    for name, T in (("arm-rectangle", 20.0), ("arm-moving-obstacle", 20.0), ("arm-wall", 20.0)):
        s = scenario.load(name)
        t_ref, ref = best_of(lambda: kinematic.integrate(s.controller, s.q0, s.v0, T), repeat=1)
        end = ref.t[-1]
        if name == "arm-wall":
            print(f"{name}: the naive baseline needs a quadratic K; V1 of section 2.6.1 is not one -- skipped")
            print(f"  reference {t_ref:.2f} s for {end:.4g} units, {ref.extra['steps']} steps")
            continue
        t_naive, nv = best_of(lambda: naive_reference(s, end, rtol, atol), repeat=1)
        gap = np.max(np.abs(nv.y[:, -1] - np.concatenate([ref.q[-1], ref.v[-1]])))
        note = f" (reference stopped: {ref.left_domain['term']} at t = {end:.4g})" if ref.left_domain else ""
        print(f"{name}, {end:.4g} units{note}, rtol {rtol:g}:")
        print(f"  reference {t_ref:7.2f} s ({ref.extra['steps']} steps), naive LSODA + FD grad P "
              f"{t_naive:7.2f} s ({nv.nfev} RHS evaluations, {nv.nfev * 2 * len(s.q0)} P evaluations)")
        print(f"  speed-up {t_naive / t_ref:6.2f} x   (target >= 50); final states differ by {gap:.2e}")
        if gap > 1e-3:
            print("  (the baseline is not valid here: its finite-difference step is larger than the margin "
                  "it differentiates, so its gradient straddles the barrier)")
        t_la, la = best_of(lambda: lsoda_analytic(s, end, rtol, atol), repeat=1)
        print(f"  LSODA with the analytic gradient (not domain-aware): {t_la:7.2f} s "
              f"({la.nfev} RHS evaluations): {t_naive / t_la:5.2f} x the naive baseline")
        print(f"  cost per RHS evaluation: reference {t_ref / (6 * max(ref.extra['steps'] + ref.extra['rejected'], 1)) * 1e6:6.1f} us, "
              f"naive {t_naive / nv.nfev * 1e6:6.1f} us")


if __name__ == "__main__":
    main()
