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
    or itself a moving point (W17, Table 3.1); with ``inside``,
    W = 1/2 (r^2 - |p - o - offset|^2) keeps p within r of a point held at an
    offset from o (the bar of the cooperative dual-arm variant).
    Beyond the thesis (the whole-body variants), p may be the closest point of
    a whole link and o that of another link or the bar: the minimum distance
    between two capsules.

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
    """W = 1/2 (|p - o|^2 - r^2) for point p; o is a fixed (x, y) or a point name.
    ``inside``: W = 1/2 (r^2 - |p - o - offset|^2).

    With ``to``, p is the point of the segment from ``point`` to ``to`` (a link)
    closest to o: the minimum distance technique. With ``center_to`` as well, o
    is itself the closest point of the segment from ``center`` to ``center_to``
    (another link, the bar): two capsules, ``radius`` the sum of their radii.
    With p = a + s (b - a) and o = c + t (e - c) the closest pair, the gradient
    needs no derivative of s or t (at an interior minimum d|p - o|^2/ds = 0, at
    an end s is constant; likewise t), so with d = p - o

        dW/da = (1 - s) d,  dW/db = s d,  dW/dc = -(1 - t) d,  dW/de = -t d,

    continuous as s or t passes an end. Where the closest pair is not unique
    (parallel links) this is one element of the subdifferential. Crossing
    segments have distance 0 (W = -r^2 / 2 < 0): outside D(V)."""

    name: str
    beta: float
    point: str
    center: tuple[float, float] | str
    radius: float
    inside: bool = False
    offset: tuple[float, float] = (0.0, 0.0)
    to: str | None = None
    center_to: str | None = None


@dataclass(frozen=True)
class Attraction:
    """One part of F: a point's distance to its target over the given axes.

    ``norm = "quadratic"``: 1/2 sum (p_a - t_a)^2; ``norm = "abs"``: sum |p_a - t_a|.
    """

    point: str
    target: tuple[float, float]
    axes: tuple[int, ...] = (0, 1)
    norm: str = "quadratic"


def _param(p, a, ab, L2):
    """The parameter in [0, 1] of the point of segment a + s ab closest to p (0 if ab = 0)."""
    return np.clip(((p - a) * ab).sum(axis=-1) / np.where(L2 > 0, L2, 1.0), 0.0, 1.0)


_ONTO, _FAR = [2, 2, 0, 0], [3, 3, 1, 1]     # each end's other segment: its start and far end


def _closest(Px, Py):
    """d = p - o for the closest pair p = a + s (b - a), o = c + t (e - c) of two
    segments, from the x and y of their ends [a, b, c, e] (B, m, 4) each; d as
    (B, m, 2), s and t (B, m). In the plane, segments that do not cross are
    closest at an end of one of them, so the pair is the best of four
    end-to-segment projections (a, b onto [c, e]; c, e onto [a, b]); crossing
    segments get d = 0. Components are kept apart: sums over an axis of
    length 2 are slow in numpy."""
    Ox, Oy = Px[..., _ONTO], Py[..., _ONTO]                # the segment each end is projected onto
    Ux, Uy = Px[..., _FAR] - Ox, Py[..., _FAR] - Oy
    Rx, Ry = Px - Ox, Py - Oy
    L = Ux * Ux + Uy * Uy
    par = np.clip((Rx * Ux + Ry * Uy) / np.where(L > 0, L, 1.0), 0.0, 1.0)
    Dx, Dy = Rx - par * Ux, Ry - par * Uy                  # each end minus its projection
    k = np.argmin(Dx * Dx + Dy * Dy, axis=-1)
    flat = k.ravel() + 4 * np.arange(k.size)             # the best of the four, as flat indices

    def pick(A):
        return A.ravel()[flat].reshape(k.shape)

    pk = pick(par)
    # d is p - o: the ends of [c, e] (k = 2, 3) give o - p
    sign = np.where(k >= 2, -1.0, 1.0)
    side = Ux * Ry - Uy * Rx                               # which side of the other segment each end lies
    crossing = (side[..., 0] * side[..., 1] < 0) & (side[..., 2] * side[..., 3] < 0)
    sign = np.where(crossing, 0.0, sign)
    d = np.stack([sign * pick(Dx), sign * pick(Dy)], axis=-1)
    s = np.where(k == 0, 0.0, np.where(k == 1, 1.0, pk))
    t = np.where(k == 2, 0.0, np.where(k == 3, 1.0, pk))
    return d, s, t


# d|s|/ds is taken as sign(s) with sign(0) = 0 (np.sign): the subgradient that
# leaves a state resting exactly on the kink without a push either way.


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

        nf = 2 * npts + nq
        bounds = [t for t in self.terms if isinstance(t, Bound)]
        circles = [t for t in self.terms if isinstance(t, Circle)]
        # Internally bounds come first, then circles; _perm restores report order.
        internal = bounds + circles
        perm = np.array([internal.index(t) for t in self.terms], dtype=int)
        self._perm = None if np.array_equal(perm, np.arange(len(perm))) else perm
        self._inv = None if self._perm is None else np.argsort(perm)
        self._nb = len(bounds)
        self._b_idx = np.array([feature_index(t.feature, f"avoid.{t.name}") for t in bounds], dtype=int)
        self._b_s = np.array([float(t.side) for t in bounds])
        self._b_c = np.array([t.c for t in bounds])
        absolute = np.array([t.absolute for t in bounds], dtype=bool)
        self._b_absf, self._b_linf = absolute.astype(float), (~absolute).astype(float)
        self._b_sel = np.zeros((len(bounds), nf))                    # dW_b / dX = (dW_b/df) * sel
        self._b_sel[np.arange(len(bounds)), self._b_idx] = 1.0
        p_idx = np.array([point_index(t.point, f"avoid.{t.name}") for t in circles], dtype=int)
        e_idx = np.array([point_index(t.to, f"avoid.{t.name}.to") if t.to else point_index(t.point, "")
                          for t in circles], dtype=int)
        for t in circles:
            if (t.to or t.center_to) and t.inside:
                raise ValueError(f"avoid.{t.name}: a link (to) can only be kept outside a circle")
            if t.center_to and not isinstance(t.center, str):
                raise ValueError(f"avoid.{t.name}: a segment obstacle runs between two points")
        moving = np.array([isinstance(t.center, str) for t in circles], dtype=bool)
        o_idx = np.array([point_index(t.center, f"avoid.{t.name}") if isinstance(t.center, str) else 0
                          for t in circles], dtype=int)
        self._c_pidx = (2 * p_idx[:, None] + np.arange(2)).reshape(-1, 2)
        self._c_eidx = (2 * e_idx[:, None] + np.arange(2)).reshape(-1, 2)   # the link's far end (= p for a point)
        f_idx = np.array([point_index(t.center_to, f"avoid.{t.name}.segment") if t.center_to else o_idx[i]
                          for i, t in enumerate(circles)], dtype=int)
        self._c_oidx = (2 * o_idx[:, None] + np.arange(2)).reshape(-1, 2)
        self._c_fidx = (2 * f_idx[:, None] + np.arange(2)).reshape(-1, 2)  # the obstacle's far end (= o)
        self._c_segments = any(t.center_to for t in circles)
        self._c_movf = moving.astype(float)[:, None]
        self._c_fixed = np.array([np.add((0.0, 0.0) if isinstance(t.center, str) else t.center, t.offset)
                                  for t in circles], dtype=float).reshape(-1, 2)
        # the four ends [a, b, c, e] of each term in one gather: X[:, ends] * mov + fix
        self._c_ends = np.stack([self._c_pidx, self._c_eidx, self._c_oidx, self._c_fidx], axis=1)
        self._c_endmov = np.stack([np.ones_like(self._c_movf), np.ones_like(self._c_movf),
                                   self._c_movf, self._c_movf], axis=1)
        self._c_endfix = np.stack([np.zeros_like(self._c_fixed), np.zeros_like(self._c_fixed),
                                   self._c_fixed, self._c_fixed], axis=1)
        self._c_side = np.array([-1.0 if t.inside else 1.0 for t in circles])   # W's sign
        self._c_r2 = np.array([t.radius ** 2 for t in circles])
        # dW_c / dX = sum_axis d_axis ((1 - s) selA + s selB - (1 - t) selC - t selE),
        # d = p - o, scaled by W's sign: A the link's first point, B its far end,
        # C, E the ends of a moving obstacle (C = E for a moving centre).
        n = np.arange(len(circles))
        self._c_selA, self._c_selB, self._c_selC, self._c_selE = (np.zeros((2, len(circles), nf)) for _ in range(4))
        for a in (0, 1):
            self._c_selA[a, n, self._c_pidx[:, a]] = self._c_side
            self._c_selB[a, n, self._c_eidx[:, a]] = self._c_side
            self._c_selC[a, n, self._c_oidx[:, a]] = moving * self._c_side
            self._c_selE[a, n, self._c_fidx[:, a]] = moving * self._c_side
        self.beta = np.array([t.beta for t in self.terms])
        self._beta_int = self.beta if self._inv is None else self.beta[self._inv]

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
        f_abs = np.array(f_abs, dtype=bool)
        self._f_absf, self._f_linf = f_abs.astype(float), (~f_abs).astype(float)
        self._f_sel = np.zeros((len(f_idx), nf))
        self._f_sel[np.arange(len(f_idx)), self._f_idx] = 1.0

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
        """W (B, m) in internal order, dW/df of the bounds (B, mb), d = p - o of the circles (B, mc, 2)."""
        f = X[:, self._b_idx]
        dg = self._b_absf * np.sign(f) + self._b_linf                # sign(f) for |f|, else 1
        gb = self._b_s * dg
        Wb = gb * f - self._b_s * self._b_c                           # s (g(f) - c), g(f) = dg * f
        # x and y of the four ends a, b, c, e of each term, (B, mc, 4) each
        # (np.take keeps them C-ordered; X[:, idx] with a 2-D idx would not)
        ex = np.take(X, self._c_ends[..., 0], axis=1) * self._c_endmov[..., 0] + self._c_endfix[..., 0]
        ey = np.take(X, self._c_ends[..., 1], axis=1) * self._c_endmov[..., 0] + self._c_endfix[..., 1]
        if self._c_segments:
            d, s, t = _closest(ex, ey)
        else:
            ends = np.stack([ex, ey], axis=-1)
            a, b, o = ends[:, :, 0], ends[:, :, 1], ends[:, :, 2]
            # every obstacle a point: the closest point of each link (t unused)
            ab = b - a
            s = _param(o, a, ab, (ab * ab).sum(axis=-1))
            d, t = a + s[..., None] * ab - o, np.zeros_like(s)
        Wc = 0.5 * self._c_side * ((d * d).sum(axis=-1) - self._c_r2)
        return np.concatenate([Wb, Wc], axis=1), gb, (d, s, t)

    def _circle_dX(self, d, s, t, w=None):
        """sum over the circle terms' dW/dX, weighted by w (B, mc), or each term's (w None)."""
        if w is not None:
            # the weighted sum as products with the selections, (B, mc) @ (mc, nf):
            # no (B, mc, nf) intermediate on the controller's path
            out = 0.0
            for ax in (0, 1):
                k = w * d[..., ax]
                out = out + (k * (1.0 - s)) @ self._c_selA[ax] + (k * s) @ self._c_selB[ax] \
                    - (k * (1.0 - t)) @ self._c_selC[ax] - (k * t) @ self._c_selE[ax]
            return out
        u, v = (1.0 - s)[..., None], s[..., None]
        y, z = (1.0 - t)[..., None], t[..., None]
        out = 0.0
        for ax in (0, 1):
            k = d[..., ax, None]
            out = out + k * (u * self._c_selA[ax] + v * self._c_selB[ax] - y * self._c_selC[ax] - z * self._c_selE[ax])
        return out

    def _attraction_X(self, X):
        e = X[:, self._f_idx] - self._f_t
        de = self._f_absf * np.sign(e) + self._f_linf * e              # dF/de
        F = (de * e * (self._f_absf + 0.5 * self._f_linf)).sum(axis=1)  # |e| or e^2 / 2
        return F, de @ self._f_sel

    def _report(self, W):
        return W if self._perm is None else W[..., self._perm]

    def margins(self, q):
        """W (B, m) and grad W (B, m, nq), in the order of ``names``."""
        X, Jp = self.features(q)
        W, gb, (d, s, t) = self._margins_X(X)
        dWdX = np.concatenate([np.broadcast_to(gb[..., None] * self._b_sel, (len(X), self._nb, X.shape[1])),
                               self._circle_dX(d, s, t)], axis=1)
        return self._report(W), self._report(self._to_q(dWdX, Jp).transpose(0, 2, 1)).transpose(0, 2, 1)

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
        W, gb, d = self._margins_X(X)
        if W.size and W.min() <= 0:
            # Outside D(V) the numbers mean nothing (callers check W); say so quietly.
            with np.errstate(divide="ignore", invalid="ignore"):
                return self._combine(F, dFdX, W, gb, d, Jp)
        return self._combine(F, dFdX, W, gb, d, Jp)

    def _combine(self, F, dFdX, W, gb, d, Jp):
        ratio = self._beta_int / W                                    # beta_i / W_i
        S = 1.0 + ratio.sum(axis=1)
        w = ratio / W                                                 # beta_i / W_i^2
        nb = self._nb
        d, s, t = d
        sum_dW = (w[:, :nb] * gb) @ self._b_sel
        if d.shape[1]:
            sum_dW = sum_dW + self._circle_dX(d, s, t, w[:, nb:])
        dPdX = dFdX * S[:, None] - F[:, None] * sum_dW
        return F * S, self._to_q(dPdX, Jp), self._report(W)
