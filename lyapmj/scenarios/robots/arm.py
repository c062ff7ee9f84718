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

from lyapmj.errors import ScenarioError
from lyapmj.scenarios.robots.chain import A_CONST, Chain, ChainGeometry


class PlanarArm(ChainGeometry):
    """Planar arm with its base at ``base`` and link lengths ``links``.

    Points, each prefixed by ``prefix``: ``elbow1 .. elbow{n-1}`` (the thesis's
    First and Second elbows), ``tip``, ``end_effector`` (a point fixed to the
    last link at ``effector = (a, b)`` in that link's frame from its joint;
    default ``(l_n, 0)``: the tip) and ``base``.
    """

    placed_coords = ()          # placing the end effector moves no coordinate

    def __init__(self, links, base=(0.0, 0.0), prefix: str = "", effector=None, where: str = "robot"):
        self.links = np.asarray(links, dtype=float)
        if self.links.ndim != 1 or len(self.links) < 1:
            raise ScenarioError(f"{where}.links", "need a list of link lengths")
        if not np.all(np.isfinite(self.links)) or np.any(self.links <= 0):
            raise ScenarioError(f"{where}.links", "every link length must be finite and > 0")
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
        # length L_i; every point is a sum of segments (eq. (2.2)).
        tri = np.tril(np.ones((n, n)))
        T = np.vstack([tri, tri[-1]])                                     # (n + 1, n)
        L = np.append(self.links, np.hypot(*self.effector))
        delta = np.append(np.zeros(n), np.arctan2(self.effector[1], self.effector[0]))
        S = np.zeros((n + 2, n + 1))                                      # S[k, i] = segment i in point k
        for k in range(n):                                                # elbows and tip
            S[k, :k + 1] = 1.0
        S[n, :n - 1] = S[n, n] = 1.0                                      # end effector; the base sums none
        self._chain = Chain(T, delta, L, S, np.zeros((n + 2, 2, n)), np.tile(self.base, (n + 2, 1)))
        self._n = n

    def chain(self):
        return self._chain

    def a_entries(self):
        return [(j, j, A_CONST, 0, 1.0) for j in range(self._n)]      # A = I

    def placed(self, q, at):
        """(robot, q) with the end effector at ``at`` when the arm is at q: the
        arm's own end effector is the point of its last link that is there."""
        return PlanarArm(self.links, self.base, self.prefix, PlanarArm.effector_at(self.links, q, at, self.base)), q

    @staticmethod
    def effector_at(links, q0, point, base=(0.0, 0.0)):
        """The offset (a, b) in the last link's frame of the point that is at
        ``point`` (world) when the arm is at ``q0``."""
        arm = PlanarArm(links, base)
        pos = arm.positions(np.asarray(q0, float)[None])
        joint = pos[0, len(links) - 2] if len(links) > 1 else np.asarray(base, float)  # last joint: elbow n-1
        phi = float(np.sum(q0))
        c, s = np.cos(phi), np.sin(phi)
        d = np.asarray(point, float) - joint
        return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])
