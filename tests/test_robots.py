"""Robot geometry: analytic points against MuJoCo sites, Jacobians against
finite differences, and the thesis's own state equations (2.3)."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from lyapmj import physics
from lyapmj.scenarios.robots import Composite, PlanarArm, PointMass
from lyapmj.scenarios.scenario import load

from test_potential import fd_grad


@pytest.mark.parametrize("name,variant", [("arm-rectangle", None), ("arm-wall", None), ("arm-moving-obstacle", None),
                                          *[(n, v) for n in ("diffdrive-1", "carlike-1") for v in ("thesis", "wheeled")]])
def test_points_equal_mujoco_sites(name, variant):
    s = load(name, variant)
    scene = physics.Scene(s)
    q = s.q0 + np.random.default_rng(0).uniform(-1.5, 1.5, size=(50, len(s.q0)))
    mine = s.robot.points(q)[0]
    theirs = physics.site_positions(scene, q)
    has_site = scene.sites >= 0
    assert has_site.all(), "every robot point has a site of its name"
    np.testing.assert_allclose(mine, theirs, atol=1e-12)
    assert np.array_equal(s.robot.positions(q), mine)          # the positions alone: the same numbers
    for k, n in enumerate(s.robot.point_names):                 # ... and one point's path alone
        assert np.array_equal(s.robot.point_path(q, n), mine[:, k])


@pytest.mark.parametrize("robot", [PlanarArm([3, 2.5, 2]), PlanarArm([1.0, 0.5], base=(0.3, -0.2)),
                                   PlanarArm([3, 2.5, 2], effector=(2.35, 1.07)),
                                   Composite([PlanarArm([3, 2, 1]), PointMass("disc")])])
def test_point_jacobians_match_finite_differences(robot):
    q = np.random.default_rng(1).uniform(-3, 3, size=(6, len(robot.coords)))
    pos, jac = robot.points(q)
    fd = fd_grad(lambda x: robot.points(x)[0], q)
    np.testing.assert_allclose(jac, fd, atol=1e-8)


def test_thesis_state_equations_2_3_track_the_tip():
    """Integrating (2.3) literally, with x1, x2 as states and dx1/dt, dx2/dt as
    printed, keeps (x1, x2) on the tip computed from the angles: the thesis's
    5-coordinate system and the 3-coordinate arm are the same dynamics."""
    l1, l2, l3 = 3.0, 2.5, 2.0
    arm = PlanarArm([l1, l2, l3])

    def rates(t):   # any smooth joint rates
        return np.array([0.3 * np.cos(t), -0.5 * np.sin(2 * t), 0.4])

    def f(t, x):
        x1, x2, x3, x4, _ = x
        x6, x7, x8 = rates(t)
        dx1 = -x6 * x2 - x7 * (x2 - l1 * np.sin(x3)) - x8 * (x2 - l1 * np.sin(x3) - l2 * np.sin(x3 + x4))
        dx2 = x6 * x1 + x7 * (x1 - l1 * np.cos(x3)) + x8 * (x1 - l1 * np.cos(x3) - l2 * np.cos(x3 + x4))
        return [dx1, dx2, x6, x7, x8]

    th0 = np.array([np.pi / 3, -2 * np.pi / 3, 2 * np.pi / 3])
    tip0 = arm.points(th0[None])[0][0, arm.point_names.index("end_effector")]
    sol = solve_ivp(f, (0, 5), [*tip0, *th0], rtol=1e-11, atol=1e-12, dense_output=True)
    t = np.linspace(0, 5, 40)
    x = sol.sol(t).T
    tip = arm.points(x[:, 2:])[0][:, arm.point_names.index("end_effector")]
    np.testing.assert_allclose(x[:, :2], tip, atol=1e-8)


def test_initial_tip_of_table_2_3_is_as_published():
    s = load("arm-wall")
    tip = s.robot.points(s.q0[None])[0][0, s.robot.point_names.index("end_effector")]
    # Table 2.3 prints 4 and 5 decimals: agree to the printed precision.
    np.testing.assert_allclose(tip, [4.29788, 2.6157], atol=5e-5)


def test_initial_tip_of_table_2_2_is_not_the_published_3_3():
    """The published angles put the tip at (3.75, 2.165), not at the printed x1, x2 = (3, 3)."""
    s = load("arm-rectangle")
    tip = s.robot.points(s.q0[None])[0][0, s.robot.point_names.index("end_effector")]
    np.testing.assert_allclose(tip, [3.75, 2.5 * np.sqrt(3) / 2], atol=1e-12)


def test_duplicate_names_are_refused():
    with pytest.raises(ValueError, match="duplicate"):
        Composite([PlanarArm([1, 1]), PlanarArm([1, 1])])


@pytest.mark.parametrize("links", [[], [1, 0], [1, -2], [1, float("nan")]])
def test_bad_links_are_refused(links):
    with pytest.raises(ValueError, match="robot.links"):
        PlanarArm(links)


def test_end_effector_fixed_off_the_tip_moves_with_the_last_link():
    """effector_at finds the point of link 3 at (3, 3) (Table 2.2's x1, x2); it
    keeps its distance to the second elbow and its angle to link 3 as the arm moves."""
    links, q0 = [3, 2.5, 2], np.array([np.pi / 3, -2 * np.pi / 3, 2 * np.pi / 3])
    off = PlanarArm.effector_at(links, q0, (3.0, 3.0))
    arm = PlanarArm(links, effector=off)
    q = np.vstack([q0, np.random.default_rng(4).uniform(-2, 2, size=(5, 3))])
    pos = arm.points(q)[0]
    np.testing.assert_allclose(pos[0, 3], [3.0, 3.0], atol=1e-12)
    rel = pos[:, 3] - pos[:, 1]                                  # from the second elbow
    np.testing.assert_allclose(np.linalg.norm(rel, axis=1), np.hypot(*off))
    link = pos[:, 2] - pos[:, 1]
    cross = link[:, 0] * rel[:, 1] - link[:, 1] * rel[:, 0]
    np.testing.assert_allclose(np.arctan2(cross, np.sum(link * rel, axis=1)), np.arctan2(off[1], off[0]))
