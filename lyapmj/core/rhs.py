"""The kinematic reference's equations: the right-hand side and its Jacobian.

The state z = (q, w). Velocity j is v_j = w_j (mode 0), or, for K = sum |v_j|
where every v_j keeps its sign, v_j = s_j exp(w_j) (mode s_j = +1 or -1), or
v_j = 0 for ever (mode 2: it starts at 0, and u_j = (...) |v_j| vanishes).
In those coordinates dw_j/dt = u_j / v_j = -alpha_j exp(w_j) - s_j G_j:
no step can change a sign that the exact flow keeps.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from lyapmj.core.control import control_inlined, flat_size, flat_work, work
from lyapmj.core.hessian import potential_hessian
from lyapmj.core.kinematics import A_of, dA_terms
from lyapmj.core.tables import CBF_QP, Tables, unpack


@njit(cache=True, error_model="numpy", inline="always")
def velocity(mode, w, v):
    """v (nv) from the integrated coordinates w (nv)."""
    for j in range(len(w)):
        m = mode[j]
        v[j] = w[j] if m == 0 else 0.0 if m == 2 else m * math.exp(w[j])


@njit(cache=True, error_model="numpy")
def _velocities(mode, Z, out):
    for k in range(Z.shape[0]):
        velocity(mode, Z[k], out[k])


def velocities(mode, w):
    """v (N, nv) from the integrated coordinates w (N, nv)."""
    w = np.ascontiguousarray(np.atleast_2d(w), dtype=float)
    out = np.empty_like(w)
    _velocities(mode, w, out)
    return out


def rhs_scratch(tab: Tables):
    """The flat scratch of ``rhs_one``."""
    return np.empty(flat_size(unpack(tab.I)))


@njit(cache=True, error_model="numpy")
def rhs_one(F, I, mode, z, dz, u, W, S):
    """``rhs`` called from Python (S: ``rhs_scratch``)."""
    t = unpack(I)
    return rhs(F, I, t, mode, z, dz, u, W, flat_work(t, S))


@njit(cache=True, error_model="numpy")
def rhs(F, I, t, mode, z, dz, u, W, wk):
    """dz/dt into dz, u and W (wk: ``control.work``); returns (V, finite, in_domain)."""
    nq, nv = t.nq, t.nv
    q = z[:nq]
    v, gP, A = wk.v, wk.gP, wk.A
    velocity(mode, z[nq:], v)
    V, _ = control_inlined(F, I, t, q, v, u, W, wk)
    for r in range(nq):
        s = 0.0
        for c in range(nv):
            s += A[r, c] * v[c]
        dz[r] = s
    for c in range(nv):
        m = mode[c]
        if m == 0:
            dz[nq + c] = u[c]
        elif m == 2:
            dz[nq + c] = 0.0
        else:
            Gc = 0.0
            for r in range(nq):
                Gc += A[r, c] * gP[r]
            dz[nq + c] = -F[t.alpha + c] * abs(v[c]) - m * Gc
    ok = math.isfinite(V)
    for i in range(nq + nv):
        ok = ok and math.isfinite(dz[i])
    inside = True
    for i in range(t.m):
        inside = inside and W[i] > 0.0
    return V, ok, inside


@njit(cache=True, error_model="numpy")
def _dG(F, I, t, q, v, gP, HP, A, dAv):
    """dG/dq = d(A^T)/dq grad P + A^T Hess P (nv, nq), with d(A v)/dq into dAv."""
    nq, nv = t.nq, t.nv
    dG = np.zeros((nv, nq))
    dA_terms(F, I, t, q, v, gP, dAv, dG)
    for c in range(nv):
        for r in range(nq):
            a = A[r, c]
            if a != 0.0:
                for l in range(nq):
                    dG[c, l] += a * HP[r, l]
    return dG


@njit(cache=True, error_model="numpy")
def rhs_jacobian(F, I, t, mode, z, J):
    """d(dz/dt)/dz into J (n, n), from the analytic Hessian of P (a CBF-QP's
    law, piecewise smooth in its active set: central differences)."""
    if t.law == CBF_QP:
        _differenced(F, I, t, mode, z, J)
        return
    nq, nv = t.nq, t.nv
    q = z[:nq]
    v = np.empty(nv)
    velocity(mode, z[nq:], v)
    P, gP, HP, W = potential_hessian(F, I, t, q)
    A = np.empty((nq, nv))
    A_of(F, I, t, q, A)
    J[:] = 0.0
    dAv = np.zeros((nq, nq))
    dG = _dG(F, I, t, q, v, gP, HP, A, dAv)
    J[:nq, :nq] = dAv
    for c in range(nv):
        _jacobian_row(F, t, mode, c, v, A, gP, dG, J)


@njit(cache=True, error_model="numpy")
def _differenced(F, I, t, mode, z, J):
    """d(dz/dt)/dz by central differences of ``rhs``."""
    n = len(z)
    zz, f1, f0 = z.copy(), np.empty(n), np.empty(n)
    u, W, wk = np.empty(t.nv), np.empty(t.m), work(t)
    for j in range(n):
        h = 1e-7 * max(1.0, abs(z[j]))
        zz[j] = z[j] + h
        rhs(F, I, t, mode, zz, f1, u, W, wk)
        zz[j] = z[j] - h
        rhs(F, I, t, mode, zz, f0, u, W, wk)
        zz[j] = z[j]
        for i in range(n):
            J[i, j] = (f1[i] - f0[i]) / (2.0 * h)


@njit(cache=True, error_model="numpy", inline="always")
def _jacobian_row(F, t, mode, c, v, A, gP, dG, J):
    """Velocity c's column of d(dq/dt)/dw and its row of d(dw/dt)/dz."""
    nq = t.nq
    m = mode[c]
    a = F[t.alpha + c]
    dv = 1.0 if m == 0 else 0.0 if m == 2 else v[c]     # dv_c / dw_c
    for r in range(nq):
        J[r, nq + c] = A[r, c] * dv
    if m == 0 and t.kinetic == 0:           # u = -alpha v - G
        for r in range(nq):
            J[nq + c, r] = -dG[c, r]
        J[nq + c, nq + c] = -a
    elif m == 0:                            # u = (-alpha v - G) |v|
        Gc = 0.0
        for r in range(nq):
            Gc += A[r, c] * gP[r]
            J[nq + c, r] = -abs(v[c]) * dG[c, r]
        sg = 1.0 if v[c] > 0 else -1.0 if v[c] < 0 else 0.0
        J[nq + c, nq + c] = -a * abs(v[c]) + (-a * v[c] - Gc) * sg
    elif m != 2:                            # dw/dt = -alpha |v| - s G
        for r in range(nq):
            J[nq + c, r] = -m * dG[c, r]
        J[nq + c, nq + c] = -a * abs(v[c])
