"""Every robot of lyapmj as one planar chain, the form the compiled core reads
(lyapmj.core): segments with absolute angles phi_i = T_i . q + delta_i and
lengths L_i; points p_k = base_k + Lin_k q + sum_i S_ki L_i (cos phi_i, sin phi_i);
and the entries of A(q), each ``(row, col, g, arg, coef)`` meaning
A[row, col] += coef * g(q[arg]) with g one of 1, cos, sin, tan."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from lyapmj.core import A_CONST, A_COS, A_SIN, A_TAN, Tables, geometry, point_path, positions

__all__ = ["Chain", "ChainGeometry", "A_CONST", "A_COS", "A_SIN", "A_TAN"]


class Chain(NamedTuple):
    T: np.ndarray       # (nseg, nq)
    delta: np.ndarray   # (nseg,)
    L: np.ndarray       # (nseg,)
    S: np.ndarray       # (npts, nseg) which segments each point sums
    lin: np.ndarray     # (npts, 2, nq)
    base: np.ndarray    # (npts, 2)


_NO_TERMS = {
    "bounds": {"s": np.zeros(0), "c": np.zeros(0), "abs": np.zeros(0), "beta": np.zeros(0),
               "idx": np.zeros(0, np.int64), "out": np.zeros(0, np.int64)},
    "circles": {"mov": np.zeros((0, 4)), "fix": np.zeros((0, 4, 2)), "side": np.zeros(0), "r2": np.zeros(0),
                "beta": np.zeros(0), "pts": np.zeros((0, 4), np.int64), "out": np.zeros(0, np.int64)},
    "attraction": {"t": np.zeros(0), "abs": np.zeros(0), "idx": np.zeros(0, np.int64)},
}


class ChainGeometry:
    """``points`` and ``A`` of a robot that defines ``chain()`` and
    ``a_entries()``, evaluated by the compiled core."""

    _geometry_tables = None

    def tables(self, **terms) -> Tables:
        """The core's tables of this robot with the given terms (none: geometry only)."""
        parts = dict(_NO_TERMS, **terms)
        parts.setdefault("alpha", np.ones(len(self.velocities)))
        parts.setdefault("kinetic", "quadratic")
        return Tables(chain=self.chain(), a_entries=self.a_entries(), nv=len(self.velocities), **parts)

    def _tab(self):
        if self._geometry_tables is None:
            self._geometry_tables = self.tables()
        return self._geometry_tables

    def share_geometry(self, tab: Tables):
        """Use ``tab`` (tables built from this robot, with any terms) for the
        robot's own points and A: they read only its chain, and packing the
        tables again costs as much as a short run's verdicts."""
        if self._geometry_tables is None:
            self._geometry_tables = tab

    def points(self, q):
        """pos (B, n_points, 2) and jac = d pos / d q (B, n_points, 2, nq)."""
        pos, jac, _, _, _ = geometry(self._tab(), q)
        return pos, jac

    def positions(self, q):
        """pos (B, n_points, 2) alone."""
        return positions(self._tab(), q)

    def point_path(self, q, name):
        """The point ``name``'s (x, y) (B, 2) at each row of q."""
        return point_path(self._tab(), q, self.point_names.index(name))

    def A(self, q):
        """A(q) (B, nq, nv)."""
        return geometry(self._tab(), q)[2]
