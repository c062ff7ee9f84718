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

The kernels read the tables through ``Tab``, a tuple of sizes and offsets
into the two arrays (integers only): handing a tuple of arrays from function
to function costs a reference count per array and call, several times the
arithmetic of a margin.

Derivatives are analytic: grad P for the controller, and the Hessian of P
for the Jacobian of the reference's right-hand side (implicit steps near a
barrier). tests/test_core.py checks both against finite differences. The
controller builds no Jacobian: it places only the points its terms read,
gathers d P / d p_k point by point and pulls each back along the point's
segments once (reverse mode), half the cost of a dual arm's state.

A batch runs LANES states at a time through the same kernels, in a layout
with the states on a trailing axis, so that every loop over a block's states
is innermost and vectorises (the lanes section below); one state is the
layout without that axis. Both give the same bits.
"""

from __future__ import annotations

import copy
import math
from collections import namedtuple

import numpy as np
import numba
from numba import njit, prange
from numba.extending import overload

from .closest import closest, congruence, distance_hessian, nearest, weight

# g of an entry of A(q): A_rc += coef * g(q_arg)
A_CONST, A_COS, A_SIN, A_TAN = 0, 1, 2, 3
KINETIC_CODE = {"quadratic": 0, "abs": 1}

# ---------------------------------------------------------------- packing ----
# The sections of the two flat arrays, in order; each is a C-ordered block.
_FLOAT = ("segT", "segd", "segL", "ptS", "ptLin", "ptB", "acoef",
          "b_s", "b_c", "b_abs", "b_beta", "c_mov", "c_fix", "c_side", "c_r2", "c_beta",
          "f_t", "f_abs", "alpha")
_INT = ("aent", "b_idx", "b_out", "c_pts", "c_out", "f_idx", "mem_off", "mem", "nz_off", "nz", "lin_off", "lin",
        "use_pt", "use_seg")
_SIZES = ("nq", "nv", "npts", "nseg", "nb", "nc", "m", "na", "ne", "kinetic", "nup", "nus")

# sizes, then the offset of every section (floats into F, ints into I)
Tab = namedtuple("Tab", _SIZES + _FLOAT + _INT)
_NHEAD = len(Tab._fields)


class Tables:
    """The packed tables of one controller: ``F`` (floats) and ``I`` (ints,
    the header first: sizes and offsets)."""

    def __init__(self, *, chain, a_entries, nv, bounds, circles, attraction, alpha, kinetic):
        T, delta, L, S, lin, base = chain
        nq, npts, nseg = T.shape[1], S.shape[0], T.shape[0]
        b, c, f = bounds, circles, attraction
        # sparse forms of S and T for ``points``: each point's segments, each
        # segment's coordinates (a chain's point lies on a few segments, a
        # segment's angle sums a few coordinates)
        mem = [np.flatnonzero(np.asarray(S)[k]) for k in range(npts)]
        nz = [np.flatnonzero(np.asarray(T)[i]) for i in range(nseg)]
        # ... and the coordinates each point moves with linearly (a platform's x, y; none on an arm)
        lin_rows = np.asarray(lin, dtype=float).reshape(npts * 2, nq)
        lz = [np.flatnonzero(lin_rows[r]) for r in range(npts * 2)]
        # the points the potential reads (attracted, bounded or an end of a
        # distance) and the segments they lie on: the controller's path places
        # these alone (a dual arm's bounds read coordinates, not its points)
        feats = [i for i in list(np.ravel(f["idx"])) + list(np.ravel(b["idx"])) if i < 2 * npts]
        use_pt = sorted({int(i) >> 1 for i in feats} | {int(k) for k in np.ravel(c["pts"])})
        use_seg = sorted({int(i) for k in use_pt for i in mem[k]})
        blocks = {
            "segT": T, "segd": delta, "segL": L, "ptS": S, "ptLin": lin, "ptB": base,
            "acoef": [e[4] for e in a_entries],
            "b_s": b["s"], "b_c": b["c"], "b_abs": b["abs"], "b_beta": b["beta"],
            "c_mov": c["mov"], "c_fix": c["fix"], "c_side": c["side"], "c_r2": c["r2"], "c_beta": c["beta"],
            "f_t": f["t"], "f_abs": f["abs"], "alpha": alpha,
            "aent": [e[:4] for e in a_entries], "b_idx": b["idx"], "b_out": b["out"], "c_pts": c["pts"],
            "c_out": c["out"], "f_idx": f["idx"],
            "mem_off": np.cumsum([0] + [len(x) for x in mem]), "mem": np.concatenate([[], *mem]),
            "nz_off": np.cumsum([0] + [len(x) for x in nz]), "nz": np.concatenate([[], *nz]),
            "lin_off": np.cumsum([0] + [len(x) for x in lz]), "lin": np.concatenate([[], *lz]),
            "use_pt": use_pt, "use_seg": use_seg,
        }
        nb, nc = len(b["s"]), len(c["side"])
        sizes = dict(nq=nq, nv=nv, npts=npts, nseg=nseg, nb=nb, nc=nc, m=nb + nc, na=len(f["t"]),
                     ne=len(a_entries), kinetic=KINETIC_CODE[kinetic], nup=len(use_pt), nus=len(use_seg))
        head = [sizes[k] for k in _SIZES]
        fl, it = [], []
        fo, io = 0, _NHEAD
        for name in _FLOAT + _INT:
            a = np.ravel(np.asarray(blocks[name], dtype=float if name in _FLOAT else np.int64))
            if name in _FLOAT:
                head.append(fo)
                fl.append(a)
                fo += a.size
            else:
                head.append(io)
                it.append(a)
                io += a.size
        self.F = np.concatenate(fl + [np.zeros(1)])
        self.I = np.concatenate([np.array(head, dtype=np.int64)] + it).astype(np.int64)
        self.nq, self.nv, self.npts, self.nseg, self.m = nq, nv, npts, nseg, sizes["m"]

    def with_gains(self, alpha, kinetic) -> "Tables":
        """These tables with other gains (alpha and the kinetic term): the
        controller's tables are its potential's but for them, and a copy
        costs less than packing them again."""
        head = Tab(*self.I[:_NHEAD].tolist())
        out = copy.copy(self)
        out.F, out.I = self.F.copy(), self.I.copy()
        out.F[head.alpha:head.alpha + self.nv] = np.asarray(alpha, dtype=float)
        out.I[_SIZES.index("kinetic")] = KINETIC_CODE[kinetic]
        return out


@njit(cache=True, error_model="numpy")
def unpack(I):
    """The sizes and offsets of the packed tables. Written out, one index
    per field: numba's ``to_fixed_tuple`` costs more a call than a
    controller's whole state (a field added to ``Tab`` fails to compile here
    until its index is)."""
    return Tab(I[0], I[1], I[2], I[3], I[4], I[5], I[6], I[7], I[8], I[9], I[10], I[11], I[12], I[13], I[14],
               I[15], I[16], I[17], I[18], I[19], I[20], I[21], I[22], I[23], I[24], I[25], I[26], I[27],
               I[28], I[29], I[30], I[31], I[32], I[33], I[34], I[35], I[36], I[37], I[38], I[39], I[40],
               I[41], I[42], I[43], I[44])


# ------------------------------------------------------------------ lanes ----
# One source, two layouts. The one-state layout holds a state's numbers as
# they are: q (nq,), pos (npts, 2), cs (nseg, 2), E (rows, 2), W (m,). A
# block's layout adds a trailing axis of LANES states: q (nq, L), pos
# (npts, 2, L), ... The kernels below index through at/put/add (a vector's
# entry i of lane b) and at2/put2/add2 (a matrix's), which numba resolves for
# each layout when it compiles: in the one-state form every loop over the
# lanes runs once and folds away, leaving the code as written for one state;
# in a block's form those loops are innermost, read contiguous memory and
# vectorise across the states. Both do the same arithmetic in the same order, lane by lane, so
# a block's lane has the bits of the one-state call (tests/test_core.py).

# states per block of a batch: each term's table entries and each loop's
# set-up are read once for this many states (the fastest of the block sizes
# tried on the whole-body dual arm; benchmarks/bench.py measures the batch)
LANES = 64


def lanes2(x):
    """The lanes of a matrix's layout (pos, cs, E): 1 for one state's (npts, 2)."""
    return 1 if x.ndim == 2 else x.shape[2]


def at(x, i, b):
    return x[i] if x.ndim == 1 else x[i, b]


def put(x, i, b, v):
    if x.ndim == 1:
        x[i] = v
    else:
        x[i, b] = v


def add(x, i, b, v):
    put(x, i, b, at(x, i, b) + v)


def at2(x, i, j, b):
    return x[i, j] if x.ndim == 2 else x[i, j, b]


def put2(x, i, j, b, v):
    if x.ndim == 2:
        x[i, j] = v
    else:
        x[i, j, b] = v


def add2(x, i, j, b, v):
    put2(x, i, j, b, at2(x, i, j, b) + v)


# the compiled forms: one implementation per layout, chosen by the array's rank
@overload(lanes2)
def _lanes2(x):
    if x.ndim == 2:
        return lambda x: 1
    return lambda x: x.shape[2]


@overload(at)
def _at(x, i, b):
    if x.ndim == 1:
        return lambda x, i, b: x[i]
    return lambda x, i, b: x[i, b]


@overload(put)
def _put(x, i, b, v):
    if x.ndim == 1:
        def one(x, i, b, v):
            x[i] = v
        return one

    def block(x, i, b, v):
        x[i, b] = v
    return block


@overload(add)
def _add(x, i, b, v):
    if x.ndim == 1:
        def one(x, i, b, v):
            x[i] += v
        return one

    def block(x, i, b, v):
        x[i, b] += v
    return block


@overload(at2)
def _at2(x, i, j, b):
    if x.ndim == 2:
        return lambda x, i, j, b: x[i, j]
    return lambda x, i, j, b: x[i, j, b]


@overload(put2)
def _put2(x, i, j, b, v):
    if x.ndim == 2:
        def one(x, i, j, b, v):
            x[i, j] = v
        return one

    def block(x, i, j, b, v):
        x[i, j, b] = v
    return block


@overload(add2)
def _add2(x, i, j, b, v):
    if x.ndim == 2:
        def one(x, i, j, b, v):
            x[i, j] += v
        return one

    def block(x, i, j, b, v):
        x[i, j, b] += v
    return block


# --------------------------------------------------------------- geometry ----

@njit(cache=True, error_model="numpy", inline="always")
def _segment(F, I, t, q, i, b):
    """L_i (cos phi_i, sin phi_i) of segment i at lane b of q."""
    phi = F[t.segd + i]
    for y in range(I[t.nz_off + i], I[t.nz_off + i + 1]):
        phi += F[t.segT + i * t.nq + I[t.nz + y]] * at(q, I[t.nz + y], b)
    return F[t.segL + i] * math.cos(phi), F[t.segL + i] * math.sin(phi)


@njit(cache=True, error_model="numpy", inline="always")
def _offset(F, I, t, q, r, b):
    """base + Lin q of point coordinate r = 2 k + axis, at lane b of q."""
    s = F[t.ptB + r]
    for y in range(I[t.lin_off + r], I[t.lin_off + r + 1]):
        s += F[t.ptLin + r * t.nq + I[t.lin + y]] * at(q, I[t.lin + y], b)
    return s


@njit(cache=True, error_model="numpy", inline="always")
def place(F, I, t, q, pos, cs, every):
    """pos (npts, 2) and cs (nseg, 2) = L_i (cos phi_i, sin phi_i), either
    layout: ``every`` point, or those the potential reads (``use_pt``, on
    the segments ``use_seg``; the rest of pos and cs is left as it was)."""
    nl = lanes2(pos)
    for z in range(t.nseg if every else t.nus):
        i = z if every else I[t.use_seg + z]
        for b in range(nl):
            c, s = _segment(F, I, t, q, i, b)
            put2(cs, i, 0, b, c)
            put2(cs, i, 1, b, s)
    for z in range(t.npts if every else t.nup):
        k = z if every else I[t.use_pt + z]
        for a in range(2):
            for b in range(nl):
                put2(pos, k, a, b, _offset(F, I, t, q, 2 * k + a, b))
            for e in range(I[t.mem_off + k], I[t.mem_off + k + 1]):
                i = I[t.mem + e]                # a segment the point lies on
                for b in range(nl):
                    add2(pos, k, a, b, at2(cs, i, a, b))


@njit(cache=True, error_model="numpy", inline="always")
def points(F, I, t, q, pos, jac, cs):
    """Every point's pos (npts, 2) and jac = d pos / d q (npts, 2, nq) at one
    q; cs as ``place``. For the callers that want the Jacobians themselves
    (the Hessian, the goals' projections, ``geometry``); the gradients of P
    and W are pulled back through cs alone (``pull_point``)."""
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
def pull_point(F, I, t, cs, k, gk, g):
    """g (nq) += J_k^T gk, J_k = d p_k / d q, from cs alone, either layout
    (gk: point k's row of a gradient with respect to the points, (2,) or
    (2, L)): a gradient with respect to a point taken back to the coordinates
    along the point's segments (reverse mode: no Jacobian is built). A lane
    whose gk is 0 is left as it was."""
    nq = t.nq
    nl = lanes2(cs)
    for a in range(2):
        r = 2 * k + a
        for z in range(I[t.lin_off + r], I[t.lin_off + r + 1]):
            j = I[t.lin + z]
            c = F[t.ptLin + r * nq + j]
            for b in range(nl):
                gx, gy = at(gk, 0, b), at(gk, 1, b)
                old = at(g, j, b)
                put(g, j, b, old + c * (gx if a == 0 else gy) if (gx != 0.0) | (gy != 0.0) else old)
    for e in range(I[t.mem_off + k], I[t.mem_off + k + 1]):
        i = I[t.mem + e]
        for z in range(I[t.nz_off + i], I[t.nz_off + i + 1]):
            j = I[t.nz + z]
            T = F[t.segT + i * nq + j]
            for b in range(nl):
                gx, gy = at(gk, 0, b), at(gk, 1, b)
                h = at2(cs, i, 0, b) * gy - at2(cs, i, 1, b) * gx     # d(L cos, L sin)/d phi . gk
                old = at(g, j, b)
                put(g, j, b, old + T * h if (gx != 0.0) | (gy != 0.0) else old)


@njit(cache=True, error_model="numpy")
def _pull_row(F, I, t, cs, k, gk, g):
    """``pull_point`` for a row of grad W (``_terms``' ROWS: the Hessian, the
    goals): called, not inlined, so that the kernels that inline ``_terms``
    for its other uses do not compile it again."""
    pull_point(F, I, t, cs, k, gk, g)


# E, the scratch of the terms, row by row: a distance term's (dS, -) and its
# four ends' gradients; (S, F); (P, V); then two gradients with respect to
# the points (``_point_grads``)
_TERM, _SF, _PV, _GRADS = 0, 5, 6, 7


@njit(cache=True, error_model="numpy", inline="always")
def _buffers(t):
    """pos, jac and cs for ``points``; E (7 + 2 npts, 2), the terms' scratch
    (rows as ``_TERM`` ... ``_GRADS`` say)."""
    return np.empty((t.npts, 2)), np.empty((t.npts, 2, t.nq)), np.empty((t.nseg, 2)), \
        np.empty((_GRADS + 2 * t.npts, 2))


@njit(cache=True, error_model="numpy", inline="always")
def _point_grads(t, E):
    """E's two (npts, 2) gradients with respect to the points, either
    layout: d S / d pos (``_terms``' SUM) and d F / d pos (``attraction``)."""
    return E[_GRADS:_GRADS + t.npts], E[_GRADS + t.npts:_GRADS + 2 * t.npts]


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


@njit(cache=True, error_model="numpy", inline="always")
def _g(kind, x):
    return 1.0 if kind == A_CONST else math.cos(x) if kind == A_COS else math.sin(x) if kind == A_SIN \
        else math.tan(x)


@njit(cache=True, error_model="numpy", inline="always")
def A_of(F, I, t, q, A):
    """A (nq, nv) at q, either layout (a block's A is (nq, nv, L))."""
    A[:] = 0.0
    for e in range(t.ne):
        r, c, g, x = I[t.aent + 4 * e], I[t.aent + 4 * e + 1], I[t.aent + 4 * e + 2], I[t.aent + 4 * e + 3]
        coef = F[t.acoef + e]
        for b in range(lanes2(A)):
            add2(A, r, c, b, coef * _g(g, at(q, x, b)))


@njit(cache=True, error_model="numpy")
def dA_terms(F, I, t, q, v, g, dAv, dATg):
    """dAv (nq, nq) += d(A(q) v)/dq and dATg (nv, nq) += d(A(q)^T g)/dq, v and g fixed."""
    for e in range(t.ne):
        r, c, kind, x = I[t.aent + 4 * e], I[t.aent + 4 * e + 1], I[t.aent + 4 * e + 2], I[t.aent + 4 * e + 3]
        if kind == A_CONST:
            continue
        d = -math.sin(q[x]) if kind == A_COS else math.cos(q[x]) if kind == A_SIN \
            else 1.0 / math.cos(q[x]) ** 2
        d *= F[t.acoef + e]
        dAv[r, x] += d * v[c]
        dATg[c, x] += d * g[r]


# ------------------------------------------------------------- the margins ----

@njit(cache=True, error_model="numpy", inline="always")
def _bound_value(x, s, c, absolute):
    """(W, dW/dx) of a bound W = s (g(x) - c), g the identity or |.|."""
    if absolute:
        return s * (abs(x) - c), s * (1.0 if x > 0 else -1.0 if x < 0 else 0.0)
    return s * (x - c), s
# d|x|/dx is taken as sign(x) with sign(0) = 0: the subgradient that leaves a
# state resting exactly on the kink without a push either way.


@njit(cache=True, error_model="numpy", inline="always")
def _end(F, I, t, j, n):
    """End n of distance term j: (robot point, its moving flag, the fixed
    position): the end is mv * pos[point] + fixed."""
    o = t.c_fix + 8 * j + 2 * n
    return I[t.c_pts + 4 * j + n], F[t.c_mov + 4 * j + n], F[o], F[o + 1]


@njit(cache=True, error_model="numpy", inline="always")
def _ends(F, I, t, j, pos, E):
    """The four ends [a, b, c, e] of distance term j into E (4, 2), one state."""
    for n in range(4):
        p, mv, fx, fy = _end(F, I, t, j, n)
        E[n, 0] = mv * pos[p, 0] + fx
        E[n, 1] = mv * pos[p, 1] + fy


@njit(cache=True, error_model="numpy", inline="always")
def _outer_add(H, a, b, w):
    """H += w a b^T."""
    for i in range(len(a)):
        for j in range(len(b)):
            H[i, j] += w * a[i] * b[j]


@njit(cache=True, error_model="numpy")
def margins(F, I, t, q, pos, cs, E, W, dW, with_grad):
    """W (m) in report order and, ``with_grad``, grad W into dW (m, nq);
    pos and cs from ``place`` (or ``points``), E scratch (``_buffers``)."""
    _terms(F, I, t, q, pos, cs, E, W, W, dW, ROWS if with_grad else VALUES)


@njit(cache=True, error_model="numpy", inline="always")
def _share(e, absolute):
    """One attracted axis's share of F and its slope: (|e|, sign e) or (e^2 / 2, e)."""
    if absolute:
        return abs(e), (1.0 if e > 0 else -1.0 if e < 0 else 0.0)
    return 0.5 * e * e, e


@njit(cache=True, error_model="numpy", inline="always")
def attraction(F, I, t, q, pos, gF, E):
    """F into E's row ``_SF`` (its second column), either layout; grad F's
    share through the coordinates into gF (nq) and d F / d pos into E's
    second gradient (``_point_grads``), for the caller to pull back."""
    n2 = 2 * t.npts
    nl = lanes2(pos)
    _, Gf = _point_grads(t, E)
    for b in range(nl):
        put2(E, _SF, 1, b, 0.0)
    gF[:] = 0.0
    Gf[:] = 0.0
    for j in range(t.na):                       # written out: see _terms
        f = I[t.f_idx + j]
        tg, absolute = F[t.f_t + j], F[t.f_abs + j] != 0.0
        k, a = f >> 1, f & 1
        for b in range(nl):
            val, w = _share((at(q, f - n2, b) if f >= n2 else at2(pos, k, a, b)) - tg, absolute)
            add2(E, _SF, 1, b, val)
            if f >= n2:
                add(gF, f - n2, b, w)
            else:
                add2(Gf, k, a, b, w)


VALUES, SUM, ROWS = 0, 1, 2      # what _terms gives besides the margins


@njit(cache=True, error_model="numpy", inline="always")
def _weighting(mode, beta, w, slope):
    """A term's share of S = 1 + sum beta / W and the weight of its grad X:
    SUM (beta / W, beta slope / W^2) for grad S's sum; ROWS (0, slope) for grad W alone."""
    if mode == SUM:
        return beta / w, beta / (w * w) * slope
    return 0.0, slope


@njit(cache=True, error_model="numpy", inline="always")
def _zeroed(g):
    g[:] = 0.0
    return g


@njit(cache=True, error_model="numpy", inline="always")
def _terms(F, I, t, q, pos, cs, E, W, gS, dW, mode):
    """Every margin W_i into W (report order), from the points, either
    layout; S = 1 + sum beta_i / W_i into E's row ``_SF``; then by ``mode``:
    VALUES nothing more; SUM puts sum beta_i grad W_i / W_i^2 into gS (nq,
    its share through the coordinates) and into E's d S / d pos
    (``_point_grads``, point by point: the caller pulls it back with F's,
    once); ROWS (one state) puts each grad W_i into dW (m, nq).

    One loop for every use, written out without helpers that take arrays:
    each call that hands on arrays costs reference counts, several times a
    term's arithmetic. A term's table entries are read once, before its loop
    over the lanes, and its lanes write their numbers to E's rows ``_TERM``
    before they are added up: loops that touch few arrays vectorise. (A term
    on a point, or a link's end, adds to the point's gradient: two additions,
    not 2 nq multiplications.)"""
    n2 = 2 * t.npts
    nl = lanes2(pos)
    Gp, _ = _point_grads(t, E)                  # d S / d pos, point by point (SUM)
    for b in range(nl):
        put2(E, _SF, 0, b, 1.0)
    if mode == SUM:
        gS[:] = 0.0
        Gp[:] = 0.0
    for j in range(t.nb):
        f = I[t.b_idx + j]
        s_, c_, absolute, beta = F[t.b_s + j], F[t.b_c + j], F[t.b_abs + j] != 0.0, F[t.b_beta + j]
        i = I[t.b_out + j]
        k, a = f >> 1, f & 1
        for b in range(nl):
            w, gb = _bound_value(at(q, f - n2, b) if f >= n2 else at2(pos, k, a, b), s_, c_, absolute)
            put(W, i, b, w)
            if mode != VALUES:
                dS, cw = _weighting(mode, beta, w, gb)
                put2(E, _TERM, 0, b, dS)
                put2(E, _TERM, 1, b, cw)
        if mode == VALUES:
            continue
        for b in range(nl):
            add2(E, _SF, 0, b, at2(E, _TERM, 0, b))
        if mode == SUM:
            for b in range(nl):
                if f >= n2:
                    add(gS, f - n2, b, at2(E, _TERM, 1, b))
                else:
                    add2(Gp, k, a, b, at2(E, _TERM, 1, b))
        else:
            g = _zeroed(dW[i])
            cw = at2(E, _TERM, 1, 0)
            if f >= n2:
                g[f - n2] += cw
            else:
                put2(E, _TERM + 1, 0, 0, cw if a == 0 else 0.0)
                put2(E, _TERM + 1, 1, 0, cw if a == 1 else 0.0)
                _pull_row(F, I, t, cs, k, E[_TERM + 1], g)
    for j in range(t.nc):
        side, r2, beta = F[t.c_side + j], F[t.c_r2 + j], F[t.c_beta + j]
        i = I[t.c_out + j]
        p0, m0, f0x, f0y = _end(F, I, t, j, 0)
        p1, m1, f1x, f1y = _end(F, I, t, j, 1)
        p2, m2, f2x, f2y = _end(F, I, t, j, 2)
        p3, m3, f3x, f3y = _end(F, I, t, j, 3)
        mv = (m0, m1, m2, m3)
        for b in range(nl):
            dx, dy, sp, tp, _, _, _ = nearest(
                m0 * at2(pos, p0, 0, b) + f0x, m0 * at2(pos, p0, 1, b) + f0y,
                m1 * at2(pos, p1, 0, b) + f1x, m1 * at2(pos, p1, 1, b) + f1y,
                m2 * at2(pos, p2, 0, b) + f2x, m2 * at2(pos, p2, 1, b) + f2y,
                m3 * at2(pos, p3, 0, b) + f3x, m3 * at2(pos, p3, 1, b) + f3y)
            w = 0.5 * side * (dx * dx + dy * dy - r2)
            put(W, i, b, w)
            if mode != VALUES:
                dS, cw = _weighting(mode, beta, w, side)
                put2(E, _TERM, 0, b, dS)
                for n in range(4):              # each end's gradient
                    c2 = cw * mv[n] * weight(n, sp, tp)
                    put2(E, _TERM + 1 + n, 0, b, c2 * dx)
                    put2(E, _TERM + 1 + n, 1, b, c2 * dy)
        if mode == VALUES:
            continue
        for b in range(nl):
            add2(E, _SF, 0, b, at2(E, _TERM, 0, b))
        g = gS if mode == SUM else _zeroed(dW[i])
        for n in range(4):
            if mv[n] == 0.0:
                continue
            p = I[t.c_pts + 4 * j + n]
            if mode == SUM:
                for a in range(2):
                    for b in range(nl):
                        add2(Gp, p, a, b, at2(E, _TERM + 1 + n, a, b))
            else:
                _pull_row(F, I, t, cs, p, E[_TERM + 1 + n], g)


@njit(cache=True, error_model="numpy", inline="always")
def potential(F, I, t, q, pos, cs, E, W, gP, gS):
    """P; grad P into gP (nq), W into W (m), either layout; pos, cs, E and gS
    (nq) are scratch: grad P = grad F S - F sum beta grad W / W^2, its
    points' part pulled back once per point (S d F / d p_k - F d(sum)/d p_k).
    P of every lane into E's row ``_PV``; returns the first lane's.
    Meaningful only where every W > 0 (callers check W)."""
    nl = lanes2(pos)
    place(F, I, t, q, pos, cs, False)
    Gp, Gf = _point_grads(t, E)
    attraction(F, I, t, q, pos, gP, E)
    _terms(F, I, t, q, pos, cs, E, W, gS, E, SUM)           # (no rows of grad W wanted)
    for i in range(t.nq):
        for b in range(nl):
            put(gP, i, b, at(gP, i, b) * at2(E, _SF, 0, b) - at2(E, _SF, 1, b) * at(gS, i, b))
    for z in range(t.nup):
        k = I[t.use_pt + z]
        for a in range(2):                       # Gf becomes the point's whole gradient
            for b in range(nl):
                put2(Gf, k, a, b, at2(Gf, k, a, b) * at2(E, _SF, 0, b) - at2(E, _SF, 1, b) * at2(Gp, k, a, b))
        pull_point(F, I, t, cs, k, Gf[k], gP)
    for b in range(nl):
        put2(E, _PV, 0, b, at2(E, _SF, 1, b) * at2(E, _SF, 0, b))
    return at2(E, _PV, 0, 0)


@njit(cache=True, error_model="numpy")
def potential_hessian(F, I, t, q):
    """P, grad P (nq), Hess P (nq, nq), W (m):
    Hess P = S Hess F + grad F grad S^T + grad S grad F^T + F Hess S,
    S = 1 + sum beta/W, grad S = -sum beta grad W / W^2,
    Hess S = sum beta (2 grad W grad W^T / W^3 - Hess W / W^2).
    W and grad W come from ``_terms``; Hess W from the chain's second
    derivatives and, for a distance, the closest pair's (``closest.distance_hessian``)."""
    n2, nq = 2 * t.npts, t.nq
    pos, jac, cs, E = _buffers(t)
    points(F, I, t, q, pos, jac, cs)
    gF = np.zeros(nq)
    HF = np.zeros((nq, nq))
    Fv = 0.0
    gx = np.empty(nq)
    for j in range(t.na):
        f = I[t.f_idx + j]
        val, w = _share((q[f - n2] if f >= n2 else pos[f >> 1, f & 1]) - F[t.f_t + j], F[t.f_abs + j] != 0.0)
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
    W = np.empty(t.m)
    dW = np.empty((t.m, nq))
    S = 1.0
    gS = np.zeros(nq)
    _terms(F, I, t, q, pos, cs, E, W, gS, dW, ROWS)
    HS = np.zeros((nq, nq))
    H8 = np.empty((8, 8))
    Jn = np.zeros((8, nq))                      # d E / d q of the four ends
    HW = np.empty((nq, nq))
    for j in range(t.nb + t.nc):
        HW[:] = 0.0
        if j < t.nb:
            i = I[t.b_out + j]
            beta = F[t.b_beta + j]
            f = I[t.b_idx + j]
            if f < n2:                               # a coordinate's second derivative is 0
                _, gb = _bound_value(pos[f >> 1, f & 1], F[t.b_s + j], F[t.b_c + j], F[t.b_abs + j] != 0.0)
                point_hessian(F, I, t, cs, f >> 1, f & 1, HW, gb)
        else:
            c = j - t.nb
            i = I[t.c_out + c]
            beta = F[t.c_beta + c]
            _ends(F, I, t, c, pos, E)
            dx, dy, s, tt, k, par, crossing = closest(E)
            side = F[t.c_side + c]
            distance_hessian(E, k, par, crossing, H8)
            Jn[:] = 0.0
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


# ------------------------------------------------------------ the control ----

@njit(cache=True, error_model="numpy", inline="always")
def work(t):
    """Scratch for ``control`` and ``rhs``, allocated once per loop, never
    per state: v (nv), grad P (nq), A (nq, nv), pos, cs, E (``place`` and
    the closest pairs), gS (nq). (Views cut from one flat array would cost a
    reshape each per call.)"""
    pos, _, cs, E = _buffers(t)
    return np.empty(t.nv), np.empty(t.nq), np.empty((t.nq, t.nv)), pos, cs, E, np.empty(t.nq)


@njit(cache=True, error_model="numpy")
def control(F, I, t, q, v, u, W, gP, A, pos, cs, E, gS):
    """u into u (nv), W, grad P, A (nq, nv), either layout; returns (V, P)
    (of the first lane; every lane's into E's row ``_PV``); the rest is
    ``work``'s scratch. u = s(v) (-alpha v - A^T grad P), V = K(v) + P.
    The one control of the batch, the one-state call, the reference's
    right-hand side and the physics loop."""
    nl = lanes2(pos)
    potential(F, I, t, q, pos, cs, E, W, gP, gS)
    A_of(F, I, t, q, A)
    absolute = t.kinetic == 1
    for b in range(nl):
        put2(E, _PV, 1, b, 0.0)                 # K, summed velocity by velocity
    for c in range(t.nv):
        alpha = F[t.alpha + c]
        for b in range(nl):
            put(u, c, b, 0.0)                   # G = A^T grad P, in u until u replaces it
        for r in range(t.nq):
            for b in range(nl):
                add(u, c, b, at2(A, r, c, b) * at(gP, r, b))
        for b in range(nl):
            vc = at(v, c, b)
            uc = -alpha * vc - at(u, c, b)
            if absolute:
                uc *= abs(vc)
                add2(E, _PV, 1, b, abs(vc))
            else:
                add2(E, _PV, 1, b, 0.5 * vc * vc)
            put(u, c, b, uc)
    for b in range(nl):
        put2(E, _PV, 1, b, at2(E, _PV, 1, b) + at2(E, _PV, 0, b))
    return at2(E, _PV, 1, 0), at2(E, _PV, 0, 0)


# ``control`` inlined where a state costs about a microsecond or less (one
# state from Python, the reference's right-hand side): the call and its 13
# arrays' reference counts are a fifth to a third of it there. Inlined into
# the physics loop's four call sites too, it would cost 20 s more of first
# compilation for a few per cent of a physics step.
_control_inline = njit(cache=True, error_model="numpy", inline="always")(control.py_func)


@njit(cache=True, error_model="numpy")
def _control_rows(F, I, Q, Vl, P, V, W, U, G, A, lo, hi):
    """Rows lo .. hi of a batch, LANES states at a time (fewer where there
    are fewer) in a block's layout; the last block's spare lanes repeat its
    last state."""
    t = unpack(I)
    L = max(1, min(LANES, hi - lo))
    nq, nv = t.nq, t.nv
    q, v, u, Wl, gP, gS, Ab, Gl = (np.empty((nq, L)), np.empty((nv, L)), np.empty((nv, L)), np.empty((t.m, L)),
                                   np.empty((nq, L)), np.empty((nq, L)), np.empty((nq, nv, L)), np.empty((nv, L)))
    pos, cs, E = np.empty((t.npts, 2, L)), np.empty((t.nseg, 2, L)), np.empty((_GRADS + 2 * t.npts, 2, L))
    for b0 in range(lo, hi, L):
        n = min(L, hi - b0)
        for b in range(L):
            r = b0 + min(b, n - 1)
            for j in range(nq):
                q[j, b] = Q[r, j]
            for c in range(nv):
                v[c, b] = Vl[r, c]
        control(F, I, t, q, v, u, Wl, gP, Ab, pos, cs, E, gS)
        for c in range(nv):                     # G = A^T grad P, as control sums it
            Gl[c] = 0.0
            for k in range(nq):
                for b in range(L):
                    Gl[c, b] += Ab[k, c, b] * gP[k, b]
        for b in range(n):
            r = b0 + b
            P[r], V[r] = E[_PV, 0, b], E[_PV, 1, b]
            for i in range(t.m):
                W[r, i] = Wl[i, b]
            for k in range(nq):
                for c in range(nv):
                    A[r, k, c] = Ab[k, c, b]
            for c in range(nv):
                U[r, c] = u[c, b]
                G[r, c] = Gl[c, b]


@njit(cache=True, error_model="numpy", parallel=True)
def _control_par(F, I, Q, Vl, P, V, W, U, G, A, chunk):
    # one range of rows per thread: the scratch is allocated once per range.
    # (The tables' tuple type cannot cross into a parallel loop's body.)
    n = Q.shape[0]
    for c in prange((n + chunk - 1) // chunk):
        _control_rows(F, I, Q, Vl, P, V, W, U, G, A, c * chunk, min(n, (c + 1) * chunk))


PARALLEL_FROM = 256      # batches this large are spread over the cores


def control_batch(tab: Tables, Q, Vl):
    """V, u, G, W, P, A for a batch (B, nq), (B, nv)."""
    Q = np.ascontiguousarray(np.atleast_2d(Q), dtype=float)
    Vl = np.ascontiguousarray(np.atleast_2d(Vl), dtype=float)
    B = Q.shape[0]
    P, V = np.empty(B), np.empty(B)
    W, U = np.empty((B, tab.m)), np.empty((B, tab.nv))
    G, A = np.empty((B, tab.nv)), np.empty((B, tab.nq, tab.nv))
    if B >= PARALLEL_FROM:
        # whole blocks per thread
        per = -(-B // numba.get_num_threads())
        _control_par(tab.F, tab.I, Q, Vl, P, V, W, U, G, A, -(-per // LANES) * LANES)
    else:
        _control_rows(tab.F, tab.I, Q, Vl, P, V, W, U, G, A, 0, B)
    return {"V": V, "u": U, "G": G, "W": W, "P": P, "A": A}


@njit(cache=True, error_model="numpy")
def _u_one(F, I, q, v, u, S):
    """u at one state; S (``flat_size`` floats) holds ``work``'s scratch, cut
    into views here: every array handed to a compiled function from Python
    costs its unboxing, more than the reshapes."""
    t = unpack(I)
    _, gP, A, pos, cs, E, gS = flat_work(t, S)
    return _control_inline(F, I, t, q, v, u, S[:t.m], gP, A, pos, cs, E, gS)[0]


@njit(cache=True, error_model="numpy")
def flat_size(t):
    """Floats of one flat scratch array for ``flat_work``, W (m) at its head."""
    return t.m + t.nv + 2 * t.nq + t.nq * t.nv + 2 * t.npts + 2 * t.nseg + 2 * (_GRADS + 2 * t.npts)


@njit(cache=True, error_model="numpy", inline="always")
def flat_work(t, S):
    """``work`` as views into the flat S (after its first m floats): for the
    calls from Python, which hand over one array rather than seven."""
    nq, nv, npts, nseg = t.nq, t.nv, t.npts, t.nseg
    o = t.m
    v = S[o:o + nv]
    o += nv
    gP = S[o:o + nq]
    o += nq
    A = S[o:o + nq * nv].reshape((nq, nv))
    o += nq * nv
    pos = S[o:o + 2 * npts].reshape((npts, 2))
    o += 2 * npts
    cs = S[o:o + 2 * nseg].reshape((nseg, 2))
    o += 2 * nseg
    E = S[o:o + 2 * (_GRADS + 2 * npts)].reshape((_GRADS + 2 * npts, 2))
    o += 2 * (_GRADS + 2 * npts)
    return v, gP, A, pos, cs, E, S[o:o + nq]


class OneState:
    """u at one state with its scratch allocated once: the policy's call."""

    def __init__(self, tab: Tables):
        self.tab = tab
        self.S = np.empty(flat_size(unpack(tab.I)))

    def u(self, q, v):
        u = np.empty(self.tab.nv)
        _u_one(self.tab.F, self.tab.I, q, v, u, self.S)
        return u


@njit(cache=True, error_model="numpy")
def _geometry(F, I, Q, pos, jac, A, W, dW, with_margins):
    t = unpack(I)
    _, _, cs, E = _buffers(t)
    for b in range(Q.shape[0]):
        points(F, I, t, Q[b], pos[b], jac[b], cs)
        A_of(F, I, t, Q[b], A[b])
        if with_margins:
            margins(F, I, t, Q[b], pos[b], cs, E, W[b], dW[b], True)


@njit(cache=True, error_model="numpy")
def _positions(F, I, Q, pos):
    t = unpack(I)
    cs = np.empty((t.nseg, 2))
    for b in range(Q.shape[0]):
        place(F, I, t, Q[b], pos[b], cs, True)


@njit(cache=True, error_model="numpy")
def _point_path(F, I, Q, k, out):
    t = unpack(I)
    for b in range(Q.shape[0]):
        q = Q[b]
        x, y = _offset(F, I, t, q, 2 * k, 0), _offset(F, I, t, q, 2 * k + 1, 0)
        for e in range(I[t.mem_off + k], I[t.mem_off + k + 1]):
            cx, cy = _segment(F, I, t, q, I[t.mem + e], 0)
            x += cx
            y += cy
        out[b, 0], out[b, 1] = x, y


def point_path(tab: Tables, Q, k):
    """Point k's (x, y) at each row of Q, (B, 2): a run's path of one point
    (its error to the target, say) costs a third of every point's."""
    Q = np.ascontiguousarray(np.atleast_2d(Q), dtype=float)
    out = np.empty((Q.shape[0], 2))
    _point_path(tab.F, tab.I, Q, int(k), out)
    return out


def positions(tab: Tables, Q):
    """pos (B, npts, 2) alone: a metric's path of a point over a run's
    thousands of samples needs neither the Jacobians nor A (most of the
    cost and the memory of ``geometry``)."""
    Q = np.ascontiguousarray(np.atleast_2d(Q), dtype=float)
    pos = np.empty((Q.shape[0], tab.npts, 2))
    _positions(tab.F, tab.I, Q, pos)
    return pos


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


@njit(cache=True, error_model="numpy")
def _margin_row(F, I, Q, W, b):
    t = unpack(I)
    pos, _, cs, E = _buffers(t)
    dW = np.empty((0, t.nq))
    place(F, I, t, Q[b], pos, cs, False)
    margins(F, I, t, Q[b], pos, cs, E, W[b], dW, False)


@njit(cache=True, error_model="numpy")
def _margin_values(F, I, Q, W):
    for b in range(Q.shape[0]):
        _margin_row(F, I, Q, W, b)


def margin_values(tab: Tables, Q):
    """W (B, m) alone: the roadmap's validity checks. (Sequential: validate
    already runs one process per core, and a parallel loop costs seconds to compile.)"""
    Q = np.ascontiguousarray(np.atleast_2d(Q), dtype=float)
    W = np.empty((len(Q), tab.m))
    _margin_values(tab.F, tab.I, Q, W)
    return W


@njit(cache=True, error_model="numpy")
def _segment_row(F, I, A, B, step, ok, i):
    t = unpack(I)
    pos, _, cs, E = _buffers(t)
    dW = np.empty((0, t.nq))
    W = np.empty(t.m)
    q = np.empty(t.nq)
    span = 0.0
    for j in range(t.nq):
        span = max(span, abs(B[i, j] - A[i, j]))
    n = max(1, int(math.ceil(span / step)))
    ok[i] = True
    for k in range(n + 1):
        f = k / n
        for j in range(t.nq):
            q[j] = A[i, j] + f * (B[i, j] - A[i, j])
        place(F, I, t, q, pos, cs, False)
        margins(F, I, t, q, pos, cs, E, W, dW, False)
        for j in range(t.m):
            if not W[j] > 0:             # NaN included
                ok[i] = False
                return


@njit(cache=True, error_model="numpy")
def _segments_inside(F, I, A, B, step, ok):
    for i in range(A.shape[0]):
        _segment_row(F, I, A, B, step, ok, i)


def segments_inside(tab: Tables, A, B, step):
    """Whether each straight segment A[i] -> B[i] in q stays in D(V), checked
    at n + 1 evenly spaced points, n = ceil(max |B - A| / step); each check
    stops at the first point outside."""
    A = np.ascontiguousarray(np.atleast_2d(A), dtype=float)
    B = np.ascontiguousarray(np.atleast_2d(B), dtype=float)
    ok = np.empty(len(A), dtype=np.bool_)
    _segments_inside(tab.F, tab.I, A, B, float(step), ok)
    return ok


@njit(cache=True, error_model="numpy")
def _gauss_newton(F, I, t, q, pts, tgt, iters, pos, jac, cs, d):
    """q moved onto the targets: minimum-norm Gauss-Newton steps
    dq = -J^T (J J^T + mu)^-1 e, mu a 1e-12 of J J^T's mean eigenvalue (the
    pseudo-inverse where J has full row rank, still defined where it has not)."""
    k = 2 * len(pts)
    J = np.empty((k, t.nq))
    e = np.empty(k)
    for _ in range(iters):
        points(F, I, t, q, pos, jac, cs)
        for r in range(len(pts)):
            for a in range(2):
                e[2 * r + a] = pos[pts[r], a] - tgt[r, a]
                J[2 * r + a] = jac[pts[r], a]
        _min_norm(J, e, d)
        for j in range(t.nq):
            q[j] -= d[j]


@njit(cache=True, error_model="numpy")
def _min_norm(J, e, d):
    """d = J^T (J J^T + mu I)^-1 e, by Gaussian elimination on the small
    symmetric positive definite k x k system (k = 2 per target point)."""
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
def _goal_row(F, I, G, pts, tgt, iters, step, b):
    t = unpack(I)
    pos, jac, cs, E = _buffers(t)
    W = np.empty(t.m)
    dW = np.empty((t.m, t.nq))
    d = np.empty(t.nq)
    k = 2 * len(pts)
    J = np.empty((k, t.nq))
    q = G[b]
    _gauss_newton(F, I, t, q, pts, tgt, 30, pos, jac, cs, d)
    for _ in range(iters):
        points(F, I, t, q, pos, jac, cs)
        margins(F, I, t, q, pos, cs, E, W, dW, True)
        g = dW[np.argmin(W)].copy()
        for r in range(len(pts)):
            for a in range(2):
                J[2 * r + a] = jac[pts[r], a]
        Jg = np.zeros(k)
        for i in range(k):
            for j in range(t.nq):
                Jg[i] += J[i, j] * g[j]
        _min_norm(J, Jg, d)                 # the part of g that moves the targets
        n2 = 0.0
        for j in range(t.nq):
            g[j] -= d[j]
            n2 += g[j] * g[j]
        nrm = math.sqrt(n2)
        if nrm > 0:
            for j in range(t.nq):
                q[j] += step * g[j] / nrm
        _gauss_newton(F, I, t, q, pts, tgt, 3, pos, jac, cs, d)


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


@njit(cache=True, error_model="numpy")
def _attraction_batch(F, I, Q, Fv, gF):
    t = unpack(I)
    pos, _, cs, E = _buffers(t)
    _, Gf = _point_grads(t, E)
    for b in range(Q.shape[0]):
        place(F, I, t, Q[b], pos, cs, False)
        attraction(F, I, t, Q[b], pos, gF[b], E)
        Fv[b] = E[_SF, 1]
        for k in range(t.npts):
            pull_point(F, I, t, cs, k, Gf[k], gF[b])


def attraction_batch(tab: Tables, Q):
    Q = np.ascontiguousarray(np.atleast_2d(Q), dtype=float)
    Fv, gF = np.empty(len(Q)), np.empty((len(Q), tab.nq))
    _attraction_batch(tab.F, tab.I, Q, Fv, gF)
    return Fv, gF


@njit(cache=True, error_model="numpy")
def _potential_batch(F, I, Q, P, gP, W):
    t = unpack(I)
    pos, _, cs, E = _buffers(t)
    gS = np.empty(t.nq)
    for b in range(Q.shape[0]):
        P[b] = potential(F, I, t, Q[b], pos, cs, E, W[b], gP[b], gS)


def potential_batch(tab: Tables, Q):
    """P (B,), grad P (B, nq), W (B, m)."""
    Q = np.ascontiguousarray(np.atleast_2d(Q), dtype=float)
    B = len(Q)
    P, gP, W = np.empty(B), np.empty((B, tab.nq)), np.empty((B, tab.m))
    _potential_batch(tab.F, tab.I, Q, P, gP, W)
    return P, gP, W


@njit(cache=True, error_model="numpy")
def _hessian_batch(F, I, Q, P, gP, HP):
    t = unpack(I)
    for b in range(Q.shape[0]):
        P[b], gP[b], HP[b], _ = potential_hessian(F, I, t, Q[b])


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

@njit(cache=True, error_model="numpy", inline="always")
def velocity(mode, w, v):
    for j in range(len(w)):
        m = mode[j]
        v[j] = w[j] if m == 0 else 0.0 if m == 2 else m * math.exp(w[j])


@njit(cache=True, error_model="numpy")
def _velocities(mode, Z, out):
    for k in range(Z.shape[0]):
        velocity(mode, Z[k], out[k])


def velocities(mode, w):
    """v (N, nv) from the integrated coordinates w (N, nv)."""
    w = np.ascontiguousarray(np.atleast_2d(w), dtype=float)
    out = np.empty_like(w)
    _velocities(mode, w, out)
    return out


def rhs_scratch(tab: Tables):
    """The flat scratch of ``rhs_one``."""
    return np.empty(flat_size(unpack(tab.I)))


@njit(cache=True, error_model="numpy")
def rhs_one(F, I, mode, z, dz, u, W, S):
    """``rhs`` called from Python (S: ``rhs_scratch``)."""
    t = unpack(I)
    return rhs(F, I, t, mode, z, dz, u, W, flat_work(t, S))


@njit(cache=True, error_model="numpy")
def rhs(F, I, t, mode, z, dz, u, W, wk):
    """dz/dt into dz, u and W (wk: ``work``); returns (V, finite, in_domain)."""
    nq, nv = t.nq, t.nv
    q = z[:nq]
    v, gP, A, pos, cs, E, gS = wk
    velocity(mode, z[nq:], v)
    V, P = _control_inline(F, I, t, q, v, u, W, gP, A, pos, cs, E, gS)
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
            dz[nq + c] = -F[t.alpha + c] * abs(v[c]) - m * G
    ok = math.isfinite(V)
    for i in range(nq + nv):
        ok = ok and math.isfinite(dz[i])
    inside = True
    for i in range(t.m):
        inside = inside and W[i] > 0.0
    return V, ok, inside


@njit(cache=True, error_model="numpy")
def rhs_jacobian(F, I, t, mode, z, J):
    """d(dz/dt)/dz into J (n, n), from the analytic Hessian of P."""
    nq, nv = t.nq, t.nv
    q = z[:nq]
    v = np.empty(nv)
    velocity(mode, z[nq:], v)
    P, gP, HP, W = potential_hessian(F, I, t, q)
    A = np.empty((nq, nv))
    A_of(F, I, t, q, A)
    J[:] = 0.0
    dAv = np.zeros((nq, nq))
    dG = np.zeros((nv, nq))                       # dG/dq = d(A^T)/dq grad P + A^T Hess P
    dA_terms(F, I, t, q, v, gP, dAv, dG)
    for c in range(nv):
        for r in range(nq):
            a = A[r, c]
            if a != 0.0:
                for l in range(nq):
                    dG[c, l] += a * HP[r, l]
    J[:nq, :nq] = dAv
    for c in range(nv):
        m = mode[c]
        a = F[t.alpha + c]
        dv = 1.0 if m == 0 else 0.0 if m == 2 else v[c]     # dv_c / dw_c
        for r in range(nq):
            J[r, nq + c] = A[r, c] * dv
        if m == 0 and t.kinetic == 0:           # u = -alpha v - G
            for r in range(nq):
                J[nq + c, r] = -dG[c, r]
            J[nq + c, nq + c] = -a
        elif m == 0:                            # u = (-alpha v - G) |v|
            G = 0.0
            for r in range(nq):
                G += A[r, c] * gP[r]
                J[nq + c, r] = -abs(v[c]) * dG[c, r]
            sg = 1.0 if v[c] > 0 else -1.0 if v[c] < 0 else 0.0
            J[nq + c, nq + c] = -a * abs(v[c]) + (-a * v[c] - G) * sg
        elif m != 2:                            # dw/dt = -alpha |v| - s G
            for r in range(nq):
                J[nq + c, r] = -m * dG[c, r]
            J[nq + c, nq + c] = -a * abs(v[c])
