"""The closest pair of two planar segments, and its derivatives: the geometry
of every distance margin (a point or a link against a centre, a point,
another link or the bar). Compiled; the margins call it for every distance.

Ends are given as E (4, 2) = [a, b, c, e]: the segments [a, b] (the robot's
link; a point where a = b) and [c, e] (the obstacle; a centre where c = e).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, error_model="numpy", inline="always")
def weight(n, s, t):
    """The envelope weight of end n of the closest pair p = a + s (b - a),
    o = c + t (e - c): d(1/2 |p - o|^2)/d(end n) = weight * (p - o), with no
    derivative of s or t (at an interior minimum the derivative along s
    vanishes, at an end s is constant), continuous as s or t passes an end.
    Where the closest pair is not unique (parallel links) this is one element
    of the subdifferential."""
    return (1.0 - s) if n == 0 else s if n == 1 else -(1.0 - t) if n == 2 else -t


@njit(cache=True, error_model="numpy", inline="always")
def _onto(k):
    return 2 if k < 2 else 0        # the start of the other segment of end k


@njit(cache=True, error_model="numpy", inline="always")
def _far(k):
    return 3 if k < 2 else 1        # ... and its far end


@njit(cache=True, error_model="numpy", inline="always")
def _onto_segment(px, py, ox, oy, fx, fy):
    """End p projected onto the segment [o, f]: (dx, dy, par, side, d2), d = p
    minus its projection, par its parameter on [o, f], side the cross product
    that says which side of the segment's line p lies on."""
    ux, uy = fx - ox, fy - oy
    rx, ry = px - ox, py - oy
    L = ux * ux + uy * uy
    par = min(1.0, max(0.0, (rx * ux + ry * uy) / (L if L > 0 else 1.0)))
    dx, dy = rx - par * ux, ry - par * uy
    return dx, dy, par, ux * ry - uy * rx, dx * dx + dy * dy


@njit(cache=True, error_model="numpy", inline="always")
def nearest(ax, ay, bx, by, cx, cy, ex, ey):
    """``closest`` of the ends given as numbers: the form the margins' term
    loops inline, which keeps every end in a register."""
    d0x, d0y, p0, s0, q0 = _onto_segment(ax, ay, cx, cy, ex, ey)    # k = 0: a onto [c, e]
    d1x, d1y, p1, s1, q1 = _onto_segment(bx, by, cx, cy, ex, ey)    # k = 1: b onto [c, e]
    d2x, d2y, p2, s2, q2 = _onto_segment(cx, cy, ax, ay, bx, by)    # k = 2: c onto [a, b]
    d3x, d3y, p3, s3, q3 = _onto_segment(ex, ey, ax, ay, bx, by)    # k = 3: e onto [a, b]
    best, kb, bx_, by_, bp = np.inf, 0, 0.0, 0.0, 0.0
    if q0 < best:
        best, kb, bx_, by_, bp = q0, 0, d0x, d0y, p0
    if q1 < best:
        best, kb, bx_, by_, bp = q1, 1, d1x, d1y, p1
    if q2 < best:
        best, kb, bx_, by_, bp = q2, 2, d2x, d2y, p2
    if q3 < best:
        best, kb, bx_, by_, bp = q3, 3, d3x, d3y, p3
    crossing = (s0 * s1 < 0) & (s2 * s3 < 0)
    sign = 0.0 if crossing else (-1.0 if kb >= 2 else 1.0)
    s = 0.0 if kb == 0 else 1.0 if kb == 1 else bp
    tt = 0.0 if kb == 2 else 1.0 if kb == 3 else bp
    return sign * bx_, sign * by_, s, tt, kb, bp, crossing


@njit(cache=True, error_model="numpy", inline="always")
def nearest_of(x):
    """``nearest`` of the ends as one tuple x = (a.x, a.y, b.x, b.y, c.x, c.y, e.x, e.y)."""
    return nearest(x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7])


@njit(cache=True, error_model="numpy", inline="always")
def closest(E):
    """The closest pair p = a + s (b - a), o = c + t (e - c) of the segments
    [a, b] and [c, e] (E = [a, b, c, e]); returns (dx, dy, s, t, k, par, crossing)
    with d = p - o. In the plane, segments that do not cross are closest at an
    end of one of them: the best of four end-to-segment projections (k = which
    end, par its parameter on the other segment). Crossing segments: d = 0."""
    return nearest(E[0, 0], E[0, 1], E[1, 0], E[1, 1], E[2, 0], E[2, 1], E[3, 0], E[3, 1])


@njit(cache=True, error_model="numpy")
def congruence(M, Hm, H, w):
    """H += w M^T Hm M."""
    r, c = M.shape
    for i in range(c):
        for j in range(c):
            acc = 0.0
            for a in range(r):
                if M[a, i] != 0.0:
                    for b in range(r):
                        acc += M[a, i] * Hm[a, b] * M[b, j]
            H[i, j] += w * acc


@njit(cache=True, error_model="numpy")
def distance_hessian(E, k, par, crossing, H):
    """H (8, 8) = d^2 (1/2 |d|^2) / dE^2 over the ends' coordinates
    [a.x, a.y, b.x, ..., e.y], for the configuration ``closest`` chose."""
    H[:] = 0.0
    if crossing:
        return
    o, f = _onto(k), _far(k)
    ux, uy = E[f, 0] - E[o, 0], E[f, 1] - E[o, 1]
    L = ux * ux + uy * uy
    if L <= 0.0 or par <= 0.0 or par >= 1.0:
        # point to point: the end and the nearer end of the other segment
        q = o if (L <= 0.0 or par <= 0.0) else f
        for a in range(2):
            H[2 * k + a, 2 * k + a] += 1.0
            H[2 * q + a, 2 * q + a] += 1.0
            H[2 * k + a, 2 * q + a] -= 1.0
            H[2 * q + a, 2 * k + a] -= 1.0
        return
    # the end against the other segment's interior: 1/2 |d|^2 = z^2 / (2 L),
    # z = R x U, R = end - o, U = f - o
    rx, ry = E[k, 0] - E[o, 0], E[k, 1] - E[o, 1]
    z = rx * uy - ry * ux
    gz = np.array([uy, -ux, -ry, rx])             # dz / d(R, U)
    gL = np.array([0.0, 0.0, 2 * ux, 2 * uy])     # dL / d(R, U)
    Hz = np.zeros((4, 4))
    Hz[0, 3] = Hz[3, 0] = 1.0
    Hz[1, 2] = Hz[2, 1] = -1.0
    HRU = np.empty((4, 4))
    for i in range(4):
        for j in range(4):
            HRU[i, j] = (gz[i] * gz[j] / L + z / L * Hz[i, j]
                         - z / (L * L) * (gz[i] * gL[j] + gL[i] * gz[j])
                         + z * z / (L ** 3) * gL[i] * gL[j])
    HRU[2, 2] -= z * z / (L * L)                  # - z^2 / (2 L^2) * Hess L, Hess L = 2 I
    HRU[3, 3] -= z * z / (L * L)
    # (R, U) = M E: R = E_k - E_o, U = E_f - E_o
    M = np.zeros((4, 8))
    for a in range(2):
        M[a, 2 * k + a] += 1.0
        M[a, 2 * o + a] -= 1.0
        M[2 + a, 2 * f + a] += 1.0
        M[2 + a, 2 * o + a] -= 1.0
    congruence(M, HRU, H, 1.0)
