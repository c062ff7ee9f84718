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

This module turns the terms into the tables of the compiled core
(lyapmj.core), which evaluates them. Everything is evaluated for a batch of
configurations: ``q`` has shape ``(B, nq)`` and every returned array has that
leading batch axis. This module does not import MuJoCo.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lyapmj import core
from lyapmj.errors import ScenarioError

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


class _Indexer:
    """Point and feature indices of a robot, with errors that name the field
    by its path in a scenario file (avoid[i], attract[k])."""

    def __init__(self, robot):
        self.robot, self.points = robot, list(robot.point_names)

    def point(self, name, field):
        if name not in self.points:
            raise ScenarioError(field, f"unknown point {name!r} (robot has {self.points})")
        return self.points.index(name)

    def feature(self, feature, field):
        # Features are laid out as [p0.x, p0.y, p1.x, ..., q0, q1, ...].
        if feature in self.robot.coords:
            return 2 * len(self.points) + self.robot.coords.index(feature)
        point, dot, axis = feature.rpartition(".")
        if not dot or axis not in AXES:
            raise ScenarioError(field, f"{feature!r} is neither a coordinate {list(self.robot.coords)} "
                                       "nor 'point.x' / 'point.y'")
        return 2 * self.point(point, field) + AXES[axis]


_INTS = {"idx", "out", "pts"}


def _arrays(d):
    return {k: np.array(v, dtype=np.int64 if k in _INTS else float) for k, v in d.items()}


def bound_table(terms, idx: _Indexer) -> dict:
    """The bounds W = s (g(X_f) - c) among ``terms``: feature, report slot, side, c, |.|, beta."""
    bounds = [(i, t) for i, t in enumerate(terms) if isinstance(t, Bound)]
    return _arrays({"idx": [idx.feature(t.feature, f"avoid[{i}]") for i, t in bounds],
                    "out": [i for i, _ in bounds], "s": [float(t.side) for _, t in bounds],
                    "c": [t.c for _, t in bounds], "abs": [float(t.absolute) for _, t in bounds],
                    "beta": [t.beta for _, t in bounds]})


def distance_table(terms, idx: _Indexer) -> dict:
    """The distances W = side / 2 (|d|^2 - r^2) among ``terms``, each as the four
    ends [a, b, c, e] of two segments: the link from ``point`` to ``to`` (a
    point: a = b) and the obstacle from ``center`` to ``center_to`` (a centre:
    c = e), each a robot point (moving) or a fixed position."""
    circles = [(i, t) for i, t in enumerate(terms) if isinstance(t, Circle)]
    c = {"pts": [], "mov": [], "fix": [], "out": [i for i, _ in circles],
         "side": [-1.0 if t.inside else 1.0 for _, t in circles],
         "r2": [t.radius ** 2 for _, t in circles], "beta": [t.beta for _, t in circles]}
    for i, t in circles:
        if (t.to or t.center_to) and t.inside:
            raise ScenarioError(f"avoid[{i}].inside", "a link (to) can only be kept outside a circle")
        if t.center_to and not isinstance(t.center, str):
            raise ScenarioError(f"avoid[{i}].segment", "a segment obstacle runs between two points")
        a = idx.point(t.point, f"avoid[{i}].point")
        e = idx.point(t.to, f"avoid[{i}].to") if t.to else a
        moving = isinstance(t.center, str)
        o = idx.point(t.center, f"avoid[{i}].{'segment' if t.center_to else 'circle'}") if moving else 0
        f = idx.point(t.center_to, f"avoid[{i}].segment") if t.center_to else o
        fixed = np.add((0.0, 0.0) if moving else t.center, t.offset)
        c["pts"].append([a, e, o, f])
        c["mov"].append([1.0, 1.0, float(moving), float(moving)])
        c["fix"].append([(0.0, 0.0), (0.0, 0.0), fixed, fixed])
    out = _arrays(c)
    out["pts"], out["mov"], out["fix"] = out["pts"].reshape(-1, 4), out["mov"].reshape(-1, 4), \
        out["fix"].reshape(-1, 4, 2)
    return out


def attraction_table(attraction, idx: _Indexer) -> dict:
    """F's attracted axes: feature, target, |.| or squared."""
    f = {"idx": [], "t": [], "abs": []}
    for n, at in enumerate(attraction):
        k = idx.point(at.point, f"attract[{n}].point")
        for ax in at.axes:
            f["idx"].append(2 * k + ax)
            f["t"].append(at.target[ax])
            f["abs"].append(float(at.norm == "abs"))
    if not f["idx"]:
        raise ScenarioError("attract", "at least one target is needed")
    return _arrays(f)


class Potential:
    """P(q) for one robot. ``terms`` are Bound and Circle margins in report
    order. Each family of terms -- bounds, distances (point, link, segment),
    attraction -- is turned into its own table by its own function below;
    the compiled core evaluates them."""

    def __init__(self, robot, attraction: list[Attraction], terms: list[Bound | Circle]):
        self.robot = robot
        self.terms = list(terms)
        self.names = tuple(t.name for t in self.terms)
        for i, n in enumerate(self.names):
            if n in self.names[:i]:
                raise ScenarioError(f"avoid[{i}].name", f"{n!r} is the name of avoid[{self.names.index(n)}] too")
        self.n_points, self.nq = len(robot.point_names), len(robot.coords)
        idx = _Indexer(robot)
        self.parts = {"bounds": bound_table(self.terms, idx), "circles": distance_table(self.terms, idx),
                      "attraction": attraction_table(attraction, idx)}
        self.beta = np.array([t.beta for t in self.terms])
        self.tables = robot.tables(**self.parts)
        robot.share_geometry(self.tables)

    def margin_bounds(self, at: dict) -> dict:
        """Upper bounds on the margins that the positions of some points alone
        decide (``at``: point -> (x, y); every attracted point on its target,
        say): term index -> bound. A bound on a point's axis is its value; the
        distance margin of a point, or of a link with that point as an end,
        against a fixed centre or a point in ``at`` is at most its value at
        that end (a link is at least as close as its ends). Terms that need
        anything else (a coordinate, a segment obstacle, an unplaced point)
        are left out. The one place these formulas live outside the core: the
        scenario's checks of its target and the feasibility bound use it."""
        at = {k: np.asarray(v, float) for k, v in at.items()}
        out = {}
        for i, t in enumerate(self.terms):
            if isinstance(t, Bound):
                point, _, axis = t.feature.rpartition(".")
                if point in at and axis in AXES:
                    g = at[point][AXES[axis]]
                    out[i] = float(t.side * ((abs(g) if t.absolute else g) - t.c))
            elif t.center_to is None:
                o = at.get(t.center) if isinstance(t.center, str) else np.asarray(t.center, float)
                ends = [at[p] for p in (t.point, t.to) if p in at]
                if o is None or not ends:
                    continue
                o = o + np.asarray(t.offset)
                d2 = [float(np.sum((p - o) ** 2)) for p in ends]
                # inside a circle a link is not allowed (Potential refuses it): a point's own value
                out[i] = 0.5 * (t.radius ** 2 - d2[0]) if t.inside else 0.5 * (min(d2) - t.radius ** 2)
        return out

    @property
    def kink_features(self):
        """The features inside an |.| (absolute bounds and attractions), where
        a derivative is one-sided."""
        b, f = self.parts["bounds"], self.parts["attraction"]
        return np.concatenate([b["idx"][b["abs"] > 0], f["idx"][f["abs"] > 0]]).astype(int)

    def features(self, q):
        """X = [p0.x, p0.y, p1.x, ..., q0, q1, ...] (B, nf) and the point Jacobians (B, 2 n_points, nq)."""
        q = np.atleast_2d(q)
        pos, jac, _, _, _ = core.geometry(self.tables, q)
        B = len(q)
        return np.concatenate([pos.reshape(B, -1), q], axis=1), jac.reshape(B, -1, self.nq)

    def margins(self, q):
        """W (B, m) and grad W (B, m, nq), in the order of ``names``."""
        _, _, _, W, dW = core.geometry(self.tables, q, with_margins=True)
        return W, dW

    def values(self, q):
        """W (B, m) alone (no gradients), for many states at once."""
        return core.margin_values(self.tables, q)

    def attraction(self, q):
        """F (B,) and grad F (B, nq)."""
        return core.attraction_batch(self.tables, q)

    def evaluate(self, q):
        """P (B,), grad P (B, nq), W (B, m). Meaningful only where every W > 0
        (outside D(V) the numbers mean nothing; callers check W)."""
        return core.potential_batch(self.tables, q)

    def hessian(self, q):
        """P (B,), grad P (B, nq) and the Hessian of P (B, nq, nq), analytic."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return core.hessian_batch(self.tables, q)
