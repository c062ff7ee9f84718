"""Anchored planar n-link arm, Ali (2006) eq. (2.1)-(2.2).

Coordinates ``theta1..thetan`` are the relative joint angles (the thesis's
x3, x4, x5 for n = 3); velocities are their rates (x6, x7, x8), so A(q) = I.

The thesis also carries the end-effector position (x1, x2) as two extra states
with dx1/dt, dx2/dt from (2.2). Those two rows are exactly the Jacobian of a
point fixed to the last link, so (x1, x2) here is the point ``tip`` computed
from the angles: the same dynamics with two fewer states, and no drift between
(x1, x2) and the arm (tests/test_robots.py integrates (2.3) literally and
compares).
"""

from __future__ import annotations

import numpy as np


class PlanarArm:
    """Planar arm with its base at ``base`` and link lengths ``links``.

    Points: ``elbow1 .. elbow{n-1}`` (the thesis's First and Second elbows) and
    ``tip``, each prefixed by ``prefix``.
    """

    def __init__(self, links, base=(0.0, 0.0), prefix: str = ""):
        self.links = np.asarray(links, dtype=float)
        if self.links.ndim != 1 or len(self.links) < 1:
            raise ValueError("robot.links: need a list of link lengths")
        if not np.all(np.isfinite(self.links)) or np.any(self.links <= 0):
            raise ValueError("robot.links: every link length must be finite and > 0")
        self.base = np.asarray(base, dtype=float)
        n = len(self.links)
        self.coords = tuple(f"{prefix}theta{i + 1}" for i in range(n))
        self.velocities = tuple(f"{prefix}theta{i + 1}_dot" for i in range(n))
        self.point_names = tuple(
            [f"{prefix}elbow{i + 1}" for i in range(n - 1)] + [f"{prefix}tip"]
        )
        # phi = q @ tri.T are the absolute link angles (point k depends on joints j <= k).
        self._tri = np.tril(np.ones((n, n)))
        # With c_i = l_i cos phi_i, s_i = l_i sin phi_i, every coordinate of every
        # point and every entry of its Jacobian is a sum of c_i or s_i over an index
        # band, so one matrix product gives them all:
        #   x_k = sum_{i<=k} c_i,   d x_k / d theta_j = -sum_{j<=i<=k} s_i,
        #   y_k = sum_{i<=k} s_i,   d y_k / d theta_j =  sum_{j<=i<=k} c_i   (eq. (2.2)).
        band = np.zeros((n, n, n))                           # band[i, k, j] = 1 if j <= i <= k
        for i in range(n):
            band[i, i:, :i + 1] = 1.0
        self._sums = np.concatenate([self._tri.T, band.reshape(n, n * n)], axis=1)  # (n, n + n^2)
        self._n = n
        self._I = np.eye(n)[None]

    def points(self, q):
        B, n = q.shape[0], self._n
        phi = q @ self._tri.T                                         # (B, n)
        cs = np.empty((B, 2, n))
        cs[:, 0] = self.links * np.cos(phi)
        cs[:, 1] = self.links * np.sin(phi)
        R = cs @ self._sums                                           # (B, 2, n + n^2)
        pos = R[:, :, :n].transpose(0, 2, 1) + self.base              # (B, n, 2)
        band = R[:, :, n:].reshape(B, 2, n, n)                        # (B, axis, k, j)
        jac = np.empty((B, n, 2, n))
        jac[:, :, 0] = -band[:, 1]
        jac[:, :, 1] = band[:, 0]
        return pos, jac

    def A(self, q):
        # Constant: returned with a batch axis of 1, which broadcasts.
        return self._I
