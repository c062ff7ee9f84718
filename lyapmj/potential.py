"""The potential of the Lyapunov-based control scheme, Ali (2006) eq. (2.9):

    P(q) = F(q) * (1 + sum_i beta_i / W_i(q)),

with its analytic gradient

    grad P = grad F * (1 + sum_i beta_i / W_i) - F * sum_i beta_i grad W_i / W_i^2.

Thesis symbols and code names:

* ``F``: target attraction, eq. (2.8) F0 = 1/2 |x - p|^2, eq. (3.2) F2 (several
  points), section 2.6.1 F1 = |x2 - p2| (``norm = "abs"``).
* ``W_i``: avoidance functions (margins), Table 2.1 and (2.4)-(2.7). Two shapes
  cover all of them:

  - ``Bound``: W = s * (g(f) - c), f a coordinate or one axis of a point,
    g = identity or |.|, s = +1 ("above c") or -1 ("below c"). W1..W16 of
    Table 2.1 and W5 of section 2.6.1 are of this form.
  - ``Circle``: W = 1/2 (|p - o|^2 - r^2), the centre o fixed (W17, Table 2.1)
    or itself a moving point (W17, Table 3.1).

Everything is evaluated for a batch of configurations: ``q`` has shape
``(B, nq)`` and every returned array has that leading batch axis. Terms of one
shape are evaluated together with index arrays, so the cost hardly grows with
the number of terms. This module does not import MuJoCo.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

AXES = {"x": 0, "y": 1}


@dataclass(frozen=True)
class Bound:
    """W = s * (g(feature) - c); feature is a coordinate name or 'point.x'/'point.y'."""

    name: str
    beta: float
    feature: str
    side: int          # +1: W = g - c ("above"), -1: W = c - g ("below")
    c: float
    absolute: bool = False


@dataclass(frozen=True)
class Circle:
    """W = 1/2 (|p - o|^2 - r^2) for point p; o is a fixed (x, y) or a point name."""

    name: str
    beta: float
    point: str
    center: tuple[float, float] | str
    radius: float


@dataclass(frozen=True)
class Attraction:
    """One part of F: a point's distance to its target over the given axes.

    ``norm = "quadratic"``: 1/2 sum (p_a - t_a)^2; ``norm = "abs"``: sum |p_a - t_a|.
    """

    point: str
    target: tuple[float, float]
    axes: tuple[int, ...] = (0, 1)
    norm: str = "quadratic"


def _sign(x):
    # sign(0) = 0: the subgradient of |.| at 0 chosen so that a state resting on
    # the kink feels no push either way (see the arm-wall scenario's notes).
    return np.sign(x)


class Potential:
    """P(q) for one robot. ``terms`` are Bound and Circle margins in report order."""

    def __init__(self, robot, attraction: list[Attraction], terms: list[Bound | Circle]):
        self.robot = robot
        self.terms = list(terms)
        self.names = tuple(t.name for t in self.terms)
        if len(set(self.names)) != len(self.names):
            raise ValueError("avoid: duplicate avoidance function names")
        pnames = list(robot.point_names)
        npts, nq = len(pnames), len(robot.coords)
        self.n_points, self.nq = npts, nq

        def point_index(name, field):
            if name not in pnames:
                raise ValueError(f"{field}: unknown point {name!r} (robot has {pnames})")
            return pnames.index(name)

        def feature_index(feature, field):
            # Features are laid out as [p0.x, p0.y, p1.x, ..., q0, q1, ...].
            if feature in robot.coords:
                return 2 * npts + robot.coords.index(feature)
            point, dot, axis = feature.rpartition(".")
            if not dot or axis not in AXES:
                raise ValueError(
                    f"{field}: {feature!r} is neither a coordinate {list(robot.coords)} "
                    "nor 'point.x' / 'point.y'")
            return 2 * point_index(point, field) + AXES[axis]

        order = {t.name: i for i, t in enumerate(self.terms)}
        bounds = [t for t in self.terms if isinstance(t, Bound)]
        circles = [t for t in self.terms if isinstance(t, Circle)]
        self._b_slot = np.array([order[t.name] for t in bounds], dtype=int)
        self._b_idx = np.array([feature_index(t.feature, f"avoid.{t.name}") for t in bounds], dtype=int)
        self._b_s = np.array([float(t.side) for t in bounds])
        self._b_c = np.array([t.c for t in bounds])
        self._b_abs = np.array([t.absolute for t in bounds], dtype=bool)
        self._c_slot = np.array([order[t.name] for t in circles], dtype=int)
        self._c_p = np.array([point_index(t.point, f"avoid.{t.name}") for t in circles], dtype=int)
        self._c_moving = np.array([isinstance(t.center, str) for t in circles], dtype=bool)
        self._c_o = np.array(
            [point_index(t.center, f"avoid.{t.name}") if isinstance(t.center, str) else 0
             for t in circles], dtype=int)
        self._c_fixed = np.array(
            [(0.0, 0.0) if isinstance(t.center, str) else t.center for t in circles],
            dtype=float).reshape(-1, 2)
        self._c_r2 = np.array([t.radius ** 2 for t in circles])
        self.beta = np.array([t.beta for t in self.terms])

        f_idx, f_t, f_abs = [], [], []
        for a in attraction:
            k = point_index(a.point, "attract.point")
            for ax in a.axes:
                f_idx.append(2 * k + ax)
                f_t.append(a.target[ax])
                f_abs.append(a.norm == "abs")
        if not f_idx:
            raise ValueError("attract: at least one target is needed")
        self._f_idx = np.array(f_idx, dtype=int)
        self._f_t = np.array(f_t)
        self._f_abs = np.array(f_abs, dtype=bool)
        self._eye = np.eye(nq)

    # -- pieces --------------------------------------------------------------
    # Every margin and F depend on q only through the features
    # X = [p0.x, p0.y, p1.x, ..., q0, q1, ...] (B, nf). Their gradients are
    # formed in feature space first and mapped to q once: d/dq = d/dX @ dX/dq.

    def features(self, q):
        """X (B, nf) and the point Jacobians (B, 2 * n_points, nq)."""
        pos, jac = self.robot.points(q)
        B = q.shape[0]
        return np.concatenate([pos.reshape(B, -1), q], axis=1), jac.reshape(B, -1, self.nq)

    def _to_q(self, dX, Jp):
        """Map gradients over features (B, ..., nf) to gradients over q (B, ..., nq)."""
        k = Jp.shape[1]
        return np.einsum("b...f,bfq->b...q", dX[..., :k], Jp) + dX[..., k:]

    def _margins_X(self, X):
        B = X.shape[0]
        W = np.empty((B, len(self.terms)))
        dWdX = np.zeros((B, len(self.terms), X.shape[1]))
        if len(self._b_idx):
            f = X[:, self._b_idx]
            dg = np.where(self._b_abs, _sign(f), 1.0)
            W[:, self._b_slot] = self._b_s * (f * dg - self._b_c)      # f * sign(f) = |f|
            dWdX[:, self._b_slot, self._b_idx] = self._b_s * dg
        if len(self._c_p):
            px = X[:, 2 * self._c_p[:, None] + (0, 1)]                   # (B, mc, 2)
            ox = np.where(self._c_moving[:, None], X[:, 2 * self._c_o[:, None] + (0, 1)], self._c_fixed)
            d = px - ox
            W[:, self._c_slot] = 0.5 * (np.sum(d * d, axis=-1) - self._c_r2)
            for a in (0, 1):
                dWdX[:, self._c_slot, 2 * self._c_p + a] = d[..., a]
                # a moving centre is pushed the other way: dW/do = -(p - o)
                dWdX[:, self._c_slot, 2 * self._c_o + a] -= np.where(self._c_moving, d[..., a], 0.0)
        return W, dWdX

    def _attraction_X(self, X):
        e = X[:, self._f_idx] - self._f_t
        de = np.where(self._f_abs, _sign(e), e)
        F = np.sum(np.where(self._f_abs, e * de, 0.5 * e * e), axis=1)
        dFdX = np.zeros_like(X)
        np.add.at(dFdX, (slice(None), self._f_idx), de)
        return F, dFdX

    def margins(self, q):
        """W (B, m) and grad W (B, m, nq), in the order of ``names``."""
        X, Jp = self.features(q)
        W, dWdX = self._margins_X(X)
        return W, self._to_q(dWdX, Jp)

    def attraction(self, q):
        """F (B,) and grad F (B, nq)."""
        X, Jp = self.features(q)
        F, dFdX = self._attraction_X(X)
        return F, self._to_q(dFdX, Jp)

    # -- the potential -------------------------------------------------------

    def evaluate(self, q):
        """P (B,), grad P (B, nq), W (B, m). Meaningful only where every W > 0."""
        X, Jp = self.features(q)
        F, dFdX = self._attraction_X(X)
        W, dWdX = self._margins_X(X)
        ratio = self.beta / W                                         # (B, m)
        S = 1.0 + ratio.sum(axis=1)
        dPdX = dFdX * S[:, None] - F[:, None] * np.einsum("bm,bmf->bf", ratio / W, dWdX)
        return F * S, self._to_q(dPdX, Jp), W
