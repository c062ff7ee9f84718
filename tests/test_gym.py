"""Gymnasium: every built-in scenario and variant registered, passing
Gymnasium's own checker, and a rollout that is lyapmj.env's, step for step."""

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import lyapmj
from lyapmj import env as lyenv
from lyapmj.claims import registry as claims
from lyapmj import gym_env
from lyapmj.scenarios import scenario

IDS = gym_env.env_ids()
# the actions (accelerations) and observations are unbounded by design: the checker's advice on that is not a failure
pytestmark = pytest.mark.filterwarnings("ignore:.*(infinity|symmetric and normalized).*:UserWarning")


def test_every_built_in_and_variant_has_an_id():
    want = {f"lyapmj/{n}" for n in scenario.builtin_names()} | {
        f"lyapmj/{n}.{v}" for n in scenario.builtin_names() for v in scenario.variant_names(n)}
    assert want | {"lyapmj/file"} == set(IDS) and set(IDS) <= set(gymnasium.registry)


@pytest.mark.parametrize("env_id", [i for i in IDS if i != "lyapmj/file"])
def test_every_environment_passes_gymnasiums_checker(env_id):
    env = gymnasium.make(env_id, duration=0.05)
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset()
    assert env.observation_space.contains(obs)


def test_a_rollout_is_the_dm_control_environments_step_for_step():
    g = gymnasium.make("lyapmj/arm-wall", duration=0.2)
    d = lyenv.load("arm-wall", duration=0.2)
    policy = lyapmj.policy("arm-wall")
    obs, _ = g.reset(seed=0)
    ts = d.reset()
    steps = 0
    while True:
        for k in obs:
            np.testing.assert_array_equal(obs[k], ts.observation[k])
        obs, reward, terminated, truncated, _ = g.step(policy(obs))
        ts = d.step(policy(ts))
        steps += 1
        assert reward == ts.reward and (terminated or truncated) == ts.last()
        if ts.last():
            break
    assert truncated and not terminated and steps == 200


def test_gymnasiums_vector_form_steps_each_copy_as_the_environment_alone():
    """make_vec (Gymnasium's synchronous vector of copies): each copy's
    observations and rewards are those of the environment stepped alone."""
    policy = lyapmj.policy("arm-wall")
    envs = gymnasium.make_vec("lyapmj/arm-wall", num_envs=2, vectorization_mode="sync", duration=0.05)
    alone = gymnasium.make("lyapmj/arm-wall", duration=0.05)
    obs, _ = envs.reset(seed=0)
    want, _ = alone.reset(seed=0)
    for _ in range(20):
        act = np.stack([policy({k: x[i] for k, x in obs.items()}) for i in range(2)])
        obs, reward, term, trunc, _ = envs.step(act)
        want, r, t, tr, _ = alone.step(act[0])
        for k in want:
            np.testing.assert_array_equal(obs[k][0], want[k])
            np.testing.assert_array_equal(obs[k][1], want[k])      # the same start, the same policy
        assert reward[0] == reward[1] == r and not term.any()
    envs.close()


def test_leaving_D_V_terminates():
    """Table 2.2's arm crosses W17 = 0 within its first steps in physics
    (tests/test_physics.py): the episode ends there, terminated, reward 0."""
    g = gymnasium.make("lyapmj/arm-rectangle", duration=1.0)
    obs, _ = g.reset()
    for _ in range(1000):
        obs, reward, terminated, truncated, _ = g.step(lyapmj.policy("arm-rectangle")(obs))
        if terminated or truncated:
            break
    assert terminated and not truncated and reward == 0.0


def test_a_scenario_file_by_its_path(tmp_path):
    f = tmp_path / "mine.toml"
    f.write_text(scenario.show("arm-wall"))
    g = gymnasium.make("lyapmj/file", path=str(f), duration=0.01)
    obs, _ = g.reset()
    np.testing.assert_array_equal(obs["q"], scenario.load("arm-wall").q0)


def test_rgb_array_is_the_video_view():
    g = gymnasium.make("lyapmj/arm-wall", duration=0.01, render_mode="rgb_array", width=160, height=120)
    g.reset()
    img = g.render()
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8 and img.std() > 0
    g.close()


def test_the_cost_is_one_exactly_where_the_run_breaks_a_claim_a_state_can_break():
    """The Safety-Gymnasium convention: info["cost"] 1 at a step whose state
    breaks a claim (here: the bar slides out of the grips of the thesis's
    dual arm), 0 elsewhere; step for step the masks of the same physics run
    judged by lyapmj.judge.metrics."""
    from lyapmj.studies import experiment
    T = 0.3
    g = gymnasium.make("lyapmj/dual-arm-bar", duration=T)
    policy = lyapmj.policy("dual-arm-bar")
    obs, _ = g.reset(seed=0)
    costs, broken = [], []
    while True:
        obs, _, terminated, truncated, info = g.step(policy(obs))
        assert info["cost"] in (0.0, 1.0) and info["cost"] == float(bool(info["violations"]))
        costs.append(info["cost"])
        broken.append(set(info["violations"]))
        if terminated or truncated:
            break
    run = experiment.run("dual-arm-bar", engines=("physics",), duration=T, search=False, drift=False)
    masks = run.trajectories["physics"].violations
    want = np.any([masks[c.name] for c in claims.BUILTIN if c.one_state and c.name in masks], axis=0)[1:]
    assert len(costs) == len(want)
    np.testing.assert_array_equal(costs, want.astype(float))
    assert 0 < sum(costs) < len(costs) and all(b <= {"holds_object"} for b in broken)
    # the arm on its wall breaks none
    g = gymnasium.make("lyapmj/arm-wall", duration=0.05)
    policy = lyapmj.policy("arm-wall")
    obs, _ = g.reset(seed=0)
    for _ in range(50):
        obs, _, _, _, info = g.step(policy(obs))
        assert info == {"cost": 0.0, "violations": []}
