"""The potential of Ali (2006) eq. (2.9), P = F S, S = 1 + sum_i beta_i / W_i,
and its gradient; or, where the tables' law says so, Khatib's artificial
potential field U = k_att F + sum_i phi(rho_i) on the same terms (``apf``).

F attracts: the sum over attracted features of 1/2 e^2 or |e|, e = X_f - target.
grad P = S grad F + F grad S; the points' parts of both are gathered point by
point and pulled back to the coordinates once per point (reverse mode): the
controller builds no Jacobian, half the cost of a dual arm's state.
"""

from __future__ import annotations

from numba import njit

from lyapmj.core.apf import gains, repulsion
from lyapmj.core.geometry import place, pull_point
from lyapmj.core.margins import barrier, margin_values
from lyapmj.core.tables import APF, CBF_QP


@njit(cache=True, error_model="numpy", inline="always")
def share(e, absolute):
    """One attracted axis's share of F and its slope: (|e|, sign e) or (e^2 / 2, e)."""
    if absolute:
        return abs(e), (1.0 if e > 0 else -1.0 if e < 0 else 0.0)
    return 0.5 * e * e, e


@njit(cache=True, error_model="numpy", inline="always")
def attraction(F, I, t, q, pos, gF, Gf):
    """F, returned; grad F's share through the coordinates into gF (nq) and
    d F / d pos into Gf (npts, 2), for the caller to pull back."""
    n2 = 2 * t.npts
    Fv = 0.0
    gF[:] = 0.0
    Gf[:] = 0.0
    for j in range(t.na):
        f = I[t.f_idx + j]
        val, w = share((q[f - n2] if f >= n2 else pos[f >> 1, f & 1]) - F[t.f_t + j], F[t.f_abs + j] != 0.0)
        Fv += val
        if f >= n2:
            gF[f - n2] += w
        else:
            Gf[f >> 1, f & 1] += w
    return Fv


@njit(cache=True, error_model="numpy", inline="always")
def potential(F, I, t, q, pos, cs, G, W, gP, gS):
    """P, returned; grad P into gP (nq); W into W (m). pos, cs, G (2, npts, 2)
    and gS (nq) are scratch. Meaningful only where every W > 0 (callers
    check W)."""
    place(F, I, t, q, pos, cs, False)
    Gp, Gf = G[0], G[1]                          # d(1 - S)/d pos and d F / d pos
    Fv = attraction(F, I, t, q, pos, gP, Gf)
    if t.law == APF:
        return _field(F, I, t, q, (pos, cs), W, (gP, gS, Gp, Gf), Fv)
    if t.law == CBF_QP:                            # a CBF-QP's: the attraction alone (its nominal's)
        margin_values(F, I, t, q, pos, W)
        for z in range(t.nup):
            k = I[t.use_pt + z]
            pull_point(F, I, t, cs, k, Gf[k, 0], Gf[k, 1], gP)
        return Fv
    S = barrier(F, I, t, q, pos, W, gS, Gp)
    for i in range(t.nq):
        gP[i] = gP[i] * S - Fv * gS[i]
    for z in range(t.nup):
        k = I[t.use_pt + z]
        for a in range(2):                       # Gf becomes the point's whole gradient
            Gf[k, a] = Gf[k, a] * S - Fv * Gp[k, a]
        pull_point(F, I, t, cs, k, Gf[k, 0], Gf[k, 1], gP)
    return Fv * S


@njit(cache=True, error_model="numpy", inline="always")
def _field(F, I, t, q, chain, W, grads, Fv):
    """U = k_att F + sum phi(rho_i), returned, from F's parts (gU and Gf of
    ``grads`` hold grad F's; gR and Gp are scratch); grad U into gU.
    ``chain``: (pos, cs)."""
    pos, cs = chain
    gU, gR, Gp, Gf = grads
    k, _, _ = gains(F, t)
    R = repulsion(F, I, t, q, pos, W, gR, Gp)
    for i in range(t.nq):
        gU[i] = k * gU[i] + gR[i]
    for z in range(t.nup):
        p = I[t.use_pt + z]
        pull_point(F, I, t, cs, p, k * Gf[p, 0] + Gp[p, 0], k * Gf[p, 1] + Gp[p, 1], gU)
    return k * Fv + R
