"""The dm_control environment: a rollout with the Lyapunov policy is the
physics run of `lyapmj run`, state for state, and so are its verdicts."""

from pathlib import Path

import numpy as np
import pytest

import lyapmj
import lyapmj.env
from lyapmj.judge import metrics
from lyapmj import physics
from lyapmj.output import report
from lyapmj.scenarios import scenario
from lyapmj.scenarios.trajectory import Trajectory

from conftest import CASES

CONTROL = Path(__file__).parent / "data" / "positive-control.toml"


def rollout(s, duration):
    env = lyapmj.env.load(s, duration=duration)
    pol = lyapmj.policy(s)
    ts = env.reset()
    obs, acts, rewards = [ts.observation], [], []
    while not ts.last():
        acts.append(pol(ts))
        ts = env.step(acts[-1])
        obs.append(ts.observation)
        rewards.append(ts.reward)
    return env, obs, np.array(acts), np.array(rewards), ts


@pytest.mark.parametrize("name, variant, T", [(str(CONTROL), None, 4.0), ("diffdrive-1", "thesis", 0.3),
                                               ("carlike-1", "wheeled", 0.3)])
def test_a_policy_rollout_is_the_physics_run_and_has_its_verdicts(name, variant, T):
    s = scenario.load(name, variant)
    env, obs, acts, rewards, last = rollout(s, T)
    ref = physics.simulate(s, T)
    q = np.array([o["q"] for o in obs])
    v = np.array([o["v"] for o in obs])
    np.testing.assert_array_equal(q, ref.q)            # bit-identical: one loop, one MuJoCo step per control step
    np.testing.assert_array_equal(v, ref.v)
    np.testing.assert_array_equal(acts, ref.u[:-1])
    np.testing.assert_array_equal(np.array([o["margins"] for o in obs]), ref.W)
    # the verdicts of lyapmj run (the rows that need no physics-only series)
    t = np.arange(len(q)) * env.physics.timestep()
    V = s.controller.evaluate(q, v)["V"]
    u = np.vstack([acts, s.controller.evaluate(q[-1:], v[-1:])["u"]])
    mine = Trajectory("physics", t, q, v, u, V, np.array([o["margins"] for o in obs]))
    scene = physics.Scene(s)
    ref.physics = ref.clearance = None                    # judge both from the same fields
    a = report.verdict_rows(metrics.evaluate(scene, physics.measured(scene, mine)))
    b = report.verdict_rows(metrics.evaluate(scene, physics.measured(scene, ref)))
    assert a == b


def test_observation_action_and_reward_are_as_documented():
    s = scenario.load(str(CONTROL))
    env, obs, acts, rewards, last = rollout(s, 4.0)
    spec = env.action_spec()
    assert spec.shape == (3,)
    assert set(obs[0]) == {"q", "v", "tip", "margins"}
    np.testing.assert_allclose(obs[-1]["tip"], s.robot.points(obs[-1]["q"][None])[0][0, s.robot.point_names.index("end_effector")])
    assert obs[-1]["margins"].shape == (len(s.potential.names),)
    assert np.all((rewards >= 0) & (rewards <= 1)) and rewards[-1] > 0.9    # 94 % of the way by t = 4
    assert last.discount == 1.0                           # ran to its time limit


def test_leaving_D_V_ends_the_episode_with_reward_0():
    s = scenario.load("arm-rectangle")                    # its physics leaves D(V) at t = 0.012
    env, obs, acts, rewards, last = rollout(s, 0.1)
    assert last.discount == 0.0 and rewards[-1] == 0.0
    assert obs[-1]["margins"].min() <= 0


@pytest.mark.parametrize("case", CASES, ids=lambda c: f"{c[0]}/{c[1]}")
def test_every_builtin_and_variant_steps_as_an_environment(case):
    """As dm_control's suite_test.py does over every task: observations match
    their specs and are finite, rewards lie in [0, 1], actions of the spec's
    shape are taken, and an episode ends by its time limit or a termination."""
    s = scenario.load(*case)
    env = lyapmj.env.load(s, duration=0.02)
    pol = lyapmj.policy(s)
    spec = env.observation_spec()
    assert env.action_spec().shape == (len(s.robot.velocities),)
    ts = env.reset()
    steps = 0
    while True:
        assert set(ts.observation) == set(spec)
        for k, o in ts.observation.items():
            spec[k].validate(o)
            assert np.all(np.isfinite(o)), (k, o)
        if ts.last():
            break
        if steps:
            assert 0.0 <= ts.reward <= 1.0
        ts = env.step(pol(ts))
        steps += 1
    # the episode ran until its time limit, or ended early because the state left D(V)
    assert steps == round(0.02 / env.physics.timestep()) or ts.observation["margins"].min() <= 0


@pytest.mark.parametrize("changes, field", [
    ({"disturbance": [{"on": "observation", "shape": "white_noise", "amplitude": 1e-3}]}, "disturbance"),
    ({"physics.obs_delay": 3}, "physics.obs_delay"),
    ({"physics.act_delay": 2}, "physics.act_delay"),
    ({"physics.obs_noise": 1e-3}, "physics.obs_noise"),
    ({"physics.control_period": 4}, "physics.control_period"),
    ({"physics.outside_domain": "brake"}, "physics.outside_domain"),
])
def test_what_only_the_closed_loop_applies_is_refused_by_an_environment_naming_the_field(changes, field):
    """The policy gives each step's action: a disturbance, a delay, noise or a
    held control would be dropped without a word, so it is refused."""
    s = scenario.load("arm-wall", changes=changes)
    with pytest.raises(lyapmj.errors.ScenarioError, match=f"^{field}: not applied in an environment"):
        lyapmj.env.load(s)


@pytest.mark.parametrize("action, says", [
    (np.zeros(2), r"expected shape \(3,\), got \(2,\)"),
    (np.zeros((1, 3)), r"expected shape \(3,\), got \(1, 3\)"),
    (np.array(["a", "b", "c"]), r"expected 3 real numbers, shape \(3,\), got dtype <U1"),
    (np.array([0.0, np.nan, 0.0]), r"expected finite numbers, shape \(3,\)"),
    (np.array([0.0, np.inf, 0.0]), r"expected finite numbers, shape \(3,\)")])
def test_an_action_of_the_wrong_shape_type_or_not_finite_is_refused_naming_the_shape(action, says):
    """The compiled loop reads nv numbers from the action: a shorter one
    would be read past its end. Refused before the step, in both environments."""
    import gymnasium

    import lyapmj.gym_env  # noqa: F401  (registers the ids)
    env = lyapmj.env.load("arm-wall", duration=0.01)
    env.reset()
    before = env.physics.data.qpos.copy()
    with pytest.raises(ValueError, match=says):
        env.step(action)
    np.testing.assert_array_equal(env.physics.data.qpos, before)      # nothing stepped
    g = gymnasium.make("lyapmj/arm-wall")
    g.reset()
    with pytest.raises(ValueError, match=says):
        g.step(action)
    g.step(np.zeros(3, np.int64))                                        # whole numbers are numbers


def test_a_read_only_action_steps_as_a_writable_one_and_compiles_nothing_new():
    from lyapmj.physics import loop as physics_loop
    a = np.arange(3.0)
    a.flags.writeable = False
    got = lyapmj.env.checked_action(a, 3)
    assert got.flags.writeable and got.flags.c_contiguous and got.dtype == float and np.array_equal(got, a)
    assert not np.shares_memory(got, a)
    s = scenario.load("arm-wall")
    env = lyapmj.env.load(s, duration=0.01)
    env.reset()
    u = s.controller.u_one(s.q0, s.v0)
    env.step(u.copy())                              # the step's kernel, as a writable action reaches it
    before = len(physics_loop._apply_one.signatures)
    u.flags.writeable = False
    ts = env.step(u)
    assert len(physics_loop._apply_one.signatures) == before
    assert np.all(np.isfinite(ts.observation["q"]))
