"""Verdicts from synthetic trajectories whose answers are known."""

import numpy as np
import pytest

from helpers import physics_record

from lyapmj.judge import metrics
from lyapmj import physics
from lyapmj.scenarios import scenario
from lyapmj.claims import registry as claims
from lyapmj.scenarios.trajectory import Trajectory


def _traj(s, t, q, V=None):
    n = len(t)
    W = s.potential.margins(q)[0]
    V = np.linspace(1, 0, n) if V is None else V
    return Trajectory("kinematic", t, q, np.zeros((n, 3)), np.zeros((n, 3)), V, W,
                      integrator={"method": "test", "rtol": 0, "atol": 0, "steps": n, "rejected": 0})


def test_convergence_time_is_the_first_time_the_error_stays_below_tolerance():
    s = scenario.load("arm-wall")
    sc = physics.Scene(s)
    t = np.linspace(0, 1, 11)
    q = np.repeat(s.q0[None], 11, axis=0)
    tr = _traj(s, t, q)
    m = metrics.evaluate(sc, physics.measured(sc, tr))
    assert m["convergence_time"] is None and not m["target_reached"]   # never moved
    # Pretend the target is where the arm rests from t = 0.6 on.
    q[6:, 0] += 0.1
    s.target = s.robot.points(q[-1:])[0][0, s.robot.point_names.index("end_effector")]
    m = metrics.evaluate(sc, physics.measured(sc, _traj(s, t, q)))
    assert m["convergence_time"] == t[6]
    assert m["target_reached"] and m["final_error"] == 0.0


def test_V_rise_is_measured_above_the_running_minimum():
    s = scenario.load("arm-wall")
    sc = physics.Scene(s)
    t = np.linspace(0, 1, 5)
    q = np.repeat(s.q0[None], 5, axis=0)
    m = metrics.evaluate(sc, physics.measured(sc, _traj(s, t, q, V=np.array([5.0, 3.0, 3.5, 3.2, 1.0]))))
    assert m["V_max_increase"] == 0.5 and not m["V_monotone"]
    m = metrics.evaluate(sc, physics.measured(sc, _traj(s, t, q, V=np.array([5.0, 3.0, 3.0, 2.0, 1.0]))))
    assert m["V_max_increase"] == 0.0 and m["V_monotone"]


def test_contacts_are_reported_with_first_time_and_depth():
    s = scenario.load("arm-rectangle")
    sc = physics.Scene(s)
    t = np.array([0.0, 1.0, 2.0])
    q = np.array([s.q0, [np.pi / 3, -np.pi / 3, 2.534], s.q0])   # tip inside the circle at t = 1
    m = metrics.evaluate(sc, physics.measured(sc, _traj(s, t, q)))
    hits = [c for c in m["contacts"] if (c["geom1"], c["geom2"]) == ("link3", "circle")]
    assert len(hits) == 1 and hits[0]["first_time"] == 1.0 and hits[0]["max_penetration"] > 0
    assert not m["contact_free"]
    assert m["min_clearance"]["link3|circle"] == -hits[0]["max_penetration"]


def test_fixed_step_headroom_is_the_least_margin_over_its_one_step_decrease():
    """W1 falls 0.1 per step from 1 (headroom 10 steps at its first sample,
    1 at its last), W2 falls 0.3 from 0.3 to 0 in one step (it jumped its
    barrier: headroom 1); a kinematic run has none."""
    from lyapmj.judge.metrics import margin_headroom
    t = np.arange(5) * 1e-3
    W = np.column_stack([1.0 - 0.1 * np.arange(5), [0.9, 0.9, 0.9, 0.3, 0.0]])
    z = np.zeros((5, 1))
    rec = physics_record(5, 1)
    h = margin_headroom(Trajectory("physics", t, z, z, z, np.zeros(5), W, physics=rec), ("W1", "W2"))
    assert h == {"steps": 1.0, "term": "W2", "time": t[3], "step_decrease": pytest.approx(0.3)}
    W[4, 1] = 0.2                  # now W2's worst step is 0.9 -> 0.3: 1.5 steps of headroom
    h = margin_headroom(Trajectory("physics", t, z, z, z, np.zeros(5), W, physics=rec), ("W1", "W2"))
    assert h["term"] == "W2" and h["steps"] == pytest.approx(1.5) and h["time"] == t[2]
    rising = np.column_stack([np.arange(5.0) + 1])
    assert margin_headroom(Trajectory("physics", t, z, z, z, np.zeros(5), rising, physics=rec), ("W1",)) is None
    assert margin_headroom(Trajectory("kinematic", t, z, z, z, np.zeros(5), W), ("W1", "W2")) is None


def test_every_verdict_is_decided_once_in_one_shape():
    """metrics.verdicts: every verdict of the report, each with its mark
    (true, false, or null where it does not apply), its number, a detail, and
    for the verdicts judged along the run when and how often they failed.
    Each verdict both ways: tests/test_verdicts.py."""
    s = scenario.load("arm-wall")
    sc = physics.Scene(s)
    t = np.linspace(0, 1, 11)
    q = np.repeat(s.q0[None], 11, axis=0)
    V = metrics.evaluate(sc, physics.measured(sc, _traj(s, t, q)))["verdicts"]
    assert tuple(V) == claims.NAMES
    assert {c.name for c in claims.BUILTIN if c.along} < set(claims.NAMES)
    for k, v in V.items():
        assert set(v) == {"ok", "outcome", "why", "shown_until", "value", "detail", "margin", "first_violation",
                          "violation_fraction"} and v["detail"], k
        assert v["outcome"] in claims.OUTCOMES, k
        assert v["ok"] in (True, False, None)
    # the arm never moved: the tip is where it started, its distance to the target stands
    tip = s.robot.positions(s.q0[None])[0, s.robot.point_names.index(s.controlled_point)]
    assert V["reaches_target"]["ok"] is False
    assert V["reaches_target"]["value"] == pytest.approx(float(np.hypot(*(tip - s.target))), rel=1e-12)


@pytest.mark.parametrize("name, variant", [("arm-wall", None), ("dual-arm-bar", "cooperative"), ("carlike-1", "wheeled")])
def test_the_metrics_for_verdicts_only_decide_the_same_verdicts(name, variant):
    """A sweep's row reads only the verdicts and their numbers: the metrics
    left out for it are read by no verdict."""
    s = scenario.load(name, variant)
    scene = physics.Scene(s)
    tr = physics.simulate(s, 0.3, scene)
    full = metrics.evaluate(scene, physics.measured(scene, tr), duration=0.3)
    lean = metrics.evaluate(scene, physics.measured(scene, tr), duration=0.3, for_verdicts_only=True)
    assert lean["verdicts"] == full["verdicts"]
    assert set(lean) < set(full) and all(lean[k] == full[k] for k in lean if k != "holds")
