"""The mobile manipulators of chapters 5 and 6: the geometry against the
thesis's own state equations, the wheeled kinematics keeping their
constraints, the steering limit, and the slip that physics measures."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from lyapmj.studies import experiment
from lyapmj.reference import integrate as kinematic
from lyapmj.judge import metrics
from lyapmj import physics
from lyapmj.scenarios import scenario
from lyapmj.scenarios.robots import MobileManipulator
from lyapmj.scenarios.trajectory import Trajectory

from helpers import physics_record
from test_potential import fd_grad

MODELS = [MobileManipulator([2, 2], "differential", "independent", 1.0),
          MobileManipulator([2, 2], "differential", "wheels", 1.0, axle=2.0),
          MobileManipulator([2, 2], "car", "independent", 3.5),
          MobileManipulator([2, 1.5], "car", "steering", 3.5, wheelbase=3.5)]


@pytest.mark.parametrize("robot", MODELS, ids=lambda r: f"{r.drive}-{r.turning}")
def test_point_jacobians_match_finite_differences(robot):
    q = np.random.default_rng(1).uniform(-1.2, 1.2, size=(6, len(robot.coords)))
    pos, jac = robot.points(q)
    np.testing.assert_allclose(jac, fd_grad(lambda x: robot.points(x)[0], q), atol=1e-8)


@pytest.mark.parametrize("robot", MODELS, ids=lambda r: f"{r.drive}-{r.turning}")
def test_the_reference_point_never_moves_sideways(robot):
    """(5.1), (6.1): dx_G/dt sin(theta0) - dy_G/dt cos(theta0) = 0 for every v."""
    rng = np.random.default_rng(2)
    q = rng.uniform(-3, 3, size=(20, len(robot.coords)))
    v = rng.uniform(-5, 5, size=(20, len(robot.velocities)))
    qd = np.matmul(robot.A(q), v[:, :, None])[:, :, 0]
    lateral = qd[:, 0] * np.sin(q[:, 2]) - qd[:, 1] * np.cos(q[:, 2])
    np.testing.assert_allclose(lateral, 0, atol=1e-12)


def _thesis_rows(x, w, lG):
    """dx1/dt, dx2/dt as printed in (5.6) and (6.7): w = (platform speed,
    turning rate, theta1 rate, theta2 rate), lG the mount (l_G, or l in (6.7))."""
    s, o, x9, x10 = w
    a0, a1, a2 = x[2], x[2] + x[3], x[2] + x[3] + x[4]
    dx1 = (s * np.cos(a0) - o * lG * np.sin(a0) - o * 2 * np.sin(a1) - x9 * 2 * np.sin(a1)
           - o * 2 * np.sin(a2) - x9 * 2 * np.sin(a2) - x10 * 2 * np.sin(a2))
    dx2 = (s * np.sin(a0) + o * lG * np.cos(a0) + o * 2 * np.cos(a1) + x9 * 2 * np.cos(a1)
           + o * 2 * np.cos(a2) + x9 * 2 * np.cos(a2) + x10 * 2 * np.cos(a2))
    return dx1, dx2


@pytest.mark.parametrize("name", ["diffdrive-1", "carlike-1"])
def test_thesis_state_equations_track_the_end_effector(name):
    """Integrating (5.6) / (6.7) literally, with x1, x2 as states, keeps them
    on the end-effector computed from the platform pose and the angles: the
    thesis's systems and the robot here are the same dynamics."""
    s = scenario.load(name, "thesis")
    r = s.robot
    # an open-loop excitation of every velocity coordinate
    def vel(t):
        return np.array([np.cos(1.3 * t + k) * (3 if k == 0 else 1) for k in range(len(r.velocities))])

    def speed_and_turn(v):                  # (5.6): (x6 + x7)/2 and x8; (6.7): x6 and x7
        return ((v[0] + v[1]) / 2, v[2], v[3], v[4]) if r.drive == "differential" else (v[0], v[1], v[2], v[3])

    def thesis(t, x):                       # x = (x1, x2, x3, x4, x5) of the thesis
        w = speed_and_turn(vel(t))
        return [*_thesis_rows(x, w, r.mount), w[1], w[2], w[3]]

    def ours(t, q):
        return (r.A(q[None]) @ vel(t))[0]

    x0 = [*s.robot.points(s.q0[None])[0][0, 3], *s.q0[2:]]
    T = np.linspace(0, 3, 31)
    a = solve_ivp(thesis, (0, 3), x0, t_eval=T, rtol=1e-11, atol=1e-12)
    b = solve_ivp(ours, (0, 3), s.q0, t_eval=T, rtol=1e-11, atol=1e-12)
    np.testing.assert_allclose(a.y[:2].T, r.points(b.y.T)[0][:, 3], atol=1e-7)
    np.testing.assert_allclose(a.y[2:].T, b.y[2:].T, atol=1e-8)


def test_the_platform_stands_where_the_published_end_effector_puts_it():
    for name, x in (("diffdrive-1", (12.63854, 8.793155)), ("carlike-2", (np.sqrt(3) + 7, 6))):
        for v in scenario.variant_names(name):
            s = scenario.load(name, v)
            np.testing.assert_allclose(s.robot.points(s.q0[None])[0][0, 3], x, atol=1e-12)


def _reference(name, variant, T=2.0):
    s = scenario.load(name, variant)
    return s, kinematic.integrate(s.controller, s.q0, s.v0, T)


def _integral(t, y, dy):
    """int y dt over the recorded steps: the trapezoid rule with its end
    correction h^2 (y0' - y1') / 12 (fourth order), y' from the recorded u."""
    h = np.diff(t)
    return np.concatenate([[0.0], np.cumsum(h * (y[1:] + y[:-1]) / 2 + h ** 2 * (dy[:-1] - dy[1:]) / 12)])


def test_wheeled_differential_drive_turns_at_the_wheel_speed_difference():
    """Along the reference: theta0(t) - theta0(0) = int (v_R - v_L) / L dt, the
    coupling (5.6) drops; and for the thesis model it is int omega dt instead."""
    s, tr = _reference("diffdrive-2", "wheeled")
    turn = tr.q[:, 2] - tr.q[0, 2]
    L = s.robot.axle
    np.testing.assert_allclose(turn, _integral(tr.t, (tr.v[:, 0] - tr.v[:, 1]) / L, (tr.u[:, 0] - tr.u[:, 1]) / L),
                               atol=1e-6)
    assert abs(turn[-1]) > 0.01                                   # it did turn
    s, tr = _reference("diffdrive-2", "thesis")
    np.testing.assert_allclose(tr.q[:, 2] - tr.q[0, 2], _integral(tr.t, tr.v[:, 2], tr.u[:, 2]), atol=1e-6)
    assert not np.allclose(tr.v[:, 2], (tr.v[:, 0] - tr.v[:, 1]) / 2.0, atol=1e-3)


def test_wheeled_car_turns_at_v_tan_phi_over_the_wheelbase_and_moves_along_its_heading():
    s, tr = _reference("carlike-1", "wheeled")
    iphi = s.robot.coords.index("phi")
    b, phi, v, u = s.robot.wheelbase, tr.q[:, iphi], tr.v[:, 0], tr.u[:, 0]
    rate = v * np.tan(phi) / b
    drate = (u * np.tan(phi) + v * tr.v[:, 1] / np.cos(phi) ** 2) / b
    np.testing.assert_allclose(tr.q[:, 2] - tr.q[0, 2], _integral(tr.t, rate, drate), atol=1e-7)
    # no side slip: each step's displacement lies along the mean heading of the step
    dx, dy = np.diff(tr.q[:, 0]), np.diff(tr.q[:, 1])
    th = (tr.q[1:, 2] + tr.q[:-1, 2]) / 2
    side = np.abs(dx * np.sin(th) - dy * np.cos(th)).sum()
    assert side < 1e-6 * np.hypot(dx, dy).sum()


def test_the_steering_stays_inside_its_limit():
    """The published run, and one that starts steering hard towards the limit."""
    s, tr = _reference("carlike-1", "wheeled", T=20.0)
    phi = tr.q[:, s.robot.coords.index("phi")]
    assert tr.left_domain is None and np.abs(phi).max() < np.pi / 4
    v0 = s.v0.copy()
    v0[s.robot.velocities.index("phi_dot")] = 5.0                # 5 rad/s towards +pi/4
    tr = kinematic.integrate(s.controller, s.q0, v0, 2.0)
    phi = tr.q[:, s.robot.coords.index("phi")]
    assert tr.left_domain is None
    assert phi.max() < np.pi / 4 and phi.max() > 0.03              # it did head for the limit
    assert np.all(tr.W > 0)


def test_slip_metrics_measure_what_the_platform_did():
    """A trajectory whose recorded rates have a known sideways and forward
    excess over A(q) v: the metrics give back exactly those."""
    s = scenario.load("diffdrive-1", "thesis")
    n = 5
    q = np.tile(s.q0, (n, 1))
    q[:, 2] = np.linspace(0, 1, n)
    v = np.tile(s.v0, (n, 1))
    qdot = np.matmul(s.robot.A(q), v[:, :, None])[:, :, 0]
    c, sn = np.cos(q[:, 2]), np.sin(q[:, 2])
    qdot[:, 0] += -0.3 * sn + 0.7 * c                 # 0.3 sideways, 0.7 forward
    qdot[:, 1] += 0.3 * c + 0.7 * sn
    qdot[:, 2] += 0.1
    rec = physics_record(n, len(s.v0), 0.1, qdot=qdot, platform_tilt=np.array([0, 0.2, 0.6, 0.1, 0]))
    tr = Trajectory("physics", np.arange(n) * 0.1, q, v, np.zeros_like(v), np.ones(n), np.ones((n, 2)), physics=rec)
    m = metrics.platform_metrics(s, tr, physics.Scene(s))
    assert m["lateral_slip_max"] == pytest.approx(0.3)
    assert m["longitudinal_slip_max"] == pytest.approx(0.7)
    assert m["turning_slip_max"] == pytest.approx(0.1)
    assert m["platform_tilt_max"] == pytest.approx(0.6)
    assert m["platform_tipped"] and m["platform_tipped_time"] == pytest.approx(0.2)


@pytest.fixture(scope="module")
def planar():
    return experiment.run("diffdrive-1", variant="thesis", duration=0.3)


def test_the_planar_base_keeps_the_no_side_slip_constraint_up_to_its_servo_lag(planar):
    k, p = planar.metrics["kinematic"], planar.metrics["physics"]
    assert k["lateral_slip_max"] < 1e-9 and k["longitudinal_slip_max"] < 1e-9
    assert not p["platform_can_tilt"] and p["platform_tilt_max"] == 0.0
    # measured from MuJoCo's rates, not assumed: nonzero, and small against the speed
    assert 0 < p["lateral_slip_max"] < 1e-3 * p["platform_speed_max"]
    assert 0 < p["longitudinal_slip_max"] < 1e-2 * p["platform_speed_max"]


def test_the_published_wheel_speeds_are_far_beyond_what_the_floor_can_take():
    """Table 5.1's state asks the wheels to shed 550-650 at alpha = 150: an
    acceleration near 1e5 against a friction limit mu g ~ 10. On real wheels the
    run ends in a verdict (the platform goes over), never in a traceback."""
    res = experiment.run("diffdrive-1", variant="wheeled", duration=0.1, engines=("physics",))
    m = res.metrics["physics"]
    assert max(m["peak_accel_commanded"]["v_R"], m["peak_accel_commanded"]["v_L"]) > 5e4
    assert m["platform_tipped"] and m["platform_tipped_time"] < 0.05
    assert m["longitudinal_slip_max"] > 100 and not m["target_reached"]
    # the record is whole up to where the run ended: one sample per step
    assert m["samples"] == round(m["time_end"] / m["timestep"]) + 1


def _control(name):
    """A state wheels can follow: the wheeled variant of a built-in at rest, a
    target 0.8 ahead, gains that ask for accelerations well inside mu g."""
    d = scenario.read_dict(name, "wheeled")
    s = scenario.load(name, "wheeled")
    th = s.q0[2]
    target = (s.robot.points(s.q0[None])[0][0, 3] + 0.8 * np.array([np.cos(th), np.sin(th)])).tolist()
    d.update(name="wheeled-control", duration=8.0,
             avoid=[{**a, "beta": 0.01} for a in d["avoid"]],
             target={"point": "end_effector", "position": target},
             attract=[{"point": "end_effector", "target": target}])
    d["initial"]["q"] = {**d["initial"]["q"], **({"phi": 0} if "phi" in s.robot.coords else {})}
    d["initial"]["v"] = {n: 0 for n in s.robot.velocities}
    d["gains"]["alpha"] = {n: 3 for n in s.robot.velocities}
    return experiment.run(scenario.from_dict(d))


@pytest.mark.parametrize("name", ["diffdrive-1", "carlike-1"])
def test_wheeled_scenes_follow_the_kinematic_model_from_a_state_wheels_can_follow(name):
    res = _control(name)
    k, p = res.metrics["kinematic"], res.metrics["physics"]
    for m in (k, p):
        assert m["completed"] and m["target_reached"] and m["contact_free"], m["final_error"]
    assert k["V_monotone"]
    # the servos' lag lets physics's V rise a little; it stays far below V(0)
    assert p["V_max_increase"] < 1e-3 * p["V_initial"]
    assert p["max_deviation_from_kinematic"] < 0.005
    assert p["lateral_slip_max"] < 0.01 and p["longitudinal_slip_max"] < 0.01
    assert p["platform_can_tilt"] and p["platform_tilt_max"] < 0.01 and not p["platform_tipped"]


def test_the_engine_integrates_the_differentials_servo_implicitly():
    """The car's rear axle is servoed through a fixed tendon (an open
    differential, mjcf/mobile/car_wheeled.xml). A velocity servo's force is
    kv (act - J qdot), J the tendon's row, so an explicit step of it has
    the eigenvalue kv dt J M^-1 J^T on the axle's common mode, above 2
    here: only an implicit step keeps it stable. Its velocity derivative
    is -kv J^T J, of which implicitfast must take at least the diagonal,
    -kv c_i^2 on each wheel's dof (the sibling wheels' cross terms lie
    outside its sparsity pattern). MuJoCo 4.2.0 leaves it out (qDeriv is
    zero there, and the car blows up), which is why
    pyproject.toml keeps mujoco below 4.2: docs/engine.md."""
    import mujoco
    s = scenario.load("carlike-1", "wheeled")
    scene = physics.Scene(s)
    m = scene.model
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    a = m.actuator("drive").id
    kv = -m.actuator_biasprm[a, 2]
    ten = m.actuator_trnid[a, 0]
    wraps = range(m.tendon_adr[ten], m.tendon_adr[ten] + m.tendon_num[ten])
    dofs = np.array([m.jnt_dofadr[m.wrap_objid[w]] for w in wraps])
    coef = np.array([m.wrap_prm[w] for w in wraps])
    d = scene.data_at(s.q0, s.v0)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    J = np.zeros(m.nv)
    J[dofs] = coef
    assert kv * m.opt.timestep * J @ np.linalg.solve(M, J) > 2      # an explicit step of this servo is unstable
    mujoco.mj_step(m, d)
    qDeriv = np.zeros((m.nv, m.nv))
    mujoco.mju_sparse2dense(qDeriv, d.qDeriv, m.D_rownnz, m.D_rowadr, m.D_colind)
    np.testing.assert_allclose(qDeriv[dofs, dofs], -kv * coef ** 2, rtol=1e-12)
