"""The analytic value and gradient of every term of P, against central finite
differences at random points of D(V)."""

import numpy as np
import pytest

from helpers import fd_gradient, random_states_in_domain
from lyapmj.scenarios.field import Attraction, Bound, Circle, Potential
from lyapmj.scenarios.robots import PlanarArm

H = 1e-6          # central-difference step: truncation ~H^2, round-off ~eps/H
RTOL = 1e-6       # what those two errors allow on these O(1..1e3) quantities


def fd_grad(fun, q):
    """d fun / dq by central differences, row by row; fun maps (B, nq) to (B, ...)."""
    return np.stack([fd_gradient(lambda x: fun(x[None])[0], qb, H) for qb in q])


def assert_close(a, b):
    scale = max(1.0, float(np.max(np.abs(b))))
    assert np.max(np.abs(a - b)) <= RTOL * scale, np.max(np.abs(a - b))


def test_grad_P_matches_finite_differences(scen):
    q = random_states_in_domain(scen, 8, np.random.default_rng(1))
    P, gradP, W = scen.potential.evaluate(q)
    assert np.all(W > 0)
    assert_close(gradP, fd_grad(lambda x: scen.potential.evaluate(x)[0], q))


def test_every_margin_gradient_matches_finite_differences(scen):
    q = random_states_in_domain(scen, 8, np.random.default_rng(2))
    W, dW = scen.potential.margins(q)
    assert dW.shape == (len(q), len(scen.potential.names), len(scen.q0))
    assert_close(dW, fd_grad(lambda x: scen.potential.margins(x)[0], q))


def test_attraction_gradient_matches_finite_differences(scen):
    q = random_states_in_domain(scen, 8, np.random.default_rng(3))
    F, dF = scen.potential.attraction(q)
    assert np.all(F >= 0)
    assert_close(dF, fd_grad(lambda x: scen.potential.attraction(x)[0], q))


def test_P_is_F_times_one_plus_sum_beta_over_W(scen):
    q = random_states_in_domain(scen, 4, np.random.default_rng(4))
    P, _, W = scen.potential.evaluate(q)
    F, _ = scen.potential.attraction(q)
    np.testing.assert_allclose(P, F * (1 + (scen.potential.beta / W).sum(axis=1)), rtol=1e-12)


def test_batch_equals_one_at_a_time(scen):
    """A batch gives each row what it gives alone (to round-off: BLAS may sum a
    batched product in another order)."""
    q = random_states_in_domain(scen, 5, np.random.default_rng(5))
    P, g, W = scen.potential.evaluate(q)
    for i in range(len(q)):
        Pi, gi, Wi = scen.potential.evaluate(q[i:i + 1])
        np.testing.assert_allclose(Pi[0], P[i], rtol=1e-13)
        np.testing.assert_allclose(gi[0], g[i], rtol=1e-12, atol=1e-12 * np.abs(g[i]).max())
        np.testing.assert_array_equal(Wi[0], W[i])


def test_margin_values_are_the_thesis_formulas():
    """Table 2.1 written out by hand for the Table 2.2 arm at one configuration."""
    l1, l2, l3 = 3.0, 2.5, 2.0
    arm = PlanarArm([l1, l2, l3])
    terms = [Bound("W2", 1, "theta2", -1, np.pi, absolute=True),
             Bound("W10", 1, "theta1", -1, np.pi / 2),
             Bound("W13", 1, "elbow2.y", -1, 6.0),
             Circle("W17", 1, "tip", (2.7, 3.5), 1.0)]
    pot = Potential(arm, [Attraction("tip", (2.0, 5.0))], terms)
    x3, x4, x5 = 0.7, -1.1, 0.9
    W, _ = pot.margins(np.array([[x3, x4, x5]]))
    x1 = l1 * np.cos(x3) + l2 * np.cos(x3 + x4) + l3 * np.cos(x3 + x4 + x5)
    x2 = l1 * np.sin(x3) + l2 * np.sin(x3 + x4) + l3 * np.sin(x3 + x4 + x5)
    expect = [np.pi - abs(x4), np.pi / 2 - x3, 6 - (l1 * np.sin(x3) + l2 * np.sin(x3 + x4)),
              0.5 * ((x1 - 2.7) ** 2 + (x2 - 3.5) ** 2 - 1.0)]
    np.testing.assert_allclose(W[0], expect, rtol=1e-13)


def test_moving_circle_pushes_both_bodies():
    """W17 of Table 3.1 depends on the tip and on the circle's centre (x9, x10)."""
    from lyapmj.scenarios.scenario import load
    s = load("arm-moving-obstacle")
    i = s.potential.names.index("W17")
    _, dW = s.potential.margins(s.q0[None])
    assert np.all(dW[0, i, 3:] != 0)      # d W17 / d(x9, x10) = -(tip - centre)
    tip = s.robot.points(s.q0[None])[0][0, s.robot.point_names.index("tip")]
    np.testing.assert_allclose(dW[0, i, 3:], -(tip - s.q0[3:]), rtol=1e-12)


@pytest.mark.parametrize("bad, field", [
    (dict(point="nope", circle=(0, 0), radius=1), "unknown point"),
    (dict(feature="tip.z"), "neither a coordinate"),
])
def test_bad_terms_are_refused_with_the_field(bad, field):
    arm = PlanarArm([1.0, 1.0])
    if "circle" in bad:
        term = Circle("Wx", 1.0, bad["point"], bad["circle"], bad["radius"])
    else:
        term = Bound("Wx", 1.0, bad["feature"], 1, 0.0)
    with pytest.raises(ValueError, match=field):
        Potential(arm, [Attraction("tip", (1.0, 1.0))], [term])


def _assert_gradients(pot, q):
    """Every margin's gradient and grad P against central differences at q."""
    _, dW = pot.margins(q)
    fd = fd_grad(lambda x: pot.margins(x)[0], q)
    np.testing.assert_allclose(dW, fd, atol=1e-6 * max(1.0, np.abs(fd).max()))
    _, gP, _ = pot.evaluate(q)
    np.testing.assert_allclose(gP, fd_grad(lambda x: pot.evaluate(x)[0], q), rtol=1e-6, atol=1e-6)


# ---- links against circles: the minimum distance technique -----------------
def _link_potential(center="disc", radius=0.4):
    from lyapmj.scenarios.robots import Composite, PointMass
    robot = Composite([PlanarArm([3, 2.5, 2]), PointMass("disc")])
    terms = [Circle("L3", 0.5, "elbow2", center, radius, to="tip"),
             Circle("L2", 0.5, "elbow1", (2.7, 3.5), 1.0, to="elbow2")]
    return Potential(robot, [Attraction("tip", (3.0, 1.8))], terms)


def _brute_distance(a, b, o):
    s = np.linspace(0, 1, 200001)[:, None]
    return np.min(np.linalg.norm(a + s * (b - a) - o, axis=1))


def test_a_link_margin_is_half_the_squared_distance_of_the_segment_minus_r_squared():
    pot = _link_potential()
    rng = np.random.default_rng(11)
    q = np.column_stack([rng.uniform(-2, 2, (20, 3)), rng.uniform(-3, 8, (20, 2))])
    W, _ = pot.margins(q)
    pts = pot.robot.points(q)[0]
    names = pot.robot.point_names
    for i in range(len(q)):
        a, b, o = pts[i, names.index("elbow2")], pts[i, names.index("tip")], q[i, 3:]
        assert W[i, 0] == pytest.approx(0.5 * (_brute_distance(a, b, o) ** 2 - 0.16), abs=1e-8)


def test_link_margin_gradients_match_finite_differences_also_where_the_closest_point_switches():
    """Random states, and states placed so that the disc's closest point is at
    an end of link 3 (s = 0 or 1) or just inside it."""
    pot = _link_potential()
    rng = np.random.default_rng(12)
    q = np.column_stack([rng.uniform(-2, 2, (12, 3)), rng.uniform(-3, 8, (12, 2))])
    # put the disc on the perpendicular through an end (+-1e-4 along the link)
    arm = pot.robot.parts[0]
    for frac in (-1e-4, 1e-4, 1 - 1e-4, 1 + 1e-4, 0.5):
        qa = rng.uniform(-2, 2, 3)
        p = arm.points(qa[None])[0][0]
        a, b = p[1], p[2]
        t = b - a
        n = np.array([-t[1], t[0]]) / np.linalg.norm(t)
        q = np.vstack([q, np.append(qa, a + frac * t + 1.3 * n)])
    _assert_gradients(pot, q)


def test_a_point_circle_is_the_link_circle_of_a_zero_length_link():
    from lyapmj.scenarios.robots import Composite, PointMass
    robot = Composite([PlanarArm([3, 2.5, 2]), PointMass("disc")])
    a = Potential(robot, [Attraction("tip", (3, 1.8))], [Circle("W", 1.0, "tip", "disc", 0.5)])
    b = Potential(robot, [Attraction("tip", (3, 1.8))], [Circle("W", 1.0, "tip", "disc", 0.5, to="tip")])
    q = np.random.default_rng(13).uniform(-2, 5, (6, 5))
    for x, y in zip(a.evaluate(q), b.evaluate(q)):
        np.testing.assert_allclose(x, y, rtol=1e-14)


# ---- links against links: two capsules ---------------------------------------
def _two_arm_potential():
    from lyapmj.scenarios.robots import Composite
    robot = Composite([PlanarArm([3, 2.5, 2], prefix="a_"), PlanarArm([3, 2.5, 2], base=(4.0, 0.5), prefix="b_")])
    terms = [Circle("L33", 0.5, "a_elbow2", "b_elbow2", 0.1, to="a_tip", center_to="b_tip"),
             Circle("L23", 0.5, "a_elbow1", "b_elbow2", 0.1, to="a_elbow2", center_to="b_tip"),
             Circle("P3", 0.5, "a_tip", "b_elbow2", 0.1, center_to="b_tip")]   # a point against a link
    return Potential(robot, [Attraction("a_tip", (3.0, 1.8))], terms)


def _brute_segments(a, b, c, e):
    """Distance of two segments: exact point-to-segment distances from 200 001 points of the first."""
    p = a + np.linspace(0, 1, 200001)[:, None] * (b - a)
    ce = e - c
    t = np.clip((p - c) @ ce / max(ce @ ce, 1e-300), 0, 1)[:, None]
    return np.min(np.linalg.norm(p - c - t * ce, axis=1))


def test_a_link_link_margin_is_half_the_squared_segment_distance_minus_r_squared_crossing_or_not():
    pot = _two_arm_potential()
    rng = np.random.default_rng(21)
    q = rng.uniform(-3, 3, (40, 6))
    W, _ = pot.margins(q)
    pts, names = pot.robot.points(q)[0], pot.robot.point_names
    P = lambda i, n: pts[i, names.index(n)]
    crossed = 0
    for i in range(len(q)):
        for j, (a, b, c, e) in enumerate([("a_elbow2", "a_tip", "b_elbow2", "b_tip"),
                                          ("a_elbow1", "a_elbow2", "b_elbow2", "b_tip"),
                                          ("a_tip", "a_tip", "b_elbow2", "b_tip")]):
            d = _brute_segments(P(i, a), P(i, b), P(i, c), P(i, e))
            crossed += d < 1e-4
            assert W[i, j] == pytest.approx(0.5 * (d ** 2 - 0.01), abs=1e-8)
    assert crossed > 0          # the sample includes crossing links (W = -r^2 / 2)


def test_link_link_gradients_match_finite_differences_also_where_the_closest_pair_switches():
    """Random states that keep the links apart, and states built so that the
    closest pair is an end of one link against the other's interior or an end
    to an end, and 1e-4 either side of that."""
    pot = _two_arm_potential()
    rng = np.random.default_rng(22)
    q = rng.uniform(-3, 3, (400, 6))
    q = q[(pot.margins(q)[0] > 1e-3).all(axis=1)][:20]
    arm_b, built = pot.robot.parts[1], 0
    # arm a fixed; arm b's link 3 placed so that its far end (tip) sits on the
    # perpendicular of a's link 3 at fraction f, offset 0.8; f near 0, 1 moves
    # the closest pair from the interior of a's link to its end.
    for f in (-1e-4, 1e-4, 0.5, 1 - 1e-4, 1 + 1e-4, 1.3):
        for _ in range(200):
            qa = rng.uniform(-1.5, 1.5, 3)
            pa = pot.robot.parts[0].points(qa[None])[0][0]
            a, b = pa[1], pa[2]
            t = (b - a) / np.linalg.norm(b - a)
            n = np.array([-t[1], t[0]])
            goal = a + f * (b - a) + 0.8 * n
            # arm b: elbow2 2 further along n, so its link 3 comes down to the goal
            d = goal + 2.0 * n - arm_b.base
            r = np.linalg.norm(d)
            if not 0.5 < r < 5.5:
                continue
            th2 = np.arccos(np.clip((r ** 2 - 3 ** 2 - 2.5 ** 2) / (2 * 3 * 2.5), -1, 1))
            th1 = np.arctan2(d[1], d[0]) - np.arctan2(2.5 * np.sin(th2), 3 + 2.5 * np.cos(th2))
            th3 = np.arctan2(-n[1], -n[0]) - th1 - th2
            x = np.append(qa, [th1, th2, th3])[None]
            tip_b = pot.robot.points(x)[0][0, pot.robot.point_names.index("b_tip")]
            if np.allclose(tip_b, goal, atol=1e-9) and (pot.margins(x)[0] > 1e-3).all():
                q = np.vstack([q, x])
                built += 1
                break
    assert built == 6
    assert (pot.margins(q)[0] > 0).all()
    _assert_gradients(pot, q)


def test_a_zero_length_segment_obstacle_is_the_moving_point_circle():
    from lyapmj.scenarios.robots import Composite, PointMass
    robot = Composite([PlanarArm([3, 2.5, 2]), PointMass("disc")])
    a = Potential(robot, [Attraction("tip", (3, 1.8))], [Circle("W", 1.0, "elbow2", "disc", 0.5, to="tip")])
    b = Potential(robot, [Attraction("tip", (3, 1.8))],
                  [Circle("W", 1.0, "elbow2", "disc", 0.5, to="tip", center_to="disc")])
    q = np.random.default_rng(23).uniform(-2, 5, (6, 5))
    for x, y in zip(a.evaluate(q), b.evaluate(q)):
        np.testing.assert_allclose(x, y, rtol=1e-14)


def test_each_family_of_terms_evaluates_on_its_own(scen):
    """Bounds and distances, each as a potential of its own family alone, give
    the same margins as in the whole P; and the margins the scenario and the
    feasibility bound read off point positions (margin_bounds) are the core's
    values where they are exact (a point's bound, a point's distance)."""
    pot = scen.potential
    q = random_states_in_domain(scen, 3, np.random.default_rng(8), spread=0.05)
    W = pot.values(q)
    attract = [Attraction(p, (0.0, 0.0)) for p in scen.robot.point_names[:1]]
    for family in (Bound, Circle):
        idx = [i for i, t in enumerate(pot.terms) if isinstance(t, family)]
        if idx:
            alone = Potential(scen.robot, attract, [pot.terms[i] for i in idx])
            np.testing.assert_array_equal(alone.values(q), W[:, idx])
    pos, _ = scen.robot.points(q[:1])
    at = dict(zip(scen.robot.point_names, pos[0]))
    for i, b in pot.margin_bounds(at).items():
        t = pot.terms[i]
        exact = isinstance(t, Bound) or t.to is None
        assert (b == pytest.approx(W[0, i], rel=1e-12, abs=1e-12)) if exact else b >= W[0, i] - 1e-12, t
