"""The kinematic reference: V never increases along it, it never integrates
outside D(V), it agrees with an independent integrator, and reruns are
bit-identical."""

import numpy as np
from scipy.integrate import solve_ivp

from lyapmj.reference import integrate as kinematic
from lyapmj.judge import metrics
from lyapmj.scenarios import scenario
from lyapmj.claims import registry as claims

SHORT = 2.0       # time units: enough to cross the fast transient of every scenario


def test_V_never_increases_along_the_reference(scen):
    tr = kinematic.integrate(scen.controller, scen.q0, scen.v0, SHORT)
    assert tr.t[-1] == SHORT and tr.left_domain is None and tr.diverged is None     # over the whole span
    rise = np.max(tr.V - np.minimum.accumulate(tr.V))
    assert rise <= metrics.V_RISE_TOL * abs(tr.V[0]), rise
    assert tr.V[-1] < tr.V[0]


def test_every_recorded_state_is_inside_D_V(scen):
    tr = kinematic.integrate(scen.controller, scen.q0, scen.v0, SHORT)
    assert tr.t[-1] == SHORT and len(tr.t) > 10
    assert np.all(tr.W > 0)


def test_agrees_with_scipy_dop853_on_a_smooth_run():
    s = scenario.load("arm-moving-obstacle")
    T = 1.0
    tr = kinematic.integrate(s.controller, s.q0, s.v0, T)
    nq = len(s.q0)

    def f(t, y):
        q, v = y[None, :nq], y[None, nq:]
        return np.concatenate([v[0], s.controller.evaluate(q, v)["u"][0]])   # A = I here

    ref = solve_ivp(f, (0, T), np.concatenate([s.q0, s.v0]), method="DOP853", rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(np.concatenate([tr.q[-1], tr.v[-1]]), ref.y[:, -1], rtol=1e-6, atol=1e-6)


def test_reruns_are_bit_identical():
    s = scenario.load("arm-wall")
    a = kinematic.integrate(s.controller, s.q0, s.v0, 1.0)
    b = kinematic.integrate(s.controller, s.q0, s.v0, 1.0)
    for k in ("t", "q", "v", "u", "V", "W"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k))


def test_initial_state_outside_D_V_is_a_verdict_not_a_run():
    s = scenario.load("arm-rectangle")
    q0 = s.q0.copy()
    q0[1] = 0.0                       # theta2 = 0: the singular configuration W1 = |x4| = 0
    tr = kinematic.integrate(s.controller, q0, s.v0, 1.0)
    assert tr.left_domain["term"] == "W1"
    assert tr.left_domain["time"] == 0.0
    assert "initial state outside D(V)" in tr.left_domain["reason"]
    assert len(tr.t) == 1


def test_a_barrier_that_cannot_be_resolved_ends_in_a_verdict_naming_it():
    """Table 2.2 as published drives the tip onto the circle (beta17 = 1e-6 acts
    only within ~1e-8 of it). With steps no shorter than 1e-5 neither method
    can follow the impact: the reference stops there and names W17."""
    s = scenario.load("arm-rectangle")
    tr = kinematic.integrate(s.controller, s.q0, s.v0, 1.0, h_min=1e-5)
    assert tr.left_domain is not None and tr.left_domain["term"] == "W17"
    assert 0 < tr.left_domain["time"] < 1.0
    assert np.all(tr.W > 0) and np.all(np.isfinite(tr.V))


def test_margin_drop_rule_forbids_jumping_a_barrier():
    s = scenario.load("arm-rectangle")
    tr = kinematic.integrate(s.controller, s.q0, s.v0, 1.0)
    ratio = tr.W[1:] / tr.W[:-1]
    assert np.all(ratio > 1 - kinematic.MARGIN_DROP)


def test_a_verdict_that_hangs_on_the_reference_gets_a_second_opinion_that_agrees():
    """Table 2.2: W17 falls to ~3e-8 of its start, so LSODA integrates the same
    flow again; both follow the tip round the circle to the same place."""
    from lyapmj.studies import experiment
    res = experiment.run("arm-rectangle", engines=("kinematic",), duration=1.5, search=False)
    chk = res.metrics["kinematic"]["reference_check"]
    assert chk is not None and "a margin fell below 0.001 of its start" in chk["why"]
    assert chk["agree"] and chk["status"] == "completed" and chk["end_time"] == 1.5
    assert chk["final_point_gap"] < 1e-4
    assert chk["min_margin"]["W17"] > 0


def test_where_the_integrators_disagree_the_report_decides_nothing():
    from lyapmj.studies import experiment
    from lyapmj.judge import metrics
    from lyapmj.output import report
    res = experiment.run("arm-wall", engines=("kinematic",), duration=1.0, search=False)
    m = res.metrics["kinematic"]
    assert m["verdicts"]["completed"]["ok"] is True
    metrics.with_reference_check(m, dict(m["reference_check"] or {}, agree=False, method="LSODA",
                                         status="left D(V)", end_time=0.5, final_error=1.0, why=["test"],
                                         final_point_gap=1.0, min_margin={"W5": -1.0},
                                         paths_apart={"most": 12.5, "at": 0.4, "until": 0.5},
                                         margin_unresolved={"term": "W5", "time": 0.3, "resolution": 2e-8,
                                                            "start": 0.3, "least": 1e-10}))
    for k in (c.name for c in claims.BUILTIN if c.on_reference):
        v = m["verdicts"][k]
        if k in ("holds_object", "recovers"):   # the arm on its wall holds nothing, is undisturbed: nothing to
            assert v["outcome"] == "does not apply" and v["detail"] in ("nothing held", "undisturbed")   # leave
            continue                                                                                 # undecided
        assert v["outcome"] == "not shown" and v["detail"].startswith("undecided: the integrators disagree"), v
        # the evidence, with its numbers: one path, ending where a margin is below what the tolerance resolves
        assert "within 12.5 times the step's error tolerance of each other in q up to t = 0.5, the last" in v["detail"]
        assert "from t = 0.3 to the reference's end W5 (from 0.3, down to 1e-10) lies below the 2e-08" in v["detail"]
    rows = report.verdict_rows(m)
    for k in ("run", "reaches target", "V non-increasing", "contact-free", "u -> 0"):
        assert rows[k].startswith("undecided: the integrators disagree"), rows[k]
    assert any("DISAGREES" in line for line in report.detail_lines(m))


def test_how_far_two_paths_lie_apart_is_read_in_units_of_the_tolerance():
    """The reference's samples at t = 0, 1, 2, 3; another method's path at
    0, 0.5, 1, 2 (it ended at 2), off by known amounts: compared only at the
    times both recorded (0, 1, 2), coordinate by coordinate against atol +
    rtol |q|; the most, where, and the last time compared. A state that is
    not finite in one of them is apart without bound."""
    rtol, atol = 1e-8, 1e-10
    q = np.array([[1.0, -2.0], [0.0, 4.0], [1.0, 1.0], [5.0, 5.0]])
    tr = type("T", (), {"t": np.array([0.0, 1.0, 2.0, 3.0]), "q": q})
    t = np.array([0.0, 0.5, 1.0, 2.0])
    other = np.array([[1.0, -2.0], [9.0, 9.0], [5e-9, 4.0], [1.0 + 3e-8, 1.0]])
    got = metrics.paths_apart(tr, t, other, rtol, atol)
    # at t = 1: 5e-9 / 1e-10 = 50 (q = 0: atol alone); at t = 2: 3e-8 / (1e-10 + 1e-8) = 2.97
    assert got["until"] == 2.0 and got["at"] == 1.0
    assert abs(got["most"] - 50.0) < 1e-6
    assert metrics.paths_apart(tr, np.array([0.25]), other[:1], rtol, atol) is None
    other[2, 1] = np.nan
    assert metrics.paths_apart(tr, t, other, rtol, atol)["most"] == np.inf


def test_the_second_opinion_hands_over_its_path_up_to_its_end():
    """Its times and q, from the start to its end time, the last state its final one."""
    s = scenario.load("arm-rectangle")
    other = kinematic.second_opinion(s.controller, s.q0, s.v0, 0.5)
    t, q = other["path"]
    assert t[0] == 0.0 and t[-1] == other["end_time"] == 0.5
    np.testing.assert_array_equal(q[0], s.q0)
    np.testing.assert_array_equal(q[-1], other["final_q"])
