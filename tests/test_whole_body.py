"""Whole-body avoidance: the margins of the whole-body variants imply that
MuJoCo finds every judged pair apart, the published targets that no
contact-free motion in D(V) reaches are said to be so, and the feasibility
judge can fail."""

import numpy as np
import pytest

from lyapmj.studies import feasibility
from lyapmj import physics
from lyapmj.scenarios import scenario

WHOLE_BODY = [n for n in scenario.builtin_names() if "whole-body" in scenario.variant_names(n)]


def test_the_chapters_with_obstacles_have_a_whole_body_variant():
    assert {"arm-rectangle", "arm-moving-obstacle", "dual-arm-bar"} <= set(WHOLE_BODY)


def _reach_experiment():
    """experiments/whole_body_reach.py, whose scan this file tests."""
    import importlib.util
    from pathlib import Path
    path = Path(__file__).resolve().parents[1] / "experiments" / "whole_body_reach.py"
    spec = importlib.util.spec_from_file_location("whole_body_reach", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _in_domain(s, n, rng, spread):
    """n states of D(V) drawn uniformly within ``spread`` of the start; the
    spread halves while D(V) is too thin a part of the box to find them."""
    got = []
    for k in range(60):
        q = s.q0 + spread * rng.uniform(-1, 1, (20_000, len(s.q0)))
        got.append(q[feasibility._valid(s, q)])
        if sum(map(len, got)) >= n:
            break
        if k % 10 == 9:
            spread /= 2
    return np.vstack(got)[:n]


@pytest.mark.parametrize("name", WHOLE_BODY)
def test_inside_D_of_V_every_judged_pair_is_apart_in_mujoco(name):
    """D(V) of a whole-body variant is contact-free: at states anywhere in it
    (not only along a run), MuJoCo's signed distance of every pair that is not
    an intended contact is positive. The thesis variant's D(V) is not."""
    s = scenario.load(name, "whole-body")
    scene = physics.Scene(s)
    rng = np.random.default_rng(7)
    q = _in_domain(s, 300, rng, spread=np.pi)
    assert len(q) == 300
    d = physics.clearance(scene, scene.qpos_of(q))[:, ~scene.intended]
    assert d.min() > 0, (np.array(scene.pair_names)[~scene.intended][np.argmin(d.min(axis=0))], d.min())


def test_the_thesis_domain_of_arm_rectangle_is_not_contact_free():
    """The contrast that makes the test above meaningful."""
    s = scenario.load("arm-rectangle", "thesis")
    scene = physics.Scene(s)
    q = _in_domain(s, 300, np.random.default_rng(7), spread=np.pi)
    assert physics.clearance(scene, scene.qpos_of(q))[:, ~scene.intended].min() < 0


def test_arm_rectangle_target_lies_outside_the_starts_part_of_D_of_V():
    """On the target (2, 5) a 3-link arm's configurations form a curve: theta1
    and the sign of theta3. Scanned at 4001 theta1, every configuration with the
    start's signs (theta2 < 0 < theta3, which W1-W4 keep within D(V)) has link 2
    or link 3 inside the circle (L2 or L3 < 0), and so has MuJoCo's capsule.
    Configurations in D(V) exist only with the other signs."""
    s = scenario.load("arm-rectangle", "whole-body")
    T = np.array([2.0, 5.0])
    q = _reach_experiment().target_curve(T, n=4001)     # the scan the report's claim rests on
    np.testing.assert_allclose(s.robot.points(q)[0][:, s.robot.point_names.index("tip")], np.tile(T, (len(q), 1)),
                               atol=1e-9)
    W, _ = s.potential.margins(q)
    names = list(s.potential.names)
    start_signs = (q[:, 1] < 0) & (q[:, 2] > 0)
    assert start_signs.sum() > 500
    links = W[start_signs][:, [names.index("L2"), names.index("L3")]]
    assert (links.min(axis=1) < 0).all()
    assert (W[~start_signs] > 0).all(axis=1).any()
    scene = physics.Scene(s)
    j = [i for i, p in enumerate(scene.pair_names) if p in ("link2|circle", "link3|circle")]
    assert len(j) == 2
    d = physics.clearance(scene, scene.qpos_of(q[start_signs][::10]))[:, j]
    assert (d.min(axis=1) < 0).all()


def test_the_judge_finds_a_witness_where_one_exists_and_none_where_none_does():
    """arm-rectangle whole-body with the target moved to where the arm can go
    around nothing (below the circle, beside the start): a witness path, verified
    contact-free in MuJoCo. The published target: none in the start's part."""
    data = scenario.read_dict("arm-rectangle", "whole-body")
    data["target"] = dict(data["target"], position=[3.0, 1.0])
    data["attract"] = [dict(data["attract"][0], target=[3.0, 1.0])]
    s = scenario.from_dict(data)
    got = feasibility.search(s, physics.Scene(s))
    assert got["found"] and got["contact_free"] and got["min_margin"] > 0
    way = np.array(got["waypoints"])
    np.testing.assert_array_equal(way[0], s.q0)
    tip = s.robot.points(way[-1:])[0][0, s.robot.point_names.index("end_effector")]
    np.testing.assert_allclose(tip, [3.0, 1.0], atol=1e-9)
    pub = feasibility.search(scenario.load("arm-rectangle", "whole-body"), physics.Scene(s))
    assert not pub["found"] and pub["goal_nodes_start_signs"] == 0


def test_moving_obstacle_equilibrium_is_outside_D_of_V_in_both_variants():
    """The targets of the tip and the circle are 0.86 apart: the link ending at
    the tip is within 0.86 of the centre, less than the radius."""
    for variant, term, r in (("thesis", "W17", 1.0), ("whole-body", "L3", 1.05)):
        eq = feasibility.equilibrium(scenario.load("arm-moving-obstacle", variant))
        assert eq["term"] == term
        assert eq["bound"] == pytest.approx(0.5 * (0.5 ** 2 + 0.7 ** 2 - r ** 2))


def test_no_search_where_a_straight_line_in_q_is_not_a_motion():
    s = scenario.load("diffdrive-2", "thesis")
    got = feasibility.search(s, physics.Scene(s))
    assert not got["searched"] and "A(q)" in got["why"]


@pytest.mark.parametrize("name", WHOLE_BODY)
def test_physics_keeps_every_margin_positive_with_steps_to_spare(name):
    """At the common 1 ms step with the control updated every step, the
    whole-body barriers (beta 0.01) are never jumped: every margin stays
    positive, every pair apart, and no step took more than a fraction of the
    margin it had left (headroom > 10 steps)."""
    from lyapmj.studies import experiment
    res = experiment.run(name, variant="whole-body", engines=("physics",), duration=2.0, search=False)
    m = res.metrics["physics"]
    assert m["completed"] and not m["left_domain"] and not m["diverged"]
    assert min(m["min_margin"].values()) > 0
    assert m["contact_free"]
    free = [p.name for p in res.scene.pairs if not p.intended]
    assert min(m["min_clearance"][p] for p in free) > 0
    assert m["margin_headroom"]["steps"] > 10


def test_a_barrier_thinner_than_a_step_is_jumped_and_the_headroom_says_so():
    """arm-rectangle as published: beta17 = 1e-6 repels only within ~1e-8 of
    the circle, and the tip crosses it in one physics step (headroom < 1)."""
    from lyapmj.studies import experiment
    m = experiment.run("arm-rectangle", engines=("physics",), duration=0.05, search=False).metrics["physics"]
    assert m["left_domain"]["term"] == "W17"
    h = m["margin_headroom"]
    assert h["term"] == "W17" and h["steps"] < 1
    assert h["time"] == pytest.approx(m["left_domain"]["time"] - 1e-3, abs=1e-9)
