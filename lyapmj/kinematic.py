"""The kinematic reference: dq/dt = A(q) v, dv/dt = u(q, v), integrated the
way the thesis checked its controllers, but never outside D(V).

The method is the embedded Dormand-Prince 5(4) pair with step-size control
(the method of scipy's RK45), written out here because scipy's solvers accept
a step before anyone can look at it. (A stiff Rosenbrock-W method, ROS34PW2,
was tried: at the reference tolerance the runs are accuracy-limited, not
stiffness-limited, and it took 1.5 to 3 times as many steps.)

A step is accepted only if

* its error estimate is within tolerance,
* every stage and the end point lie in D(V) (every W_i > 0) with finite u, and
* no margin loses more than ``MARGIN_DROP`` of its value in one step, so a
  step cannot jump across a thin barrier between two positive samples.

When no step of at least ``h_min`` can be accepted, the run ends with a
verdict naming the term (or the non-finite value), the time and the reason.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .trajectory import Trajectory

MARGIN_DROP = 0.9     # a step may consume at most 90 % of any margin W_i
RTOL, ATOL = 1e-8, 1e-10
# The built-in scenarios take at most ~24 000 accepted steps; a file whose
# gains make the reference 10 times stiffer than that ends in a verdict.
MAX_STEPS = 200_000
# A margin this small relative to its start means the step size collapsed
# against that barrier, not somewhere in the open domain.
BARRIER_NEAR = 1e-3


class _Eval(NamedTuple):
    """f at a batch of states, and what the record and the domain check need."""
    dy: np.ndarray          # (B, n) = (A(q) v, u)
    u: np.ndarray           # (B, nv)
    V: np.ndarray           # (B,)
    W: np.ndarray           # (B, m)
    in_domain: np.ndarray   # (B,) every W_i > 0
    finite: np.ndarray      # (B,)

    def why_not(self, row=0):
        """None if row is usable, else ("domain", term index) or ("nonfinite", None)."""
        if not self.in_domain[row]:
            return ("domain", int(np.argmin(self.W[row])))
        if not self.finite[row]:
            return ("nonfinite", None)
        return None


class _Rhs:
    """f(y) = (A(q) v, u(q, v)) for a batch of states."""

    def __init__(self, controller, nq):
        self.c, self.nq = controller, nq

    def __call__(self, Y):
        Y = np.atleast_2d(Y)
        q, v = Y[:, :self.nq], Y[:, self.nq:]
        ev = self.c.evaluate(q, v)
        dy = np.empty_like(Y)
        dy[:, :self.nq] = np.matmul(ev["A"], v[:, :, None])[:, :, 0]
        dy[:, self.nq:] = ev["u"]
        W = ev["W"]
        in_domain = W.min(axis=1) > 0 if W.shape[1] else np.ones(len(Y), bool)
        finite = np.isfinite(dy.sum(axis=1) + ev["V"])     # a NaN or inf anywhere shows in the sum
        return _Eval(dy, ev["u"], ev["V"], W, in_domain, finite)


# ---------------------------------------------------------------- DOPRI5 ----
# Dormand-Prince 5(4) tableau (Hairer, Norsett, Wanner I, Table 5.2).
_DP_A = [np.array(row) for row in (
    [],
    [1 / 5],
    [3 / 40, 9 / 40],
    [44 / 45, -56 / 15, 32 / 9],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656],
    [35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84],
)]
_DP_B = np.array([35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0])
_DP_E = _DP_B - np.array([5179 / 57600, 0, 7571 / 16695, 393 / 640, -92097 / 339200, 187 / 2100, 1 / 40])


def _dopri_step(f, y, h, f0, err_norm):
    """One attempt. Returns (why_rejected or None, y_new, f(y_new), err)."""
    K = np.empty((7, len(y)))
    K[0] = f0.dy[0]
    for s in range(1, 7):
        ys = y + h * (_DP_A[s] @ K[:s])
        fs = f(ys)
        why = fs.why_not()
        if why:
            return why, None, None, np.inf
        K[s] = fs.dy[0]
    # FSAL: the 7th stage was evaluated at y_new.
    return None, ys, fs, err_norm(h * (_DP_E @ K), y, ys)


# ------------------------------------------------------------ the driver ----

def integrate(controller, q0, v0, duration, *, rtol=RTOL, atol=ATOL, h_max=0.01, h_min=1e-10,
              max_steps=MAX_STEPS):
    """Integrate from (q0, v0) for ``duration``; returns a Trajectory.

    ``h_max`` also bounds the spacing of the recorded samples. More than
    ``max_steps`` accepted steps end the run with a verdict (the system is too
    stiff for an explicit reference), not with hours of computing.
    """
    nq = len(q0)
    names = controller.potential.names
    f = _Rhs(controller, nq)
    y = np.concatenate([np.asarray(q0, float), np.asarray(v0, float)])

    def err_norm(e, y0, y1):
        return float(np.sqrt(np.mean((e / (atol + rtol * np.maximum(np.abs(y0), np.abs(y1)))) ** 2)))

    fy = f(y)
    t = 0.0
    rec = {"t": [t], "y": [y], "u": [fy.u[0]], "V": [fy.V[0]], "W": [fy.W[0]]}
    left = diverged = None
    why0 = fy.why_not()
    if why0:
        left, diverged = _verdict_initial(why0, names, fy.W[0])
    h = min(h_max, 1e-3)
    last_fail = None
    steps = rejected = 0
    while left is None and diverged is None and t < duration - 1e-12:
        if steps >= max_steps:
            diverged = {"time": float(t), "reason": f"the reference needed more than {max_steps} steps "
                                                    f"(step {h:.3g}): too stiff for an explicit integrator"}
            break
        h = min(h, duration - t)
        why, y_new, f_new, err = _dopri_step(f, y, h, fy, err_norm)
        if why is None and err <= 1.0:
            W_old, W_new = fy.W[0], f_new.W[0]
            if W_old.size and not np.all(W_new > (1.0 - MARGIN_DROP) * W_old):
                why = ("drop", int(np.argmin(W_new / W_old)))
        if why is None and err <= 1.0:
            t += h
            y, fy = y_new, f_new
            steps += 1
            rec["t"].append(t)
            rec["y"].append(y)
            rec["u"].append(fy.u[0])
            rec["V"].append(fy.V[0])
            rec["W"].append(fy.W[0])
            factor = 5.0 if err == 0 else min(5.0, max(0.2, 0.9 * err ** -0.2))
            h = min(h_max, h * factor)
            last_fail = None
            continue
        rejected += 1
        if why is not None:
            last_fail = why
            h *= 0.25
        else:
            h *= max(0.2, 0.9 * err ** -0.2)
        if h < h_min:
            left, diverged = _verdict_fail(last_fail, names, t, fy.W[0], rec["W"][0])
    y_rec = np.array(rec["y"])
    return Trajectory(
        engine="kinematic", t=np.array(rec["t"]), q=y_rec[:, :nq], v=y_rec[:, nq:],
        u=np.array(rec["u"]), V=np.array(rec["V"]),
        W=np.array(rec["W"]).reshape(len(rec["t"]), len(names)),
        left_domain=left, diverged=diverged,
        extra={"method": "Dormand-Prince 5(4), domain-aware", "rtol": rtol, "atol": atol,
               "steps": steps, "rejected": rejected})


def _verdict_initial(why, names, W):
    kind, i = why
    if kind == "domain":
        return ({"term": names[i], "time": 0.0,
                 "reason": f"initial state outside D(V): {names[i]} = {W[i]:.6g} <= 0"}, None)
    return None, {"time": 0.0, "reason": "non-finite V or u at the initial state"}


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
