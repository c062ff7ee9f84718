"""Anchored planar n-link arm, Ali (2006) eq. (2.1)-(2.2).

Coordinates ``theta1..thetan`` are the relative joint angles (the thesis's
x3, x4, x5 for n = 3); velocities are their rates (x6, x7, x8), so A(q) = I.

The thesis also carries the end-effector position (x1, x2) as two extra states
with dx1/dt, dx2/dt from (2.2). Those two rows are exactly the velocity of a
point fixed to the last link, so (x1, x2) here is the point ``end_effector``
computed from the angles: the same dynamics with two fewer states and no drift
(tests/test_robots.py integrates (2.3) literally and compares). It is the tip
unless the initial (x1, x2) says otherwise (Tables 2.2 and 3.2 print an x1, x2
that their angles do not give): then it is the point
of the last link that starts there.
"""

from __future__ import annotations

import numpy as np


class PlanarArm:
    """Planar arm with its base at ``base`` and link lengths ``links``.

    Points, each prefixed by ``prefix``: ``elbow1 .. elbow{n-1}`` (the thesis's
    First and Second elbows), ``tip``, ``end_effector`` (a point fixed to the
    last link at ``effector = (a, b)`` in that link's frame from its joint;
    default ``(l_n, 0)``: the tip) and ``base``.
    """

    def __init__(self, links, base=(0.0, 0.0), prefix: str = "", effector=None):
        self.links = np.asarray(links, dtype=float)
        if self.links.ndim != 1 or len(self.links) < 1:
            raise ValueError("robot.links: need a list of link lengths")
        if not np.all(np.isfinite(self.links)) or np.any(self.links <= 0):
            raise ValueError("robot.links: every link length must be finite and > 0")
        self.base = np.asarray(base, dtype=float)
        self.prefix = prefix
        self.label = prefix.rstrip("_") or "arm"
        n = len(self.links)
        self.effector = np.array((self.links[-1], 0.0) if effector is None else effector, dtype=float)
        self.coords = tuple(f"{prefix}theta{i + 1}" for i in range(n))
        self.velocities = tuple(f"{prefix}theta{i + 1}_dot" for i in range(n))
        # The base last: a fixed point (zero Jacobian), so that link 1 can carry
        # a margin from the base to elbow 1 like every other link.
        self.point_names = tuple(
            [f"{prefix}elbow{i + 1}" for i in range(n - 1)] + [f"{prefix}tip", f"{prefix}end_effector",
                                                               f"{prefix}base"])
        # Segments: the n links and the vector from the last joint to the end
        # effector. Segment i has absolute angle phi_i = (T q)_i + delta_i and
        # length L_i; with c_i = L_i cos phi_i, s_i = L_i sin phi_i, every point
        # is a sum of segments and every Jacobian entry a sum over the segments
        # that joint j turns (eq. (2.2)):
        #   x_k = sum_{i in S_k} c_i,  d x_k / d theta_j = -sum_{i in S_k, T_ij = 1} s_i,
        #   y_k = sum_{i in S_k} s_i,  d y_k / d theta_j =  sum_{i in S_k, T_ij = 1} c_i,
        # so one matrix product gives them all.
        tri = np.tril(np.ones((n, n)))
        self._T = np.vstack([tri, tri[-1]])                               # (n + 1, n)
        self._L = np.append(self.links, np.hypot(*self.effector))
        self._delta = np.append(np.zeros(n), np.arctan2(self.effector[1], self.effector[0]))
        S = np.zeros((n + 1, n + 1))                                      # S[i, k] = segment i in point k
        for k in range(n):                                                # elbows and tip
            S[:k + 1, k] = 1.0
        S[:n - 1, n] = S[n, n] = 1.0                                      # end effector
        dep = S[:, :, None] * self._T[:, None, :]                         # (segment, point, joint)
        self._sums = np.concatenate([S, dep.reshape(n + 1, -1)], axis=1)
        self._n = n
        self._I = np.eye(n)[None]

    @staticmethod
    def effector_at(links, q0, point, base=(0.0, 0.0)):
        """The offset (a, b) in the last link's frame of the point that is at
        ``point`` (world) when the arm is at ``q0``."""
        arm = PlanarArm(links, base)
        pos, _ = arm.points(np.asarray(q0, float)[None])
        joint = pos[0, len(links) - 2] if len(links) > 1 else np.asarray(base, float)  # last joint: elbow n-1
        phi = float(np.sum(q0))
        c, s = np.cos(phi), np.sin(phi)
        d = np.asarray(point, float) - joint
        return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])

    def points(self, q):
        B, n = q.shape[0], self._n
        phi = q @ self._T.T + self._delta                                 # (B, n + 1)
        cs = np.empty((B, 2, n + 1))
        cs[:, 0] = self._L * np.cos(phi)
        cs[:, 1] = self._L * np.sin(phi)
        R = cs @ self._sums                                               # (B, 2, P + P n)
        P = n + 1
        pos = np.empty((B, P + 1, 2))
        pos[:, :P] = R[:, :, :P].transpose(0, 2, 1) + self.base          # (B, P, 2)
        pos[:, P] = self.base
        band = R[:, :, P:].reshape(B, 2, P, n)                            # (B, axis, point, joint)
        jac = np.zeros((B, P + 1, 2, n))
        jac[:, :P, 0] = -band[:, 1]
        jac[:, :P, 1] = band[:, 0]
        return pos, jac

    def A(self, q):
        # Constant: returned with a batch axis of 1, which broadcasts.
        return self._I
