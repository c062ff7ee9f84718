"""Real actuation over the model's ideal one (scenario physics.drive's
torque_limit and kv, control_period, timestep, obs_noise, mass_scale, friction_scale,
obs_delay, act_delay): each does what it says, and the ideal one changes nothing."""

import mujoco
import numpy as np
import pytest

from lyapmj import core, physics
from lyapmj.scenarios import scenario


def _run(changes, name="arm-wall", T=0.2):
    s = scenario.load(name, changes=changes)
    scene = physics.Scene(s)
    return s, scene, physics.simulate(s, T, scene)


def test_the_ideal_actuation_changes_nothing():
    s, scene, tr = _run({})
    m0 = mujoco.MjModel.from_xml_path(str(s.scene))
    for f in ("actuator_gainprm", "actuator_biasprm", "actuator_forcerange", "body_mass", "geom_friction"):
        np.testing.assert_array_equal(getattr(scene.model, f), getattr(m0, f))
    _, _, same = _run({"physics.obs_noise": 0.0, "physics.control_period": 1, "physics.obs_delay": 0,
                       "physics.act_delay": 0})
    np.testing.assert_array_equal(same.q, tr.q)
    np.testing.assert_array_equal(tr.physics.computed_u, tr.u)


def test_a_torque_limit_caps_every_actuator_the_loop_drives():
    _, _, ideal = _run({})
    F = 0.5 * np.abs(ideal.physics.actuator_force).max()
    _, scene, tr = _run({"physics.drive.kind": "servo", "physics.drive.torque_limit": F})
    assert np.abs(tr.physics.actuator_force).max() <= F * (1 + 1e-12)
    assert not np.array_equal(tr.q, ideal.q)
    for a in scene.velocities.act_meas:
        assert scene.model.actuator_forcelimited[a] and tuple(scene.model.actuator_forcerange[a]) == (-F, F)


def test_u_is_held_for_the_control_period():
    _, _, tr = _run({"physics.control_period": 7})
    k = np.arange(len(tr.t) - 1)
    np.testing.assert_array_equal(tr.u[k], tr.u[k - k % 7])
    assert not np.array_equal(tr.u[7], tr.u[0])                 # and it changes from one period to the next


def test_the_time_step_and_the_servo_gain_are_the_scenarios():
    _, scene, tr = _run({"physics.timestep": 5e-4, "physics.drive.kind": "servo", "physics.drive.kv": 1e6})
    assert tr.physics.timestep == 5e-4 and np.allclose(np.diff(tr.t), 5e-4)
    a = scene.velocities.act_meas[0]
    assert scene.model.actuator_gainprm[a, 0] == 1e6 and scene.model.actuator_biasprm[a, 2] == -1e6


def test_sensing_noise_is_seeded_and_the_verdicts_judge_the_true_state():
    s, _, a = _run({"physics.obs_noise": 1e-3, "physics.noise_seed": 5})
    _, _, b = _run({"physics.obs_noise": 1e-3, "physics.noise_seed": 5})
    _, _, c = _run({"physics.obs_noise": 1e-3, "physics.noise_seed": 6})
    np.testing.assert_array_equal(a.q, b.q)
    assert not np.array_equal(a.q, c.q)
    np.testing.assert_allclose(a.W, s.potential.values(a.q), rtol=1e-12, atol=1e-12)    # margins of the true q
    np.testing.assert_allclose(a.V, s.controller.evaluate(a.q, a.v)["V"], rtol=1e-12)


def test_masses_and_friction_are_scaled():
    s, scene, tr = _run({"physics.mass_scale": 2.0, "physics.friction_scale": 0.5}, name="carlike-1")
    m0 = mujoco.MjModel.from_xml_path(str(s.scene))
    np.testing.assert_allclose(scene.model.body_mass[1:], 2 * m0.body_mass[1:])
    np.testing.assert_allclose(scene.model.body_inertia[1:], 2 * m0.body_inertia[1:])
    np.testing.assert_allclose(scene.model.geom_friction, 0.5 * m0.geom_friction)
    assert tr.diverged is None


def _u_at(s, tr, rows):
    """u as the controller computes it at the true states of the given samples."""
    return core.control_batch(s.controller.tables, tr.q[rows], tr.v[rows])["u"]


@pytest.mark.parametrize("name", ["arm-wall", "diffdrive-1"])
@pytest.mark.parametrize("k", [1, 6])
def test_an_observation_delay_of_k_steps_computes_u_from_the_state_k_steps_before(name, k):
    s, _, tr = _run({"physics.obs_delay": k}, name=name)
    j = np.arange(len(tr.t))
    np.testing.assert_array_equal(tr.physics.computed_u, _u_at(s, tr, np.maximum(j - k, 0)))
    np.testing.assert_array_equal(tr.u, tr.physics.computed_u)


@pytest.mark.parametrize("name", ["arm-wall", "diffdrive-1"])
@pytest.mark.parametrize("k", [1, 6])
def test_an_actuation_delay_of_k_steps_sends_each_u_k_steps_later(name, k):
    s, _, tr = _run({"physics.act_delay": k}, name=name)
    np.testing.assert_array_equal(tr.physics.computed_u, _u_at(s, tr, np.arange(len(tr.t))))
    np.testing.assert_array_equal(tr.u[k:], tr.physics.computed_u[:-k])
    np.testing.assert_array_equal(tr.u[:k], 0.0)


def test_delays_compose_with_the_control_period():
    p, ko, ka = 4, 3, 2
    s, _, tr = _run({"physics.control_period": p, "physics.obs_delay": ko, "physics.act_delay": ka})
    j = np.arange(len(tr.t))
    np.testing.assert_array_equal(tr.physics.computed_u, _u_at(s, tr, np.maximum(j - j % p - ko, 0)))
    np.testing.assert_array_equal(tr.u[ka:], tr.physics.computed_u[:-ka])


def test_the_delayed_command_is_the_one_that_moves_the_arm():
    """The servos track the u they are sent: the realised accelerations follow
    the delayed command, not the one just computed."""
    k = 25
    _, _, tr = _run({"physics.act_delay": k}, T=0.5)
    a = tr.physics.a_real[k:-1]
    assert np.abs(a - tr.u[k:-1]).max() < 0.1 * np.abs(a - tr.physics.computed_u[k:-1]).max()


@pytest.mark.parametrize("key, value, says", [("control_period", 0, "whole number >= 1"),
                                             ("obs_delay", -1, "whole number >= 0"),
                                             ("act_delay", 2.5, "whole number >= 0"),
                                             ("obs_noise", -1.0, "must be >= 0"), ("drive.torque_limit", 0, "> 0")])
def test_bad_actuation_is_refused_naming_the_field(key, value, says):
    with pytest.raises(scenario.ScenarioError, match=f"^physics.{key}: .*{says}"):
        scenario.load("arm-wall", changes={f"physics.{key}": value})
