"""Configurations that put points on their targets: the feasibility search's
goals (lyapmj.studies.feasibility), projected by Gauss-Newton and spread along the
targets' null space up the smallest margin."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from lyapmj.core.geometry import points
from lyapmj.core.margins import margin_rows
from lyapmj.core.tables import Tables, unpack


@njit(cache=True, error_model="numpy")
def _min_norm(J, e, d):
    """d = J^T (J J^T + mu I)^-1 e, by Gaussian elimination on the small
    symmetric positive definite k x k system (k = 2 per target point), mu
    a 1e-12 of J J^T's mean eigenvalue (the pseudo-inverse where J has full
    row rank, still defined where it has not)."""
    k, nq = J.shape
    M = np.empty((k, k + 1))
    tr = 0.0
    for i in range(k):
        for j in range(k):
            acc = 0.0
            for c in range(nq):
                acc += J[i, c] * J[j, c]
            M[i, j] = acc
        tr += M[i, i]
        M[i, k] = e[i]
    for i in range(k):
        M[i, i] += 1e-12 * tr / k
    for i in range(k):                      # no pivoting needed: positive definite
        for r in range(i + 1, k):
            f = M[r, i] / M[i, i]
            for c in range(i, k + 1):
                M[r, c] -= f * M[i, c]
    y = np.empty(k)
    for i in range(k - 1, -1, -1):
        acc = M[i, k]
        for c in range(i + 1, k):
            acc -= M[i, c] * y[c]
        y[i] = acc / M[i, i]
    for c in range(nq):
        acc = 0.0
        for i in range(k):
            acc += J[i, c] * y[i]
        d[c] = acc


@njit(cache=True, error_model="numpy")
def _target_jacobian(jac, pts, J):
    """The rows of the target points' Jacobians, (2 len(pts), nq)."""
    for r in range(len(pts)):
        for a in range(2):
            J[2 * r + a] = jac[pts[r], a]


@njit(cache=True, error_model="numpy")
def _gauss_newton(F, I, t, q, goal, iters, pos, jac, cs, d):
    """q moved onto the targets (points ``goal[0]`` at ``goal[1]``): minimum-norm
    steps dq = -J^T (J J^T + mu)^-1 e."""
    pts, tgt = goal
    k = 2 * len(pts)
    J = np.empty((k, t.nq))
    e = np.empty(k)
    for _ in range(iters):
        points(F, I, t, q, pos, jac, cs)
        for r in range(len(pts)):
            for a in range(2):
                e[2 * r + a] = pos[pts[r], a] - tgt[r, a]
        _target_jacobian(jac, pts, J)
        _min_norm(J, e, d)
        for j in range(t.nq):
            q[j] -= d[j]


@njit(cache=True, error_model="numpy")
def _spread(q, g, J, d, step):
    """q moved by ``step`` along the part of g that leaves the targets where they are."""
    nq, k = len(q), J.shape[0]
    Jg = np.zeros(k)
    for i in range(k):
        for j in range(nq):
            Jg[i] += J[i, j] * g[j]
    _min_norm(J, Jg, d)                 # the part of g that moves the targets
    n2 = 0.0
    for j in range(nq):
        g[j] -= d[j]
        n2 += g[j] * g[j]
    nrm = math.sqrt(n2)
    if nrm > 0:
        for j in range(nq):
            q[j] += step * g[j] / nrm


@njit(cache=True, error_model="numpy")
def _goal_row(F, I, G, pts, tgt, iters, step, b):
    t = unpack(I)
    pos, jac, cs = np.empty((t.npts, 2)), np.empty((t.npts, 2, t.nq)), np.empty((t.nseg, 2))
    W, dW = np.empty(t.m), np.empty((t.m, t.nq))
    d = np.empty(t.nq)
    J = np.empty((2 * len(pts), t.nq))
    q = G[b]
    _gauss_newton(F, I, t, q, (pts, tgt), 30, pos, jac, cs, d)
    for _ in range(iters if t.m else 0):          # (no margin to climb: a free arm's projection stands)
        points(F, I, t, q, pos, jac, cs)
        margin_rows(F, I, t, q, pos, cs, W, dW)
        _target_jacobian(jac, pts, J)
        _spread(q, dW[np.argmin(W)].copy(), J, d, step)
        _gauss_newton(F, I, t, q, (pts, tgt), 3, pos, jac, cs, d)


@njit(cache=True, error_model="numpy")
def _goals(F, I, G, pts, tgt, iters, step):
    for b in range(G.shape[0]):
        _goal_row(F, I, G, pts, tgt, iters, step, b)


def goals(tab: Tables, G, pts, tgt, iters, step):
    """Each row of G projected onto the targets (points ``pts`` at ``tgt``),
    then moved ``iters`` times by ``step`` along the targets' null space up
    the gradient of its smallest margin, and projected again; in place."""
    _goals(tab.F, tab.I, G, np.asarray(pts, np.int64), np.ascontiguousarray(tgt, dtype=float), int(iters),
           float(step))
    return G
