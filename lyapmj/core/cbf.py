"""The CBF-QP safety filter over the thesis's attraction (Ames et al. 2019),
each margin an exponential control barrier function of relative degree two
(Nguyen and Sreenath 2016) along dq/dt = A(q) v, dv/dt = u:

    u_nom = -alpha v - A^T grad F,
    h_i = W_i,   dh_i/dt = grad W_i . A v,
    d2h_i/dt2 = (A v)^T Hess W_i (A v) + grad W_i . (dA/dt) v + grad W_i . A u,
    u = argmin 1/2 |u - u_nom|^2  subject to  d2h_i/dt2 + k1 dh_i/dt + k0 h_i >= 0,

with k1 = 2 p, k0 = p^2 (both poles of each barrier's dynamics at -p; p is
the law's gain, ``Tab.law_g``). The QP is ``qp.solve``'s; where it has no
solution u is not a number, which the loops take as the run's end. V = K +
F, the nominal's Lyapunov function; W the margins.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from lyapmj.core.geometry import points, pull_point
from lyapmj.core.hessian import _margin_hessian
from lyapmj.core.kinematics import A_of, dA_terms
from lyapmj.core.margins import margin_rows
from lyapmj.core.potential import attraction
from lyapmj.core.qp import solve


@njit(cache=True, error_model="numpy")
def cbf_control(F, I, t, q, v, u, W, wk):
    """u into u (nv), W (m), grad F into wk.gP, A into wk.A; returns (V, F)."""
    return cbf_solve(F, I, t, q, v, u, W, wk, np.empty(t.m))


@njit(cache=True, error_model="numpy")
def cbf_solve(F, I, t, q, v, u, W, wk, lam):
    """``cbf_control``, the QP's multipliers into lam (m)."""
    nq, nv, m = t.nq, t.nv, t.m
    gF, A = wk.gP, wk.A
    pos, jac, cs = np.empty((t.npts, 2)), np.empty((t.npts, 2, nq)), np.empty((t.nseg, 2))
    points(F, I, t, q, pos, jac, cs)
    Gf = np.empty((t.npts, 2))
    Fv = attraction(F, I, t, q, pos, gF, Gf)
    for k in range(t.npts):
        pull_point(F, I, t, cs, k, Gf[k, 0], Gf[k, 1], gF)
    A_of(F, I, t, q, A)
    u0 = np.empty(nv)
    K = 0.0
    for c in range(nv):
        G = 0.0
        for r in range(nq):
            G += A[r, c] * gF[r]
        u0[c] = -F[t.alpha + c] * v[c] - G
        K += 0.5 * v[c] * v[c]
    Gm, hm = np.empty((m, nv)), np.empty(m)
    _rows(F, I, t, q, v, (pos, jac, cs), A, W, Gm, hm)
    if solve(Gm, hm, u0, u, lam) != 0:
        u[:] = np.nan
    return K + Fv, Fv


@njit(cache=True, error_model="numpy")
def _rows(F, I, t, q, v, chain, A, W, Gm, hm):
    """The barrier conditions Gm u >= hm, one per margin; W (m)."""
    nq, nv, m = t.nq, t.nv, t.m
    p = F[t.law_g]
    k1, k0 = 2.0 * p, p * p
    dW = np.empty((m, nq))
    margin_rows(F, I, t, q, chain[0], chain[2], W, dW)
    qd = np.zeros(nq)                            # A v
    for r in range(nq):
        for c in range(nv):
            qd[r] += A[r, c] * v[c]
    dAv, unused = np.zeros((nq, nq)), np.zeros((nv, nq))
    dA_terms(F, I, t, q, v, np.zeros(nq), dAv, unused)
    acc = dAv @ qd                               # (dA/dt) v
    scratch = (np.empty((nq, nq)), np.empty((4, 2)), np.empty((8, 8)), np.zeros((8, nq)))
    HW = scratch[0]
    for j in range(t.nb + t.nc):
        i, _ = _margin_hessian(F, I, t, chain, j, scratch)
        hd, curv = 0.0, 0.0
        for r in range(nq):
            hd += dW[i, r] * qd[r]
            curv += dW[i, r] * acc[r]
            for l in range(nq):
                curv += qd[r] * HW[r, l] * qd[l]
        for c in range(nv):
            s = 0.0
            for r in range(nq):
                s += dW[i, r] * A[r, c]
            Gm[i, c] = s
        hm[i] = -curv - k1 * hd - k0 * W[i]
