"""The closest pair of two planar segments (lyapmj.core.closest), on its own:
the distance against a brute-force search, the envelope gradient and the
Hessian of 1/2 |d|^2 against finite differences, crossing segments at 0."""

import numpy as np
import pytest
from numba import njit

from helpers import fd_gradient
from lyapmj.core import closest as cp


@njit
def _half_d2(E):
    dx, dy, s, t, k, par, crossing = cp.closest(E)
    return 0.5 * (dx * dx + dy * dy)


@njit
def _grad(E):
    dx, dy, s, t, k, par, crossing = cp.closest(E)
    g = np.zeros(8)
    for n in range(4):
        w = cp.weight(n, s, t)
        g[2 * n] = w * dx
        g[2 * n + 1] = w * dy
    return g


@njit
def _hess(E):
    dx, dy, s, t, k, par, crossing = cp.closest(E)
    H = np.empty((8, 8))
    cp.distance_hessian(E, k, par, crossing, H)
    return H


def _brute(E, n=20001):
    """Every point of [a, b] (finely sampled), each projected onto [c, e]:
    the least squared distance, halved."""
    s = np.linspace(0, 1, n)[:, None]
    p = E[0] + s * (E[1] - E[0])
    u = E[3] - E[2]
    t = np.clip(((p - E[2]) @ u) / max(u @ u, 1e-300), 0, 1)[:, None]
    return 0.5 * np.min(np.sum((p - E[2] - t * u) ** 2, axis=1))


def _segments(rng, n):
    out = []
    while len(out) < n:
        E = rng.uniform(-2, 2, (4, 2))
        dx, dy, s, t, k, par, crossing = cp.closest(E)
        # away from ties between two candidate ends and from touching ends, where 1/2 |d|^2 has a kink
        if not crossing and 0.02 < par < 0.98 and dx * dx + dy * dy > 1e-2:
            out.append(E)
    return out


def test_distance_is_the_least_over_both_segments():
    rng = np.random.default_rng(0)
    for E in (rng.uniform(-2, 2, (4, 2)) for _ in range(200)):
        assert _half_d2(E) == pytest.approx(_brute(E), abs=1e-5)


def test_crossing_segments_are_at_distance_zero():
    E = np.array([[-1.0, 0.0], [1.0, 0.0], [0.0, -1.0], [0.0, 1.0]])
    assert cp.closest(E)[6] and _half_d2(E) == 0.0
    assert _half_d2(np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 1.0], [1.0, 1.0]])) == 1.0     # two points


def test_envelope_gradient_and_hessian_match_finite_differences():
    rng = np.random.default_rng(1)
    for E in _segments(rng, 40):
        x = E.ravel()
        g = _grad(E)
        np.testing.assert_allclose(g, fd_gradient(lambda y: _half_d2(y.reshape(4, 2)), x), atol=1e-7)
        H = _hess(E)
        np.testing.assert_allclose(H, fd_gradient(lambda y: _grad(y.reshape(4, 2)), x), atol=1e-6)
        np.testing.assert_allclose(H, H.T, atol=1e-12)
