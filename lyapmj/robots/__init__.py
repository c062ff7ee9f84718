"""Robots as geometry: named coordinates, named points with Jacobians, and A(q).

A robot never computes a potential or a control. It supplies, for a batch of
configurations ``q`` of shape ``(B, nq)``:

* ``coords``: the names of the position coordinates q (the MuJoCo joint names),
* ``velocities``: the names of the velocity coordinates v (``dq/dt = A(q) v``),
* ``point_names`` and ``points(q) -> (pos, jac)`` with ``pos`` of shape
  ``(B, n_points, 2)`` and ``jac = d pos / d q`` of shape ``(B, n_points, 2, nq)``,
* ``A(q)`` of shape ``(B, nq, nv)``, or ``(1, nq, nv)`` where it does not
  depend on q (it broadcasts).

Everything the Lyapunov core needs comes through this interface, so the core
never branches on the kind of robot.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from .arm import PlanarArm
from .mobile import MobileManipulator
from .point_mass import PointMass


class Robot(Protocol):
    coords: tuple[str, ...]
    velocities: tuple[str, ...]
    point_names: tuple[str, ...]

    def points(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...

    def A(self, q: np.ndarray) -> np.ndarray: ...


class Composite:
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
                raise ValueError(f"robot: duplicate {kind} name(s) {sorted(dup)}")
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

    def points(self, q):
        B, nq = q.shape
        pos = np.empty((B, len(self.point_names), 2))
        jac = np.zeros((B, len(self.point_names), 2, nq))
        k = 0
        for p, sq in zip(self.parts, self._q_slices):
            pp, pj = p.points(q[:, sq])
            n = pp.shape[1]
            pos[:, k:k + n] = pp
            jac[:, k:k + n, :, sq] = pj
            k += n
        return pos, jac

    def A(self, q):
        parts = [p.A(q[:, sq]) for p, sq in zip(self.parts, self._q_slices)]
        B = max(a.shape[0] for a in parts)
        out = np.zeros((B, len(self.coords), len(self.velocities)))
        for a, sq, sv in zip(parts, self._q_slices, self._v_slices):
            out[:, sq, sv] = a
        return out


__all__ = ["Robot", "Composite", "MobileManipulator", "PlanarArm", "PointMass"]
