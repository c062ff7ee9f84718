"""The core's numbers for many states at once, from Python: each function
takes rows of q (B, nq) and runs one compiled loop over them, state by state."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from lyapmj.core.control import Work, control, work
from lyapmj.core.geometry import offset, place, points, pull_point, segment
from lyapmj.core.hessian import potential_hessian
from lyapmj.core.kinematics import A_of
from lyapmj.core.margins import margin_rows, margin_values as _margin_values
from lyapmj.core.potential import attraction, potential
from lyapmj.core.tables import Tables, unpack


def _rows(Q):
    return np.ascontiguousarray(np.atleast_2d(Q), dtype=float)


@njit(cache=True, error_model="numpy")
def _geometry(F, I, Q, pos, jac, A, W, dW, with_margins):
    t = unpack(I)
    cs = np.empty((t.nseg, 2))
    for b in range(Q.shape[0]):
        points(F, I, t, Q[b], pos[b], jac[b], cs)
        A_of(F, I, t, Q[b], A[b])
        if with_margins:
            margin_rows(F, I, t, Q[b], pos[b], cs, W[b], dW[b])


def geometry(tab: Tables, Q, with_margins=False):
    """pos (B, npts, 2), jac (B, npts, 2, nq), A (B, nq, nv), and with
    ``with_margins`` W (B, m), grad W (B, m, nq)."""
    Q = _rows(Q)
    B = Q.shape[0]
    pos, jac = np.empty((B, tab.npts, 2)), np.empty((B, tab.npts, 2, tab.nq))
    A = np.empty((B, tab.nq, tab.nv))
    k = B if with_margins else 0
    W, dW = np.empty((k, tab.m)), np.empty((k, tab.m, tab.nq))
    _geometry(tab.F, tab.I, Q, pos, jac, A, W, dW, with_margins)
    return pos, jac, A, W, dW


@njit(cache=True, error_model="numpy")
def _positions(F, I, Q, pos):
    t = unpack(I)
    cs = np.empty((t.nseg, 2))
    for b in range(Q.shape[0]):
        place(F, I, t, Q[b], pos[b], cs, True)


def positions(tab: Tables, Q):
    """pos (B, npts, 2) alone: a metric's path of a point over a run's
    thousands of samples needs neither the Jacobians nor A (most of the
    cost and the memory of ``geometry``)."""
    Q = _rows(Q)
    pos = np.empty((Q.shape[0], tab.npts, 2))
    _positions(tab.F, tab.I, Q, pos)
    return pos


@njit(cache=True, error_model="numpy")
def _point_path(F, I, Q, k, out):
    t = unpack(I)
    for b in range(Q.shape[0]):
        q = Q[b]
        x, y = offset(F, I, t, q, 2 * k), offset(F, I, t, q, 2 * k + 1)
        for e in range(I[t.mem_off + k], I[t.mem_off + k + 1]):
            cx, cy = segment(F, I, t, q, I[t.mem + e])
            x += cx
            y += cy
        out[b, 0], out[b, 1] = x, y


def point_path(tab: Tables, Q, k):
    """Point k's (x, y) at each row of Q, (B, 2): a run's path of one point
    (its error to the target, say) costs a third of every point's."""
    Q = _rows(Q)
    out = np.empty((Q.shape[0], 2))
    _point_path(tab.F, tab.I, Q, int(k), out)
    return out


@njit(cache=True, error_model="numpy")
def _values(F, I, Q, W):
    t = unpack(I)
    pos, cs = np.empty((t.npts, 2)), np.empty((t.nseg, 2))
    for b in range(Q.shape[0]):
        place(F, I, t, Q[b], pos, cs, False)
        _margin_values(F, I, t, Q[b], pos, W[b])


def margin_values(tab: Tables, Q):
    """W (B, m) alone: the roadmap's validity checks."""
    Q = _rows(Q)
    W = np.empty((len(Q), tab.m))
    _values(tab.F, tab.I, Q, W)
    return W


@njit(cache=True, error_model="numpy")
def _segment_inside(F, I, t, a, b, step, pos, cs, W, q):
    """Whether the straight segment a -> b in q stays in D(V) (module doc of ``segments_inside``)."""
    span = 0.0
    for j in range(t.nq):
        span = max(span, abs(b[j] - a[j]))
    n = max(1, int(math.ceil(span / step)))
    for k in range(n + 1):
        f = k / n
        for j in range(t.nq):
            q[j] = a[j] + f * (b[j] - a[j])
        place(F, I, t, q, pos, cs, False)
        _margin_values(F, I, t, q, pos, W)
        for j in range(t.m):
            if not W[j] > 0:             # NaN included
                return False
    return True


@njit(cache=True, error_model="numpy")
def _segments_inside(F, I, A, B, step, ok):
    t = unpack(I)
    pos, cs, W, q = np.empty((t.npts, 2)), np.empty((t.nseg, 2)), np.empty(t.m), np.empty(t.nq)
    for i in range(A.shape[0]):
        ok[i] = _segment_inside(F, I, t, A[i], B[i], step, pos, cs, W, q)


def segments_inside(tab: Tables, A, B, step):
    """Whether each straight segment A[i] -> B[i] in q stays in D(V), checked
    at n + 1 evenly spaced points, n = ceil(max |B - A| / step); each check
    stops at the first point outside."""
    A, B = _rows(A), _rows(B)
    ok = np.empty(len(A), dtype=np.bool_)
    _segments_inside(tab.F, tab.I, A, B, float(step), ok)
    return ok


@njit(cache=True, error_model="numpy")
def _attraction_batch(F, I, Q, Fv, gF):
    t = unpack(I)
    pos, cs, Gf = np.empty((t.npts, 2)), np.empty((t.nseg, 2)), np.empty((t.npts, 2))
    for b in range(Q.shape[0]):
        place(F, I, t, Q[b], pos, cs, False)
        Fv[b] = attraction(F, I, t, Q[b], pos, gF[b], Gf)
        for k in range(t.npts):
            pull_point(F, I, t, cs, k, Gf[k, 0], Gf[k, 1], gF[b])


def attraction_batch(tab: Tables, Q):
    """F (B,) and grad F (B, nq)."""
    Q = _rows(Q)
    Fv, gF = np.empty(len(Q)), np.empty((len(Q), tab.nq))
    _attraction_batch(tab.F, tab.I, Q, Fv, gF)
    return Fv, gF


@njit(cache=True, error_model="numpy")
def _potential_batch(F, I, Q, P, gP, W):
    t = unpack(I)
    wk = work(t)
    for b in range(Q.shape[0]):
        P[b] = potential(F, I, t, Q[b], wk.pos, wk.cs, wk.G, W[b], gP[b], wk.gS)


def potential_batch(tab: Tables, Q):
    """P (B,), grad P (B, nq), W (B, m)."""
    Q = _rows(Q)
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
    Q = _rows(Q)
    B = len(Q)
    P, gP, HP = np.empty(B), np.empty((B, tab.nq)), np.empty((B, tab.nq, tab.nq))
    _hessian_batch(tab.F, tab.I, Q, P, gP, HP)
    return P, gP, HP


@njit(cache=True, error_model="numpy")
def _control_batch(F, I, Q, Vl, P, V, W, U, G, A):
    t = unpack(I)
    wk = work(t)
    gP = wk.gP
    for b in range(Q.shape[0]):
        # A(q) straight into its row of the output
        V[b], P[b] = control(F, I, t, Q[b], Vl[b], U[b], W[b], Work(wk.v, gP, A[b], wk.pos, wk.cs, wk.G, wk.gS))
        for c in range(t.nv):                   # G = A^T grad P, as control sums it
            Gc = 0.0
            for r in range(t.nq):
                Gc += A[b, r, c] * gP[r]
            G[b, c] = Gc


def control_batch(tab: Tables, Q, Vl):
    """V, u, G, W, P, A for a batch (B, nq), (B, nv)."""
    Q, Vl = _rows(Q), _rows(Vl)
    B = Q.shape[0]
    P, V = np.empty(B), np.empty(B)
    W, U = np.empty((B, tab.m)), np.empty((B, tab.nv))
    G, A = np.empty((B, tab.nv)), np.empty((B, tab.nq, tab.nv))
    _control_batch(tab.F, tab.I, Q, Vl, P, V, W, U, G, A)
    return {"V": V, "u": U, "G": G, "W": W, "P": P, "A": A}
