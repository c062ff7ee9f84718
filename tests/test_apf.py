"""Khatib's artificial potential field on the thesis's terms (`[controller]
kind = "apf"`): its force is minus the gradient of its potential (finite
differences), its potential is the one it declares (computed here from the
margins and the attraction, apart from the core), its Hessian the gradient's
derivative, its law makes dV/dt = -sum alpha_j v_j^2 for V = |v|^2 / 2 + U,
V never rises along its reference, and a bad [controller] table is refused
naming the field."""

import numpy as np
import pytest

from helpers import lyapmj, random_states_in_domain

from lyapmj import core
from lyapmj.reference import integrate as kinematic
from lyapmj.scenarios import scenario
from lyapmj.errors import ScenarioError
from lyapmj.scenarios.field import Circle

from conftest import IN_DOMAIN

APF = {"controller": {"kind": "apf", "k_att": 1.5, "eta": 0.7, "rho0": 1.2}}
# one case of each kind of robot and of term (bounds, a circle, moving obstacles, whole-body distances, a platform)
CASES = [c for c in IN_DOMAIN if c in {("arm-rectangle", "thesis"), ("arm-moving-obstacle", "thesis"),
                                       ("arm-rectangle", "whole-body"), ("dual-arm-bar", "whole-body"),
                                       ("diffdrive-1", "thesis")}]


@pytest.fixture(params=CASES, ids=lambda c: f"{c[0]}/{c[1]}", scope="module")
def apf(request):
    data = scenario.read_dict(*request.param) | APF
    return scenario.from_dict(data, scenario.origin(request.param[0]))


def _states(s, n, seed):
    return random_states_in_domain(s, n, np.random.default_rng(seed))


def _U_here(s, q):
    """U = k_att F + sum eta/2 (1/rho - 1/rho0)^2 over rho < rho0, from the
    potential's own margins and attraction (numpy, not the core's field)."""
    g = s.controller.gains
    F = s.potential.attraction(q)[0]
    W = s.potential.values(q)
    U = g["k_att"] * F
    for i, term in enumerate(s.potential.terms):
        rho = W[:, i]
        if isinstance(term, Circle):                 # W = side/2 (|d|^2 - r^2): the clearance side (|d| - r)
            side = -1.0 if term.inside else 1.0
            r = term.radius
            rho = side * (np.sqrt(r * r + 2 * side * W[:, i]) - r)
        near = rho < g["rho0"]
        U = U + np.where(near, 0.5 * g["eta"] * (1 / rho - 1 / g["rho0"]) ** 2, 0.0)
    return U


def test_the_field_is_the_potential_it_declares(apf):
    q = _states(apf, 8, 1)
    U = core.potential_batch(apf.controller.tables, q)[0]
    np.testing.assert_allclose(U, _U_here(apf, q), rtol=1e-12, atol=1e-12)


def test_the_force_is_minus_the_gradient_of_the_field(apf):
    tab, h = apf.controller.tables, 1e-6
    for q in _states(apf, 4, 2):
        _, grad, _ = core.potential_batch(tab, q[None])
        fd = [(core.potential_batch(tab, (q + h * e)[None])[0][0] - core.potential_batch(tab, (q - h * e)[None])[0][0])
              / (2 * h) for e in np.eye(len(q))]
        np.testing.assert_allclose(grad[0], fd, rtol=1e-6, atol=1e-6 * max(1.0, np.abs(grad).max()))
        # the law pushes down the field: G = A^T grad U, u = -alpha v - G
        ev = apf.controller.evaluate(q[None], np.zeros((1, len(apf.v0))))
        np.testing.assert_allclose(ev["u"], -ev["G"], rtol=1e-12)


def test_the_hessian_is_the_gradient_s_derivative(apf):
    tab, h = apf.controller.tables, 1e-6
    for q in _states(apf, 2, 3):
        _, g, H = core.hessian_batch(tab, q[None])
        fd = np.array([(core.hessian_batch(tab, (q + h * e)[None])[1][0] - core.hessian_batch(tab, (q - h * e)[None])[1][0])
                       / (2 * h) for e in np.eye(len(q))])
        np.testing.assert_allclose(H[0], fd, rtol=1e-5, atol=1e-5 * max(1.0, np.abs(H).max()))


def test_dV_dt_is_minus_alpha_v_squared(apf):
    from test_controller import dV_dt_numeric
    c = apf.controller
    q = _states(apf, 5, 4)
    v = np.random.default_rng(5).uniform(-1, 1, size=(len(q), len(apf.v0)))
    # (states as near as 1e-3 to a barrier, where the field's third derivative is ~ rho^-5: a short time step)
    np.testing.assert_allclose(dV_dt_numeric(c, q, v, c.evaluate(q, v)["u"], h=1e-7), -(c.alpha * v * v).sum(axis=1),
                               rtol=1e-4, atol=1e-6 * np.max(np.abs(c.evaluate(q, v)["V"])))


def test_V_never_rises_along_the_field_s_reference():
    s = scenario.load("arm-rectangle", changes={"controller.kind": "apf"})
    ref = kinematic.integrate(s.controller, s.q0, s.v0, 6.0)
    assert ref.left_domain is None and ref.diverged is None
    assert np.all(np.diff(ref.V) <= 1e-8 * abs(ref.V[0]))
    assert np.allclose(ref.V, 0.5 * (ref.v ** 2).sum(axis=1) + core.potential_batch(s.controller.tables, ref.q)[0])


def test_the_thesis_s_controller_is_the_default_and_is_named_in_the_metrics(tmp_path):
    assert scenario.load("arm-wall").controller.kind == "lbcs"
    r = lyapmj("run", "arm-wall", "--controller", "apf", "--engine", "kinematic", "--duration", "0.5",
               "--no-figures", "--out", str(tmp_path / "r"))
    assert r.returncode == 0, r.stderr
    import json
    m = json.loads((tmp_path / "r" / "kinematic" / "metrics.json").read_text())
    assert m["controller"] == {"kind": "apf", "k_att": 1.0, "eta": 1.0, "rho0": 0.5}
    # arm-wall's K = sum |v_j| is the thesis's; the field's own is |v|^2 / 2
    assert scenario.load("arm-wall", changes={"controller.kind": "apf"}).controller.kinetic == "quadratic"


@pytest.mark.parametrize("changes, says", [
    ({"controller.kind": "pid"}, "controller.kind: must be one of"),
    ({"controller.kind": "apf", "controller.eta": -1.0}, "controller.eta"),
    ({"controller.kind": "apf", "controller.rho0": 0.0}, "controller.rho0"),
    ({"controller.eta": 1.0}, "controller.eta: unknown key"),           # the thesis's has no eta
    ({"controller": {"kind": "apf", "gain": 2}}, "controller.gain: unknown key"),
])
def test_a_bad_controller_table_is_refused_naming_the_field(changes, says):
    with pytest.raises(ScenarioError, match=says.replace(".", r"\.")):
        scenario.load("arm-rectangle", changes=changes)


def test_an_unknown_controller_on_the_command_line_is_one_line_and_writes_nothing(tmp_path):
    r = lyapmj("run", "arm-wall", "--controller", "pid", "--out", str(tmp_path / "r"))
    assert r.returncode == 2 and "controller.kind" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "r").exists()


def test_the_field_is_finite_where_a_grip_sits_at_its_centre():
    """dual-arm-bar's grips start exactly where they hold the bar (d = 0):
    the clearance r - |d| has a kink there, and the field takes its
    subgradient 0, not 0 times infinity."""
    s = scenario.load("dual-arm-bar", "whole-body", changes={"controller.kind": "apf"})
    ev = s.controller.evaluate(s.q0[None], s.v0[None])
    assert np.all(np.isfinite(ev["u"])) and np.isfinite(ev["V"][0])
    _, _, H = core.hessian_batch(s.controller.tables, s.q0[None])
    assert np.all(np.isfinite(H))
