"""The Hessian of P, analytic: for the Jacobian of the reference's
right-hand side (implicit steps near a barrier).

    Hess P = S Hess F + grad F grad S^T + grad S grad F^T + F Hess S,
    S = 1 + sum beta / W,  grad S = -sum beta grad W / W^2,
    Hess S = sum beta (2 grad W grad W^T / W^3 - Hess W / W^2),

W and grad W from ``margins.margin_rows``; Hess W from the chain's second
derivatives and, for a distance, the closest pair's (``closest.distance_hessian``).
For the artificial potential field (``apf``), U = k_att F + sum phi(rho_i):

    Hess U = k_att Hess F + sum (phi_WW grad W grad W^T + phi_W Hess W),

phi_W and phi_WW its derivatives in W (``apf.term_weights``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from lyapmj.core.apf import clearance, gains, phi, term_weights
from lyapmj.core.closest import closest, congruence, distance_hessian, weight
from lyapmj.core.geometry import point_hessian, points
from lyapmj.core.margins import bound_value, ends, margin_rows
from lyapmj.core.potential import share
from lyapmj.core.tables import APF, CBF_QP


@njit(cache=True, error_model="numpy")
def _outer_add(H, a, b, w):
    """H += w a b^T."""
    for i in range(len(a)):
        for j in range(len(b)):
            H[i, j] += w * a[i] * b[j]


@njit(cache=True, error_model="numpy")
def _attraction_hessian(F, I, t, pos, jac, cs, q, gF, HF):
    """F, returned; grad F into gF and Hess F into HF (both zeroed here)."""
    n2, nq = 2 * t.npts, t.nq
    gF[:] = 0.0
    HF[:] = 0.0
    Fv = 0.0
    gx = np.empty(nq)
    for j in range(t.na):
        f = I[t.f_idx + j]
        val, w = share((q[f - n2] if f >= n2 else pos[f >> 1, f & 1]) - F[t.f_t + j], F[t.f_abs + j] != 0.0)
        Fv += val
        gx[:] = 0.0                                  # grad X_f
        if f >= n2:
            gx[f - n2] = 1.0
        else:
            gx[:] = jac[f >> 1, f & 1]
            point_hessian(F, I, t, cs, f >> 1, f & 1, HF, w)
        if F[t.f_abs + j] == 0.0:
            _outer_add(HF, gx, gx, 1.0)             # d^2 (e^2 / 2) = grad e grad e^T + e Hess e
        gF += w * gx
    return Fv


@njit(cache=True, error_model="numpy", inline="always")
def ends_into(F, I, t, j, pos, E):
    """The four ends [a, b, c, e] of distance j into E (4, 2)."""
    x = ends(F, I, t, j, pos)
    for n in range(4):
        E[n, 0], E[n, 1] = x[2 * n], x[2 * n + 1]


@njit(cache=True, error_model="numpy", inline="always")
def _margin_hessian(F, I, t, chain, j, scratch):
    """Hess W of margin j (bounds first, then distances) into scratch's HW
    (zeroed here); returns (its place, beta). chain: (pos, jac, cs) from
    ``points``; scratch: HW (nq, nq), E (4, 2), H8 (8, 8), Jn (8, nq)."""
    pos, jac, cs = chain
    HW, E, H8, Jn = scratch
    n2 = 2 * t.npts
    HW[:] = 0.0
    if j < t.nb:
        f = I[t.b_idx + j]
        if f < n2:                               # a coordinate's second derivative is 0
            _, gb = bound_value(pos[f >> 1, f & 1], F[t.b_s + j], F[t.b_c + j], F[t.b_abs + j] != 0.0)
            point_hessian(F, I, t, cs, f >> 1, f & 1, HW, gb)
        return I[t.b_out + j], F[t.b_beta + j]
    c = j - t.nb
    ends_into(F, I, t, c, pos, E)
    dx, dy, s, tt, k, par, crossing = closest(E)
    side = F[t.c_side + c]
    distance_hessian(E, k, par, crossing, H8)
    Jn[:] = 0.0                                  # d E / d q of the four ends
    for n in range(4):
        mv = F[t.c_mov + 4 * c + n]
        if mv == 0.0:
            continue
        p = I[t.c_pts + 4 * c + n]
        wt = side * mv * weight(n, s, tt)
        for a in range(2):
            Jn[2 * n + a] = mv * jac[p, a]
            point_hessian(F, I, t, cs, p, a, HW, wt * (dx if a == 0 else dy))
    congruence(Jn, H8, HW, side)
    return I[t.c_out + c], F[t.c_beta + c]


@njit(cache=True, error_model="numpy")
def potential_hessian(F, I, t, q):
    """P, grad P (nq), Hess P (nq, nq), W (m)."""
    nq = t.nq
    pos, jac, cs = np.empty((t.npts, 2)), np.empty((t.npts, 2, nq)), np.empty((t.nseg, 2))
    points(F, I, t, q, pos, jac, cs)
    gF, HF = np.empty(nq), np.empty((nq, nq))
    Fv = _attraction_hessian(F, I, t, pos, jac, cs, q, gF, HF)
    W, dW = np.empty(t.m), np.empty((t.m, nq))
    margin_rows(F, I, t, q, pos, cs, W, dW)
    HW = np.empty((nq, nq))
    scratch = (HW, np.empty((4, 2)), np.empty((8, 8)), np.zeros((8, nq)))
    if t.law == APF:
        return _field_hessian(F, I, t, (pos, jac, cs), (Fv, gF, HF), (W, dW), scratch)
    if t.law == CBF_QP:                            # a CBF-QP's potential: the attraction alone
        return Fv, gF, HF, W
    S = 1.0
    gS, HS = np.zeros(nq), np.zeros((nq, nq))
    for j in range(t.nb + t.nc):
        i, beta = _margin_hessian(F, I, t, (pos, jac, cs), j, scratch)
        w, gW = W[i], dW[i]
        S += beta / w
        gS -= beta / (w * w) * gW
        _outer_add(HS, gW, gW, 2.0 * beta / (w * w * w))
        HS -= beta / (w * w) * HW
    gP = gF * S + Fv * gS
    HP = S * HF + Fv * HS
    _outer_add(HP, gF, gS, 1.0)
    _outer_add(HP, gS, gF, 1.0)
    return Fv * S, gP, HP, W


@njit(cache=True, error_model="numpy")
def _field_hessian(F, I, t, chain, att, rows, scratch):
    """U, grad U, Hess U, W of the artificial potential field."""
    Fv, gF, HF = att
    W, dW = rows
    k, _, _ = gains(F, t)
    U, gU, HU = k * Fv, k * gF, k * HF
    HW = scratch[0]
    for j in range(t.nb + t.nc):
        i, _ = _margin_hessian(F, I, t, chain, j, scratch)
        from_grad, from_hess = term_weights(F, t, j, W[i])
        if from_grad == 0.0 and from_hess == 0.0:
            continue                              # beyond rho0
        _outer_add(HU, dW[i], dW[i], from_grad)
        HU += from_hess * HW
        gU += from_hess * dW[i]
    U += _repulsion_value(F, I, t, W)
    return U, gU, HU, W


@njit(cache=True, error_model="numpy")
def _repulsion_value(F, I, t, W):
    """sum phi(rho_i) from the margins W."""
    _, eta, rho0 = gains(F, t)
    R = 0.0
    for j in range(t.nb + t.nc):
        i = I[t.b_out + j] if j < t.nb else I[t.c_out + j - t.nb]
        rho = W[i] if j < t.nb else clearance(F, t, j - t.nb, W[i])[0]
        R += phi(rho, eta, rho0)[0]
    return R
