"""The CBF-QP safety filter (`[controller] kind = "cbf-qp"`): its QP solver
meets the KKT conditions and agrees with quadprog on random problems, the
law's u is the minimiser of |u - u_nom|^2 under barrier conditions built
here apart from the core (finite-difference Hessians of the margins), those
conditions hold at every accepted step of the kinematic reference, and a QP
without a solution ends a run with a verdict that says so."""

import numpy as np
import pytest

from helpers import fd_gradient, random_states_in_domain

from lyapmj import core
from lyapmj.reference import integrate as kinematic
from lyapmj.scenarios import scenario
from lyapmj.scenarios.controller import LyapunovController
from lyapmj.core.qp import solve
from lyapmj.scenarios.field import Attraction, Circle, Potential
from lyapmj.scenarios.robots import PointMass

CASES = [("arm-rectangle", "thesis"), ("arm-rectangle", "whole-body"), ("dual-arm-bar", "whole-body"),
         ("diffdrive-1", "thesis")]


def test_the_qp_meets_its_kkt_conditions_and_agrees_with_quadprog():
    import quadprog                                  # part of the test extra
    rng = np.random.default_rng(0)
    solved = infeasible = 0
    for _ in range(400):
        n, m = int(rng.integers(2, 9)), int(rng.integers(1, 25))
        G, h, x0 = rng.standard_normal((m, n)), 2 * rng.standard_normal(m), rng.standard_normal(n)
        x, lam = np.empty(n), np.empty(m)
        status = solve(G, h, x0, x, lam)
        try:
            ref = quadprog.solve_qp(np.eye(n), x0, G.T, h)[0]
        except ValueError:                          # "constraints are inconsistent, no solution"
            ref = None
        if status == 0:
            solved += 1
            scale = 1 + np.abs(lam).max()
            assert np.abs(x - x0 - G.T @ lam).max() <= 1e-9 * scale                # stationarity
            assert (G @ x - h).min() >= -1e-9 * (1 + np.abs(h).max())              # primal feasibility
            assert lam.min() >= 0 and np.abs(lam * (G @ x - h)).max() <= 1e-8 * scale * (1 + np.abs(h).max())
            assert ref is not None and np.abs(ref - x).max() <= 1e-6
        else:
            infeasible += 1
            assert status == 1 and ref is None
    assert solved > 100 and infeasible > 10


def _cbf(case, p=2.0):
    data = scenario.read_dict(*case) | {"controller": {"kind": "cbf-qp", "p": p}}
    return scenario.from_dict(data, scenario.origin(case[0]))


def _conditions(s, q, v, h=1e-6):
    """(G, b, u_nom) of the barrier conditions G u >= b at (q, v), built from
    the potential's margins and gradients, the robot's A(q) and finite
    differences (not the core's Hessians)."""
    c, p = s.controller, s.controller.gains["p"]
    W, dW = (x[0] for x in s.potential.margins(q[None]))
    A = s.robot.A(q[None])[0]
    qd = A @ v
    dWp = s.potential.margins((q + h * qd)[None])[1][0]
    dWm = s.potential.margins((q - h * qd)[None])[1][0]
    Ap, Am = s.robot.A((q + h * qd)[None])[0], s.robot.A((q - h * qd)[None])[0]
    curv = ((dWp - dWm) / (2 * h)) @ qd + dW @ ((Ap - Am) / (2 * h) @ v)     # d/dt (grad W) . A v, v fixed
    G = dW @ A
    b = -curv - 2 * p * (dW @ qd) - p * p * W
    gF = core.attraction_batch(c.tables, q[None])[1][0]
    return G, b, -c.alpha * v - A.T @ gF


@pytest.mark.parametrize("case", CASES, ids=lambda c: f"{c[0]}/{c[1]}")
def test_u_is_the_least_change_of_u_nom_that_meets_every_barrier_condition(case):
    import quadprog                                  # part of the test extra
    s = _cbf(case)
    rng = np.random.default_rng(3)
    compared = 0
    for q in random_states_in_domain(s, 8, rng):
        v = rng.uniform(-1, 1, len(s.v0))
        G, b, u_nom = _conditions(s, q, v)
        u = s.controller.u_one(q, v)
        try:
            ref = quadprog.solve_qp(np.eye(len(v)), u_nom, G.T, b)[0]
        except ValueError:                           # no solution: neither has the law
            assert np.all(np.isnan(u)) and "no solution" in s.controller.why_undefined(q, v)
            continue
        np.testing.assert_allclose(u, ref, rtol=1e-5, atol=1e-5 * (1 + np.abs(ref).max()))
        compared += 1
    assert compared >= 2


def test_the_barrier_conditions_hold_at_every_accepted_step_of_the_reference():
    s = _cbf(("arm-rectangle", "thesis"))
    ref = kinematic.integrate(s.controller, s.q0, s.v0, 6.0)
    assert ref.diverged is None and len(ref.t) > 100
    worst = 0.0
    for q, v, u in zip(ref.q[::5], ref.v[::5], ref.u[::5]):
        G, b, _ = _conditions(s, q, v)
        worst = min(worst, float(np.min((G @ u - b) / (1 + np.abs(b)))))
    assert worst >= -1e-5
    assert np.all(ref.W > 0)


def test_a_qp_without_a_solution_is_said_so():
    """A point in the lens of two discs it must stay inside, moving fast
    across their line of centres: both barrier conditions ask for more
    acceleration away from each centre than the other allows."""
    robot = PointMass("p")
    terms = [Circle("in1", 1.0, "p", (-0.5, 0.0), 1.0, inside=True), Circle("in2", 1.0, "p", (0.5, 0.0), 1.0,
                                                                           inside=True)]
    c = LyapunovController(Potential(robot, [Attraction("p", (0.0, 0.5))], terms), [1.0, 1.0], "quadratic",
                           "cbf-qp", {"p": 2.0})
    assert np.all(np.isnan(c.u_one(np.zeros(2), np.array([0.0, 10.0]))))
    assert "no solution" in c.why_undefined(np.zeros(2), np.array([0.0, 10.0]))
    assert np.all(np.isfinite(c.u_one(np.zeros(2), np.array([0.0, 0.1])))) and c.why_undefined(
        np.zeros(2), np.array([0.0, 0.1])) is None


def _lens():
    robot = PointMass("p")
    terms = [Circle("in1", 1.0, "p", (-0.5, 0.0), 1.0, inside=True), Circle("in2", 1.0, "p", (0.5, 0.0), 1.0,
                                                                           inside=True)]
    return LyapunovController(Potential(robot, [Attraction("p", (0.0, 0.5))], terms), [1.0, 1.0], "quadratic",
                              "cbf-qp", {"p": 2.0})


@pytest.mark.parametrize("q0, v0, start", [((0.0, 0.0), (0.0, 10.0), True), ((0.0, -0.5), (0.0, 2.0), False)])
def test_a_qp_without_a_solution_ends_the_reference_as_the_systems_and_lsoda_agrees(q0, v0, start):
    """Where the QP has no solution, at the start or along the way, the
    reference ends there with the law's reason (not an integrator's), and the
    second opinion ends where it does, as the system's end."""
    c, q0, v0 = _lens(), np.array(q0), np.array(v0)
    ref = kinematic.integrate(c, q0, v0, 2.0)
    d = ref.diverged
    assert d is not None and d.get("undefined") and "no solution" in d["reason"], d
    assert (d["time"] == 0.0) == start
    other = kinematic.second_opinion(c, q0, v0, 2.0, times=ref.t)
    assert other["diverged"] is not None and abs(other["diverged"]["time"] - d["time"]) <= 0.02, (other, d)


def test_the_laws_pieces_are_its_active_barrier_conditions_and_their_switches_are_counted():
    """The CBF-QP's pieces (``Controller.pieces``) are the barrier conditions
    its QP holds active, checked against the conditions built here apart
    from the core (``_conditions``): an active one is met with equality,
    and u is u_nom plus the active normals times nonnegative multipliers
    (KKT: stationarity, complementary slackness). A state without a solution
    is a piece of its own. The thesis's smooth law has none. Along a run, a
    change of piece is a switch: counted, per unit of time, with the
    shortest piece, here on pieces decided by hand."""
    s = _cbf(("arm-rectangle", "thesis"))
    c = s.controller
    rng = np.random.default_rng(3)
    Q = random_states_in_domain(s, 40, rng)
    Vl = rng.standard_normal((40, len(s.v0)))
    on = c.pieces(Q, Vl)
    m = len(s.potential.names)
    assert on.shape == (40, m + 1)
    u = c.evaluate(Q, Vl)["u"]
    solved = np.isfinite(u).all(axis=1)
    assert np.array_equal(on[:, m], ~solved) and not on[~solved, :m].any()
    for q, v, uk, act in zip(Q[solved], Vl[solved], u[solved], on[solved, :m]):
        G, b, u_nom = _conditions(s, q, v)
        scale = 1 + np.abs(b).max() + np.abs(G).max() * np.abs(uk).max()
        assert np.all(np.abs(G[act] @ uk - b[act]) <= 1e-5 * scale)                     # active: tight
        assert np.all(G[~act] @ uk - b[~act] >= -1e-5 * scale)                          # the rest: met
        lam, *_ = np.linalg.lstsq(G[act].T, uk - u_nom, rcond=None)                     # u - u_nom = G_A^T lam
        assert np.allclose(G[act].T @ lam, uk - u_nom, atol=1e-5 * (1 + np.abs(uk - u_nom).max()))
        assert np.all(lam >= -1e-6 * (1 + np.abs(lam).max()))
    assert solved.sum() >= 20 and len(np.unique(on[solved], axis=0)) > 1    # several pieces among the solved
    assert scenario.load("arm-rectangle").controller.pieces(Q, Vl) is None          # the thesis's law is smooth

    class Stub:
        def pieces(self, Q, Vl):
            return np.array([[0, 0], [0, 0], [1, 0], [1, 0], [0, 0], [0, 1]], bool)[:len(Q)]
    tr = type("T", (), {"t": np.array([0.0, 1.0, 2.0, 2.5, 4.0, 8.0]), "q": np.zeros((6, 1)), "v": np.zeros((6, 1))})
    sw = kinematic.law_switches(Stub(), tr)
    assert sw == {"switches": 3, "per_unit_time": 3 / 8, "pieces": 3, "shortest_piece": 2.0}


def test_a_margin_below_what_the_tolerance_resolves_is_told_from_one_above():
    """A run that ends with a margin below the change of W that one step's
    error tolerance allows there (sum_r |dW/dq_r| (atol + rtol |q_r|), the
    gradient taken here by central differences of the margins' values) names
    it, with the span of its stretch below around where it is read (the run's
    end, or the other method's earlier end: an earlier dip that recovered
    does not count), that resolution and its least value over the stretch;
    the margin the run left D(V) by is the one named, or the one asked for;
    a margin above its resolution there is not. Chunks of 2 samples: the
    stretch is found across them."""
    s = scenario.load("arm-rectangle")
    names = list(s.potential.names)
    i, j = names.index("W17"), names.index("W5")
    rtol, atol = 1e-8, 1e-10
    rng = np.random.default_rng(3)
    Q = s.q0 + 0.02 * rng.standard_normal((6, len(s.q0)))
    grad = np.stack([fd_gradient(lambda x: s.potential.values(x[None])[0], q) for q in Q])   # (6, m, nq)
    res = (np.abs(grad) * (atol + rtol * np.abs(Q))[:, None, :]).sum(axis=2)                  # (6, m)
    W = s.potential.values(Q)
    #          below     above   below       below        below        below
    W[:, i] = [0.9, res[1, i] / 2, 1.0, res[3, i] / 2, res[4, i] / 10, res[5, i] / 3]
    tr = type("T", (), {"t": np.arange(6.0), "q": Q, "W": W, "left_domain": None,
                        "integrator": {"rtol": rtol, "atol": atol}})
    got = kinematic.margin_unresolved(s.controller, tr, chunk=2)
    assert got["term"] == "W17" and got["time"] == 3.0 and got["start"] == 0.9 and got["least"] == res[4, i] / 10
    assert got["resolution"] == pytest.approx(res[3, i], rel=1e-5)
    # W5 deeper below its resolution at the end, but the run left D(V) by W17: W17 it is
    W[:, j] = res[:, j] / 100
    tr.left_domain = {"term": "W17", "time": 5.0, "reason": "test"}
    assert kinematic.margin_unresolved(s.controller, tr, chunk=2)["term"] == "W17"
    tr.left_domain = None                                  # else the least resolved at the end: W5, from the start
    got = kinematic.margin_unresolved(s.controller, tr, chunk=2)
    assert got["term"] == "W5" and got["time"] == 0.0
    assert got["ends"] is None                             # (to the reference's end)
    W[:, j] = s.potential.values(Q)[:, j]
    W[5, i] = 2 * res[5, i]                                # above at the end: nothing to say
    assert kinematic.margin_unresolved(s.controller, tr, chunk=2) is None
    # read where the other method ended first (t = 4): the stretch from 3, ending at 5, where W17 is above again
    got = kinematic.margin_unresolved(s.controller, tr, until=4.0, chunk=2)
    assert (got["term"], got["time"], got["ends"], got["least"]) == ("W17", 3.0, 5.0, res[4, i] / 10)
    assert kinematic.margin_unresolved(s.controller, tr, until=2.0, chunk=2) is None      # (above at t = 2)
    assert kinematic.margin_unresolved(s.controller, tr, until=4.0, term="W5", chunk=2) is None   # W5 is resolved
    tr.integrator = None                                   # (a trajectory no integrator made)
    assert kinematic.margin_unresolved(s.controller, tr) is None
