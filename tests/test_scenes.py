"""Every MJCF scene compiles, names everything, steps without a MuJoCo
warning, and agrees with the numbers of its scenario."""

import mujoco
import numpy as np
import pytest

from lyapmj import physics, scenario
from lyapmj.scenario import mjcf_dir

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
