"""Every MJCF scene compiles, names everything, steps without a MuJoCo
warning, and agrees with the numbers of its scenario."""

import mujoco
import numpy as np
import pytest

from lyapmj import physics
from lyapmj.scenarios import scenario
from lyapmj.scenarios.scenario import mjcf_dir

from conftest import CASES

SCENES = sorted(mjcf_dir().glob("*/scene_*.xml"))


def test_every_scene_has_a_scenario():
    used = {scenario.load(n, v).scene.resolve() for n, v in CASES}
    assert {p.resolve() for p in SCENES} == used


@pytest.mark.parametrize("path", SCENES, ids=lambda p: p.name)
def test_scene_compiles_names_everything_and_steps_without_warnings(path):
    m = mujoco.MjModel.from_xml_path(str(path))
    for kind, n in (("body", m.nbody), ("joint", m.njnt), ("geom", m.ngeom),
                    ("site", m.nsite), ("actuator", m.nu)):
        for i in range(1 if kind == "body" else 0, n):      # body 0 is the world
            assert getattr(m, kind)(i).name, f"{path.name}: unnamed {kind} {i}"
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    for _ in range(500):
        d.ctrl[:] = rng.uniform(-1, 1, m.nu)
        mujoco.mj_step(m, d)
    assert all(w.number == 0 for w in d.warning), [w.number for w in d.warning]


SPAN = 0.3


@pytest.mark.parametrize("name", scenario.builtin_names())
def test_closed_loop_physics_steps_without_warnings(name):
    """Every scenario as published (its own variant), over the whole span: a
    run that the controller ends early (it left D(V): a verdict) is carried on
    from where it stopped with its last commands held, so the scene itself is
    stepped through SPAN in the state the scheme drove it to. The wheeled
    variants start at the published wheel speeds, which real wheels cannot
    follow (a verdict, tests/test_mobile.py); their scenes are shown sound from
    a state wheels can follow in tests/test_mobile.py."""
    s = scenario.load(name)
    scene = physics.Scene(s)
    m = scene.model
    d = mujoco.MjData(m)
    tr = physics.simulate(s, SPAN, scene, data=d)
    assert tr.diverged is None
    if tr.t[-1] < SPAN - 1e-9:
        assert tr.left_domain is not None                   # the only other way a run ends early
    assert d.time == pytest.approx(tr.t[-1])
    while d.time < SPAN - 1e-9:
        mujoco.mj_step(m, d)
    assert all(w.number == 0 for w in d.warning), [w.number for w in d.warning]


def _face(m, name, axis, side):
    g = m.geom(name)
    return g.pos[axis] + side * g.size[axis]


def _term(s, name):
    return next(t for t in s.potential.terms if t.name == name)


@pytest.mark.parametrize("name", ["arm-rectangle", "arm-moving-obstacle"])
def test_walls_are_where_the_avoidance_functions_put_them(name):
    s = scenario.load(name)
    m = physics.Scene(s).model
    a, b = _term(s, "W6").c, _term(s, "W8").c
    assert _face(m, "left_wall", 0, +1) == pytest.approx(_term(s, "W5").c)
    assert _face(m, "right_wall", 0, -1) == pytest.approx(a)
    assert _face(m, "floor", 1, +1) == pytest.approx(_term(s, "W7").c)
    assert _face(m, "roof", 1, -1) == pytest.approx(b)
    assert (a, b) == (4.5, 6.0)                            # Table 2.2 / 3.2


def test_circle_is_the_one_of_W17():
    s = scenario.load("arm-rectangle")
    m = physics.Scene(s).model
    w17 = _term(s, "W17")
    np.testing.assert_allclose(m.geom("circle").pos[:2], w17.center)
    assert m.geom("circle").size[0] == pytest.approx(w17.radius)


def test_moving_disc_has_the_radius_of_W17_and_starts_where_the_table_says():
    s = scenario.load("arm-moving-obstacle")
    sc = physics.Scene(s)
    assert sc.model.geom("disc").size[0] == pytest.approx(_term(s, "W17").radius)
    d = sc.data_at(s.q0)
    np.testing.assert_allclose(d.geom("disc").xpos[:2], [1.2, 5.0])


def test_the_tip_touches_the_wall_at_t0_in_arm_wall():
    s = scenario.load("arm-wall")
    sc = physics.Scene(s)
    dist = physics.clearance(sc, sc.qpos_of(s.q0))[0]
    j = sc.pair_names.index("link3|wall")
    # Table 2.3 prints x1 = 4.29788; the wall is placed at that precision.
    assert abs(dist[j]) < 1e-5
    assert sc.intended[j]


def test_clearance_is_the_signed_distance():
    """Link 3 against the right wall (a thick box): the signed distance is
    a - max(x_elbow2, x_tip) - capsule radius, penetration included."""
    s = scenario.load("arm-rectangle")
    sc = physics.Scene(s)
    r = sc.model.geom("link3").size[0]
    j = sc.pair_names.index("link3|right_wall")
    q = s.q0 + np.random.default_rng(3).uniform(-0.6, 0.6, size=(200, 3))
    pts = s.robot.points(q)[0]
    gap = 4.5 - np.maximum(pts[:, 1, 0], pts[:, 2, 0]) - r
    ys = pts[:, 1:, 1]
    # shallower than the wall's half thickness, and beside the box (y in [-1, 7])
    keep = (gap > -0.3) & np.all((ys > -0.9) & (ys < 6.9), axis=1)
    dist = physics.clearance(sc, sc.qpos_of(q[keep]))[:, j]
    assert (gap[keep] < 0).any() and (gap[keep] > 0).any()
    np.testing.assert_allclose(dist, np.minimum(gap[keep], physics.DISTMAX), atol=1e-6)


@pytest.mark.parametrize("name, obstacle", [("arm-rectangle", "circle"), ("arm-moving-obstacle", "disc")])
def test_a_link_against_the_circle_is_the_planar_distance(name, obstacle):
    """The circle is a pillar (a vertical capsule) around the arm's plane: a
    link's signed distance to it is the planar one, from the link capsule's
    segment to the circle's centre less both radii, however deep the link is
    in it (a cylinder's would stop at its half height: the way out over its top)."""
    s = scenario.load(name)
    sc = physics.Scene(s)
    m = sc.model
    ro = m.geom(obstacle).size[0]
    q = s.q0 + np.random.default_rng(4).uniform(-1.5, 1.5, size=(400, len(s.q0)))
    qpos = sc.qpos_of(q)
    dist = physics.clearance(sc, qpos)
    d = mujoco.MjData(m)
    deep = 0
    for k in range(len(q)):
        d.qpos[:] = qpos[k]
        mujoco.mj_kinematics(m, d)
        c = d.geom(obstacle).xpos[:2]
        for link in ("link1", "link2", "link3"):
            g = d.geom(link)
            r, h = m.geom(link).size[:2]
            axis = g.xmat.reshape(3, 3)[:2, 2] * h
            a, b = g.xpos[:2] - axis, g.xpos[:2] + axis
            t = np.clip(np.dot(c - a, b - a) / np.dot(b - a, b - a), 0, 1)
            planar = np.linalg.norm(a + t * (b - a) - c) - ro - r
            deep += planar < -0.5
            j = sc.pair_names.index(f"{link}|{obstacle}")
            assert dist[k, j] == pytest.approx(min(planar, physics.DISTMAX), abs=1e-9), (k, link)
    assert deep > 10                                        # penetrations deeper than the old half height
