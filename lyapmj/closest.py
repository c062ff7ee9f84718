"""The closest pair of two planar segments, and its derivatives: the geometry
of every distance margin (a point or a link against a centre, a point,
another link or the bar). Compiled, inlined into the core's term loop.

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


# The rows of ``closest_all``'s array: the ends, then what it finds.
AX, AY, BX, BY, CX, CY, EX, EY, DX, DY, S_, T_, K_, PAR, CROSSING = range(15)
CLOSEST_ROWS = 15


@njit(cache=True, error_model="numpy", inline="always")
def _onto_end(px, py, ox, oy, ux, uy, L):
    """An end p projected onto the segment from o along u (L = |u|^2, 1
    where it is 0): (d = p - nearest, its square, the parameter, the side
    u x (p - o))."""
    rx, ry = px - ox, py - oy
    p = min(1.0, max(0.0, (rx * ux + ry * uy) / L))
    dx, dy = rx - p * ux, ry - p * uy
    return dx, dy, dx * dx + dy * dy, p, ux * ry - uy * rx


@njit(cache=True, error_model="numpy", inline="always")
def closest_all(Z, n):
    """The closest pair p = a + s (b - a), o = c + t (e - c) of the segments
    [a, b] and [c, e] of each column j < n of Z (the rows named above: the
    ends in, the rest out): d = p - o (DX, DY), S_, T_, K_ (which end), PAR
    (its parameter on the other segment) and CROSSING (1 where they cross:
    d = 0). In the plane, segments that do not cross are closest at an end
    of one of them: the best of four end-to-segment projections, the first
    of equals. Written without branches, one column at a time from rows of
    Z, so that the compiler does several columns at once (a dual arm's
    sixteen link pairs in a third of the time they take one by one)."""
    for j in range(n):
        ax, ay, bx, by = Z[AX, j], Z[AY, j], Z[BX, j], Z[BY, j]
        cx, cy, ex, ey = Z[CX, j], Z[CY, j], Z[EX, j], Z[EY, j]
        u1x, u1y, u2x, u2y = bx - ax, by - ay, ex - cx, ey - cy
        L1, L2 = u1x * u1x + u1y * u1y, u2x * u2x + u2y * u2y
        L1 = L1 if L1 > 0 else 1.0
        L2 = L2 if L2 > 0 else 1.0
        dx0, dy0, d0, p0, s0 = _onto_end(ax, ay, cx, cy, u2x, u2y, L2)
        dx1, dy1, d1, p1, s1 = _onto_end(bx, by, cx, cy, u2x, u2y, L2)
        dx2, dy2, d2, p2, s2 = _onto_end(cx, cy, ax, ay, u1x, u1y, L1)
        dx3, dy3, d3, p3, s3 = _onto_end(ex, ey, ax, ay, u1x, u1y, L1)
        c = d0 < np.inf                                   # (false only for NaN: d = 0 then, k = 0)
        best, k, bx_, by_, bp = (d0 if c else np.inf), 0.0, (dx0 if c else 0.0), (dy0 if c else 0.0), \
            (p0 if c else 0.0)
        c = d1 < best
        best, k, bx_, by_, bp = (d1 if c else best), (1.0 if c else k), (dx1 if c else bx_), \
            (dy1 if c else by_), (p1 if c else bp)
        c = d2 < best
        best, k, bx_, by_, bp = (d2 if c else best), (2.0 if c else k), (dx2 if c else bx_), \
            (dy2 if c else by_), (p2 if c else bp)
        c = d3 < best
        k, bx_, by_, bp = (3.0 if c else k), (dx3 if c else bx_), (dy3 if c else by_), (p3 if c else bp)
        crossing = (s0 * s1 < 0) & (s2 * s3 < 0)
        sign = 0.0 if crossing else (-1.0 if k >= 2 else 1.0)
        Z[DX, j] = sign * bx_
        Z[DY, j] = sign * by_
        # (not a chain of conditions: one keeps the compiler from doing the columns together)
        Z[S_, j] = bp if k >= 2 else k          # an end of [a, b] (k = 0, 1), else the projection's
        Z[T_, j] = bp if k < 2 else k - 2.0     # an end of [c, e] (k = 2, 3), else the projection's
        Z[K_, j] = k
        Z[PAR, j] = bp
        Z[CROSSING, j] = 1.0 if crossing else 0.0


@njit(cache=True, error_model="numpy")
def closest(E):
    """``closest_all`` of one pair, E = [a, b, c, e] (4, 2): (dx, dy, s, t,
    k, par, crossing)."""
    Z = np.empty((CLOSEST_ROWS, 1))
    for n in range(4):
        Z[2 * n, 0], Z[2 * n + 1, 0] = E[n, 0], E[n, 1]
    closest_all(Z, 1)
    return Z[DX, 0], Z[DY, 0], Z[S_, 0], Z[T_, 0], int(Z[K_, 0]), Z[PAR, 0], Z[CROSSING, 0] != 0.0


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
