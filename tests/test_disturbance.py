"""Disturbances (lyapmj.scenarios.disturbance): each shape is the function it is
declared to be, seeded draws replay, and the compiled loop applies each kind
where theory puts it: on what the controller reads, on what the actuators
get, as generalized forces, as a push whose lever arm is MuJoCo's own."""

import mujoco
import numpy as np
import pytest

from lyapmj import core, physics
from lyapmj.scenarios import disturbance, scenario
from lyapmj.reference import integrate as kinematic
from lyapmj.errors import ModelMapError, ScenarioError
from lyapmj.physics import loop


def _disturbed(entries, name="arm-wall", variant=None, **changes):
    data = scenario.read_dict(name, variant) | {"disturbance": entries}
    for p, v in changes.items():
        data = scenario.set_path(data, p, v)
    return scenario.from_dict(data, scenario.origin(name))


def _signals(s, T):
    scene = physics.Scene(s)
    return scene, loop.signals_of(scene, int(round(T / scene.model.opt.timestep)))


def _u_at(s, q, v):
    return core.control_batch(s.controller.tables, q, v)["u"]


T = 0.2


# ------------------------------------------------------------ the shapes ----

def _one(**entry):
    return _disturbed([{"on": "action", "amplitude": 1.0, **entry}]).disturbances[0]


def test_an_impulse_is_one_on_its_window_and_decays_as_declared():
    t = np.arange(0, 1, 0.001)
    s = disturbance.shape(_one(shape="impulse", start=0.2, duration=0.1), t, 2, None, 0.2)
    assert np.array_equal(s[:, 0], ((t >= 0.2) & (t < 0.2 + 0.1)).astype(float)) and np.array_equal(s[:, 0], s[:, 1])
    s = disturbance.shape(_one(shape="impulse", start=0.2, duration=0.1, decay=0.05), t, 1, None, 0.2)[:, 0]
    on = (t >= 0.2) & (t < 0.2 + 0.1)
    np.testing.assert_allclose(s[on], np.exp(-(t[on] - 0.2) / 0.05), rtol=1e-15)
    assert not s[~on].any()


def test_a_step_and_a_periodic_disturbance_are_their_functions():
    t = np.arange(0, 2, 0.01)
    assert np.array_equal(disturbance.shape(_one(shape="step", start=0.5), t, 1, None, 0.5)[:, 0], (t >= 0.5) * 1.0)
    s = disturbance.shape(_one(shape="periodic", frequency=3.0, phase=0.4), t, 1, None, 0.0)[:, 0]
    np.testing.assert_allclose(s, np.sin(2 * np.pi * 3.0 * t + 0.4), rtol=0, atol=1e-15)
    # without a phase, one drawn from the seed: fixed for a run, another for another seed
    a, b, c = (disturbance.shape(_one(shape="periodic", frequency=3.0), t, 1, np.random.default_rng(k), 0.0)
               for k in (1, 1, 2))
    assert np.array_equal(a, b) and not np.array_equal(a, c) and np.abs(a).max() <= 1


def test_noise_is_seeded_bounded_and_inside_its_window():
    t = np.arange(0, 1, 0.001)
    u = disturbance.shape(_one(shape="uniform", start=0.1, duration=0.5), t, 3, np.random.default_rng(0), 0.1)
    on = (t >= 0.1) & (t < 0.6)
    assert np.abs(u[on]).max() <= 1 and np.abs(u[on]).max() > 0.99 and not u[~on].any()
    w1 = disturbance.shape(_one(shape="white_noise"), t, 2, np.random.default_rng(7), 0.0)
    w2 = disturbance.shape(_one(shape="white_noise"), t, 2, np.random.default_rng(7), 0.0)
    assert np.array_equal(w1, w2) and abs(w1.std() - 1) < 0.05 and abs(w1.mean()) < 0.05


def test_a_seed_left_out_is_derived_from_the_run_and_replays_when_given():
    entries = [{"on": "observation", "shape": "white_noise", "amplitude": 1e-3}]
    s = _disturbed(entries)
    a = physics.simulate(s, T)
    seed = a.disturbed["seeds"][0]
    assert seed == disturbance.seeds(s.disturbances, s.physics.actuation.noise_seed)[0]
    b = physics.simulate(_disturbed([entries[0] | {"seed": seed}]), T)
    c = physics.simulate(_disturbed(entries, **{"physics.noise_seed": 1}), T)
    np.testing.assert_array_equal(a.q, b.q)
    assert not np.array_equal(a.q, c.q)


# ------------------------------------------------------- in the loop -------

def test_an_action_disturbance_is_added_to_what_the_actuators_get():
    s = _disturbed([{"on": "action", "shape": "step", "amplitude": 0.3, "coords": ["theta2_dot"], "start": 0.05}])
    tr = physics.simulate(s, T)
    _, sig = _signals(s, T)
    np.testing.assert_array_equal(tr.u, tr.physics.computed_u + sig.act[:len(tr.t)])
    assert (sig.act[:, 1] == 0.3 * (np.arange(len(sig.act)) * physics.Scene(s).model.opt.timestep >= 0.05)).all()
    np.testing.assert_array_equal(tr.physics.computed_u, _u_at(s, tr.q, tr.v))


@pytest.mark.parametrize("delay", [0, 4])
def test_an_observation_disturbance_is_what_the_controller_reads(delay):
    s = _disturbed([{"on": "observation", "shape": "uniform", "amplitude": 2e-3}], **{"physics.obs_delay": delay})
    tr = physics.simulate(s, T)
    _, sig = _signals(s, T)
    nq = len(s.q0)
    j = np.maximum(np.arange(len(tr.t)) - delay, 0)
    seen = np.hstack([tr.q, tr.v])[j] + sig.obs[j]
    np.testing.assert_array_equal(tr.physics.computed_u, _u_at(s, seen[:, :nq], seen[:, nq:]))
    np.testing.assert_allclose(tr.W, s.potential.values(tr.q), rtol=1e-12, atol=1e-12)    # judged: the true state


def test_a_disturbed_run_is_the_undisturbed_one_until_it_starts():
    s = _disturbed([{"on": "push", "shape": "impulse", "body": "link3", "force": [20, 0, 0], "start": 0.1,
                     "duration": 0.02}])
    a, b = physics.simulate(s, T), physics.simulate(scenario.load("arm-wall"), T)
    k = int(np.argmax(a.t >= 0.1))
    np.testing.assert_array_equal(a.q[:k + 1], b.q[:k + 1])        # the push acts in step k
    assert not np.array_equal(a.q[k + 1], b.q[k + 1])


def test_a_torque_on_the_first_link_is_the_generalized_force_on_its_joint():
    """xfrc_applied's torque about z on link 1 and qfrc_applied on theta1
    are the same force: the same motion, to rounding."""
    tau = 200.0                   # the velocity servos are stiff: a small torque barely moves the arm
    a = physics.simulate(_disturbed([{"on": "force", "shape": "step", "amplitude": tau, "coords": ["theta1"]}]), T)
    b = physics.simulate(_disturbed([{"on": "push", "shape": "step", "body": "link1", "torque": [0, 0, tau]}]), T)
    c = physics.simulate(scenario.load("arm-wall"), T)
    np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-12)
    assert np.abs(a.q - c.q).max() > 1e-7


def test_a_push_at_a_point_is_mujocos_force_at_that_point():
    """The wrench the loop writes at the centre of mass (the force and the
    lever arm's torque) gives the generalized force of mj_applyFT at the point."""
    pt, f, tq = np.array([0.4, 0.1, 0.0]), np.array([3.0, -2.0, 1.0]), np.array([0.0, 0.2, -0.1])
    s = _disturbed([{"on": "push", "shape": "step", "body": "link3", "force": f.tolist(), "torque": tq.tolist(),
                     "point": pt.tolist()}])
    scene, sig = _signals(s, T)
    m, d = scene.model, scene.data_at(s.q0 + 0.3, s.v0)
    run = loop.Run(1, m.opt.timestep, 1, 0.0, np.zeros((0, 6)), 0, 0, sig.obs, sig.act, sig.qfrc, sig.push,
                   sig.bodies, sig.points, sig.at_com, loop.STOP, np.zeros(3))
    loop._pushed_one(5, run, loop.mj_of(d))
    b = int(sig.bodies[0])
    mine, theirs = np.zeros(m.nv), np.zeros(m.nv)
    mujoco.mj_applyFT(m, d, d.xfrc_applied[b, :3].copy(), d.xfrc_applied[b, 3:].copy(), d.xipos[b].copy(), b, mine)
    at = d.xpos[b] + d.xmat[b].reshape(3, 3) @ pt
    mujoco.mj_applyFT(m, d, f, tq, at, b, theirs)
    np.testing.assert_allclose(mine, theirs, rtol=1e-12, atol=1e-12)
    assert np.abs(theirs).max() > 0.1


def test_pushes_repeat_and_a_random_start_is_seeded():
    s = _disturbed([{"on": "push", "shape": "impulse", "body": "link2", "force": [1, 0, 0], "duration": 0.01,
                     "every": 0.05, "random_start": [0.0, 0.02], "seed": 3}])
    scene, sig = _signals(s, T)
    dt = scene.model.opt.timestep
    on = np.flatnonzero(sig.push[:, 0, 0])
    starts = on[np.diff(on, prepend=-10) > 1] * dt
    first = np.random.default_rng(3).uniform(0.0, 0.02)
    np.testing.assert_allclose(starts, first + 0.05 * np.arange(len(starts)), atol=dt)
    assert len(starts) == 4 and sig.last_end is None


def test_disturbed_runs_stepped_together_are_the_runs_alone():
    push = {"on": "push", "shape": "impulse", "body": "link3", "duration": 0.05, "start": 0.05, "point": [0.3, 0, 0]}
    noise = {"on": "observation", "shape": "white_noise", "amplitude": 1e-3}
    ss = [_disturbed([push | {"force": [f, 0, 0]}, noise | {"seed": k}]) for k, f in enumerate((5.0, 15.0, 30.0))]
    together = physics.simulate_batch(ss, T)
    for s, b in zip(ss, together, strict=True):
        a = physics.simulate(s, T)
        for f in ("t", "q", "v", "u", "V", "W", "clearance"):
            np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
        np.testing.assert_array_equal(a.physics.computed_u, b.physics.computed_u)
        assert a.disturbed == b.disturbed
    assert not np.array_equal(together[0].q, together[2].q)


# ------------------------------------------------------------ bad input ----

@pytest.mark.parametrize("entry, says", [
    ({"on": "gravity", "shape": "step", "amplitude": 1}, "disturbance[0].on: must be one of"),
    ({"on": "action", "shape": "pulse", "amplitude": 1}, "disturbance[0].shape: must be one of"),
    ({"on": "action", "shape": "impulse", "amplitude": 1}, "disturbance[0].duration: an impulse needs a duration"),
    ({"on": "action", "shape": "impulse", "amplitude": 1, "duration": -0.1}, "disturbance[0].duration: must be > 0"),
    ({"on": "action", "shape": "step"}, "disturbance[0].amplitude: missing"),
    ({"on": "action", "shape": "step", "amplitude": 1, "coords": ["theta1"]},
     "disturbance[0].coords: 'theta1' is not one of"),
    ({"on": "force", "shape": "step", "amplitude": 1, "body": "link1"}, "disturbance[0].body: only for on = 'push'"),
    ({"on": "push", "shape": "step", "force": [1, 0, 0]}, "disturbance[0].body: missing"),
    ({"on": "push", "shape": "step", "body": "link1", "amplitude": 2}, "disturbance[0].amplitude: a push has"),
    ({"on": "action", "shape": "step", "amplitude": 1, "start": -1}, "disturbance[0].start: must be >= 0"),
    ({"on": "action", "shape": "step", "amplitude": 1, "colour": 1}, "disturbance[0].colour: unknown key"),
])
def test_a_bad_disturbance_is_refused_naming_its_field(entry, says):
    with pytest.raises(ScenarioError, match="^" + says.replace("[", r"\[").replace("]", r"\]")):
        _disturbed([entry])


def test_a_push_on_a_body_the_model_lacks_is_refused_by_the_model_check():
    s = _disturbed([{"on": "push", "shape": "step", "body": "link9", "force": [1, 0, 0]}])
    with pytest.raises(ModelMapError, match=r"^disturbance\[0\].body: no body 'link9'"):
        physics.Scene(s)


# ------------------------------------------------------------ recovers ----

def _judged(entries, T):
    from lyapmj.studies import experiment
    s = _disturbed(entries, name="carlike-1")
    return experiment.run(s, duration=T, search=False).metrics


def test_recovers_reads_the_error_after_the_last_disturbance_ends():
    kick = {"on": "action", "shape": "impulse", "amplitude": 200.0, "coords": ["v"], "duration": 0.1}
    back = _judged([kick | {"start": 3.0}], 8.0)
    ph = back["physics"]
    v = ph["verdicts"]["recovers"]
    assert v["ok"] is True and v["value"] == max(ph["convergence_time"] - 3.1, 0.0) and v["value"] > 0
    assert ph["disturbances"]["last_end"] == 3.1 and ph["disturbances"]["applied"] is True
    # the reference meets the same kick, and recovers from it too
    assert back["kinematic"]["verdicts"]["recovers"]["ok"] is True
    late = _judged([kick | {"start": 7.85}], 8.0)["physics"]["verdicts"]["recovers"]
    assert late["ok"] is False and late["detail"].startswith("not back within the tolerance")


def test_recovers_applies_only_where_every_disturbance_ends_in_the_run():
    noise = {"on": "observation", "shape": "white_noise", "amplitude": 1e-4}
    assert _judged([noise], 1.0)["physics"]["verdicts"]["recovers"]["ok"] is None
    assert _judged([], 0.5)["physics"]["verdicts"]["recovers"]["detail"] == "undisturbed"


def test_a_sweep_varies_a_disturbance_that_set_gives(tmp_path):
    import pyarrow.parquet as pq

    from lyapmj.studies import sweep
    push = [{"on": "push", "shape": "impulse", "body": "link3", "force": [0.0, 0, 0], "start": 0.05, "duration": 0.05}]
    spec = sweep.Spec("arm-wall", None, vary=(sweep.parse_axis("disturbance[0].force[0]=0:400:2", "--vary"),),
                      engine="physics", duration=0.2, fixed={"disturbance": push})
    rows = pq.read_table(sweep.run(spec, tmp_path / "s")).to_pylist()
    assert [r["disturbance[0].force[0]"] for r in rows] == [0.0, 400.0]
    from lyapmj.studies import experiment
    s = _disturbed([push[0] | {"force": [400.0, 0, 0]}])
    m = experiment.run(s, ("physics",), 0.2, search=False).metrics["physics"]
    assert rows[1]["final_error"] == m["final_error"] and rows[1]["time_end"] == m["time_end"]
    assert rows[0]["final_error"] != rows[1]["final_error"]


# ------------------------------------------------------- the reference ----

def _reference(entries, name="carlike-1", T=1.0):
    s = _disturbed(entries, name=name)
    scene = physics.Scene(s)
    dt = scene.model.opt.timestep
    sig = physics.signals_of(scene, int(round(T / dt)))
    return s, kinematic.integrate(s.controller, s.q0, s.v0, T, signals=sig), dt


def test_the_reference_applies_an_action_disturbance_to_the_u_it_integrates():
    s, ref, dt = _reference([{"on": "action", "shape": "step", "amplitude": 0.7, "coords": ["v"], "start": 0.3}])
    before, after = ref.t < 0.3 - 1e-9, ref.t > 0.3 + dt
    law = _u_at(s, ref.q, ref.v)
    np.testing.assert_allclose(ref.u[before], law[before], rtol=1e-12, atol=1e-12)
    shifted = law[after].copy()
    shifted[:, s.robot.velocities.index("v")] += 0.7
    np.testing.assert_allclose(ref.u[after], shifted, rtol=1e-12, atol=1e-12)
    assert ref.disturbed is not None and after.sum() > 10


def test_the_reference_computes_u_at_the_state_as_seen():
    s, ref, dt = _reference([{"on": "observation", "shape": "step", "amplitude": 0.05, "coords": ["theta1"],
                              "start": 0.2}])
    after = ref.t > 0.2 + dt
    q = ref.q[after].copy()
    q[:, s.robot.coords.index("theta1")] += 0.05
    np.testing.assert_allclose(ref.u[after], _u_at(s, q, ref.v[after]), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(ref.W, s.potential.values(ref.q), rtol=1e-12, atol=1e-12)    # the true state's


def test_the_reference_and_physics_meet_the_same_kick():
    from lyapmj.studies import experiment
    kick = {"on": "action", "shape": "impulse", "amplitude": 50.0, "coords": ["v"], "duration": 0.1, "start": 0.5}
    calm = experiment.run(_disturbed([], name="carlike-1"), duration=2.0, search=False).metrics
    hit = experiment.run(_disturbed([kick], name="carlike-1"), duration=2.0, search=False).metrics
    assert hit["kinematic"]["disturbances"]["applied"] and hit["physics"]["disturbances"]["applied"]
    # the kick's effect on the error is the same in both engines
    effect = {e: hit[e]["final_error"] - calm[e]["final_error"] for e in ("kinematic", "physics")}
    assert abs(effect["kinematic"]) > 1e-3
    assert abs(effect["physics"] - effect["kinematic"]) < 0.2 * abs(effect["kinematic"])


def test_what_the_reference_cannot_apply_it_leaves_out_and_says_so():
    from lyapmj.studies import experiment
    push = {"on": "push", "shape": "impulse", "body": "link3", "force": [50, 0, 0], "duration": 0.05, "start": 0.1}
    s, ref, _ = _reference([push], name="arm-wall", T=0.5)          # a push needs masses
    plain = kinematic.integrate(s.controller, s.q0, s.v0, 0.5)
    np.testing.assert_array_equal(ref.q, plain.q)
    assert ref.disturbed is None
    m = experiment.run(_disturbed([push], name="arm-wall"), duration=0.3, search=False).metrics
    assert m["kinematic"]["disturbances"]["entries"][0]["applied"] is False
    assert m["physics"]["disturbances"]["entries"][0]["applied"] is True


# With K = sum |v_j| (arm-wall) the reference keeps each rate's sign in its own
# coordinates; a rate a disturbance reads wrong or pushes goes plain over it.
def test_a_disturbance_of_zero_leaves_the_sign_keeping_reference_bit_for_bit():
    zero = {"on": "observation", "shape": "step", "amplitude": 0.0, "coords": ["theta1_dot"], "start": 0.0}
    s, ref, _ = _reference([zero], name="arm-wall", T=1.0)
    plain = kinematic.integrate(s.controller, s.q0, s.v0, 1.0)
    assert ref.disturbed is not None
    np.testing.assert_array_equal(ref.q, plain.q)
    np.testing.assert_array_equal(ref.v, plain.v)


def test_on_arm_wall_an_action_on_a_rate_is_integrated_from_where_it_starts():
    step = {"on": "action", "shape": "step", "amplitude": 0.5, "coords": ["theta1_dot"], "start": 0.5}
    s, ref, dt = _reference([step], name="arm-wall", T=1.0)
    plain = kinematic.integrate(s.controller, s.q0, s.v0, 1.0)
    before, after = ref.t < 0.5 - 1e-9, ref.t > 0.5 + dt
    np.testing.assert_array_equal(ref.q[before], plain.q[:before.sum()])        # the same steps up to it
    law = _u_at(s, ref.q, ref.v)
    law[:, 0] += 0.5
    np.testing.assert_allclose(ref.u[after], law[after], rtol=1e-12, atol=1e-12)
    assert "v_j itself where one does" in ref.integrator["coordinates"]


def test_on_arm_wall_a_misread_angle_keeps_every_rates_sign():
    step = {"on": "observation", "shape": "step", "amplitude": 1e-3, "coords": ["theta2"], "start": 0.3}
    s, ref, dt = _reference([step], name="arm-wall", T=1.0)
    after = ref.t > 0.3 + dt
    q = ref.q[after].copy()
    q[:, 1] += 1e-3
    np.testing.assert_allclose(ref.u[after], _u_at(s, q, ref.v[after]), rtol=1e-10, atol=1e-12)
    assert all(len(set(np.sign(ref.v[:, j]))) == 1 for j in range(ref.v.shape[1]))     # u_j still vanishes with v_j


def test_a_disturbed_reference_whose_integrator_gives_up_leaves_its_verdicts_undecided():
    """Pushed into the wall the reference is too stiff for a small step budget:
    that is the method's limit, not the scheme's (no second opinion integrates
    a disturbed flow)."""
    from lyapmj.judge import metrics
    step = {"on": "action", "shape": "step", "amplitude": 0.5, "coords": ["theta1_dot"], "start": 0.5}
    s = _disturbed([step], name="arm-wall")
    scene, sig = _signals(s, 8.0)
    ref = kinematic.integrate(s.controller, s.q0, s.v0, 8.0, signals=sig, max_steps=8000)
    assert ref.diverged["gave_up"] is True and "more than 8000 steps" in ref.diverged["reason"]
    ref.clearance = physics.clearance(scene, scene.qpos_along(ref))
    v = metrics.evaluate(scene, physics.measured(scene, ref), duration=8.0)["verdicts"]
    for k in ("completed", "reaches_target", "V_non_increasing"):
        assert v[k]["ok"] is None and "integrator gave up" in v[k]["detail"], k


def test_a_controller_reading_a_state_outside_D_V_ends_the_reference_as_the_system_s():
    noise = {"on": "observation", "shape": "white_noise", "amplitude": 1e-4}
    s, ref, _ = _reference([noise], name="arm-wall", T=3.0)
    assert ref.diverged is not None and "gave_up" not in ref.diverged
    assert ref.diverged["reason"].startswith("the controller read a state outside D(V) (W5 = ")
