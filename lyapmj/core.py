"""The compiled Lyapunov core: every number the scheme needs, from tables.

A scenario is data. ``lyapmj.scenario`` turns it into a robot (geometry) and a
potential (terms); ``Tables`` packs both into two flat arrays, one of floats
and one of integers, that fixed kernels read. No code is generated from a file:
every scenario runs through the same compiled functions, compiled once (and
cached on disk, so a second process does not compile again).

Robots as tables. Every robot of lyapmj is a planar chain: segment i has the
absolute angle phi_i = T_i . q + delta_i and length L_i, and point k is

    p_k(q) = base_k + Lin_k q + sum_i S_ki L_i (cos phi_i, sin phi_i),

so its Jacobian and Hessian follow by differentiating cos and sin once or
twice (an arm: the links; a platform: its pose plus the mount and the links;
a driven circle: Lin = I). dq/dt = A(q) v with A_rc = sum coef g(q_arg),
g one of 1, cos, sin, tan.

The potential, Ali (2006) eq. (2.9): P = F (1 + sum_i beta_i / W_i) over
the features X = [p0.x, p0.y, p1.x, ..., q0, q1, ...]:

* a bound W = s (g(X_f) - c), g the identity or |.| (W1..W16 of Table 2.1);
* a distance W = side / 2 (|d|^2 - r^2) with d = p - o the closest pair of
  the segments [a, b] and [c, e] (a point is a segment of length 0; a fixed
  centre an end that does not move): W17 and the whole-body margins;
* F = sum over attracted axes of 1/2 e^2 or |e|.

The controller, section 2.4.1: G = A(q)^T grad P, u = s(v) (-alpha v - G),
s(v) = 1 for K = 1/2 |v|^2 and |v| for K = sum |v_j| (section 2.6.1).

Derivatives are analytic: grad P for the controller, and the Hessian of P
for the Jacobian of the reference's right-hand side (implicit steps near a
barrier). tests/test_core.py checks both against finite differences.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit, prange

# g of an entry of A(q): A_rc += coef * g(q_arg)
A_CONST, A_COS, A_SIN, A_TAN = 0, 1, 2, 3
KINETIC_CODE = {"quadratic": 0, "abs": 1}

# ---------------------------------------------------------------- packing ----
# The sections of the two flat arrays, in order. Each float section is a
# C-ordered block; its shape is written in the integer header.
_FLOAT = ("segT", "segd", "segL", "ptS", "ptLin", "ptB", "acoef",
          "b_s", "b_c", "b_abs", "b_beta", "c_mov", "c_fix", "c_side", "c_r2", "c_beta",
          "f_t", "f_abs", "alpha")
_INT = ("aent", "b_idx", "b_out", "c_pts", "c_out", "f_idx")
_SIZES = ("nq", "nv", "npts", "nseg", "nb", "nc", "m", "kinetic")
_NHEAD = len(_SIZES) + 4 * (len(_FLOAT) + len(_INT))

Tab = namedtuple("Tab", _SIZES + _FLOAT + _INT)


class Tables:
    """The packed tables of one controller: ``F`` (floats) and ``I`` (ints)."""

    def __init__(self, *, chain, a_entries, nv, bounds, circles, attraction, alpha, kinetic):
        T, delta, L, S, lin, base = chain
        nq, npts, nseg = T.shape[1], S.shape[0], T.shape[0]
        ae = np.array([e[:4] for e in a_entries], dtype=np.int64).reshape(-1, 4)
        ac = np.array([e[4] for e in a_entries], dtype=float)
        b = bounds
        c = circles
        f = attraction
        blocks = {
            "segT": T, "segd": delta, "segL": L, "ptS": S, "ptLin": lin, "ptB": base, "acoef": ac,
            "b_s": b["s"], "b_c": b["c"], "b_abs": b["abs"], "b_beta": b["beta"],
            "c_mov": c["mov"], "c_fix": c["fix"], "c_side": c["side"], "c_r2": c["r2"], "c_beta": c["beta"],
            "f_t": f["t"], "f_abs": f["abs"], "alpha": alpha,
            "aent": ae, "b_idx": b["idx"], "b_out": b["out"], "c_pts": c["pts"], "c_out": c["out"],
            "f_idx": f["idx"],
        }
        sizes = dict(nq=nq, nv=nv, npts=npts, nseg=nseg, nb=len(b["s"]), nc=len(c["side"]),
                     m=len(b["s"]) + len(c["side"]), kinetic=KINETIC_CODE[kinetic])
        head = [sizes[k] for k in _SIZES]
        fl, it = [], []
        fo = io = 0
        for name in _FLOAT + _INT:
            a = np.ascontiguousarray(blocks[name], dtype=float if name in _FLOAT else np.int64)
            shape = (list(a.shape) + [1, 1, 1])[:3] if a.ndim else [1, 1, 1]
            off = fo if name in _FLOAT else io
            head += [off, *shape]
            if name in _FLOAT:
                fl.append(a.ravel())
                fo += a.size
            else:
                it.append(a.ravel())
                io += a.size
        self.F = np.concatenate(fl) if fo else np.zeros(0)
        ints = np.concatenate(it) if io else np.zeros(0, np.int64)
        self.I = np.concatenate([np.array(head, dtype=np.int64), ints]).astype(np.int64)
        self.nq, self.nv, self.npts, self.m = nq, nv, npts, sizes["m"]


@njit(cache=True)
def _block(I, k):
    return I[len(_SIZES) + 4 * k], I[len(_SIZES) + 4 * k + 1], I[len(_SIZES) + 4 * k + 2], \
        I[len(_SIZES) + 4 * k + 3]


@njit(cache=True)
def unpack(F, I):
    """The named views of the packed tables (no copies)."""
    ints = I[_NHEAD:]
    nF = len(_FLOAT)

    def f1(k):
        off, a, b, c = _block(I, k)
        return F[off:off + a]

    def f2(k):
        off, a, b, c = _block(I, k)
        return F[off:off + a * b].reshape((a, b))

    def f3(k):
        off, a, b, c = _block(I, k)
        return F[off:off + a * b * c].reshape((a, b, c))

    def i1(k):
        off, a, b, c = _block(I, nF + k)
        return ints[off:off + a]

    def i2(k):
        off, a, b, c = _block(I, nF + k)
        return ints[off:off + a * b].reshape((a, b))

    return Tab(I[0], I[1], I[2], I[3], I[4], I[5], I[6], I[7],
               f2(0), f1(1), f1(2), f2(3), f3(4), f2(5), f1(6),
               f1(7), f1(8), f1(9), f1(10), f2(11), f3(12), f1(13), f1(14), f1(15),
               f1(16), f1(17), f1(18),
               i2(0), i1(1), i1(2), i2(3), i1(4), i1(5))


# --------------------------------------------------------------- geometry ----

@njit(cache=True)
def points(t, q, pos, jac):
    """pos (npts, 2) and jac = d pos / d q (npts, 2, nq) at one q."""
    nq = t.nq
    cs = np.empty((t.nseg, 2))
    for i in range(t.nseg):
        phi = t.segd[i]
        for j in range(nq):
            phi += t.segT[i, j] * q[j]
        cs[i, 0] = t.segL[i] * math.cos(phi)
        cs[i, 1] = t.segL[i] * math.sin(phi)
    for k in range(t.npts):
        for a in range(2):
            s = t.ptB[k, a]
            for j in range(nq):
                s += t.ptLin[k, a, j] * q[j]
                jac[k, a, j] = t.ptLin[k, a, j]
            pos[k, a] = s
        for i in range(t.nseg):
            if t.ptS[k, i] != 0.0:
                pos[k, 0] += cs[i, 0]
                pos[k, 1] += cs[i, 1]
                for j in range(nq):
                    Tij = t.segT[i, j]
                    if Tij != 0.0:
                        jac[k, 0, j] -= Tij * cs[i, 1]
                        jac[k, 1, j] += Tij * cs[i, 0]
    return cs


@njit(cache=True)
def point_hessian(t, cs, k, a, H):
    """H (nq, nq) += d^2 p_k[a] / dq^2 (cs from ``points``)."""
    for i in range(t.nseg):
        if t.ptS[k, i] != 0.0:
            e = cs[i, a]                     # L_i cos (a = 0) or L_i sin (a = 1)
            for j in range(t.nq):
                if t.segT[i, j] != 0.0:
                    for l in range(t.nq):
                        H[j, l] -= e * t.segT[i, j] * t.segT[i, l]


@njit(cache=True)
def A_of(t, q, A):
    """A (nq, nv) at one q."""
    A[:] = 0.0
    for e in range(len(t.acoef)):
        r, c, g, x = t.aent[e, 0], t.aent[e, 1], t.aent[e, 2], t.aent[e, 3]
        val = 1.0 if g == A_CONST else math.cos(q[x]) if g == A_COS else math.sin(q[x]) if g == A_SIN \
            else math.tan(q[x])
        A[r, c] += t.acoef[e] * val


@njit(cache=True)
def dA_times(t, q, v, g, out):
    """out (nq, nq) += d(A(q) v)/dq, and with g (nq) given, returns (nv, nq)
    d(A^T g)/dq for fixed g."""
    dATg = np.zeros((t.nv, t.nq))
    for e in range(len(t.acoef)):
        r, c, kind, x = t.aent[e, 0], t.aent[e, 1], t.aent[e, 2], t.aent[e, 3]
        if kind == A_CONST:
            continue
        d = -math.sin(q[x]) if kind == A_COS else math.cos(q[x]) if kind == A_SIN \
            else 1.0 / math.cos(q[x]) ** 2
        d *= t.acoef[e]
        out[r, x] += d * v[c]
        dATg[c, x] += d * g[r]
    return dATg


# ------------------------------------------------------------- the margins ----

@njit(cache=True)
def _ends(t, j, pos, E):
    """The four ends [a, b, c, e] of distance term j, (4, 2)."""
    for n in range(4):
        p = t.c_pts[j, n]
        for a in range(2):
            E[n, a] = t.c_mov[j, n] * pos[p, a] + t.c_fix[j, n, a]


_ONTO = (2, 2, 0, 0)       # each end's other segment: its start ...
_FAR = (3, 3, 1, 1)        # ... and its far end


@njit(cache=True)
def closest(E):
    """The closest pair p = a + s (b - a), o = c + t (e - c) of the segments
    [a, b] and [c, e] (E = [a, b, c, e]); returns (dx, dy, s, t, k, par, crossing)
    with d = p - o. In the plane, segments that do not cross are closest at an
    end of one of them: the best of four end-to-segment projections (k = which
    end, par its parameter on the other segment). Crossing segments: d = 0."""
    best, kb = np.inf, 0
    Dx = np.empty(4)
    Dy = np.empty(4)
    par = np.empty(4)
    side = np.empty(4)
    for k in range(4):
        o, f = _ONTO[k], _FAR[k]
        ux, uy = E[f, 0] - E[o, 0], E[f, 1] - E[o, 1]
        rx, ry = E[k, 0] - E[o, 0], E[k, 1] - E[o, 1]
        L = ux * ux + uy * uy
        p = (rx * ux + ry * uy) / (L if L > 0 else 1.0)
        p = min(1.0, max(0.0, p))
        par[k] = p
        Dx[k], Dy[k] = rx - p * ux, ry - p * uy
        side[k] = ux * ry - uy * rx
        d2 = Dx[k] * Dx[k] + Dy[k] * Dy[k]
        if d2 < best:
            best, kb = d2, k
    crossing = side[0] * side[1] < 0 and side[2] * side[3] < 0
    sign = 0.0 if crossing else (-1.0 if kb >= 2 else 1.0)
    s = 0.0 if kb == 0 else 1.0 if kb == 1 else par[kb]
    tt = 0.0 if kb == 2 else 1.0 if kb == 3 else par[kb]
    return sign * Dx[kb], sign * Dy[kb], s, tt, kb, par[kb], crossing


@njit(cache=True)
def _distance_hessian(E, k, par, crossing, H):
    """H (8, 8) = d^2 (1/2 |d|^2) / dE^2 over the ends' coordinates
    [a.x, a.y, b.x, ..., e.y], for the configuration ``closest`` chose."""
    H[:] = 0.0
    if crossing:
        return
    o, f = _ONTO[k], _FAR[k]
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
    # the end against the segment's interior: 1/2 |d|^2 = z^2 / (2 L),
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
    H[:] = M.T @ HRU @ M


@njit(cache=True)
def _X(t, f, pos, q):
    """Feature f: a point's axis or a coordinate."""
    n2 = 2 * t.npts
    return q[f - n2] if f >= n2 else pos[f // 2, f % 2]


@njit(cache=True)
def _feature_grad(t, f, jac, g, w):
    """g (nq) += w * d X_f / dq."""
    n2 = 2 * t.npts
    if f >= n2:
        g[f - n2] += w
    else:
        k, a = f // 2, f % 2
        for j in range(t.nq):
            g[j] += w * jac[k, a, j]


@njit(cache=True)
def _feature_hess(t, cs, f, H, w):
    """H (nq, nq) += w * d^2 X_f / dq^2 (a coordinate's is 0)."""
    if f < 2 * t.npts and w != 0.0:
        Hk = np.zeros((t.nq, t.nq))
        point_hessian(t, cs, f // 2, f % 2, Hk)
        H += w * Hk


@njit(cache=True)
def _bound(t, j, pos, q):
    """(W, dW/dX_f) of bound j."""
    x = _X(t, t.b_idx[j], pos, q)
    if t.b_abs[j] != 0.0:
        return t.b_s[j] * (abs(x) - t.b_c[j]), t.b_s[j] * (1.0 if x > 0 else -1.0 if x < 0 else 0.0)
    return t.b_s[j] * (x - t.b_c[j]), t.b_s[j]
# d|x|/dx is taken as sign(x) with sign(0) = 0: the subgradient that leaves a
# state resting exactly on the kink without a push either way.


@njit(cache=True)
def _distance_grad(t, j, jac, dx, dy, s, tt, w, g):
    """g (nq) += w * grad (1/2 |d|^2): by the envelope argument d/da = (1 - s) d,
    d/db = s d, d/dc = -(1 - t) d, d/de = -t d, no derivative of s or t (at an
    interior minimum the derivative along s vanishes, at an end s is constant),
    continuous as s or t passes an end. Where the closest pair is not unique
    (parallel links) this is one element of the subdifferential."""
    wts = ((1.0 - s), s, -(1.0 - tt), -tt)
    for n in range(4):
        m = t.c_mov[j, n]
        if m == 0.0:
            continue
        p = t.c_pts[j, n]
        cw = w * m * wts[n]
        for i in range(t.nq):
            g[i] += cw * (dx * jac[p, 0, i] + dy * jac[p, 1, i])


@njit(cache=True)
def margins(t, q, pos, jac, W, dW, with_grad):
    """W (m) in report order and, ``with_grad``, grad W into dW (m, nq)."""
    E = np.empty((4, 2))
    for j in range(t.nb):
        i = t.b_out[j]
        W[i], gb = _bound(t, j, pos, q)
        if with_grad:
            dW[i, :] = 0.0
            _feature_grad(t, t.b_idx[j], jac, dW[i], gb)
    for j in range(t.nc):
        _ends(t, j, pos, E)
        dx, dy, s, tt, k, par, crossing = closest(E)
        i = t.c_out[j]
        W[i] = 0.5 * t.c_side[j] * (dx * dx + dy * dy - t.c_r2[j])
        if with_grad:
            dW[i, :] = 0.0
            _distance_grad(t, j, jac, dx, dy, s, tt, t.c_side[j], dW[i])


@njit(cache=True)
def attraction(t, q, pos, jac, gF):
    """F and grad F into gF (nq)."""
    Fv = 0.0
    gF[:] = 0.0
    for j in range(len(t.f_idx)):
        e = _X(t, t.f_idx[j], pos, q) - t.f_t[j]
        if t.f_abs[j] != 0.0:
            Fv += abs(e)
            w = 1.0 if e > 0 else -1.0 if e < 0 else 0.0
        else:
            Fv += 0.5 * e * e
            w = e
        _feature_grad(t, t.f_idx[j], jac, gF, w)
    return Fv


@njit(cache=True)
def potential(t, q, pos, jac, W, gP):
    """P; grad P into gP (nq), W into W (m):
    grad P = grad F (1 + sum beta/W) - F sum beta grad W / W^2.
    Meaningful only where every W > 0 (callers check W)."""
    points(t, q, pos, jac)
    Fv = attraction(t, q, pos, jac, gP)
    S = 1.0
    gS = np.zeros(t.nq)                          # sum beta_i grad W_i / W_i^2
    E = np.empty((4, 2))
    for j in range(t.nb):
        w, gb = _bound(t, j, pos, q)
        W[t.b_out[j]] = w
        S += t.b_beta[j] / w
        _feature_grad(t, t.b_idx[j], jac, gS, t.b_beta[j] / (w * w) * gb)
    for j in range(t.nc):
        _ends(t, j, pos, E)
        dx, dy, s, tt, k, par, crossing = closest(E)
        w = 0.5 * t.c_side[j] * (dx * dx + dy * dy - t.c_r2[j])
        W[t.c_out[j]] = w
        S += t.c_beta[j] / w
        _distance_grad(t, j, jac, dx, dy, s, tt, t.c_side[j] * t.c_beta[j] / (w * w), gS)
    for i in range(t.nq):
        gP[i] = gP[i] * S - Fv * gS[i]
    return Fv * S


@njit(cache=True)
def potential_hessian(t, q):
    """P, grad P (nq), Hess P (nq, nq), W (m):
    Hess P = S Hess F + grad F grad S^T + grad S grad F^T + F Hess S,
    S = 1 + sum beta/W, grad S = -sum beta grad W / W^2,
    Hess S = sum beta (2 grad W grad W^T / W^3 - Hess W / W^2)."""
    nq = t.nq
    pos = np.empty((t.npts, 2))
    jac = np.empty((t.npts, 2, nq))
    cs = points(t, q, pos, jac)
    gF = np.zeros(nq)
    HF = np.zeros((nq, nq))
    Fv = 0.0
    for j in range(len(t.f_idx)):
        f = t.f_idx[j]
        e = _X(t, f, pos, q) - t.f_t[j]
        gx = np.zeros(nq)
        _feature_grad(t, f, jac, gx, 1.0)
        if t.f_abs[j] != 0.0:
            Fv += abs(e)
            w = 1.0 if e > 0 else -1.0 if e < 0 else 0.0
        else:
            Fv += 0.5 * e * e
            w = e
            HF += np.outer(gx, gx)
        gF += w * gx
        _feature_hess(t, cs, f, HF, w)
    S = 1.0
    gS = np.zeros(nq)
    HS = np.zeros((nq, nq))
    W = np.empty(t.m)
    E = np.empty((4, 2))
    H8 = np.empty((8, 8))
    Jn = np.zeros((8, nq))                      # d E / d q of the four ends
    for j in range(t.nb + t.nc):
        gW = np.zeros(nq)
        HW = np.zeros((nq, nq))
        if j < t.nb:
            w, gb = _bound(t, j, pos, q)
            W[t.b_out[j]] = w
            beta = t.b_beta[j]
            _feature_grad(t, t.b_idx[j], jac, gW, gb)
            _feature_hess(t, cs, t.b_idx[j], HW, gb)
        else:
            c = j - t.nb
            _ends(t, c, pos, E)
            dx, dy, s, tt, k, par, crossing = closest(E)
            side = t.c_side[c]
            w = 0.5 * side * (dx * dx + dy * dy - t.c_r2[c])
            W[t.c_out[c]] = w
            beta = t.c_beta[c]
            _distance_grad(t, c, jac, dx, dy, s, tt, side, gW)
            _distance_hessian(E, k, par, crossing, H8)
            wts = ((1.0 - s), s, -(1.0 - tt), -tt)
            Jn[:] = 0.0
            for n in range(4):
                mv = t.c_mov[c, n]
                p = t.c_pts[c, n]
                for a in range(2):
                    Jn[2 * n + a] = mv * jac[p, a]
                    if mv != 0.0:
                        _feature_hess(t, cs, 2 * p + a, HW, side * mv * wts[n] * (dx if a == 0 else dy))
            HW += side * (Jn.T @ H8 @ Jn)
        S += beta / w
        gS -= beta / (w * w) * gW
        HS += beta * (2.0 / (w * w * w) * np.outer(gW, gW) - HW / (w * w))
    gP = gF * S + Fv * gS
    HP = S * HF + np.outer(gF, gS) + np.outer(gS, gF) + Fv * HS
    return Fv * S, gP, HP, W


# ------------------------------------------------------------ the control ----

@njit(cache=True)
def control(t, q, v, pos, jac, W, gP, A, u):
    """u into u (nv), A into A (nq, nv); returns (V, P).
    u = s(v) (-alpha v - A^T grad P), V = K(v) + P."""
    P = potential(t, q, pos, jac, W, gP)
    A_of(t, q, A)
    K = 0.0
    for c in range(t.nv):
        G = 0.0
        for r in range(t.nq):
            G += A[r, c] * gP[r]
        u[c] = -t.alpha[c] * v[c] - G
        if t.kinetic == 1:
            u[c] *= abs(v[c])
            K += abs(v[c])
        else:
            K += 0.5 * v[c] * v[c]
    return K + P, P


@njit(cache=True, parallel=True)
def _control_par(F, I, Q, Vl, P, V, W, U, G, A):
    t = unpack(F, I)
    for b in prange(Q.shape[0]):
        pos = np.empty((t.npts, 2))
        jac = np.empty((t.npts, 2, t.nq))
        gP = np.empty(t.nq)
        V[b], P[b] = control(t, Q[b], Vl[b], pos, jac, W[b], gP, A[b], U[b])
        for c in range(t.nv):
            s = 0.0
            for r in range(t.nq):
                s += A[b, r, c] * gP[r]
            G[b, c] = s


@njit(cache=True)
def _control_seq(F, I, Q, Vl, P, V, W, U, G, A):
    t = unpack(F, I)
    pos = np.empty((t.npts, 2))
    jac = np.empty((t.npts, 2, t.nq))
    gP = np.empty(t.nq)
    for b in range(Q.shape[0]):
        V[b], P[b] = control(t, Q[b], Vl[b], pos, jac, W[b], gP, A[b], U[b])
        for c in range(t.nv):
            s = 0.0
            for r in range(t.nq):
                s += A[b, r, c] * gP[r]
            G[b, c] = s


PARALLEL_FROM = 256      # batches this large are spread over the cores


def control_batch(tab: Tables, Q, Vl):
    """V, u, G, W, P, A for a batch (B, nq), (B, nv)."""
    Q = np.ascontiguousarray(Q, dtype=float)
    Vl = np.ascontiguousarray(Vl, dtype=float)
    B = Q.shape[0]
    P, V = np.empty(B), np.empty(B)
    W, U = np.empty((B, tab.m)), np.empty((B, tab.nv))
    G, A = np.empty((B, tab.nv)), np.empty((B, tab.nq, tab.nv))
    (_control_par if B >= PARALLEL_FROM else _control_seq)(tab.F, tab.I, Q, Vl, P, V, W, U, G, A)
    return {"V": V, "u": U, "G": G, "W": W, "P": P, "A": A}


@njit(cache=True)
def _u_one(F, I, q, v, u):
    t = unpack(F, I)
    pos = np.empty((t.npts, 2))
    jac = np.empty((t.npts, 2, t.nq))
    W = np.empty(t.m)
    gP = np.empty(t.nq)
    A = np.empty((t.nq, t.nv))
    return control(t, q, v, pos, jac, W, gP, A, u)[0]


def u_one(tab: Tables, q, v):
    """u (nv,) at one state: the policy's call (about a microsecond)."""
    u = np.empty(tab.nv)
    _u_one(tab.F, tab.I, np.ascontiguousarray(q, dtype=float), np.ascontiguousarray(v, dtype=float), u)
    return u


@njit(cache=True)
def _geometry(F, I, Q, pos, jac, A, W, dW, with_margins):
    t = unpack(F, I)
    for b in range(Q.shape[0]):
        points(t, Q[b], pos[b], jac[b])
        A_of(t, Q[b], A[b])
        if with_margins:
            margins(t, Q[b], pos[b], jac[b], W[b], dW[b], True)


def geometry(tab: Tables, Q, with_margins=False):
    """pos (B, npts, 2), jac (B, npts, 2, nq), A (B, nq, nv), and with
    ``with_margins`` W (B, m), grad W (B, m, nq)."""
    Q = np.ascontiguousarray(np.atleast_2d(Q), dtype=float)
    B = Q.shape[0]
    pos, jac = np.empty((B, tab.npts, 2)), np.empty((B, tab.npts, 2, tab.nq))
    A = np.empty((B, tab.nq, tab.nv))
    k = B if with_margins else 0
    W, dW = np.empty((k, tab.m)), np.empty((k, tab.m, tab.nq))
    _geometry(tab.F, tab.I, Q, pos, jac, A, W, dW, with_margins)
    return pos, jac, A, W, dW


@njit(cache=True)
def _attraction_batch(F, I, Q, Fv, gF):
    t = unpack(F, I)
    pos = np.empty((t.npts, 2))
    jac = np.empty((t.npts, 2, t.nq))
    for b in range(Q.shape[0]):
        points(t, Q[b], pos, jac)
        Fv[b] = attraction(t, Q[b], pos, jac, gF[b])


def attraction_batch(tab: Tables, Q):
    Q = np.ascontiguousarray(np.atleast_2d(Q), dtype=float)
    Fv, gF = np.empty(len(Q)), np.empty((len(Q), tab.nq))
    _attraction_batch(tab.F, tab.I, Q, Fv, gF)
    return Fv, gF


@njit(cache=True)
def _hessian_batch(F, I, Q, P, gP, HP):
    t = unpack(F, I)
    for b in range(Q.shape[0]):
        P[b], gP[b], HP[b], _ = potential_hessian(t, Q[b])


def hessian_batch(tab: Tables, Q):
    """P (B,), grad P (B, nq), Hess P (B, nq, nq)."""
    Q = np.ascontiguousarray(np.atleast_2d(Q), dtype=float)
    B = len(Q)
    P, gP, HP = np.empty(B), np.empty((B, tab.nq)), np.empty((B, tab.nq, tab.nq))
    _hessian_batch(tab.F, tab.I, Q, P, gP, HP)
    return P, gP, HP


# ------------------------------------------------ the reference's equations --
# The state z = (q, w). Velocity j is v_j = w_j (mode 0), or, for K = sum |v_j|
# where every v_j keeps its sign, v_j = s_j exp(w_j) (mode s_j = +1 or -1), or
# v_j = 0 for ever (mode 2: it starts at 0, and u_j = (...) |v_j| vanishes).
# In those coordinates dw_j/dt = u_j / v_j = -alpha_j exp(w_j) - s_j G_j:
# no step can change a sign that the exact flow keeps.

@njit(cache=True)
def velocity(mode, w, v):
    for j in range(len(w)):
        m = mode[j]
        v[j] = w[j] if m == 0 else 0.0 if m == 2 else m * math.exp(w[j])


@njit(cache=True)
def rhs(t, mode, z, dz, u, W):
    """dz/dt into dz, u and W; returns (V, finite, in_domain)."""
    nq, nv = t.nq, t.nv
    q = z[:nq]
    v = np.empty(nv)
    velocity(mode, z[nq:], v)
    pos = np.empty((t.npts, 2))
    jac = np.empty((t.npts, 2, nq))
    gP = np.empty(nq)
    A = np.empty((nq, nv))
    V, P = control(t, q, v, pos, jac, W, gP, A, u)
    for r in range(nq):
        s = 0.0
        for c in range(nv):
            s += A[r, c] * v[c]
        dz[r] = s
    for c in range(nv):
        m = mode[c]
        if m == 0:
            dz[nq + c] = u[c]
        elif m == 2:
            dz[nq + c] = 0.0
        else:
            G = 0.0
            for r in range(nq):
                G += A[r, c] * gP[r]
            dz[nq + c] = -t.alpha[c] * abs(v[c]) - m * G
    ok = math.isfinite(V)
    for i in range(nq + nv):
        ok = ok and math.isfinite(dz[i])
    inside = True
    for i in range(t.m):
        inside = inside and W[i] > 0.0
    return V, ok, inside


@njit(cache=True)
def rhs_jacobian(t, mode, z, J):
    """d(dz/dt)/dz into J (n, n), from the analytic Hessian of P."""
    nq, nv = t.nq, t.nv
    q = z[:nq]
    v = np.empty(nv)
    velocity(mode, z[nq:], v)
    P, gP, HP, W = potential_hessian(t, q)
    A = np.empty((nq, nv))
    A_of(t, q, A)
    J[:] = 0.0
    dATg = dA_times(t, q, v, gP, J[:nq, :nq])
    dG = dATg + A.T @ HP                          # dG/dq (nv, nq)
    for c in range(nv):
        m = mode[c]
        dv = 1.0 if m == 0 else 0.0 if m == 2 else v[c]     # dv_c / dw_c
        for r in range(nq):
            J[r, nq + c] = A[r, c] * dv
        if m == 0 and t.kinetic == 0:           # u = -alpha v - G
            for r in range(nq):
                J[nq + c, r] = -dG[c, r]
            J[nq + c, nq + c] = -t.alpha[c]
        elif m == 0:                            # u = (-alpha v - G) |v|
            G = 0.0
            for r in range(nq):
                G += A[r, c] * gP[r]
                J[nq + c, r] = -abs(v[c]) * dG[c, r]
            sg = 1.0 if v[c] > 0 else -1.0 if v[c] < 0 else 0.0
            J[nq + c, nq + c] = -t.alpha[c] * abs(v[c]) + (-t.alpha[c] * v[c] - G) * sg
        elif m != 2:
            for r in range(nq):
                J[nq + c, r] = -m * dG[c, r]
            J[nq + c, nq + c] = -t.alpha[c] * abs(v[c])


@njit(cache=True)
def _potential_batch(F, I, Q, P, gP, W):
    t = unpack(F, I)
    pos = np.empty((t.npts, 2))
    jac = np.empty((t.npts, 2, t.nq))
    for b in range(Q.shape[0]):
        P[b] = potential(t, Q[b], pos, jac, W[b], gP[b])


def potential_batch(tab: Tables, Q):
    """P (B,), grad P (B, nq), W (B, m)."""
    Q = np.ascontiguousarray(np.atleast_2d(Q), dtype=float)
    B = len(Q)
    P, gP, W = np.empty(B), np.empty((B, tab.nq)), np.empty((B, tab.m))
    with np.errstate(divide="ignore", invalid="ignore"):
        _potential_batch(tab.F, tab.I, Q, P, gP, W)
    return P, gP, W
