"""Khatib's artificial potential field (1986) on the thesis's terms:

    U = k_att F + sum_i phi(rho_i),
    phi(rho) = eta / 2 (1 / rho - 1 / rho0)^2 for rho < rho0, else 0,

F the thesis's attraction and rho_i the clearance of margin W_i: the margin
itself for a bound (W = s (g(X_f) - c) is already a distance or an angle),
and for a distance W = side / 2 (|d|^2 - r^2) the Euclidean clearance
rho = side (|d| - r), so that drho/dW = 1 / |d| and
d^2 rho / dW^2 = -side / |d|^3. The law u = -alpha v - A^T grad U descends
it as the thesis's descends P (lyapmj.core.control); only the potential
differs. k_att, eta and rho0 are the law's gains (``Tab.law_g``).
"""

from __future__ import annotations

import math

from numba import njit

from lyapmj.core.closest import nearest_of, weight
from lyapmj.core.margins import bound, distance, ends


@njit(cache=True, error_model="numpy", inline="always")
def gains(F, t):
    """(k_att, eta, rho0)."""
    return F[t.law_g], F[t.law_g + 1], F[t.law_g + 2]


@njit(cache=True, error_model="numpy", inline="always")
def phi(rho, eta, rho0):
    """(phi, dphi/drho, d^2 phi/drho^2) at the clearance rho (> 0)."""
    if rho >= rho0:
        return 0.0, 0.0, 0.0
    a = 1.0 / rho - 1.0 / rho0
    return 0.5 * eta * a * a, -eta * a / (rho * rho), eta * (1.0 / rho ** 4 + 2.0 * a / rho ** 3)


@njit(cache=True, error_model="numpy", inline="always")
def clearance(F, t, j, w):
    """Distance j's (rho, drho/dW, d^2 rho/dW^2) from its W. At d = 0 (a
    point at the centre it must stay near) rho has a kink: its subgradient 0
    is taken, as sign(0) = 0 for the bounds."""
    side = F[t.c_side + j]
    d = math.sqrt(max(F[t.c_r2 + j] + 2.0 * side * w, 0.0))
    if d == 0.0:
        return -side * math.sqrt(F[t.c_r2 + j]), 0.0, 0.0
    return side * (d - math.sqrt(F[t.c_r2 + j])), 1.0 / d, -side / (d * d * d)


@njit(cache=True, error_model="numpy", inline="always")
def repulsion(F, I, t, q, pos, W, gR, Gp):
    """sum_i phi(rho_i), returned; W (m); its gradient through the coordinates
    into gR (nq) and through the points into Gp (npts, 2) (as ``barrier``)."""
    _, eta, rho0 = gains(F, t)
    n2 = 2 * t.npts
    R = 0.0
    gR[:] = 0.0
    Gp[:] = 0.0
    for j in range(t.nb):
        f = I[t.b_idx + j]
        w, slope = bound(F, t, j, q[f - n2] if f >= n2 else pos[f >> 1, f & 1])
        W[I[t.b_out + j]] = w
        p, dp, _ = phi(w, eta, rho0)
        R += p
        if f >= n2:
            gR[f - n2] += dp * slope
        else:
            Gp[f >> 1, f & 1] += dp * slope
    for j in range(t.nc):
        dx, dy, sp, tp, _, _, _ = nearest_of(ends(F, I, t, j, pos))
        w = distance(F, t, j, dx * dx + dy * dy)
        W[I[t.c_out + j]] = w
        rho, drho, _ = clearance(F, t, j, w)
        p, dp, _ = phi(rho, eta, rho0)
        R += p
        cw = dp * drho * F[t.c_side + j]            # dphi/dW times dW/d(d)'s side
        for n in range(4):
            mv = F[t.c_mov + 4 * j + n]
            if mv == 0.0:
                continue
            c = cw * mv * weight(n, sp, tp)
            k = I[t.c_pts + 4 * j + n]
            Gp[k, 0] += c * dx
            Gp[k, 1] += c * dy
    return R


@njit(cache=True, error_model="numpy", inline="always")
def term_weights(F, t, j, w):
    """Margin j's (bounds first, then distances) share of Hess U per grad W grad W^T
    and per Hess W: d^2 phi / dW^2 and d phi / dW."""
    _, eta, rho0 = gains(F, t)
    if j < t.nb:
        _, dp, d2p = phi(w, eta, rho0)
        return d2p, dp
    rho, a, b = clearance(F, t, j - t.nb, w)
    _, dp, d2p = phi(rho, eta, rho0)
    return d2p * a * a + dp * b, dp * a
