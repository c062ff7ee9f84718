"""The compiled core: the analytic Hessian of P and the Jacobian of the
reference's right-hand side against finite differences, one state against a
batch, and the sign-keeping coordinates of K = sum |v_j|."""

import numpy as np
import pytest

from helpers import fd_gradient as _fd
from helpers import random_states_in_domain
from lyapmj import core
from lyapmj.reference import integrate as kinematic
from lyapmj.scenarios import scenario


def _close(a, b, rtol=1e-5):
    scale = max(1.0, float(np.max(np.abs(b))))
    assert np.max(np.abs(a - b)) <= rtol * scale, (np.max(np.abs(a - b)), scale)


def test_hessian_of_P_matches_finite_differences_of_its_gradient(scen):
    q = random_states_in_domain(scen, 4, np.random.default_rng(3), spread=0.05)
    P, g, Hs = scen.potential.hessian(q)
    np.testing.assert_allclose(g, scen.potential.evaluate(q)[1], rtol=1e-12, atol=1e-12)
    for k in range(len(q)):
        fd = _fd(lambda x: scen.potential.evaluate(x[None])[1][0], q[k])
        _close(Hs[k], fd)
        np.testing.assert_allclose(Hs[k], Hs[k].T, rtol=0, atol=1e-9 * max(1.0, np.abs(Hs[k]).max()))


def _rhs(c, mode, z):
    tab = c.tables
    dz, u, W = np.empty(len(z)), np.empty(tab.nv), np.empty(tab.m)
    core.rhs_one(tab.F, tab.I, mode, z, dz, u, W, core.rhs_scratch(tab))
    return dz


def test_jacobian_of_the_reference_matches_finite_differences(scen):
    c = scen.controller
    rng = np.random.default_rng(4)
    q = random_states_in_domain(scen, 2, rng, spread=0.05)
    for qk in q:
        v = scen.v0 + 0.1 * rng.standard_normal(len(scen.v0))
        mode = kinematic.sign_modes(c, v)
        z = np.concatenate([qk, kinematic.to_state(mode, v)])
        J = np.empty((len(z), len(z)))
        core.rhs_jacobian(c.tables.F, c.tables.I, core.unpack(c.tables.I), mode, z, J)
        _close(J, _fd(lambda x: _rhs(c, mode, x), z))


def test_one_state_and_any_batch_give_the_same_bits(scen):
    """Each row of a batch has the bits of the same state alone, in a batch of
    its own and through the one-state call."""
    rng = np.random.default_rng(5)
    q = random_states_in_domain(scen, 300, rng, spread=0.05)
    v = scen.v0 + 0.1 * rng.standard_normal((len(q), len(scen.v0)))
    big = scen.controller.evaluate(q, v)
    small = scen.controller.evaluate(q[:7], v[:7])
    for key in ("u", "V", "G", "W", "P", "A"):
        np.testing.assert_array_equal(big[key][:7], small[key])
    one = np.array([scen.controller.u_one(qk, vk) for qk, vk in zip(q, v)])
    np.testing.assert_array_equal(one, big["u"])


def test_under_K_abs_every_rate_keeps_its_sign_in_the_reference():
    """Section 2.6.1: u_j = (-alpha_j v_j - G_j)|v_j| vanishes with v_j, so no
    v_j can change sign in the exact flow; the reference integrates v_j =
    s_j exp(w_j) and keeps them."""
    s = scenario.load("arm-wall")
    tr = kinematic.integrate(s.controller, s.q0, s.v0, s.duration)
    assert tr.t[-1] == pytest.approx(s.duration)
    # none turns the other way; where the potential pushes against a rate it
    # decays towards 0 (below the smallest double by t ~ 5 for theta1_dot)
    assert np.all(np.isfinite(tr.v)) and np.all(tr.v * np.sign(s.v0) >= 0)
    assert np.all(tr.v[1] != 0)
    assert tr.integrator["coordinates"].startswith("v_j = s_j exp(w_j)")


def test_a_rate_that_starts_at_zero_stays_zero_under_K_abs():
    s = scenario.load("arm-wall")
    v0 = s.v0.copy()
    v0[1] = 0.0
    tr = kinematic.integrate(s.controller, s.q0, v0, 1.0)
    assert np.all(tr.v[:, 1] == 0.0) and np.all(tr.v[:, 0] > 0)


def test_the_thin_barrier_of_table_2_2_is_followed_by_the_implicit_method():
    """beta17 = 1e-6: the tip hits the circle at t ~ 0.0125 and the margin
    bottoms out near 1e-8. The explicit method alone cannot follow that (its
    step collapses); the run goes on implicitly, past it, inside D(V)."""
    s = scenario.load("arm-rectangle")
    tr = kinematic.integrate(s.controller, s.q0, s.v0, 0.5)
    assert tr.left_domain is None and tr.diverged is None
    assert tr.t[-1] == pytest.approx(0.5)
    assert np.all(tr.W > 0) and tr.W[:, -1].min() < 1e-6
    used = tr.integrator["methods"]
    assert used[kinematic.METHODS[1]]["accepted"] > 0 and tr.integrator["switches"] > 0


def test_the_second_opinion_agrees_with_the_reference_on_table_2_3():
    s = scenario.load("arm-wall")
    T = 5.0
    tr = kinematic.integrate(s.controller, s.q0, s.v0, T)
    other = kinematic.second_opinion(s.controller, s.q0, s.v0, T, times=tr.t)
    assert other["status"] == "completed" and other["end_time"] == pytest.approx(T)
    np.testing.assert_allclose(other["final_q"], tr.q[-1], rtol=1e-5, atol=1e-6)
    assert np.all(np.asarray(other["final_v"]) * np.sign(s.v0) >= 0)


def test_where_the_flow_itself_leaves_D_V_both_integrators_say_so():
    """With the target on a wall (F = 0 where W = 0) P stays finite at the
    barrier, and a point thrown at it crosses in finite time: the exact flow
    leaves D(V). The reference ends there with a verdict naming the margin,
    and LSODA's dense output leaves D(V) by the same margin at the same time."""
    from lyapmj.scenarios.controller import LyapunovController
    from lyapmj.scenarios.field import Attraction, Bound, Potential
    from lyapmj.scenarios.robots import PointMass
    pot = Potential(PointMass("p"), [Attraction("p", (0.0, 0.0))], [Bound("W", 1.0, "p.x", +1, 0.0)])
    c = LyapunovController(pot, [1.0, 1.0])
    q0, v0 = np.array([1.0, 0.0]), np.array([-3.0, 0.0])
    tr = kinematic.integrate(c, q0, v0, 2.0)
    assert tr.left_domain is not None and tr.left_domain["term"] == "W"
    assert np.all(tr.W > 0)
    other = kinematic.second_opinion(c, q0, v0, 2.0, times=tr.t)
    assert other["status"] == "left D(V)" and other["left_domain"]["term"] == "W"
    assert other["end_time"] == pytest.approx(tr.left_domain["time"], abs=2e-3)


def test_a_state_outside_D_V_at_the_start_is_outside_for_the_second_opinion_too():
    s = scenario.load("arm-rectangle", "thesis-x1x2")
    other = kinematic.second_opinion(s.controller, s.q0, s.v0, 1.0)
    assert other["status"] == "left D(V)" and other["end_time"] == 0.0
    assert other["left_domain"]["term"] == "W17"
