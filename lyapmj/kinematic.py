"""The kinematic reference: dq/dt = A(q) v, dv/dt = u(q, v), integrated the
way the thesis checked its controllers, but never outside D(V).

The integrator is an embedded Dormand-Prince 5(4) pair with step-size control
(the method of scipy's RK45), written out here because scipy's solvers accept
a step before anyone can look at it. A step is accepted only if

* its error estimate is within tolerance,
* every stage and the end point lie in D(V) (every W_i > 0) with finite u, and
* no margin loses more than ``MARGIN_DROP`` of its value in one step, so a
  step cannot jump across a thin barrier between two positive samples.

When no step of at least ``h_min`` can be accepted, the run ends with a
verdict naming the term (or the non-finite value), the time and the reason.
"""

from __future__ import annotations

import numpy as np

from .trajectory import Trajectory

# Dormand-Prince 5(4) tableau (Hairer, Norsett, Wanner, Table 5.2).
_C = np.array([0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1, 1])
_A = [
    [],
    [1 / 5],
    [3 / 40, 9 / 40],
    [44 / 45, -56 / 15, 32 / 9],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656],
    [35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84],
]
_B = np.array([35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0])
_E = _B - np.array([5179 / 57600, 0, 7571 / 16695, 393 / 640, -92097 / 339200, 187 / 2100, 1 / 40])

MARGIN_DROP = 0.9     # a step may consume at most 90 % of any margin W_i
RTOL, ATOL = 1e-8, 1e-10


class _Eval:
    """One right-hand-side evaluation and what the record needs of it."""

    __slots__ = ("dy", "u", "V", "W", "ok", "why")

    def __init__(self, controller, y, nq):
        q, v = y[None, :nq], y[None, nq:]
        ev = controller.evaluate(q, v)
        self.W = ev["W"][0]
        self.u = ev["u"][0]
        self.V = float(ev["V"][0])
        dq = ev["A"][0] @ v[0]
        self.dy = np.concatenate([dq, self.u])
        self.ok, self.why = True, None
        if self.W.size and np.min(self.W) <= 0:
            self.ok, self.why = False, ("domain", int(np.argmin(self.W)))
        elif not (np.all(np.isfinite(self.dy)) and np.isfinite(self.V)):
            self.ok, self.why = False, ("nonfinite", None)


def integrate(controller, q0, v0, duration, *, rtol=RTOL, atol=ATOL, h_max=0.01, h_min=1e-10):
    """Integrate from (q0, v0) for ``duration``; returns a Trajectory.

    ``h_max`` also bounds the spacing of the recorded samples.
    """
    nq = len(q0)
    names = controller.potential.names
    y = np.concatenate([np.asarray(q0, float), np.asarray(v0, float)])
    t = 0.0
    k = _Eval(controller, y, nq)
    rec_t, rec_y, rec_u, rec_V, rec_W = [t], [y], [k.u], [k.V], [k.W]
    left, diverged = None, None
    if not k.ok:
        left, diverged = _verdict(k, names, t, initial=True)
    h = min(h_max, 1e-3)
    last_fail = None
    while left is None and diverged is None and t < duration - 1e-12:
        h = min(h, duration - t)
        K = [k.dy]
        stages_ok, fail = True, None
        for s in range(1, 7):
            ys = y + h * sum(a * K[j] for j, a in enumerate(_A[s]) if a)
            ks = _Eval(controller, ys, nq)
            if not ks.ok:
                stages_ok, fail = False, ks
                break
            K.append(ks.dy)
        if stages_ok:
            y_new = y + h * sum(b * K[j] for j, b in enumerate(_B) if b)
            # FSAL: the 7th stage was evaluated at y_new.
            k_new = ks
            err_vec = h * sum(e * K[j] for j, e in enumerate(_E) if e)
            scale = atol + rtol * np.maximum(np.abs(y), np.abs(y_new))
            err = float(np.sqrt(np.mean((err_vec / scale) ** 2)))
            drop_ok = (not k.W.size) or np.all(k_new.W > (1.0 - MARGIN_DROP) * k.W)
            if err <= 1.0 and drop_ok:
                t += h
                y, k = y_new, k_new
                rec_t.append(t)
                rec_y.append(y)
                rec_u.append(k.u)
                rec_V.append(k.V)
                rec_W.append(k.W)
                factor = 5.0 if err == 0 else min(5.0, max(0.2, 0.9 * err ** -0.2))
                h = min(h_max, h * factor)
                last_fail = None
                continue
            if not drop_ok:
                last_fail = ("drop", int(np.argmin(k_new.W / k.W)))
            factor = 0.25 if not drop_ok else max(0.2, 0.9 * err ** -0.2)
            h *= factor
        else:
            last_fail = fail.why
            h *= 0.25
        if h < h_min:
            left, diverged = _verdict_fail(last_fail, names, t, k.W, rec_W[0])
    y_rec = np.array(rec_y)
    return Trajectory(
        engine="kinematic", t=np.array(rec_t), q=y_rec[:, :nq], v=y_rec[:, nq:],
        u=np.array(rec_u), V=np.array(rec_V), W=np.array(rec_W).reshape(len(rec_t), len(names)),
        left_domain=left, diverged=diverged,
        extra={"rtol": rtol, "atol": atol, "steps": len(rec_t) - 1})


def _verdict(k, names, t, initial=False):
    kind, i = k.why
    if kind == "domain":
        return ({"term": names[i], "time": t,
                 "reason": f"initial state outside D(V): {names[i]} = {k.W[i]:.6g} <= 0"}, None)
    return None, {"time": t, "reason": "non-finite V or u at the initial state"}


# A margin this small relative to its start means the step size collapsed
# against that barrier, not somewhere in the open domain.
BARRIER_NEAR = 1e-3


def _verdict_fail(why, names, t, W, W0):
    kind, i = why if why else ("error", None)
    if kind == "domain":
        return ({"term": names[i], "time": t,
                 "reason": f"no step of the integrator stays inside D(V): {names[i]} would reach 0"}, None)
    if kind == "drop":
        return ({"term": names[i], "time": t,
                 "reason": f"{names[i]} collapses faster than any step can follow (barrier reached)"}, None)
    if W.size:
        rel = W / np.maximum(np.abs(W0), 1e-300)
        i = int(np.argmin(rel))
        if rel[i] < BARRIER_NEAR:
            return ({"term": names[i], "time": t,
                     "reason": f"the step size collapsed at the barrier {names[i]} = {W[i]:.3g}: "
                               "the integration cannot continue inside D(V)"}, None)
    return None, {"time": t, "reason": "step size underflow: the right-hand side is non-finite or too stiff"}
