"""The kinematic reference: dq/dt = A(q) v, dv/dt = u(q, v), integrated the
way the thesis checked its controllers, but never outside D(V), and keeping
what the exact flow keeps.

Two methods, both compiled with the right-hand side (lyapmj.core):

* the embedded Dormand-Prince 5(4) pair (the method of scipy's RK45), where
  the flow is not stiff;
* the 3-stage Radau IIA collocation method (order 5, L-stable, Hairer and
  Wanner II, IV.8) with simplified Newton iterations on the analytic
  Jacobian (the Hessian of P), where it is: close to a thin barrier
  (beta / W^2 of a small beta) the flow has a time scale far below the
  explicit method's stability limit.

The run starts explicit. When an explicit step would have to be shorter than
``SWITCH_H`` the run goes on implicitly, and tries the explicit method again
after ``SPELL`` implicit steps (as LSODA switches between Adams and BDF).

A step of either method is accepted only if

* its error estimate is within tolerance,
* every stage and the end point lie in D(V) (every W_i > 0) with finite u, and
* no margin loses more than ``MARGIN_DROP`` of its value in one step, so a
  step cannot jump across a thin barrier between two positive samples.

With K = sum ``|v_j|`` (section 2.6.1) every rate keeps its sign in the exact
flow (u_j vanishes with v_j); the reference integrates v_j = s_j exp(w_j)
there, so no step can change one (lyapmj.core.rhs). Over an interval where a
disturbance reads v_j wrong or adds to u_j, u_j no longer vanishes with v_j and
its sign may change: there v_j is integrated as itself, and back in the
sign-keeping coordinates once the disturbance leaves it alone.

When no step of at least ``h_min`` can be accepted by either method, the run
ends with a verdict naming the term (or the non-finite value), the time and
the reason.
"""

from __future__ import annotations

import math
import warnings
from collections import namedtuple

import numpy as np
from numba import njit

from lyapmj import core
from lyapmj.scenarios.trajectory import Trajectory

__all__ = ["METHODS", "Opinion", "integrate", "second_look", "second_opinion"]

MARGIN_DROP = 0.9     # a step may consume at most 90 % of any margin W_i
RTOL, ATOL = 1e-8, 1e-10
# The built-in scenarios take at most ~24 000 accepted steps; a file whose
# gains make the reference 10 times stiffer than that ends in a verdict.
MAX_STEPS = 200_000
# A margin this small relative to its start means the step size collapsed
# against that barrier, not somewhere in the open domain.
BARRIER_NEAR = 1e-3
# Steps far shorter than the scenarios' times: an impact on a barrier of beta ~ 1e-6
# lasts ~1e-8 (W bottoms out near F beta / K); t + h stays exact for t < 100.
H_MIN = 1e-13
SWITCH_H = 1e-6       # an explicit step this short: go on with the implicit method
SPELL = 50            # implicit steps before the explicit method is tried again
METHODS = ("Dormand-Prince 5(4)", "Radau IIA (order 5)")
CHUNK = 4096          # samples handed back per call of the compiled driver

# why a step was refused
OK, DOMAIN, NONFINITE, DROP, NEWTON = 0, 1, 2, 3, 4
# how the compiled driver stopped
RUNNING, DONE, FULL, FAILED, TOO_MANY = 0, 1, 2, 3, 4

# ---------------------------------------------------------------- DOPRI5 ----
# Dormand-Prince 5(4) tableau (Hairer, Norsett, Wanner I, Table 5.2).
_DP_A = np.array([
    [0, 0, 0, 0, 0, 0],
    [1 / 5, 0, 0, 0, 0, 0],
    [3 / 40, 9 / 40, 0, 0, 0, 0],
    [44 / 45, -56 / 15, 32 / 9, 0, 0, 0],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0, 0],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656, 0],
    [35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84],
])
_DP_B = np.array([35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0])
_DP_E = _DP_B - np.array([5179 / 57600, 0, 7571 / 16695, 393 / 640, -92097 / 339200, 187 / 2100, 1 / 40])

# ---------------------------------------------------------------- Radau5 ----
_S6 = 6 ** 0.5
_RA = np.array([
    [(88 - 7 * _S6) / 360, (296 - 169 * _S6) / 1800, (-2 + 3 * _S6) / 225],
    [(296 + 169 * _S6) / 1800, (88 + 7 * _S6) / 360, (-2 - 3 * _S6) / 225],
    [(16 - _S6) / 36, (16 + _S6) / 36, 1 / 9],
])
# the error estimate of RADAU5 (Hairer and Wanner II, IV.8, (8.19)-(8.20))
_R_GAMMA = 3 + 3 ** (2 / 3) - 3 ** (1 / 3)
_R_E = np.array([-13 - 7 * _S6, -13 + 7 * _S6, -1]) / 3
_NEWTON_MAXITER = 8
_BACKTRACK = 30       # halvings of a Newton update at most


@njit(cache=True, error_model="numpy")
def _lu(M):
    """LU factors of M with partial pivoting, in place; returns the pivots
    (or None-like -1 in piv[0] when singular)."""
    n = M.shape[0]
    piv = np.arange(n)
    for k in range(n):
        p = k
        best = abs(M[k, k])
        for i in range(k + 1, n):
            if abs(M[i, k]) > best:
                best, p = abs(M[i, k]), i
        if best == 0.0 or not math.isfinite(best):
            piv[0] = -1
            return piv
        if p != k:
            for j in range(n):
                M[k, j], M[p, j] = M[p, j], M[k, j]
            piv[k], piv[p] = piv[p], piv[k]
        for i in range(k + 1, n):
            M[i, k] /= M[k, k]
            f = M[i, k]
            if f != 0.0:
                for j in range(k + 1, n):
                    M[i, j] -= f * M[k, j]
    return piv


@njit(cache=True, error_model="numpy")
def _solve(LU, piv, b):
    n = LU.shape[0]
    x = np.empty(n)
    for i in range(n):
        x[i] = b[piv[i]]
    for i in range(n):
        for j in range(i):
            x[i] -= LU[i, j] * x[j]
    for i in range(n - 1, -1, -1):
        for j in range(i + 1, n):
            x[i] -= LU[i, j] * x[j]
        x[i] /= LU[i, i]
    return x


@njit(cache=True, error_model="numpy", inline="always")
def _norm(e, y0, y1, rtol, atol):
    s = 0.0
    for i in range(len(e)):
        sc = atol + rtol * max(abs(y0[i]), abs(y1[i]))
        s += (e[i] / sc) ** 2
    return math.sqrt(s / len(e))


# The driver's records. The right-hand side: the tables, their sizes and
# offsets, the scratch of ``core.rhs`` and how each velocity is integrated.
Rhs = namedtuple("Rhs", "F I t wk mode dist")
# the disturbances the reference applies (lyapmj.scenarios.disturbance.Signals' observation
# and action rows, piecewise constant over physics steps of dt): the steps
# where a row changes (``breaks``), the interval between breaks in force (``at``) and its rows
# (``shift`` on z, ``act`` on u), and scratch for u at the state as seen
Dist = namedtuple("Dist", "on dt obs act_rows breaks at shift act z2 dz2 u2 W2")
# the run's bounds: its end, the tolerances, the step's range, the most steps
Tol = namedtuple("Tol", "duration rtol atol h_max h_min max_steps")
# a step's end as an attempt left it: y, f(y), u and W there
Trial = namedtuple("Trial", "y f u W")
# the samples handed back: time, state, u, V, W
Out = namedtuple("Out", "t y u V W")
# what the driver carries from one call to the next, and its counts
CARRIED = np.dtype([
    ("time", np.float64), ("h", np.float64),            # where the run is, and its next step
    ("method", np.int64), ("spell", np.int64),          # 0 explicit, 1 implicit; implicit steps since the switch
    ("last_fail", np.int64), ("last_term", np.int64),   # why the last step was refused, and the margin it hit
    ("switches", np.int64),                             # changes of method
    ("accepted", np.int64, (2,)), ("rejected", np.int64, (2,)),    # steps per method
    ("evaluations", np.int64), ("jacobians", np.int64)])


@njit(cache=True, error_model="numpy", inline="always")
def _eval(rhs, z, dz, u, W):
    """f at z; returns (V, why) with why OK, DOMAIN or NONFINITE."""
    V, finite, inside = core.rhs(rhs.F, rhs.I, rhs.t, rhs.mode, z, dz, u, W, rhs.wk)
    if rhs.dist.on:
        finite = _disturbed(rhs, z, dz, u) and finite
    if not inside:
        return V, DOMAIN
    if not finite:
        return V, NONFINITE
    return V, OK


@njit(cache=True, error_model="numpy")
def _disturbed(rhs, z, dz, u):
    """The interval's disturbances over f at z (the margins and V stay the true
    state's): u computed at the state as seen (z + shift), then the action's
    row added, as the accelerations dz/dt of the plain velocities. A rate in
    sign-keeping coordinates is one the interval leaves alone (``_coordinates``):
    only q is seen wrong, so its dw/dt = u_j / v_j is the rate's at the state
    as seen. Returns whether u is finite."""
    d, nq = rhs.dist, rhs.t.nq
    if len(d.obs):
        for i in range(len(z)):
            d.z2[i] = z[i] + d.shift[i]
        core.rhs(rhs.F, rhs.I, rhs.t, rhs.mode, d.z2, d.dz2, d.u2, d.W2, rhs.wk)
        u[:] = d.u2
    ok = True
    for c in range(len(u)):
        if len(d.act_rows):
            u[c] += d.act[c]
        if rhs.mode[c] == 0:
            dz[nq + c] = u[c]
        elif len(d.obs):
            dz[nq + c] = d.dz2[nq + c]
        ok = ok and math.isfinite(u[c])
    return ok


@njit(cache=True, error_model="numpy")
def _coordinates(t, mode, y, d):
    """With K = sum ``|v_j|``, under the interval's rows: each rate they read
    wrong or push (u_j no longer vanishes with v_j) integrated as plain v, each
    they leave alone in the sign-keeping coordinates (exact there again); y
    converted where a rate changes coordinates."""
    if t.kinetic != 1:
        return
    nq = t.nq
    for c in range(t.nv):
        hit = (len(d.obs) > 0 and d.shift[nq + c] != 0.0) or (len(d.act_rows) > 0 and d.act[c] != 0.0)
        w = y[nq + c]
        if hit and mode[c] != 0:
            y[nq + c] = 0.0 if mode[c] == 2 else mode[c] * math.exp(w)
            mode[c] = 0
        elif not hit and mode[c] == 0:
            mode[c] = 1 if w > 0 else -1 if w < 0 else 2
            y[nq + c] = 0.0 if w == 0 else math.log(abs(w))


@njit(cache=True, error_model="numpy")
def _interval(rhs, c, y, fy):
    """Where the run enters another interval of constant disturbances (between
    two breaks): their rows set, and f(y) evaluated again under them (the last
    step's f was the last interval's). Returns the time the interval ends
    (inf: the rows do not change again), which no step crosses."""
    d = rhs.dist
    g = int(math.floor(c.time / d.dt + 1e-6))
    j = np.searchsorted(d.breaks, g, side="right")
    if j != d.at[0]:
        d.at[0] = j
        if len(d.obs):
            d.shift[:] = d.obs[min(g, len(d.obs) - 1)]
        if len(d.act_rows):
            d.act[:] = d.act_rows[min(g, len(d.act_rows) - 1)]
        _coordinates(rhs.t, rhs.mode, y, d)
        _eval(rhs, y, fy, d.u2, d.W2)           # (u and W there are not kept)
        c.evaluations += 1
    return d.breaks[j] * d.dt if j < len(d.breaks) else np.inf


@njit(cache=True, error_model="numpy")
def _dopri(rhs, y, h, f0, tol, trial, K, ys, e):
    """One explicit attempt; returns (why, err, V_new, evaluations). K (7, n),
    ys, e (n): scratch."""
    n = len(y)
    K[0] = f0
    V = 0.0
    for s in range(1, 7):
        for i in range(n):
            acc = 0.0
            for j in range(s):
                acc += _DP_A[s, j] * K[j, i]
            ys[i] = y[i] + h * acc
        V, why = _eval(rhs, ys, K[s], trial.u, trial.W)
        if why != OK:
            return why, np.inf, V, s
    trial.y[:] = ys                     # FSAL: the 7th stage is at the step's end
    trial.f[:] = K[6]
    e[:] = 0.0
    for j in range(7):
        for i in range(n):
            e[i] += h * _DP_E[j] * K[j, i]
    return OK, _norm(e, y, trial.y, tol.rtol, tol.atol), V, 6


@njit(cache=True, error_model="numpy")
def _collocation_matrix(h, J):
    """I - h (A x J) of the simplified Newton iteration, LU-factored: (M, pivots)."""
    n = J.shape[0]
    M = np.empty((3 * n, 3 * n))
    for a in range(3):
        for b in range(3):
            for i in range(n):
                for j in range(n):
                    M[a * n + i, b * n + j] = -h * _RA[a, b] * J[i, j]
            if a == b:
                for i in range(n):
                    M[a * n + i, a * n + i] += 1.0
    return M, _lu(M)


@njit(cache=True, error_model="numpy", inline="always")
def _residual(h, Fz, Z, r):
    """r = h (A x I) F(Z) - Z, the residual of the collocation equations."""
    n = Fz.shape[1]
    for a in range(3):
        for i in range(n):
            acc = 0.0
            for b in range(3):
                acc += _RA[a, b] * Fz[b, i]
            r[a * n + i] = h * acc - Z[a * n + i]


@njit(cache=True, error_model="numpy")
def _stages_inside(rhs, y, Z, dZ, Zt, Fz, trial):
    """Newton's update Z + lam dZ, halved until every stage lies in D(V) (its
    linearisation can overshoot into a barrier the solution stays clear of);
    the last stage is the step's end, its u and W left in ``trial``. Returns
    (why, lam, V, evaluations)."""
    n = len(y)
    lam, why, V, nev = 1.0, DOMAIN, 0.0, 0
    for _ in range(_BACKTRACK):
        for i in range(3 * n):
            Zt[i] = Z[i] + lam * dZ[i]
        for a in range(3):
            for i in range(n):
                trial.y[i] = y[i] + Zt[a * n + i]
            V, why = _eval(rhs, trial.y, Fz[a], trial.u, trial.W)
            nev += 1
            if why != OK:
                break
        if why == OK:
            break
        lam *= 0.5
    return why, lam, V, nev


@njit(cache=True, error_model="numpy")
def _newton(rhs, y, h, f0, J, tol, trial, Z, Fz):
    """The collocation stages Z by simplified Newton iterations from Z = 0;
    returns (why, V at the end, evaluations), why NEWTON where they do not
    converge."""
    n = len(y)
    M, piv = _collocation_matrix(h, J)
    if piv[0] < 0:
        return NEWTON, 0.0, 0
    scale = np.empty(n)
    for i in range(n):
        scale[i] = tol.atol + tol.rtol * abs(y[i])
    eps = max(10 * 2.220446049250313e-16 / tol.rtol, min(0.03, tol.rtol ** 0.5))
    Z[:] = 0.0
    for a in range(3):
        Fz[a] = f0                        # Z = 0: every stage at y
    Zt, r = np.empty(3 * n), np.empty(3 * n)
    norm_old, V, nev = -1.0, 0.0, 0
    for it in range(1, _NEWTON_MAXITER + 1):
        _residual(h, Fz, Z, r)
        dZ = _solve(M, piv, r)
        nrm = 0.0
        for a in range(3):
            for i in range(n):
                nrm += (dZ[a * n + i] / scale[i]) ** 2
        nrm = math.sqrt(nrm / (3 * n))
        rate = -1.0
        if norm_old > 0:
            rate = nrm / norm_old
            if rate >= 1 or rate ** (_NEWTON_MAXITER - it + 1) / (1 - rate) * nrm > eps:
                break
        why, lam, V, k = _stages_inside(rhs, y, Z, dZ, Zt, Fz, trial)
        nev += k
        if why != OK:
            return why, V, nev
        Z[:] = Zt
        if lam == 1.0 and (nrm == 0.0 or (rate >= 0 and rate / (1 - rate) * nrm < eps)):
            return OK, V, nev
        norm_old = nrm if lam == 1.0 else -1.0     # a damped update says nothing of the rate
    return NEWTON, V, nev


@njit(cache=True, error_model="numpy")
def _radau(rhs, y, h, f0, J, tol, trial, retry):
    """One implicit attempt; returns (why, err, V_new, evaluations)."""
    n = len(y)
    Z, Fz = np.empty(3 * n), np.empty((3, n))
    why, V, nev = _newton(rhs, y, h, f0, J, tol, trial, Z, Fz)
    if why != OK:
        return why, np.inf, V, nev
    trial.f[:] = Fz[2]                  # the end y + Z_3 (c = 1), evaluated last
    why, err, k = _radau_error(rhs, y, h, f0, J, tol, trial, Z, retry)
    return why, err, V, nev + k


@njit(cache=True, error_model="numpy")
def _radau_error(rhs, y, h, f0, J, tol, trial, Z, retry):
    """The error estimate of RADAU5: (gamma / h - J)^-1 (f0 + sum_a E_a Z_a / h);
    after a rejection one more solve damps its stiff components (Hairer and
    Wanner II, IV.8, (8.21)). Returns (why, err, evaluations)."""
    n = len(y)
    Me = -J.copy()
    for i in range(n):
        Me[i, i] += _R_GAMMA / h
    pe = _lu(Me)
    if pe[0] < 0:
        return NEWTON, np.inf, 0
    ze = np.empty(n)
    for i in range(n):
        ze[i] = f0[i] + (_R_E[0] * Z[i] + _R_E[1] * Z[n + i] + _R_E[2] * Z[2 * n + i]) / h
    err = _solve(Me, pe, ze)
    nrm = _norm(err, y, trial.y, tol.rtol, tol.atol)
    if not (retry and nrm > 1):
        return OK, nrm, 0
    fe, ue, We = np.empty(n), np.empty(len(trial.u)), np.empty(len(trial.W))
    _, why = _eval(rhs, y + err, fe, ue, We)
    if why == OK:
        for i in range(n):
            ze[i] = fe[i] + (ze[i] - f0[i])
        nrm = _norm(_solve(Me, pe, ze), y, trial.y, tol.rtol, tol.atol)
    return OK, nrm, 1


@njit(cache=True, error_model="numpy")
def _attempt(rhs, c, y, fy, h, tol, trial, J, scratch, retry):
    """One step of the method in use from y; returns (why, err, V, the method
    that made it). A short implicit step that fails (Newton lost in an impact
    on a barrier, faster than any linearisation) is tried by the explicit
    method before it is shortened."""
    K, ys, e = scratch
    if c.method == 0:
        why, err, V, nev = _dopri(rhs, y, h, fy, tol, trial, K, ys, e)
        c.evaluations += nev
        return why, err, V, 0
    why, err, V, nev = _radau(rhs, y, h, fy, J, tol, trial, retry)
    c.evaluations += nev
    if (why != OK or err > 1.0) and h < SWITCH_H:
        c.rejected[1] += 1
        why, err, V, nev = _dopri(rhs, y, h, fy, tol, trial, K, ys, e)
        c.evaluations += nev
        return why, err, V, 0
    return why, err, V, 1


@njit(cache=True, error_model="numpy", inline="always")
def _dropped(trial, W0):
    """The first margin that loses more than MARGIN_DROP of its value in the step, or -1."""
    for i in range(len(W0)):
        if not trial.W[i] > (1.0 - MARGIN_DROP) * W0[i]:
            return i
    return -1


@njit(cache=True, error_model="numpy", inline="always")
def _least(W):
    """The margin nearest 0 (where a step left D(V))."""
    j = 0
    for i in range(len(W)):
        if W[i] < W[j]:
            j = i
    return j


@njit(cache=True, error_model="numpy", inline="always")
def _accepted(c, err, used, tol):
    """After an accepted step: the next step's length, and the explicit
    method tried again after SPELL implicit steps."""
    if used == 0:
        factor = 5.0 if err == 0 else min(5.0, max(0.2, 0.9 * err ** -0.2))
    else:
        factor = 10.0 if err == 0 else min(10.0, max(0.2, 0.9 * err ** -0.25))
    c.h = min(tol.h_max, c.h * factor)
    c.last_fail = OK
    if c.method == 1:
        c.spell += 1
        if c.spell >= SPELL:
            c.method, c.spell = 0, 0
            c.switches += 1


@njit(cache=True, error_model="numpy", inline="always")
def _refused(c, why, err, used):
    """After a refused step: a shorter one; True where the explicit method
    goes on implicitly (the flow is stiff here: the Jacobian is due)."""
    c.rejected[used] += 1
    if why != OK:
        c.last_fail = why
        c.h *= 0.25 if why != NEWTON else 0.5
    else:
        c.h *= max(0.2, 0.9 * err ** (-0.2 if used == 0 else -0.25))
    if c.method == 0 and c.h < SWITCH_H:
        c.method, c.spell = 1, 0
        c.switches += 1
        c.h = max(c.h, SWITCH_H)
        return True
    return False


@njit(cache=True, error_model="numpy", inline="always")
def _stop(c, k, tol, out):
    """Why the driver stops before its next step (RUNNING: it does not)."""
    if c.time >= tol.duration - 1e-12:
        return DONE
    if k >= len(out.t):
        return FULL
    if c.accepted[0] + c.accepted[1] >= tol.max_steps:
        return TOO_MANY
    return RUNNING


@njit(cache=True, error_model="numpy")
def _drive(F, I, mode, dist, carried, y, fy, tol, out):
    """Integrate from y (f(y) in fy), as ``carried`` says where the run is,
    under the disturbances ``dist``, until the end, a failure, or full buffers
    ``out``; returns (status, samples written)."""
    t = core.unpack(I)
    n, c = len(y), carried[0]
    rhs = Rhs(F, I, t, core.work(t), mode, dist)
    dist.at[0] = -1
    trial = Trial(np.empty(n), np.empty(n), np.empty(t.nv), np.empty(t.m))
    J, scratch = np.empty((n, n)), (np.empty((7, n)), np.empty(n), np.empty(n))
    W0 = np.empty(t.m)
    _eval(rhs, y, fy, np.empty(t.nv), W0)         # the margins at y (for the drop rule)
    c.evaluations += 1
    have_J, retry, k = False, False, 0
    while True:
        status = _stop(c, k, tol, out)
        if status != RUNNING:
            return status, k
        c.h = min(c.h, tol.duration - c.time)
        if dist.on:
            c.h = max(min(c.h, _interval(rhs, c, y, fy) - c.time), 1e-15)
        h = c.h
        if c.method == 1 and not have_J:
            core.rhs_jacobian(F, I, t, mode, y, J)
            c.jacobians += 1
            have_J = True
        why, err, V, used = _attempt(rhs, c, y, fy, h, tol, trial, J, scratch, retry)
        if why == OK and err <= 1.0:
            i = _dropped(trial, W0)
            if i >= 0:
                why, c.last_term = DROP, i
        elif why == DOMAIN:
            c.last_term = _least(trial.W)
        if why == OK and err <= 1.0:
            c.time += h
            y[:], fy[:], W0[:] = trial.y, trial.f, trial.W
            c.accepted[used] += 1
            out.t[k], out.y[k], out.u[k], out.V[k], out.W[k] = c.time, y, trial.u, V, trial.W
            core.velocity(mode, y[t.nq:], out.y[k, t.nq:])       # the samples hold v
            k += 1
            have_J, retry = False, False
            _accepted(c, err, used, tol)
            continue
        retry = True
        if _refused(c, why, err, used):
            have_J = False
            continue
        if c.h < tol.h_min:
            return FAILED, k


def sign_modes(controller, v0):
    """How each velocity is integrated: 0 as v; with K = sum ``|v_j|``, +1 or -1 as
    v_j = s_j exp(w_j), or 2 when it starts at 0 and stays there."""
    if controller.kinetic != "abs":
        return np.zeros(len(v0), np.int64)
    return np.where(v0 > 0, 1, np.where(v0 < 0, -1, 2)).astype(np.int64)


def to_state(mode, v):
    """w from v (the integrated coordinates)."""
    with np.errstate(divide="ignore"):
        return np.where(mode == 0, v, np.where(mode == 2, 0.0, np.log(np.abs(v))))


# ------------------------------------------------------------ the driver ----

def integrate(controller, q0, v0, duration, *, rtol=RTOL, atol=ATOL, h_max=0.01, h_min=H_MIN,
              max_steps=MAX_STEPS, signals=None):
    """The kinematic reference dq/dt = A(q) v, dv/dt = u from (q0, v0).

    Args:
        controller: the scenario's controller (compiled, or a law in Python:
            then scipy's Radau, lyapmj.reference.python_law).
        q0: (nq,) the initial coordinates.
        v0: (nv,) the initial velocities.
        duration: the time to integrate.
        rtol, atol: the local error's tolerances.
        h_max: the largest step; it also bounds the spacing of the samples.
        h_min: the smallest step before the run ends with a verdict.
        max_steps: more accepted steps end the run with a verdict (the
            system too stiff to integrate in reasonable time), not with
            hours of computing.
        signals: the run's disturbances (lyapmj.scenarios.disturbance.Signals,
            rows per physics step): the observation's and the action's are
            applied, piecewise constant over those steps (with K =
            ``sum |v_j|``, a rate they read wrong or push integrated as plain
            v over those steps).

    Returns:
        The Trajectory at its N samples: t (N,), q (N, nq), v (N, nv), u
        (N, nv), V (N,), W (N, m); ``left_domain`` where it left D(V), and
        the integrator's account.
    """
    if not controller.compiled:                 # a law in Python: scipy's integrators
        from lyapmj.reference import python_law
        return python_law.integrate(controller, q0, v0, duration, rtol=rtol, atol=atol, h_max=h_max,
                                          max_steps=max_steps, signals=signals)
    q0, v0 = np.asarray(q0, float), np.asarray(v0, float)
    tab, names = controller.tables, controller.potential.names
    mode = sign_modes(controller, v0)
    y = np.concatenate([q0, to_state(mode, v0)])
    dist = _dist(tab, mode, signals)
    first, left, diverged = _first_sample(tab, mode, y, names, dist)
    carried = np.zeros(1, CARRIED)
    c = carried[0]
    c["h"], c["last_fail"] = min(h_max, 1e-3), OK
    status, samples = RUNNING, [first]
    if left is None and diverged is None:
        status = _run_on(tab, (mode, dist), carried, y, Tol(float(duration), rtol, atol, h_max, h_min, max_steps),
                         samples)
        if status == TOO_MANY:
            diverged = {"time": float(c["time"]), "reason": f"the reference needed more than {max_steps} steps "
                                                           f"(step {c['h']:.3g}): too stiff to integrate"}
    t, Y, U, V, Wr = (np.concatenate(col) for col in zip(*samples))
    Wr = Wr.reshape(len(t), len(names))
    if status == FAILED:
        left, diverged = _verdict_fail(int(c["last_fail"]), int(c["last_term"]), names, t[-1], Wr[-1], Wr[0])
    nq = len(q0)
    if diverged is not None and status in (FAILED, RUNNING):
        diverged = undefined_end(controller, Y[-1, :nq], Y[-1, nq:], float(t[-1])) or diverged
    if dist.on and diverged is not None and status in (FAILED, TOO_MANY):
        diverged = _disturbed_end(controller, Y[-1, :nq], dist, diverged)
    return Trajectory(engine="kinematic", t=t, q=Y[:, :nq], v=Y[:, nq:], u=U, V=V, W=Wr,
                      left_domain=left, diverged=diverged,
                      integrator=_account(c, rtol, atol, _coordinates_used(controller, dist.on)),
                      disturbed={"seeds": signals.seeds, "last_end": signals.last_end} if dist.on else None)


# how far ahead of the last state a law is probed for where it is not defined
PROBES = (0.0, 1e-12, 1e-9, 1e-6, 1e-4, 1e-3)


def law_switches(controller, traj) -> dict | None:
    """Where the law is piecewise smooth (``Controller.pieces``: the
    CBF-QP's active set), how its u switches along the reference's samples:
    the switches, their number per unit of time, the pieces visited and the
    shortest time spent on one; None for a smooth law. An integrator that
    steps over such switches keeps its order on neither side: two methods
    need not agree there."""
    on = controller.pieces(traj.q, traj.v)
    if on is None or len(on) < 2:
        return None
    changed = np.flatnonzero(np.any(on[1:] != on[:-1], axis=1))
    span = float(traj.t[-1] - traj.t[0])
    at = traj.t[changed + 1]
    return {"switches": int(len(changed)), "per_unit_time": len(changed) / span if span > 0 else None,
            "pieces": int(len(np.unique(on, axis=0))),
            "shortest_piece": float(np.min(np.diff(at))) if len(at) > 1 else None}


def margin_unresolved(controller, traj, until=None, term=None, chunk=CHUNK) -> dict | None:
    """Where a run ends with a margin below what the reference's error
    tolerance resolves. An accepted step's local error moves q_r by about
    ``atol + rtol |q_r|`` or more (the run's own rtol and atol; the norm is
    an RMS over the state, so one coordinate may take more), which moves W_i
    by about ``sum_r |dW_i/dq_r| (atol + rtol |q_r|)`` or more: its
    resolution, a lower estimate. Below it, neither this method nor another
    at the same tolerance decides where W_i reaches 0, or whether it does
    (an active CBF approaches its barrier asymptotically, W'' + 2p W' + p^2
    W = 0): two methods need not end together.

    Read at the reference's last sample up to ``until`` (the earlier of two
    methods' ends; default its own end), for the margin ``term`` (default:
    the one the reference left D(V) by, else the one least resolved there);
    reported only if it lies below there: its name, the span of the stretch
    below around that sample (``time`` to ``ends``, None: to the reference's
    end), its resolution at the stretch's start, its start and its least
    value over the stretch. None otherwise."""
    if not traj.W.shape[1] or not traj.integrator or not len(traj.t):
        return None
    tol = (traj.integrator["rtol"], traj.integrator["atol"])
    names = list(controller.potential.names)
    finite = np.all(np.isfinite(traj.q), axis=1) & np.all(np.isfinite(traj.W), axis=1)
    ok = np.flatnonzero(finite & (traj.t <= (np.inf if until is None else until)))
    if not len(ok):
        return None
    at = int(ok[-1])
    res_at = _resolution(controller, traj.q[at:at + 1], tol)[0]
    ld = traj.left_domain
    i = names.index(term) if term else names.index(ld["term"]) if ld else int(np.argmin(traj.W[at] / res_at))
    if not traj.W[at, i] < res_at[i]:
        return None
    first, last = _stretch(controller, traj, i, at, tol, chunk)
    res_first = float(_resolution(controller, traj.q[first:first + 1], tol)[0, i])
    return {"term": names[i], "time": float(traj.t[first]),
            "ends": float(traj.t[last + 1]) if last + 1 < len(traj.t) else None, "resolution": res_first,
            "start": float(traj.W[0, i]), "least": float(np.nanmin(traj.W[first:last + 1, i]))}


def _stretch(controller, traj, i, at, tol, chunk):
    """The first and last samples of the run of samples around ``at`` at
    which margin i lies below its resolution (a state not finite is not below)."""
    def below(k0, k1):
        return traj.W[k0:k1, i] < _resolution(controller, traj.q[k0:k1], tol)[:, i]
    first = at
    while first > 0:
        k0 = max(0, first - chunk)
        above = np.flatnonzero(~below(k0, first))
        if len(above):
            first = k0 + int(above[-1]) + 1
            break
        first = k0
    last, n = at, len(traj.t)
    while last < n - 1:
        k1 = min(n, last + 1 + chunk)
        above = np.flatnonzero(~below(last + 1, k1))
        if len(above):
            last = last + int(above[0])
            break
        last = k1 - 1
    return first, last


def _resolution(controller, Q, tol):
    """``sum_r |dW_i/dq_r| (atol + rtol |q_r|)`` at each state of Q (N, nq):
    (N, m); NaN where the state is not finite."""
    rtol, atol = tol
    out = np.full((len(Q), len(controller.potential.names)), np.nan)
    good = np.all(np.isfinite(Q), axis=1)
    if good.any():
        dW = controller.potential.margins(Q[good])[1]
        out[good] = np.einsum("kir,kr->ki", np.abs(dW), atol + rtol * np.abs(Q[good]))
    return out


def undefined_end(controller, q, v, t) -> dict | None:
    """Where a run that could not go on met a state at which the law says it
    is not defined (a CBF-QP without a solution): the system's end, marked
    ``undefined``, at the first of ``PROBES`` ahead of (q, v) along dq/dt =
    A(q) v, dv/dt = u where the law says so; None where it does not."""
    if not controller.compiled or not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
        return None
    e = controller.evaluate(q[None], v[None])
    A, u = e["A"][0], e["u"][0]
    for h in PROBES:
        u_h = u if np.all(np.isfinite(u)) else np.zeros_like(u)
        why = controller.why_undefined(q + h * (A @ v), v + h * u_h)
        if why:
            return {"time": t + h, "reason": why, "undefined": True}
    return None


def _disturbed_end(controller, q, dist, diverged) -> dict:
    """Why a disturbed reference could not go on: the system's where the
    controller read a state outside D(V) (u is not defined there, as in
    physics); else its integrator gave up (``gave_up``: the verdicts that hang
    on the reference are undecided, for LSODA's second opinion integrates the
    undisturbed flow)."""
    if len(dist.obs):
        W = controller.potential.margins((q + dist.shift[:len(q)])[None])[0][0]
        if W.size and W.min() <= 0:
            i, names = int(np.argmin(W)), controller.potential.names
            return {"time": diverged["time"], "reason": f"the controller read a state outside D(V) ({names[i]} = "
                                                        f"{W[i]:.3g} as seen): u is not defined there"}
    return diverged | {"gave_up": True}


def applies(signals) -> bool:
    """Whether the reference applies these disturbances: an observation's or
    an action's (forces and pushes need masses)."""
    return signals is not None and (len(signals.obs) > 0 or len(signals.act) > 0)


def _dist(tab, mode, signals):
    """The driver's ``Dist`` for the signals (off where it applies none)."""
    n, nv = int(tab.nq) + len(mode), len(mode)
    on = applies(signals)
    obs = signals.obs if on else np.zeros((0, n))
    act = signals.act if on else np.zeros((0, nv))
    rows = [r for r in (obs, act) if len(r)]
    changed = np.zeros(max((len(r) for r in rows), default=0), bool)
    for r in rows:
        changed[1:] |= np.any(r[1:] != r[:-1], axis=1)
    return Dist(on, float(signals.dt) if on else 1.0, np.ascontiguousarray(obs, float), np.ascontiguousarray(act, float),
                np.flatnonzero(changed).astype(np.int64), np.full(1, -1, np.int64), np.zeros(n), np.zeros(nv),
                np.empty(n), np.empty(n), np.empty(nv), np.empty(int(tab.m)))


def _first_sample(tab, mode, y, names, dist):
    """The sample at t = 0 (t, y, u, V, W, each with a leading axis of one), and
    the verdict where the run cannot start: outside D(V), or not finite."""
    u0, W0 = np.empty(len(mode)), np.empty(len(names))
    with np.errstate(all="ignore"):
        V0, finite, inside = core.rhs_one(tab.F, tab.I, mode, y, np.empty(len(y)), u0, W0, core.rhs_scratch(tab))
        if dist.on:
            finite = _at_start(tab.F, tab.I, mode, dist, y, u0) and finite
    nq = len(y) - len(mode)
    first = (np.array([0.0]), np.concatenate([y[:nq], core.velocities(mode, y[nq:])[0]])[None], u0[None],
             np.array([V0]), W0[None])
    if not inside:
        i = int(np.argmin(W0))
        return first, {"term": names[i], "time": 0.0,
                       "reason": f"initial state outside D(V): {names[i]} = {W0[i]:.6g} <= 0"}, None
    if not finite:
        return first, None, {"time": 0.0, "reason": "non-finite V or u at the initial state"}
    return first, None, None


def _run_on(tab, how, carried, y, tol, samples):
    """The compiled driver, CHUNK samples at a time, until it stops; its samples
    appended to ``samples``; its status. ``how``: (mode, dist)."""
    mode, dist = how
    n, nv, m = len(y), len(mode), int(tab.m)
    fy = np.empty(n)
    while True:
        out = Out(np.empty(CHUNK), np.empty((CHUNK, n)), np.empty((CHUNK, nv)), np.empty(CHUNK), np.empty((CHUNK, m)))
        with np.errstate(all="ignore"):
            status, k = _drive(tab.F, tab.I, mode, dist, carried, y, fy, tol, out)
        samples.append(tuple(b[:k] for b in out))
        if status != FULL:
            return status


def _coordinates_used(controller, disturbed) -> str:
    if controller.kinetic != "abs":
        return "v"
    return ("v_j = s_j exp(w_j): every rate keeps its sign" if not disturbed else
            "v_j = s_j exp(w_j) (the rate keeps its sign) where no disturbance reads v_j wrong or adds to u_j; "
            "v_j itself where one does")


def _account(c, rtol, atol, coordinates) -> dict:
    """How the reference was integrated: methods, steps, evaluations."""
    acc, rej = c["accepted"], c["rejected"]
    return {"method": "Dormand-Prince 5(4) and Radau IIA 5, domain-aware" if c["switches"] else
            "Dormand-Prince 5(4), domain-aware",
            "rtol": rtol, "atol": atol, "steps": int(acc.sum()), "rejected": int(rej.sum()),
            "methods": {METHODS[0]: {"accepted": int(acc[0]), "rejected": int(rej[0])},
                        METHODS[1]: {"accepted": int(acc[1]), "rejected": int(rej[1])}},
            "switches": int(c["switches"]), "rhs_evaluations": int(c["evaluations"]),
            "jacobians": int(c["jacobians"]),
            "coordinates": coordinates}


@njit(cache=True, error_model="numpy")
def _at_start(F, I, mode, dist, y, u):
    """u at t = 0 under the disturbances' first rows; whether it is finite."""
    t = core.unpack(I)
    rhs = Rhs(F, I, t, core.work(t), mode, dist)
    if len(dist.obs):
        dist.shift[:] = dist.obs[0]
    if len(dist.act_rows):
        dist.act[:] = dist.act_rows[0]
    _coordinates(t, mode, y, dist)
    dz, W = np.empty(len(y)), np.empty(t.m)
    core.rhs(F, I, t, mode, y, dz, u, W, rhs.wk)
    return _disturbed(rhs, y, dz, u)


def _verdict_fail(why, term, names, t, W, W0):
    if why == DOMAIN:
        return ({"term": names[term], "time": t,
                 "reason": f"no step of either integrator stays inside D(V): {names[term]} would reach 0"}, None)
    if why == DROP:
        return ({"term": names[term], "time": t,
                 "reason": f"{names[term]} collapses faster than any step can follow (barrier reached)"}, None)
    if W.size:
        rel = W / np.maximum(np.abs(W0), 1e-300)
        i = int(np.argmin(rel))
        if rel[i] < BARRIER_NEAR:
            return ({"term": names[i], "time": t,
                     "reason": f"the step size collapsed at the barrier {names[i]} = {W[i]:.3g}: "
                               "the integration cannot continue inside D(V)"}, None)
    return None, {"time": t, "reason": "step size underflow: the right-hand side is non-finite or too stiff"}


# ------------------------------------------------------- a second opinion ----
# Where a verdict hangs on the reference (it ends early, a margin all but
# vanishes, the final error lies at the tolerance), an independent method
# integrates the same flow again: scipy's LSODA (Adams / BDF with automatic
# switching, ODEPACK) on the compiled right-hand side and analytic Jacobian,
# in the same sign-keeping coordinates and tolerances, D(V) checked on its
# dense output.

CHECK_MARGIN = 1e-3    # a margin below this fraction of its start
CHECK_NEAR = 0.2       # a final error within 20 % of the tolerance
GRID = 1e-3            # D(V) checked on the dense output at least this often
SECOND = "LSODA (ODEPACK, via scipy's odeint), the core's Jacobian"
# the second opinion's budget of right-hand side evaluations, all output times together
SECOND_EVALUATIONS = 10 * MAX_STEPS


# The reference's own check: why it needs a second opinion (``needs_check``),
# LSODA's run (``second_opinion``), and where the two could part, computed
# with it for the judge to read: the law's switches and the margin the
# reference's tolerance does not resolve where the first of the two ended
Opinion = namedtuple("Opinion", "why other switches unresolved")


def second_look(s, ref, duration) -> Opinion | None:
    """Scenario s's reference run ref, checked by a second integration of
    the same flow where needs_check finds a reason; None where it finds none
    or the reference was disturbed (LSODA integrates the undisturbed flow)."""
    if ref.disturbed is not None:
        return None
    why = needs_check(ref, duration, float(s.target_error(ref.q)[-1]), s.tolerance)
    if not why:
        return None
    other = second_opinion(s.controller, s.q0, s.v0, duration, times=ref.t)
    other_first = other["end_time"] < ref.t[-1] and other["left_domain"]
    return Opinion(why, other, law_switches(s.controller, ref),
                   margin_unresolved(s.controller, ref, until=min(other["end_time"], float(ref.t[-1])),
                                     term=other["left_domain"]["term"] if other_first else None))


def needs_check(traj, duration, final_error, tolerance) -> list[str]:
    """Why a reference run needs a second opinion (empty: it does not)."""
    why = []
    if traj.t[-1] < duration - 1e-9:
        why.append("ended before its duration")
    if traj.W.size and np.any(traj.W.min(axis=0) < CHECK_MARGIN * np.abs(traj.W[0])):
        why.append(f"a margin fell below {CHECK_MARGIN:g} of its start")
    if final_error is not None and abs(final_error - tolerance) <= CHECK_NEAR * tolerance:
        why.append(f"final error within {CHECK_NEAR:.0%} of the tolerance")
    return why


@njit(cache=True, error_model="numpy")
def _jac_one(F, I, mode, z, J):
    core.rhs_jacobian(F, I, core.unpack(I), mode, z, J)


def second_opinion(controller, q0, v0, duration, *, rtol=RTOL, atol=ATOL, times=None) -> dict:
    """The same flow by LSODA (scipy's odeint: ODEPACK's loop, the compiled
    right-hand side and analytic Jacobian): end time, final state, smallest
    margins, and where it left D(V) if it did; ``path``: its times and q up
    to its end (not written out). D(V) is checked on LSODA's own interpolant
    at ``times`` (the reference's samples) and every ``GRID``."""
    tab = controller.tables
    q0, v0 = np.asarray(q0, float), np.asarray(v0, float)
    nq, m, names = len(q0), tab.m, controller.potential.names
    mode = sign_modes(controller, v0)
    head = {"method": SECOND, "rtol": rtol, "atol": atol}
    W0 = core.potential_batch(tab, q0[None])[2][0]
    if m and not np.all(W0 > 0):
        i = int(np.argmin(W0))
        return head | {"status": "left D(V)", "end_time": 0.0, "final_q": q0.tolist(), "final_v": v0.tolist(),
                       "min_margin": {nm: float(W0[j]) for j, nm in enumerate(names)},
                       "left_domain": {"term": names[i], "time": 0.0, "reason": "the initial state is outside D(V)"},
                       "steps": 0, "rhs_evaluations": 0, "path": (np.zeros(1), q0[None])}
    grid = np.arange(0.0, duration, GRID)
    t_all = np.unique(np.concatenate([grid, [duration], [] if times is None else np.asarray(times, float)]))
    t_all = t_all[(t_all >= 0) & (t_all <= duration)]
    if controller.compiled:
        Z, info = _lsoda(tab, mode, np.concatenate([q0, to_state(mode, v0)]), t_all, rtol, atol)
    else:
        from lyapmj.reference import python_law
        Z, info = python_law.second_opinion(controller, q0, v0, duration, rtol=rtol, atol=atol, times=t_all)
        head["method"] = "LSODA (ODEPACK, via scipy's odeint), the law in Python"
    Wd = core.potential_batch(tab, Z[:, :nq])[2]
    out = _outside(Z, Wd, info, t_all, m)
    end = int(np.argmax(out)) - 1 if out.any() else len(Z) - 1
    left = None
    if out.any() and m and np.isfinite(Wd[end + 1]).all() and (Wd[end + 1] <= 0).any():
        i = int(np.argmin(Wd[end + 1]))
        left = {"term": names[i], "time": float(t_all[end + 1]), "reason": "LSODA's solution leaves D(V)"}
    end = max(end, 0)
    zf = Z[end]
    ended = _system_end(controller, info, out.any() and left is None, zf, mode, float(t_all[end]))
    status = ("completed" if not out.any() else "left D(V)" if left else
              f"the law is not defined: {ended['reason']}" if ended and ended.get("undefined") else
              f"failed: {ended['reason'] if ended else info['message']}")
    return head | {"status": status, "diverged": ended,
                   "end_time": float(t_all[end]),
                   "final_q": zf[:nq].tolist(), "final_v": core.velocities(mode, zf[nq:])[0].tolist(),
                   "min_margin": {nm: float(Wd[:end + 1, i].min()) for i, nm in enumerate(names)},
                   "left_domain": left, "steps": int(info["nst"][-1]), "rhs_evaluations": int(info["nfe"][-1]),
                   "path": (t_all[:end + 1], Z[:end + 1, :nq])}


def _system_end(controller, info, stopped, z, mode, t) -> dict | None:
    """Where LSODA stopped (``stopped``) at the system's end, not its own:
    at a state where the law is not defined (``undefined``), or where the
    solution stops being finite though odeint took every step it was asked
    for (a finite-time escape); None where LSODA itself failed."""
    if not stopped:
        return None
    nq = len(z) - len(mode)
    undefined = info.get("undefined") or undefined_end(controller, z[:nq], core.velocities(mode, z[nq:])[0], t)
    if undefined:
        return undefined
    return {"time": t, "reason": "the solution is not finite beyond"} \
        if info["message"] == "Integration successful." else None


def _lsoda(tab, mode, z0, t_all, rtol, atol):
    """odeint's solution at ``t_all`` from z0, with the compiled right-hand
    side and Jacobian. Its step budget is per output time; the right-hand
    side's evaluations are bounded in all (``SECOND_EVALUATIONS``): past
    them it returns no number and LSODA stops, so that a flow it crawls
    through (a law that chatters at a barrier) ends instead of running for
    hours. info["exhausted"] says so."""
    from scipy.integrate import odeint
    n, S = len(z0), core.rhs_scratch(tab)
    u, W = np.empty(len(mode)), np.empty(tab.m)
    count = [0]

    def f(t, z):
        dz = np.empty(n)
        count[0] += 1
        if count[0] > SECOND_EVALUATIONS:
            dz[:] = np.nan
            return dz
        core.rhs_one(tab.F, tab.I, mode, z, dz, u, W, S)
        return dz

    def jac(t, z):
        J = np.empty((n, n))
        _jac_one(tab.F, tab.I, mode, z, J)
        return J

    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")           # a failure is reported with its message by the caller
        Z, info = odeint(f, z0, t_all, Dfun=jac, rtol=rtol, atol=atol, tfirst=True, full_output=True,
                         mxstep=MAX_STEPS, printmessg=False)
    info["exhausted"] = count[0] > SECOND_EVALUATIONS
    if info["exhausted"]:
        info["message"] = f"more than {SECOND_EVALUATIONS} right-hand side evaluations: too stiff to integrate"
    return Z, info


def _outside(Z, Wd, info, t_all, m):
    """Which samples are outside D(V), not finite, or past where odeint stopped
    (it fills the times it did not reach with its last state)."""
    out = ((Wd <= 0).any(axis=1) | ~np.isfinite(Wd).all(axis=1)) if m else np.zeros(len(Z), bool)
    out |= ~np.isfinite(Z).all(axis=1)
    if info["message"] != "Integration successful.":
        reached = np.flatnonzero(info["tcur"] >= t_all[1:] - 1e-12) if len(t_all) > 1 else np.zeros(0, int)
        out[(reached[-1] + 2 if len(reached) else 1):] = True
    return out
