"""The margins W_i > 0 of D(V), and the barrier S = 1 + sum beta_i / W_i.

Over the features X = [p0.x, p0.y, p1.x, ..., q0, q1, ...] (feature f is
``pos[f >> 1, f & 1]`` below 2 npts, else ``q[f - 2 npts]``):

* a bound W = s (g(X_f) - c), g the identity or |.| (W1..W16 of Table 2.1);
* a distance W = side / 2 (|d|^2 - r^2) with d = p - o the closest pair of
  the segments [a, b] and [c, e] (a point is a segment of length 0; a fixed
  centre an end that does not move): W17 and the whole-body margins.

Three uses, one function each: the values alone (``margin_values``), each
grad W_i (``margin_rows``: the Hessian, the goals, the metrics), and S with
its gradient (``barrier``: the controller's P). A gradient with respect to a
point is gathered point by point, for the caller to pull back once
(``geometry.pull_point``).

The helpers of the term loops hand numbers back, not arrays on: an inlined
helper that passes an array to another costs reference counts in the loop,
several times a term's arithmetic.
"""

from __future__ import annotations

from numba import njit

from lyapmj.core.closest import nearest_of, weight
from lyapmj.core.geometry import pull_point


@njit(cache=True, error_model="numpy", inline="always")
def bound_value(x, s, c, absolute):
    """(W, dW/dx) of a bound W = s (g(x) - c), g the identity or |.|."""
    if absolute:
        return s * (abs(x) - c), s * (1.0 if x > 0 else -1.0 if x < 0 else 0.0)
    return s * (x - c), s
# d|x|/dx is taken as sign(x) with sign(0) = 0: the subgradient that leaves a
# state resting exactly on the kink without a push either way.


@njit(cache=True, error_model="numpy", inline="always")
def bound(F, t, j, x):
    """Bound j at its feature's value x: (W, dW/dx)."""
    return bound_value(x, F[t.b_s + j], F[t.b_c + j], F[t.b_abs + j] != 0.0)


@njit(cache=True, error_model="numpy", inline="always")
def end(F, I, t, j, n):
    """End n of distance j: (robot point, its moving flag, the fixed
    position): the end is mv * pos[point] + fixed."""
    o = t.c_fix + 8 * j + 2 * n
    return I[t.c_pts + 4 * j + n], F[t.c_mov + 4 * j + n], F[o], F[o + 1]


@njit(cache=True, error_model="numpy", inline="always")
def ends(F, I, t, j, pos):
    """The four ends [a, b, c, e] of distance j, as eight numbers (a.x, a.y, b.x, ...)."""
    p0, m0, f0x, f0y = end(F, I, t, j, 0)
    p1, m1, f1x, f1y = end(F, I, t, j, 1)
    p2, m2, f2x, f2y = end(F, I, t, j, 2)
    p3, m3, f3x, f3y = end(F, I, t, j, 3)
    return (m0 * pos[p0, 0] + f0x, m0 * pos[p0, 1] + f0y, m1 * pos[p1, 0] + f1x, m1 * pos[p1, 1] + f1y,
            m2 * pos[p2, 0] + f2x, m2 * pos[p2, 1] + f2y, m3 * pos[p3, 0] + f3x, m3 * pos[p3, 1] + f3y)


@njit(cache=True, error_model="numpy", inline="always")
def distance(F, t, j, d2):
    """Distance j's W from |d|^2."""
    return 0.5 * F[t.c_side + j] * (d2 - F[t.c_r2 + j])


@njit(cache=True, error_model="numpy", inline="always")
def margin_values(F, I, t, q, pos, W):
    """W (m) in report order, from the points (``geometry.place``)."""
    n2 = 2 * t.npts
    for j in range(t.nb):
        f = I[t.b_idx + j]
        w, _ = bound(F, t, j, q[f - n2] if f >= n2 else pos[f >> 1, f & 1])
        W[I[t.b_out + j]] = w
    for j in range(t.nc):
        dx, dy, _, _, _, _, _ = nearest_of(ends(F, I, t, j, pos))
        W[I[t.c_out + j]] = distance(F, t, j, dx * dx + dy * dy)


@njit(cache=True, error_model="numpy")
def margin_rows(F, I, t, q, pos, cs, W, dW):
    """W (m) and each grad W_i into dW (m, nq)."""
    n2 = 2 * t.npts
    for j in range(t.nb):
        f = I[t.b_idx + j]
        w, slope = bound(F, t, j, q[f - n2] if f >= n2 else pos[f >> 1, f & 1])
        i = I[t.b_out + j]
        W[i] = w
        g = dW[i]
        g[:] = 0.0
        if f >= n2:
            g[f - n2] += slope
        else:
            a = f & 1
            pull_point(F, I, t, cs, f >> 1, slope if a == 0 else 0.0, slope if a == 1 else 0.0, g)
    for j in range(t.nc):
        dx, dy, sp, tp, _, _, _ = nearest_of(ends(F, I, t, j, pos))
        i = I[t.c_out + j]
        W[i] = distance(F, t, j, dx * dx + dy * dy)
        g = dW[i]
        g[:] = 0.0
        side = F[t.c_side + j]
        for n in range(4):                      # each moving end's share
            mv = F[t.c_mov + 4 * j + n]
            if mv == 0.0:
                continue
            c = side * mv * weight(n, sp, tp)
            pull_point(F, I, t, cs, I[t.c_pts + 4 * j + n], c * dx, c * dy, g)


@njit(cache=True, error_model="numpy", inline="always")
def barrier(F, I, t, q, pos, W, gS, Gp):
    """S = 1 + sum beta_i / W_i, returned; W (m); sum beta_i grad W_i / W_i^2
    (the gradient of 1 - S) through the coordinates into gS (nq) and through
    the points into Gp (npts, 2)."""
    n2 = 2 * t.npts
    S = 1.0
    gS[:] = 0.0
    Gp[:] = 0.0
    for j in range(t.nb):
        f = I[t.b_idx + j]
        w, slope = bound(F, t, j, q[f - n2] if f >= n2 else pos[f >> 1, f & 1])
        W[I[t.b_out + j]] = w
        beta = F[t.b_beta + j]
        S += beta / w
        c = beta / (w * w) * slope
        if f >= n2:
            gS[f - n2] += c
        else:
            Gp[f >> 1, f & 1] += c
    for j in range(t.nc):
        dx, dy, sp, tp, _, _, _ = nearest_of(ends(F, I, t, j, pos))
        w = distance(F, t, j, dx * dx + dy * dy)
        W[I[t.c_out + j]] = w
        beta = F[t.c_beta + j]
        S += beta / w
        cw = beta / (w * w) * F[t.c_side + j]
        for n in range(4):
            mv = F[t.c_mov + 4 * j + n]
            if mv == 0.0:
                continue
            c = cw * mv * weight(n, sp, tp)
            p = I[t.c_pts + 4 * j + n]
            Gp[p, 0] += c * dx
            Gp[p, 1] += c * dy
    return S
