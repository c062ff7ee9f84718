"""Robots as geometry: named coordinates, named points with Jacobians, and A(q).

A robot never computes a potential or a control. It supplies, for a batch of
configurations ``q`` of shape ``(B, nq)``:

* ``coords``: the names of the position coordinates q (the MuJoCo joint names),
* ``velocities``: the names of the velocity coordinates v (``dq/dt = A(q) v``),
* ``point_names`` and ``points(q) -> (pos, jac)`` with ``pos`` of shape
  ``(B, n_points, 2)`` and ``jac = d pos / d q`` of shape ``(B, n_points, 2, nq)``,
* ``positions(q) -> pos`` alone, for the paths of points over a run,
* ``A(q)`` of shape ``(B, nq, nv)``, or ``(1, nq, nv)`` where it does not
  depend on q (it broadcasts).

Everything the Lyapunov core needs comes through this interface, so the core
never branches on the kind of robot.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from lyapmj.errors import ScenarioError
from lyapmj.scenarios.robots.arm import PlanarArm
from lyapmj.scenarios.robots.chain import Chain, ChainGeometry
from lyapmj.scenarios.robots.mobile import MobileManipulator
from lyapmj.scenarios.robots.point_mass import PointMass


class Robot(Protocol):
    coords: tuple[str, ...]
    velocities: tuple[str, ...]
    point_names: tuple[str, ...]

    def points(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...

    def positions(self, q: np.ndarray) -> np.ndarray: ...

    def point_path(self, q: np.ndarray, name: str) -> np.ndarray: ...

    def A(self, q: np.ndarray) -> np.ndarray: ...


class Composite(ChainGeometry):
    """Several independent robots side by side (an arm and a driven obstacle).

    Coordinates, velocities and points are concatenated in the order given;
    A(q) is block diagonal and each point depends only on its own robot's q.
    """

    def __init__(self, parts: list[Robot]):
        self.parts = list(parts)
        self.coords = tuple(c for p in parts for c in p.coords)
        self.velocities = tuple(c for p in parts for c in p.velocities)
        self.point_names = tuple(n for p in parts for n in p.point_names)
        for kind, names in (("coordinate", self.coords), ("point", self.point_names)):
            dup = {n for n in names if names.count(n) > 1}
            if dup:
                raise ScenarioError("robot", f"duplicate {kind} name(s) {sorted(dup)}")
        self._q_slices, self._v_slices = [], []
        i = j = 0
        for p in parts:
            self._q_slices.append(slice(i, i + len(p.coords)))
            self._v_slices.append(slice(j, j + len(p.velocities)))
            i += len(p.coords)
            j += len(p.velocities)

    @property
    def velocity_parts(self):
        """(label, slice of v) of each part: which velocities each robot owns."""
        return [(p.label, sv) for p, sv in zip(self.parts, self._v_slices)]

    def chain(self):
        nq = len(self.coords)
        chains = [p.chain() for p in self.parts]
        T = np.zeros((sum(len(c.L) for c in chains), nq))
        S = np.zeros((len(self.point_names), len(T)))
        lin = np.zeros((len(self.point_names), 2, nq))
        i = k = 0
        for c, sq in zip(chains, self._q_slices):
            ns, npt = len(c.L), len(c.base)
            T[i:i + ns, sq] = c.T
            S[k:k + npt, i:i + ns] = c.S
            lin[k:k + npt, :, sq] = c.lin
            i, k = i + ns, k + npt
        return Chain(T, np.concatenate([c.delta for c in chains]), np.concatenate([c.L for c in chains]),
                     S, lin, np.concatenate([c.base for c in chains]))

    def a_entries(self):
        return [(r + sq.start, c + sv.start, g, a + sq.start, k)
                for p, sq, sv in zip(self.parts, self._q_slices, self._v_slices)
                for r, c, g, a, k in p.a_entries()]


__all__ = ["Robot", "Chain", "ChainGeometry", "Composite", "MobileManipulator", "PlanarArm", "PointMass"]
