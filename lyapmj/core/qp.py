"""A dual active-set QP for the CBF-QP's small problems (Goldfarb and
Idnani 1983, with the identity Hessian):

    minimise 1/2 |x - x0|^2  subject to  G x >= h,

G (m, n). From the unconstrained minimum x0 it adds the most violated
constraint, stepping in the primal (z: n_p projected off the active normals)
and the dual (r), dropping an active constraint whose multiplier would turn
negative; the active normals' Gram matrix is solved afresh each step (the
problems have n <= 12 unknowns). Returns 0 (solved), 1 (infeasible: the
violated constraint's normal lies in the span of active ones whose
multipliers cannot shrink) or 2 (the iteration limit).
"""

from __future__ import annotations

import numpy as np
from numba import njit

TOL = 1e-10


@njit(cache=True, error_model="numpy")
def _directions(G, act, k, npv, z, r, M, y):
    """z = (I - N^T (N N^T)^-1 N) n_p and r = (N N^T)^-1 N n_p over the k
    active rows N = G[act[:k]]; M (k, k), y (k) scratch. Returns False where
    N N^T is singular."""
    n = len(npv)
    for a in range(k):
        ra = act[a]
        s = 0.0
        for c in range(n):
            s += G[ra, c] * npv[c]
        y[a] = s
        for b in range(k):
            rb = act[b]
            s = 0.0
            for c in range(n):
                s += G[ra, c] * G[rb, c]
            M[a, b] = s
    # Gaussian elimination with partial pivoting, r = M^-1 y
    for a in range(k):
        r[a] = y[a]
    for col in range(k):
        p = col
        for i in range(col + 1, k):
            if abs(M[i, col]) > abs(M[p, col]):
                p = i
        if abs(M[p, col]) < 1e-14:
            return False
        if p != col:
            for j in range(k):
                M[col, j], M[p, j] = M[p, j], M[col, j]
            r[col], r[p] = r[p], r[col]
        for i in range(col + 1, k):
            f = M[i, col] / M[col, col]
            for j in range(col, k):
                M[i, j] -= f * M[col, j]
            r[i] -= f * r[col]
    for i in range(k - 1, -1, -1):
        s = r[i]
        for j in range(i + 1, k):
            s -= M[i, j] * r[j]
        r[i] = s / M[i, i]
    for c in range(n):
        s = npv[c]
        for a in range(k):
            s -= G[act[a], c] * r[a]
        z[c] = s
    return True


@njit(cache=True, error_model="numpy")
def _most_violated(G, h, x, act, k):
    """The inactive constraint violated most (relative to 1 + |h_j|), or -1."""
    m, n = G.shape
    p, worst = -1, -TOL
    for j in range(m):
        s = -h[j]
        for c in range(n):
            s += G[j, c] * x[c]
        s /= 1.0 + abs(h[j])
        if s < worst:
            inactive = True
            for a in range(k):
                if act[a] == j:
                    inactive = False
            if inactive:
                p, worst = j, s
    return p


@njit(cache=True, error_model="numpy")
def solve(G, h, x0, x, lam):
    """x (n) and the multipliers lam (m) of the QP; the status."""
    m, n = G.shape
    x[:] = x0
    lam[:] = 0.0
    act = np.empty(n + 1, np.int64)
    k = 0
    z, r = np.empty(n), np.empty(n + 1)
    M, y = np.empty((n + 1, n + 1)), np.empty(n + 1)
    for _ in range(10 * (m + n) + 10):
        p = _most_violated(G, h, x, act, k)
        if p < 0:
            return 0
        npv = G[p]
        while True:
            if not _directions(G, act, k, npv, z, r, M, y):
                return 1
            zz, nn = 0.0, 0.0
            for c in range(n):
                zz += z[c] * npv[c]
                nn += npv[c] * npv[c]
            t1, drop = np.inf, -1
            for a in range(k):
                if r[a] > 0.0 and lam[act[a]] / r[a] < t1:
                    t1, drop = lam[act[a]] / r[a], a
            s = -h[p]
            for c in range(n):
                s += G[p, c] * x[c]
            # (n_p all but in the span of the active normals: no primal step)
            t2 = -s / zz if zz > 1e-10 * nn else np.inf
            if t2 == np.inf and t1 == np.inf:
                return 1
            t = min(t1, t2)
            for c in range(n):
                x[c] += t * z[c] if t2 != np.inf else 0.0
            for a in range(k):
                lam[act[a]] -= t * r[a]
            lam[p] += t
            if t == t2:
                act[k] = p
                k += 1
                break
            lam[act[drop]] = 0.0                     # a blocking constraint leaves the active set
            for a in range(drop, k - 1):
                act[a] = act[a + 1]
            k -= 1
    return 2
