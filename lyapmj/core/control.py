"""The control law, section 2.4.1: G = A(q)^T grad P, u = s(v) (-alpha v - G),
s(v) = 1 for K = 1/2 |v|^2 and |v| for K = sum |v_j| (section 2.6.1);
V = K(v) + P. The one control of the batch, the one-state call, the
reference's right-hand side and the physics loop."""

from __future__ import annotations

from collections import namedtuple

import numpy as np
from numba import njit

from lyapmj.core.cbf import cbf_control, cbf_solve
from lyapmj.core.kinematics import A_of
from lyapmj.core.potential import potential
from lyapmj.core.tables import CBF_QP, Tables, unpack


# Scratch for ``control`` and ``reference.rhs``, allocated once per loop,
# never per state: v (nv), grad P (nq), A (nq, nv), pos (npts, 2), cs (nseg,
# 2), G (2, npts, 2: the points' gradients), gS (nq). ``control`` leaves
# grad P in gP and A(q) in A.
Work = namedtuple("Work", "v gP A pos cs G gS")


@njit(cache=True, error_model="numpy", inline="always")
def work(t):
    """A ``Work`` for the tables' sizes."""
    return Work(np.empty(t.nv), np.empty(t.nq), np.empty((t.nq, t.nv)), np.empty((t.npts, 2)),
                np.empty((t.nseg, 2)), np.empty((2, t.npts, 2)), np.empty(t.nq))


@njit(cache=True, error_model="numpy")
def control(F, I, t, q, v, u, W, wk):
    """u into u (nv), W (m), grad P into wk.gP (nq), A(q) into wk.A (nq, nv);
    returns (V, P). A CBF-QP's law (``t.law`` CBF_QP) is its own (lyapmj.core.cbf)."""
    if t.law == CBF_QP:
        return cbf_control(F, I, t, q, v, u, W, wk)
    gP, A = wk.gP, wk.A
    P = potential(F, I, t, q, wk.pos, wk.cs, wk.G, W, gP, wk.gS)
    A_of(F, I, t, q, A)
    absolute = t.kinetic == 1
    K = 0.0                                     # summed velocity by velocity
    for c in range(t.nv):
        Gc = 0.0                                # G = A^T grad P
        for r in range(t.nq):
            Gc += A[r, c] * gP[r]
        vc = v[c]
        uc = -F[t.alpha + c] * vc - Gc
        if absolute:
            uc *= abs(vc)
            K += abs(vc)
        else:
            K += 0.5 * vc * vc
        u[c] = uc
    return K + P, P


# The same law inlined where a state is cheap (the reference's right-hand
# side): there a call, with a reference count for each of its arrays, is a
# sizeable share of the cost. The physics loop, the batch and the one-state
# call from Python (whose own call costs more) call it: each inlined copy
# adds the whole potential's compilation to the install.
control_inlined = njit(cache=True, error_model="numpy", inline="always")(control.py_func)


@njit(cache=True, error_model="numpy")
def flat_size(t):
    """Floats of one flat scratch array for ``flat_work``, W (m) at its head."""
    return t.m + t.nv + 2 * t.nq + t.nq * t.nv + 2 * t.npts + 2 * t.nseg + 4 * t.npts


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
    G = S[o:o + 4 * npts].reshape((2, npts, 2))
    o += 4 * npts
    return Work(v, gP, A, pos, cs, G, S[o:o + nq])


@njit(cache=True, error_model="numpy")
def _u_one(F, I, q, v, u, S):
    """u at one state; S (``flat_size`` floats) holds ``work``'s scratch, cut
    into views here: every array handed to a compiled function from Python
    costs its unboxing, more than the reshapes."""
    t = unpack(I)
    return control(F, I, t, q, v, u, S[:t.m], flat_work(t, S))[0]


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
def cbf_multipliers(F, I, Q, Vl):
    """The QP's multipliers (N, m) at each state (Q (N, nq), Vl (N, nv)): a
    barrier condition is active where its multiplier is > 0; NaN where the
    QP has no solution. Which smooth piece of the law each state is on."""
    t = unpack(I)
    out = np.empty((len(Q), t.m))
    u, W = np.empty(t.nv), np.empty(t.m)
    wk = work(t)
    for k in range(len(Q)):
        cbf_solve(F, I, t, Q[k], Vl[k], u, W, wk, out[k])
        if not np.isfinite(u[0]):
            out[k] = np.nan
    return out
