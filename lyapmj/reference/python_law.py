"""The kinematic reference of a law in Python: a user's lyapmj.Controller
without a compiled form. The flow is the compiled reference's,

    dq/dt = A(q) v,   dv/dt = u(t, q, v),

integrated by scipy's Radau IIA 5 (implicit, stiff-safe: the compiled
reference's own fallback method), step by step, so that the run ends where
the least margin W_i reaches 0 or where the law gives no usable u. Its second opinion is scipy's
LSODA on the same right-hand side. Disturbances of the observation and the
action are applied as in the compiled reference, piecewise constant over
physics's steps: each span of constant disturbances is integrated on its own.
"""

from __future__ import annotations

import warnings

import numpy as np

from lyapmj.scenarios.controller import guarded_u
from lyapmj.scenarios.trajectory import Trajectory


class _Stop(Exception):
    """The law gave no usable u: the run ends here with ``why``."""

    def __init__(self, t, why):
        super().__init__(why)
        self.t, self.why = t, why


class _Budget(_Stop):
    """More evaluations than the reference's budget."""


class _Flow:
    """The right-hand side of one law, its evaluations counted; ``_Stop``
    where the law gives no usable u."""

    def __init__(self, controller, nq, budget):
        self.c, self.nq, self.nv = controller, nq, len(controller.alpha)
        self.budget, self.count = budget, 0
        self.shift, self.push = np.zeros(nq + self.nv), np.zeros(self.nv)
        self.traceback = None            # the last traceback of a law that raised

    def u(self, t, z):
        seen = z + self.shift
        u, why, self.traceback = guarded_u(self.c, t, seen[:self.nq], seen[self.nq:])
        if why:
            raise _Stop(t, why)
        return u + self.push

    def __call__(self, t, z):
        self.count += 1
        if self.count > self.budget:
            raise _Budget(t, f"the reference needed more than {self.budget} right-hand side evaluations: "
                             "too stiff to integrate")
        q, v = z[:self.nq], z[self.nq:]
        return np.concatenate([self.c.robot.A(q[None])[0] @ v, self.u(t, z)])

    def least_margin(self, z):
        W = self.c.potential.values(z[None, :self.nq])[0]
        return float(W.min()) if W.size else 1.0


def _spans(duration, signals):
    """(t0, t1, row) of each span of constant disturbances (row None: none)."""
    if signals is None or not (len(signals.obs) or len(signals.act)):
        return [(0.0, float(duration), None)]
    rows = [r for r in (signals.obs, signals.act) if len(r)]
    n = max(len(r) for r in rows)
    changed = np.zeros(n, bool)
    for r in rows:
        changed[1:] |= np.any(r[1:] != r[:-1], axis=1)
    starts = [0] + [int(i) for i in np.flatnonzero(changed) if i * signals.dt < duration]
    ends = [i * signals.dt for i in starts[1:]] + [float(duration)]
    return [(i * signals.dt, e, i) for i, e in zip(starts, ends)]


def _disturb(flow, signals, row):
    if row is None:
        return
    if len(signals.obs):
        flow.shift[:] = signals.obs[min(row, len(signals.obs) - 1)]
    if len(signals.act):
        flow.push[:] = signals.act[min(row, len(signals.act) - 1)]


# a step this much smaller than t, and the law still gives no usable u: it fails at t
H_FLOOR = 1e-12


def _crossing(flow, dense, t0, t1):
    """Where the least margin reaches 0 on a step (bisection on the step's interpolant)."""
    for _ in range(60):
        tm = 0.5 * (t0 + t1)
        if flow.least_margin(dense(tm)) > 0:
            t0 = tm
        else:
            t1 = tm
    return t1


def _span(flow, span, z, tol, out):
    """One span (t0, t1) of constant disturbances by Radau IIA 5, its accepted
    steps appended to ``out``; (the end, z) with the end None where it
    reached t1, else ("left", t), ("unusable", t, why) or ("failed", t, why).
    Where the law gives no usable u inside a step, the step is tried again
    from the last accepted state, ten times shorter, until it is H_FLOOR of t:
    a stage may ask beyond where the run goes."""
    from scipy.integrate import Radau
    t, t1 = span
    rtol, atol, h_max = tol
    h = min(h_max, 1e-3, t1 - t)
    while True:
        solver = None
        try:
            solver = Radau(flow, t, z, t1, rtol=rtol, atol=atol, max_step=h_max, first_step=h, jac=_jac(flow))
            while solver.status == "running":
                why = solver.step()
                if solver.status == "failed":
                    return ("failed", t, why), z
                if flow.least_margin(solver.y) <= 0:
                    tc = _crossing(flow, solver.dense_output(), t, solver.t)
                    z = solver.dense_output()(tc)
                    out.append((tc, z))
                    return ("left", tc), z
                t, z = solver.t, solver.y.copy()
                out.append((t, z))
                h = solver.step_size or h
            return None, z
        except _Budget:
            raise
        except _Stop as e:
            h = (solver.step_size if solver is not None and solver.step_size else h) / 10
            if h < H_FLOOR * max(1.0, abs(t)):
                return ("unusable", t, e.why), z


def _jac(flow):
    def jac(t, z):
        """Forward differences, as Radau's own estimate."""
        f0, n = flow(t, z), len(z)
        J = np.empty((n, n))
        for i in range(n):
            hi = 1.5e-8 * max(1.0, abs(z[i]))
            zi = z.copy()
            zi[i] += hi
            J[:, i] = (flow(t, zi) - f0) / hi
        return J
    return jac


def integrate(controller, q0, v0, duration, *, rtol, atol, h_max, max_steps, signals=None) -> Trajectory:
    """The reference of a law in Python from (q0, v0) for ``duration``:
    samples at Radau's accepted steps (at most ``h_max`` apart). It ends with
    a verdict where a margin reaches 0, where u is not usable (the wrong
    shape, not finite) or past 10 ``max_steps`` evaluations of the law."""
    q0, v0 = np.asarray(q0, float), np.asarray(v0, float)
    nq = len(q0)
    flow = _Flow(controller, nq, 10 * max_steps)
    z = np.concatenate([q0, v0])
    samples, end = [(0.0, z)], None
    W0 = controller.potential.values(q0[None])[0]
    if W0.size and W0.min() <= 0:
        end = ("left", 0.0)
    try:
        for t0, t1, row in ([] if end else _spans(duration, signals)):
            _disturb(flow, signals, row)
            with np.errstate(all="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore")
                end, z = _span(flow, (t0, t1), z, (rtol, atol, h_max), samples)
            if end:
                break
    except _Budget as e:
        end = ("failed", e.t, e.why)
    t, Z = np.array([s[0] for s in samples]), np.array([s[1] for s in samples])
    return _trajectory(controller, flow, t, Z, _ends(controller, Z[-1, :nq], end, len(samples) == 1),
                       {"method": "Radau IIA 5 (scipy), the law in Python", "rtol": rtol, "atol": atol,
                        "steps": len(samples) - 1, "rhs_evaluations": flow.count, "coordinates": "v"}, signals)


def _ends(controller, q, end, at_start) -> tuple:
    """(left_domain, diverged) of how the reference ended."""
    if end is None:
        return None, None
    if end[0] == "left":
        W = controller.potential.values(q[None])[0]
        i, names = int(np.argmin(W)), controller.potential.names
        where = "initial state outside D(V)" if at_start and end[1] == 0.0 else "the reference left D(V)"
        return {"term": names[i], "time": float(end[1]), "reason": f"{where}: {names[i]} = {W[i]:.6g}"}, None
    if end[0] == "unusable":
        return None, {"time": float(end[1]), "reason": end[2], "undefined": True}
    return None, {"time": float(end[1]), "reason": f"Radau stopped: {end[2]}", "gave_up": True}


def _trajectory(controller, flow, t, Z, ends, account, signals) -> Trajectory:
    """The samples' u (the law's, at the state as seen), V (the controller's own) and W."""
    nq = flow.nq
    q, v = Z[:, :nq], Z[:, nq:]
    U = np.full((len(t), flow.nv), np.nan)
    tb = flow.traceback
    for k in range(len(t)):
        try:
            U[k] = flow.u(t[k], Z[k])
        except _Stop:
            break
    V = controller.V_along(q, v)
    W = controller.potential.values(q)
    disturbed = None if signals is None or not (len(signals.obs) or len(signals.act)) else \
        {"seeds": signals.seeds, "last_end": signals.last_end}
    undefined = ends[1] is not None and ends[1].get("undefined")
    return Trajectory(engine="kinematic", t=t, q=q, v=v, u=U, V=V, W=W, left_domain=ends[0], diverged=ends[1],
                      integrator=account, disturbed=disturbed, error=(flow.traceback or tb) if undefined else None)


def second_opinion(controller, q0, v0, duration, *, rtol, atol, times) -> tuple:
    """LSODA's solution of the same undisturbed flow at ``times``: (Z, info),
    as kinematic.second_opinion reads odeint's; a law that gives no usable u
    ends it there (info's ``undefined`` says where and why)."""
    from scipy.integrate import odeint
    q0, v0 = np.asarray(q0, float), np.asarray(v0, float)
    flow = _Flow(controller, len(q0), 10 ** 6)

    unusable = []

    def f(t, z):
        try:
            return flow(t, z)
        except _Stop as e:                   # odeint ends where the derivative is not a number
            unusable.append((float(e.t), e.why))
            return np.full(len(z), np.nan)

    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        Z, info = odeint(f, np.concatenate([q0, v0]), times, rtol=rtol, atol=atol, tfirst=True, full_output=True,
                         printmessg=False)
        if unusable and not np.all(np.isfinite(Z)):
            t, why = _onset(f, unusable, times, Z, duration, rtol, atol)
            _up_to(f, times, Z, t, ONSET * duration, rtol, atol)
            info["message"], info["undefined"] = why, {"time": t, "reason": why, "undefined": True}
    return Z, info


def _up_to(f, times, Z, t_end, h, rtol, atol):
    """Z's rows at the times between its last finite row and ``t_end``
    (where u stops being usable), integrated again in steps of at most h, so
    that the solution ends where the law does (rows it cannot reach stay
    as they were)."""
    from scipy.integrate import odeint
    times = np.asarray(times)
    good = np.flatnonzero(np.isfinite(Z).all(axis=1) & (times < t_end))
    if not len(good):
        return
    k = good[-1]
    later = np.flatnonzero((times > times[k]) & (times < t_end))
    if len(later):
        Zs = odeint(f, Z[k], np.r_[times[k], times[later]], rtol=rtol, atol=atol, tfirst=True, hmax=h,
                    printmessg=False)
        ok = np.isfinite(Zs[1:]).all(axis=1)
        Z[later[ok]] = Zs[1:][ok]


def _onset(f, unusable, times, Z, duration, rtol, atol) -> tuple:
    """Where u stops being usable on LSODA's solution: its step went past it
    (the first failing evaluation can lie a whole step beyond). Restarted
    from its last output before that, its steps at most a tenth of the gap,
    until the gap is ONSET of the duration: the onset's time and why, as
    Radau finds it by its shorter retries."""
    from scipy.integrate import odeint
    t_bad, why = min(unusable)
    good = np.flatnonzero(np.isfinite(Z).all(axis=1) & (np.asarray(times) < t_bad))
    if not len(good):                         # unusable at the start
        return t_bad, why
    t0, z0 = float(times[good[-1]]), Z[good[-1]]
    while t_bad - t0 > ONSET * duration:
        unusable.clear()
        grid = np.linspace(t0, t_bad, 11)
        Zs = odeint(f, z0, grid, rtol=rtol, atol=atol, tfirst=True, hmax=(t_bad - t0) / 10, printmessg=False)
        if not unusable:                      # usable all the way: the failing evaluation was off the solution
            break
        t_bad, why = min(unusable)
        ok = np.flatnonzero(np.isfinite(Zs).all(axis=1) & (grid < t_bad))
        t0, z0 = float(grid[ok[-1]]), Zs[ok[-1]]
    return t_bad, why


ONSET = 1e-4          # the share of the duration within which the second opinion finds where u stops being usable
