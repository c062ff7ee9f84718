"""The controller makes dV/dt = -sum alpha_j v_j^2 along dq/dt = A v, dv/dt = u,
checked with a finite-difference gradient of V (independent of grad P)."""

import numpy as np
import pytest

from helpers import random_states_in_domain
from lyapmj.scenarios.controller import LyapunovController


def dV_dt_numeric(c, q, v, u, h=1e-6):
    """d/dt V(q + t A v, v + t u) at t = 0, by central differences in time."""
    A = np.broadcast_to(c.robot.A(q), (len(q),) + c.robot.A(q).shape[1:])
    dq = np.einsum("bqv,bv->bq", A, v)
    Vp = c.evaluate(q + h * dq, v + h * u)["V"]
    Vm = c.evaluate(q - h * dq, v - h * u)["V"]
    return (Vp - Vm) / (2 * h)


def test_dV_dt_is_minus_alpha_v_squared(scen):
    rng = np.random.default_rng(7)
    q = random_states_in_domain(scen, 6, rng)
    # velocities away from 0: the abs kinetic term of arm-wall is smooth there
    v = rng.uniform(0.2, 1.0, size=(len(q), len(scen.v0))) * rng.choice([-1, 1], size=(len(q), len(scen.v0)))
    c = scen.controller
    u = c.evaluate(q, v)["u"]
    expect = -(c.alpha * v * v).sum(axis=1)
    got = dV_dt_numeric(c, q, v, u)
    np.testing.assert_allclose(got, expect, rtol=1e-5, atol=1e-6 * np.max(np.abs(c.evaluate(q, v)["V"])))


def test_u_is_minus_alpha_v_minus_A_transpose_grad_P(scen):
    q = random_states_in_domain(scen, 3, np.random.default_rng(8))
    v = np.full((len(q), len(scen.v0)), 0.3)
    c = scen.controller
    _, gradP, _ = c.potential.evaluate(q)
    A = np.broadcast_to(c.robot.A(q), (len(q),) + c.robot.A(q).shape[1:])
    G = np.einsum("bqv,bq->bv", A, gradP)
    s = np.abs(v) if c.kinetic == "abs" else 1.0
    np.testing.assert_allclose(c.evaluate(q, v)["u"], s * (-c.alpha * v - G), rtol=1e-12)


def test_abs_kinetic_keeps_the_sign_of_each_rate():
    """u_j = (-alpha_j v_j - G_j)|v_j| vanishes with v_j (section 2.6.1)."""
    from lyapmj.scenarios.scenario import load
    s = load("arm-wall")
    v = np.array([[0.0, 0.2, -0.1]])
    assert s.controller.evaluate(s.q0[None], v)["u"][0, 0] == 0.0


@pytest.mark.parametrize("alpha, msg", [([1, 2], "need 3"), ([1, 0, 1], "> 0"), ([1, np.inf, 1], "finite")])
def test_bad_alpha_is_refused(alpha, msg):
    from lyapmj.scenarios.scenario import load
    s = load("arm-rectangle")
    with pytest.raises(ValueError, match=msg):
        LyapunovController(s.potential, alpha)


def test_the_controllers_tables_are_its_potentials_with_its_gains(scen):
    """The controller copies its potential's tables and writes its gains in:
    the same arrays as packing the robot and terms again with them."""
    c = scen.controller
    packed = c.robot.tables(**c.potential.parts, alpha=c.alpha, kinetic=c.kinetic)
    assert np.array_equal(c.tables.F, packed.F) and np.array_equal(c.tables.I, packed.I)
    assert not np.shares_memory(c.tables.F, c.potential.tables.F)
