"""dq/dt = A(q) v: A's entries and their derivatives.

A_rc = sum over its entries of coef g(q_arg), g one of 1, cos, sin, tan
(``tables.A_CONST`` ...): a fixed arm has A = I, a platform's pose rotates
its velocities, a car's heading rate is v tan(steering) / l.
"""

from __future__ import annotations

import math

from numba import njit

from lyapmj.core.tables import A_CONST, A_COS, A_SIN


@njit(cache=True, error_model="numpy", inline="always")
def _g(kind, x):
    return 1.0 if kind == A_CONST else math.cos(x) if kind == A_COS else math.sin(x) if kind == A_SIN \
        else math.tan(x)


@njit(cache=True, error_model="numpy", inline="always")
def A_of(F, I, t, q, A):
    """A (nq, nv) at q."""
    A[:] = 0.0
    for e in range(t.ne):
        r, c, g, x = I[t.aent + 4 * e], I[t.aent + 4 * e + 1], I[t.aent + 4 * e + 2], I[t.aent + 4 * e + 3]
        A[r, c] += F[t.acoef + e] * _g(g, q[x])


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
