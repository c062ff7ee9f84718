"""The robot as a planar chain: its points, their Jacobians and Hessians.

Segment i has the absolute angle phi_i = T_i . q + delta_i and length L_i,
and point k is

    p_k(q) = base_k + Lin_k q + sum_i S_ki L_i (cos phi_i, sin phi_i),

so its derivatives follow by differentiating cos and sin once or twice (an
arm: the links; a platform: its pose plus the mount and the links; a driven
circle: Lin = I). cs holds each segment's L_i (cos phi_i, sin phi_i).
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True, error_model="numpy", inline="always")
def segment(F, I, t, q, i):
    """L_i (cos phi_i, sin phi_i) of segment i."""
    phi = F[t.segd + i]
    for y in range(I[t.nz_off + i], I[t.nz_off + i + 1]):
        j = I[t.nz + y]
        phi += F[t.segT + i * t.nq + j] * q[j]
    return F[t.segL + i] * math.cos(phi), F[t.segL + i] * math.sin(phi)


@njit(cache=True, error_model="numpy", inline="always")
def offset(F, I, t, q, r):
    """base + Lin q of point coordinate r = 2 k + axis."""
    s = F[t.ptB + r]
    for y in range(I[t.lin_off + r], I[t.lin_off + r + 1]):
        j = I[t.lin + y]
        s += F[t.ptLin + r * t.nq + j] * q[j]
    return s


@njit(cache=True, error_model="numpy", inline="always")
def place(F, I, t, q, pos, cs, every):
    """pos (npts, 2) and cs (nseg, 2): ``every`` point, or those the
    potential reads (``use_pt``, on the segments ``use_seg``; the rest of pos
    and cs is left as it was)."""
    for z in range(t.nseg if every else t.nus):
        i = z if every else I[t.use_seg + z]
        cs[i, 0], cs[i, 1] = segment(F, I, t, q, i)
    for z in range(t.npts if every else t.nup):
        k = z if every else I[t.use_pt + z]
        for a in range(2):
            pos[k, a] = offset(F, I, t, q, 2 * k + a)
            for e in range(I[t.mem_off + k], I[t.mem_off + k + 1]):
                pos[k, a] += cs[I[t.mem + e], a]      # a segment the point lies on


@njit(cache=True, error_model="numpy")
def points(F, I, t, q, pos, jac, cs):
    """Every point's pos (npts, 2) and jac = d pos / d q (npts, 2, nq), cs as
    ``place``: for the callers that want the Jacobians themselves (the
    Hessian, the goals' projections, ``geometry``); the gradients of P and W
    are pulled back through cs alone (``pull_point``)."""
    nq = t.nq
    place(F, I, t, q, pos, cs, True)
    jac[:] = 0.0
    for k in range(t.npts):
        for a in range(2):
            r = 2 * k + a
            for z in range(I[t.lin_off + r], I[t.lin_off + r + 1]):
                j = I[t.lin + z]
                jac[k, a, j] = F[t.ptLin + r * nq + j]
        for e in range(I[t.mem_off + k], I[t.mem_off + k + 1]):
            i = I[t.mem + e]                    # a segment the point lies on
            for z in range(I[t.nz_off + i], I[t.nz_off + i + 1]):
                j = I[t.nz + z]                 # a coordinate of its angle
                Tij = F[t.segT + i * nq + j]
                jac[k, 0, j] -= Tij * cs[i, 1]
                jac[k, 1, j] += Tij * cs[i, 0]


@njit(cache=True, error_model="numpy", inline="always")
def pull_point(F, I, t, cs, k, gx, gy, g):
    """g (nq) += J_k^T (gx, gy), J_k = d p_k / d q, from cs alone: a gradient
    with respect to point k taken back to the coordinates along the point's
    segments (reverse mode: no Jacobian is built). Nothing where (gx, gy) = 0."""
    if gx == 0.0 and gy == 0.0:
        return
    nq = t.nq
    for a in range(2):
        r = 2 * k + a
        for z in range(I[t.lin_off + r], I[t.lin_off + r + 1]):
            j = I[t.lin + z]
            g[j] += F[t.ptLin + r * nq + j] * (gx if a == 0 else gy)
    for e in range(I[t.mem_off + k], I[t.mem_off + k + 1]):
        i = I[t.mem + e]
        h = cs[i, 0] * gy - cs[i, 1] * gx       # d(L cos, L sin)/d phi . (gx, gy)
        for z in range(I[t.nz_off + i], I[t.nz_off + i + 1]):
            j = I[t.nz + z]
            g[j] += F[t.segT + i * nq + j] * h


@njit(cache=True, error_model="numpy")
def point_hessian(F, I, t, cs, k, a, H, w):
    """H (nq, nq) += w * d^2 p_k[a] / dq^2 (cs from ``points``)."""
    nq, ns = t.nq, t.nseg
    for i in range(ns):
        if F[t.ptS + k * ns + i] != 0.0:
            e = w * cs[i, a]                 # L_i cos (a = 0) or L_i sin (a = 1)
            for j in range(nq):
                Tij = F[t.segT + i * nq + j]
                if Tij != 0.0:
                    for l in range(nq):
                        H[j, l] -= e * Tij * F[t.segT + i * nq + l]
