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
        # (n, n) lower-triangular ones: phi = q @ tri.T gives absolute link angles,
        # and point k depends on joint j <= k only.
        self._tri = np.tril(np.ones((n, n)))

    def points(self, q):
        phi = q @ self._tri.T                                        # (B, n) absolute link angles
        seg = self.links * np.stack([np.cos(phi), np.sin(phi)], axis=1)  # (B, 2, n) link vectors
        P = self.base[:, None] + np.cumsum(seg, axis=-1)              # (B, 2, n) elbows and tip
        prev = np.concatenate([np.broadcast_to(self.base[:, None], P[..., :1].shape), P[..., :-1]], axis=-1)
        # eq. (2.2): d p_k / d theta_j = (-(y_k - y_{j-1}), x_k - x_{j-1}) for j <= k,
        # the velocity of point k when joint j turns at unit rate.
        D = (P[..., :, None] - prev[..., None, :]) * self._tri       # (B, 2, k, j)
        jac = np.stack([-D[:, 1], D[:, 0]], axis=2)                  # (B, k, 2, j)
        return P.transpose(0, 2, 1), jac

    def A(self, q):
        return np.broadcast_to(np.eye(len(self.links)), (q.shape[0], len(self.links), len(self.links)))
