"""The drives (``[physics.drive]``), against what theory says of a velocity
servo on a single hinge of known inertia: its gain from its bandwidth, its
time constant, its saturated acceleration, an impulse's effect; the values a
drive refuses; what a run asked of its drives."""

import math
import warnings

import mujoco
import numpy as np
import pytest

from lyapmj.studies import experiment
from lyapmj.judge import metrics
from lyapmj.physics.drive import delivered_forces
from lyapmj import physics
from lyapmj.scenarios import scenario
from lyapmj.errors import ScenarioError

# One hinge about z (gravity does no work on it), a rod of 1 kg and length 1
# along x from the hinge: I = m l^2 / 3 about the hinge, with the rod's
# radius' share, I = m (l^2 / 3 + r^2 / 4) for a thin cylinder; MuJoCo's own
# number is taken from the model below and checked against this.
MJCF = """<mujoco>
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast"/>
  <worldbody>
    <body name="link1">
      <joint name="theta1" type="hinge" axis="0 0 1"/>
      <geom type="cylinder" fromto="0 0 0 1 0 0" size="0.01" mass="1"/>
      <site name="tip" pos="1 0 0"/>
      <site name="end_effector" pos="1 0 0"/>
    </body>
  </worldbody>
  <actuator>
    <general name="theta1" joint="theta1" dyntype="integrator" gainprm="1e8" biastype="affine"
             biasprm="0 0 -1e8" actearly="true"/>
  </actuator>
</mujoco>
"""
SCENARIO = """name = "hinge"
title = "one hinge"
source = "test"
variant = "one"
scene = "hinge.xml"
duration = 1.0
tolerance = 0.05
avoid = []

[[robot]]
kind = "planar_arm"
links = [1]

[initial]
q = { theta1 = 0.0 }
v = { theta1_dot = 0.0 }

[gains]
alpha = { theta1_dot = 1 }

[target]
point = "end_effector"
position = [0.0, 1.0]

[[attract]]
point = "end_effector"
target = [0.0, 1.0]
"""
INERTIA = 1.0 * (1.0 / 3 + 0.01 ** 2 / 4)


@pytest.fixture
def hinge(tmp_path):
    (tmp_path / "hinge.xml").write_text(MJCF)
    (tmp_path / "hinge.toml").write_text(SCENARIO)
    return tmp_path / "hinge.toml"


def _scene(path, drive):
    return physics.Scene(scenario.load(str(path), changes={"physics.drive": drive}))


def test_a_bandwidth_gives_kv_2_pi_f_on_the_reflected_inertia(hinge):
    """kv = 2 pi f I: the rod's I about its hinge, m (l^2/3 + r^2/4), and
    MuJoCo's M at the initial state agree."""
    sc = _scene(hinge, {"kind": "servo", "bandwidth": 10.0})
    d = sc.data_at(sc.scenario.q0, sc.scenario.v0)
    M = np.zeros((1, 1))
    mujoco.mj_fullM(sc.model, d, M)
    assert M[0, 0] == pytest.approx(INERTIA, rel=1e-9)
    assert sc.model.actuator_gainprm[0, 0] == pytest.approx(2 * math.pi * 10.0 * INERTIA, rel=1e-9)
    assert sc.model.actuator_biasprm[0, 2] == -sc.model.actuator_gainprm[0, 0]


def _step_response(sc, target, steps):
    """The rate after each step, from rest, with the servo's set point held at target (u = 0)."""
    m = sc.model
    d = sc.data_at(sc.scenario.q0, sc.scenario.v0)
    d.act[0], d.ctrl[0] = target, 0.0
    out = []
    for _ in range(steps):
        mujoco.mj_step(m, d)
        out.append(d.qvel[0])
    return np.array(out)


@pytest.mark.parametrize("f", [2.0, 10.0, 50.0])
def test_a_servo_follows_a_step_with_the_time_constant_of_its_bandwidth(hinge, f):
    """I w' = kv (w* - w), kv = 2 pi f I: w = w* (1 - exp(-t / tau)), tau =
    1 / (2 pi f). The implicit step of that linear equation is exactly
    w_k = w* (1 - (1 + dt / tau)^-k), which MuJoCo gives to round-off, and
    which lies within the step's error, about (dt / tau)^2 k / 2 of w*, of the
    continuous one."""
    sc = _scene(hinge, {"kind": "servo", "bandwidth": f})
    dt, tau, target = sc.model.opt.timestep, 1 / (2 * math.pi * f), 2.0
    k = np.arange(1, int(3 * tau / dt) + 1)
    w = _step_response(sc, target, len(k))
    np.testing.assert_allclose(w, target * (1 - (1 + dt / tau) ** -k), rtol=1e-9, atol=1e-12)
    continuous = target * (1 - np.exp(-k * dt / tau))
    assert np.all(np.abs(w - continuous) <= target * (dt / tau) ** 2 * k / 2 + 1e-12)
    # the time constant read off the response: where it reaches 1 - 1/e of the step
    t63 = dt * np.interp(1 - math.exp(-1), w / target, k)
    assert t63 == pytest.approx(tau, abs=dt)


def test_saturated_the_acceleration_is_the_torque_limit_over_the_inertia(hinge):
    """A set point far away, the force capped at tau_max: w' = tau_max / I."""
    tau_max = 0.5
    sc = _scene(hinge, {"kind": "servo", "bandwidth": 20.0, "torque_limit": tau_max})
    w = _step_response(sc, 1e3, 200)
    a = np.diff(np.concatenate([[0.0], w])) / sc.model.opt.timestep
    np.testing.assert_allclose(a, tau_max / INERTIA, rtol=1e-9)


def test_an_impulse_changes_the_rate_by_j_over_i_and_decays_with_the_servo(hinge):
    """A force F for one step dt, J = F dt, on a servo holding w = 0: the
    implicit step gives dw = J / (I + dt kv) (J / I as dt kv / I -> 0), then
    the change decays by 1 / (1 + dt kv / I) a step, the time constant I / kv.
    The ideal drive (kv = 1e8) cancels it within the step."""
    for drive, kv in (({"kind": "servo", "kv": 0.5}, 0.5), ({"kind": "ideal"}, 1e8)):
        sc = _scene(hinge, drive)
        m, dt = sc.model, sc.model.opt.timestep
        d = sc.data_at(sc.scenario.q0, sc.scenario.v0)
        J = 0.01
        d.qfrc_applied[0] = J / dt
        mujoco.mj_step(m, d)
        d.qfrc_applied[0] = 0.0
        w = [d.qvel[0]]
        for _ in range(50):
            mujoco.mj_step(m, d)
            w.append(d.qvel[0])
        assert w[0] == pytest.approx(J / (INERTIA + dt * kv), rel=1e-9)
        np.testing.assert_allclose(np.array(w[1:]) / np.array(w[:-1]), 1 / (1 + dt * kv / INERTIA), rtol=1e-6)
        if kv < 1:                                         # dt kv / I = 0.0015: J / I, to that share
            assert w[0] == pytest.approx(J / INERTIA, rel=2 * dt * kv / INERTIA)
    assert abs(w[0]) < 1e-5 * J / INERTIA                  # ideal: I / (I + dt kv) = 3.3e-6 of J / I is left


def test_a_speed_limit_keeps_the_set_point_and_the_rate_within_it(hinge):
    sc = _scene(hinge, {"kind": "servo", "bandwidth": 20.0, "speed_limit": 0.3})
    m = sc.model
    d = sc.data_at(sc.scenario.q0, sc.scenario.v0)
    for _ in range(400):
        d.ctrl[0] = 10.0                          # an acceleration command that would pass any speed
        mujoco.mj_step(m, d)
        assert abs(d.act[0]) <= 0.3 + 1e-12
    assert d.qvel[0] == pytest.approx(0.3, rel=1e-3)


def test_armature_damping_and_friction_loss_go_to_the_joint(hinge):
    sc = _scene(hinge, {"kind": "servo", "kv": 5.0, "armature": 0.2, "damping": 0.1, "friction_loss": 0.05})
    m = sc.model
    assert (m.dof_armature[0], m.dof_damping[0], m.dof_frictionloss[0]) == (0.2, 0.1, 0.05)
    # the bandwidth reads the inertia with the armature in it
    sc = _scene(hinge, {"kind": "servo", "bandwidth": 10.0, "armature": 0.2})
    assert sc.model.actuator_gainprm[0, 0] == pytest.approx(2 * math.pi * 10.0 * (INERTIA + 0.2), rel=1e-9)


@pytest.mark.parametrize("drive, key, said", [
    ({"kind": "servo", "torque_limit": -1.0}, "physics.drive.torque_limit", "must be > 0"),
    ({"kind": "servo", "speed_limit": 0.0}, "physics.drive.speed_limit", "must be > 0"),
    ({"kind": "servo", "bandwidth": 600.0}, "physics.drive.bandwidth", "above the Nyquist frequency 1 / (2 dt) = 500 Hz"),
    ({"kind": "servo", "theta1_dot": {"bandwidth": 501.0}}, "physics.drive.theta1_dot.bandwidth", "Nyquist"),
    ({"kind": "servo", "bandwidth": 5.0, "kv": 2.0}, "physics.drive.kv", "not both"),
    ({"kind": "ideal", "torque_limit": 5.0}, "physics.drive.torque_limit", "the ideal drive takes none"),
    ({"kind": "motor"}, "physics.drive.kind", "must be one of 'ideal', 'servo'"),
    ({"kind": "servo", "theta9_dot": {}}, "physics.drive.theta9_dot", "unknown key"),
    ({"kind": "servo", "armature": -0.1}, "physics.drive.armature", "must be >= 0"),
])
def test_bad_drive_values_are_refused_naming_the_key(hinge, drive, key, said):
    with pytest.raises(ScenarioError) as e:
        _scene(hinge, drive)
    assert str(e.value).startswith(f"{key}:") and said in str(e.value)


def test_the_old_spellings_keep_working_as_a_servo_with_a_warning():
    with pytest.warns(FutureWarning, match="physics.force_limit is physics.drive.torque_limit"):
        s = scenario.load("arm-wall", changes={"physics.force_limit": 5.0, "physics.servo_kv": 1e6})
    assert s.physics.drive.kind == "servo"
    assert (s.physics.drive.common.torque_limit, s.physics.drive.common.kv) == (5.0, 1e6)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(ScenarioError, match="physics.force_limit: give it as physics.drive.torque_limit"):
            scenario.load("arm-wall", changes={"physics.force_limit": 5.0, "physics.drive.kind": "servo"})
        # the old gain beside a drive table of any key: the old key is named, not one the user never gave
        with pytest.raises(ScenarioError, match=r"^physics.servo_kv: give it as physics.drive.kv"):
            scenario.load("arm-wall", changes={"physics.servo_kv": 1e6, "physics.drive.bandwidth": 20.0})


def test_a_velocitys_whole_drive_table_is_a_key_path():
    s = scenario.load("arm-wall", changes={"physics.drive.kind": "servo",
                                           "physics.drive.theta2_dot": {"torque_limit": 12.0}})
    assert s.physics.drive.of("theta2_dot").torque_limit == 12.0 and s.physics.drive.of("theta1_dot").torque_limit is None
    data = scenario.set_path(scenario.read_dict("arm-wall"), "physics.drive.theta2_dot", {"kv": 9.0})
    assert scenario.get_path(data, "physics.drive.theta2_dot") == {"kv": 9.0}
    assert scenario.get_path(data, "physics.drive.theta2_dot.kv") == 9.0
    with pytest.raises(ScenarioError, match=r"^physics.drive.elbow: unknown key"):
        scenario.load("arm-wall", changes={"physics.drive.kind": "servo", "physics.drive.elbow": {"kv": 1.0}})


def test_a_run_says_what_it_asked_of_its_drives():
    """Every physics run's metrics name the drive; the builtins' ideal drive
    has no limit. Under a limit on one joint, the share of steps whose force
    met it is the share the engine clamped, and the joint never got more."""
    res = experiment.run("arm-wall", engines=("physics",), duration=0.3, search=False)
    dr = res.metrics["physics"]["drive"]
    assert dr["kind"] == "ideal" and set(dr["actuators"]) == {"theta1_dot", "theta2_dot", "theta3_dot"}
    assert all(a["torque_limit"] is None and a["saturated_fraction"] is None for a in dr["actuators"].values())
    limit = 30.0
    s = scenario.load("arm-wall", changes={"physics.drive": {"kind": "servo", "bandwidth": 20.0,
                                                             "theta1_dot": {"torque_limit": limit}}})
    res = experiment.run(s, engines=("physics",), duration=0.3, search=False)
    tr, dr = res.trajectories["physics"], res.metrics["physics"]["drive"]
    a = dr["actuators"]["theta1_dot"]
    assert dr["kind"] == "servo" and a["torque_limit"] == [-limit, limit]
    explicit = np.abs(tr.physics.actuator_force[:-1, 0])          # (theta1_dot's scale is 1)
    assert a["saturated_fraction"] == pytest.approx(np.mean(explicit >= limit * (1 - 1e-6)))
    assert 0 < a["saturated_fraction"] < 1             # 30 N m is less than the start asks of theta1
    assert a["torque_peak"] <= limit * (1 + 1e-12)
    assert dr["actuators"]["theta2_dot"]["torque_limit"] is None


def test_the_speed_limits_share_counts_the_steps_whose_set_point_is_at_it(hinge):
    """Commanded far past the limit, the set point sits at it from the step
    it reaches it on: (limit - w0) / (dt u) steps in, here 0.3 / (1e-3 * 10) = 30."""
    s = scenario.load(str(hinge), changes={"physics.drive": {"kind": "servo", "bandwidth": 20.0, "speed_limit": 0.3}})
    sc = physics.Scene(s)
    tr = physics.simulate(s, 0.2, sc)
    tr.u[:] = 10.0                                        # (as if the law had asked for it: the record alone)
    _, act, _, _ = delivered_forces(sc.model, sc.velocities.act_meas[0], tr, 0, 1.0)
    assert np.argmax(act >= 0.3 - 1e-12) == 29 and np.all(act[29:] == 0.3)


@pytest.mark.parametrize("drive", [{"kind": "ideal"}, {"kind": "servo", "bandwidth": 10.0}])
def test_the_force_the_joint_got_is_its_inertia_times_its_acceleration_and_its_work_the_energy(hinge, drive):
    """On a free hinge (no gravity, contact, damping or friction) the force
    the joint got over step k is I (w_{k+1} - w_k) / dt, whatever the
    engine's explicit force said (kv dt u larger under the ideal drive). Its
    work, sum tau_k w_{k+1} dt, is then the change in kinetic energy plus the
    implicit step's own dissipation, I/2 sum (w_{k+1} - w_k)^2, exactly."""
    s = scenario.load(str(hinge), changes={"physics.drive": drive})
    sc = physics.Scene(s)
    tr = physics.simulate(s, 0.5, sc)
    dt, w = tr.physics.timestep, tr.v[:, 0]
    tau, *_ = delivered_forces(sc.model, sc.velocities.act_meas[0], tr, 0, 1.0)
    newton = INERTIA * np.diff(w) / dt
    np.testing.assert_allclose(tau, newton, rtol=1e-6, atol=1e-9 * np.abs(newton).max())
    if drive["kind"] == "ideal":                          # the explicit force is nothing the joint got
        assert np.abs(tr.physics.actuator_force[:-1, 0]).max() > 100 * np.abs(tau).max()
    dr = metrics.evaluate(sc, physics.measured(sc, tr), duration=0.5)["drive"]["actuators"]["theta1_dot"]
    kinetic = 0.5 * INERTIA * (w[-1] ** 2 - w[0] ** 2)
    dissipated = 0.5 * INERTIA * np.sum(np.diff(w) ** 2)
    assert dr["work"] == pytest.approx(kinetic + dissipated, rel=1e-6)
    assert dissipated < 1e-2 * abs(kinetic)
    assert dr["torque_peak"] == pytest.approx(np.abs(newton).max(), rel=1e-6)


def test_a_velocitys_own_table_may_keep_it_ideal_but_an_internal_velocity_has_none():
    d = scenario.load("arm-wall", changes={"physics.drive": {"kind": "servo", "torque_limit": 100.0,
                                                             "theta3_dot": {"kind": "ideal"}}}).physics.drive
    assert d.of("theta3_dot") == scenario.DriveSpec() and d.of("theta1_dot").torque_limit == 100.0
    assert d.kind == "mixed"
    with pytest.raises(ScenarioError, match=r"^physics.drive.v_R: an internal velocity"):
        scenario.load("diffdrive-1", changes={"physics.drive": {"kind": "servo", "v_R": {"torque_limit": 1.0}}})


def test_a_scene_whose_gains_read_the_initial_state_is_not_rebound_to_another():
    """kv from a bandwidth is 2 pi f I at the initial state: another start is another model."""
    drive = {"kind": "servo", "bandwidth": 10.0}
    sc = physics.Scene(scenario.load("arm-wall", changes={"physics.drive": drive}))
    with pytest.raises(ValueError, match="rebound"):
        sc.rebound(scenario.load("arm-wall", changes={"physics.drive": drive, "initial.q.theta1": 1.0}))
    sc = physics.Scene(scenario.load("arm-wall", changes={"physics.drive": {"kind": "servo", "kv": 500.0}}))
    other = scenario.load("arm-wall", changes={"physics.drive": {"kind": "servo", "kv": 500.0}, "initial.q.theta1": 1.0})
    assert sc.rebound(other).model is sc.model                      # a gain given as kv reads no state


# ----------------------------------------------------------- the catalogue ----
def test_every_value_of_the_catalogue_names_its_source():
    """Each model's values and its sources table name the same keys, and each
    source is one the file's [sources] writes out."""
    import tomllib
    from importlib import resources
    from lyapmj.scenarios import catalogue
    raw = tomllib.loads(resources.files("lyapmj.scenarios.catalogue").joinpath("drives.toml").read_text())
    assert raw["models"]
    for name, e in raw["models"].items():
        given = {k for k in catalogue.DRIVE_VALUES if k in e}
        assert given and set(e["sources"]) == given, name
        assert set(e["sources"].values()) <= set(raw["sources"]), name
        assert set(e) <= {"words", "sources", *catalogue.DRIVE_VALUES}, name
    assert all(m["sources"][k] for m in catalogue.drive_models().values() for k in m["values"])
    # the figures the catalogue's sources give (UR's, Franka's and ROBOTIS's own tables)
    v = {n: m["values"] for n, m in catalogue.drive_models().items()}
    assert (v["ur10e-size4"]["torque_limit"], v["ur10e-size3"]["torque_limit"], v["ur10e-size2"]["torque_limit"]) \
        == (330.0, 150.0, 56.0)
    assert v["ur10e-size4"]["speed_limit"] == pytest.approx(math.radians(120), abs=1e-4)
    assert v["panda-heavy"]["speed_limit"] == 2.175 and v["panda-light"]["torque_limit"] == 12.0
    assert v["xm430-w210"]["speed_limit"] == pytest.approx(77 * 2 * math.pi / 60, abs=1e-4)


def test_a_model_fills_the_keys_a_drive_table_leaves_out():
    """Values given beat the model's; a velocity's own model beats the
    table's values and model (its own values beat both); an ideal drive
    takes only the limits, and enforces none."""
    d = scenario.load("arm-wall", changes={"physics.drive": {
        "kind": "servo", "model": "ur10e-size4", "bandwidth": 10.0, "damping": 0.5, "torque_limit": 200.0,
        "theta3_dot": {"model": "ur10e-size2"}, "theta2_dot": {"model": "ur10e-size3", "damping": 7.0}}}).physics.drive
    assert (d.common.torque_limit, d.common.speed_limit, d.common.armature, d.common.damping) == (200.0, 2.0944, 0.1, 0.5)
    t3 = d.of("theta3_dot")
    assert (t3.model, t3.torque_limit, t3.speed_limit, t3.damping, t3.bandwidth) == ("ur10e-size2", 56.0, 3.1416, 2.0, 10.0)
    t2 = d.of("theta2_dot")
    assert (t2.torque_limit, t2.damping) == (150.0, 7.0)
    t = scenario.load("arm-wall", changes={"physics.drive": {"kind": "servo", "bandwidth": 10.0,
                                                             "theta1_dot": {"kind": "torque"}}}).physics.drive
    assert t.of("theta1_dot").bandwidth is None and t.of("theta2_dot").bandwidth == 10.0
    ideal = scenario.load("arm-wall", changes={"physics.drive": {"model": "ur10e-size3"}}).physics.drive.common
    assert (ideal.kind, ideal.torque_limit, ideal.speed_limit, ideal.armature, ideal.damping) == \
        ("ideal", 150.0, 3.1416, None, None)
    sc = physics.Scene(scenario.load("arm-wall", changes={"physics.drive": {"model": "ur10e-size3"}}))
    plain = physics.Scene(scenario.load("arm-wall"))
    for f in ("actuator_forcelimited", "actuator_actlimited", "actuator_gainprm", "dof_armature", "dof_damping"):
        np.testing.assert_array_equal(getattr(sc.model, f), getattr(plain.model, f), err_msg=f)


@pytest.mark.parametrize("drive, key", [
    ({"kind": "servo", "model": "ur99"}, "physics.drive.model"),
    ({"kind": "servo", "theta2_dot": {"model": "ur99"}}, "physics.drive.theta2_dot.model"),
])
def test_a_model_the_catalogue_lacks_is_refused_naming_the_key(drive, key):
    with pytest.raises(ScenarioError, match=rf"^{key}: no drive model 'ur99' in the catalogue \(it has ur10e-size4, "):
        scenario.load("arm-wall", changes={"physics.drive": drive})


# ------------------------------------------------------ within_drive_limits ----
def _judged(hinge, monkeypatch, model):
    """The hinge's run on the ideal drive, judged against a catalogue model of
    the test's own (the ideal drive realises u: the joint gets I u)."""
    from lyapmj.scenarios import catalogue
    raw = {"sources": {"test": "this test"},
           "models": {"test-drive": {"words": "a test's drive", **model, "sources": {k: "test" for k in model}}}}
    monkeypatch.setattr(catalogue, "_read", lambda: raw)
    s = scenario.load(str(hinge), changes={"physics.drive": {"model": "test-drive"}})
    res = experiment.run(s, engines=("physics",), search=False)
    return res.trajectories["physics"], res.metrics["physics"]["verdicts"]["within_drive_limits"]


def test_the_drive_limits_read_what_the_joint_needs_against_what_the_drive_gives(hinge, monkeypatch):
    """On a free hinge an ideal drive gives I u: the verdict's number is the
    largest of I max|u| / the torque limit, max|w| / the speed limit and the
    RMS of I u / the continuous rating; its first violation the first sample
    whose I |u| is past the limit, its share theirs."""
    tr, v = _judged(hinge, monkeypatch, {"torque_limit": 10.0, "speed_limit": 5.0})
    need, rate = INERTIA * np.abs(tr.u[:-1, 0]), np.abs(tr.v[:, 0])
    assert v["outcome"] == "holds" and v["first_violation"] is None and v["violation_fraction"] == 0
    assert v["value"] == pytest.approx(max(need.max() / 10.0, rate.max() / 5.0), rel=2e-3)
    assert v["margin"] == pytest.approx(1 - v["value"])
    limit = 0.5 * need.max()
    tr, v = _judged(hinge, monkeypatch, {"torque_limit": limit})
    past = need > limit
    assert v["outcome"] == "fails" and v["value"] == pytest.approx(need.max() / limit, rel=2e-3)
    assert v["margin"] < 0 and "needs force" in v["detail"] and f"gives {limit:.3g}" in v["detail"]
    assert v["first_violation"] == pytest.approx(tr.t[np.argmax(past)], abs=2 * tr.physics.timestep)
    assert v["violation_fraction"] == pytest.approx(past.sum() / len(tr.t), abs=3 / len(tr.t))
    rms = np.sqrt(np.mean(need ** 2))
    tr, v = _judged(hinge, monkeypatch, {"torque_limit": 10.0, "torque_continuous": 0.5 * rms})
    assert v["outcome"] == "fails" and v["value"] == pytest.approx(2.0, rel=2e-3) and "RMS force" in v["detail"]


def test_a_servo_at_its_torque_limit_is_not_within_it(hinge):
    """A servo held at its limit gives the limit and asks more: the claim
    fails from the first step the engine clamped, for the share it did."""
    limit = 0.05
    s = scenario.load(str(hinge), changes={"physics.drive": {"kind": "servo", "bandwidth": 50.0, "torque_limit": limit}})
    res = experiment.run(s, engines=("physics",), search=False)
    tr, v = res.trajectories["physics"], res.metrics["physics"]["verdicts"]["within_drive_limits"]
    clamped = np.abs(tr.physics.actuator_force[:-1, 0]) >= limit * (1 - 1e-6)
    assert clamped.any() and v["outcome"] == "fails" and v["margin"] < 0
    assert v["first_violation"] == tr.t[np.argmax(clamped)]
    assert v["violation_fraction"] == pytest.approx(clamped.sum() / len(tr.t))
    assert res.metrics["physics"]["drive"]["actuators"]["theta1_dot"]["torque_peak"] <= limit * (1 + 1e-12)


def test_no_limit_declared_is_no_claim_of_limits():
    res = experiment.run("arm-wall", engines=("kinematic", "physics"), duration=0.05, search=False)
    assert res.metrics["physics"]["verdicts"]["within_drive_limits"]["outcome"] == "does not apply"
    assert res.metrics["kinematic"]["verdicts"]["within_drive_limits"]["outcome"] == "does not apply"


def test_every_builtin_has_a_real_drives_variant_beyond_the_thesis():
    """Each built-in's real-drives variant names catalogue drives on every
    joint of its robot (the moving circle, no robot, stays ideal), and a
    mobile one extends its wheeled variant (real wheels)."""
    for name in scenario.builtin_names():
        assert "real-drives" in scenario.variant_names(name), name
        s = scenario.load(name, "real-drives")
        assert s.reading == "beyond"
        robot_dots = [n for n in s.robot.velocities if not n.startswith("disc")]
        assert all(s.physics.drive.of(n).kind == "servo" and s.physics.drive.of(n).model for n in robot_dots), name
        if "wheeled" in scenario.variant_names(name):
            assert s.scene == scenario.load(name, "wheeled").scene


# ---------------------------------------------------------- computed torque ----
def test_computed_torque_realises_u_to_round_off_and_is_mujocos_inverse_dynamics():
    """On arm-rectangle's whole-body run (three coupled joints, Coriolis
    forces, no contact, damping or friction): the realised acceleration is u
    to round-off, and the torque each step applied is M u + bias, as
    MuJoCo's mj_rne gives it from the step's state (plus the armature's
    share, which mj_rne leaves out)."""
    s = scenario.load("arm-rectangle", "whole-body", changes={"physics.drive": {"kind": "torque", "armature": 0.3}})
    sc = physics.Scene(s)
    assert sc.model.na == 0 and all(sc.model.actuator_dyntype == int(mujoco.mjtDyn.mjDYN_NONE))
    tr = physics.simulate(s, 0.5, sc)
    a, u = tr.physics.a_real[:-1], tr.u[:-1]
    assert np.abs(a - u).max() <= 1e-12 * np.abs(u).max()
    d = mujoco.MjData(sc.model)
    for k in (0, 1, 100, len(u) - 1):
        sc.data_at(tr.q[k], tr.v[k], into=d)
        mujoco.mj_forward(sc.model, d)
        d.qacc[:] = u[k]
        rne = np.zeros(sc.model.nv)
        mujoco.mj_rne(sc.model, d, 1, rne)
        np.testing.assert_allclose(tr.physics.actuator_force[k], rne + 0.3 * u[k], rtol=1e-10,
                                   atol=1e-10 * np.abs(rne).max())


def test_computed_torque_at_its_limit_accelerates_at_the_limit_over_the_inertia(hinge):
    limit = 0.1                                            # less than the I |u| = 0.33 the start asks
    s = scenario.load(str(hinge), changes={"physics.drive": {"kind": "torque", "torque_limit": limit}})
    res = experiment.run(s, engines=("physics",), search=False)
    tr = res.trajectories["physics"]
    f = tr.physics.actuator_force[:-1, 0]
    at = np.abs(f) >= limit * (1 - 1e-9)
    assert at[0]                                           # (held at it from the first step)
    np.testing.assert_allclose(np.abs(tr.physics.a_real[:-1, 0][at]), limit / INERTIA, rtol=1e-9)
    v = res.metrics["physics"]["verdicts"]["within_drive_limits"]
    need = INERTIA * np.abs(tr.u[:-1, 0])
    assert v["outcome"] == "fails" and v["first_violation"] == tr.t[0]
    assert v["value"] == pytest.approx(need.max() / limit, rel=1e-9)        # what computed torque asked, I u
    dr = res.metrics["physics"]["drive"]
    assert dr["kind"] == "torque" and dr["actuators"]["theta1_dot"]["saturated_fraction"] == pytest.approx(at.mean())


@pytest.mark.parametrize("name, variant, said", [
    ("dual-arm-bar", "thesis", "joint 'bar_x''s is no measured velocity's"),
    ("diffdrive-1", "wheeled", "is no measured velocity's"),
    ("diffdrive-1", "thesis", "the planar base's servos follow rates"),
    ("carlike-1", "wheeled", "v's is a tendon's"),
])
def test_computed_torque_is_refused_where_u_does_not_name_every_dof(name, variant, said):
    with pytest.raises(ScenarioError) as e:
        physics.Scene(scenario.load(name, variant, changes={"physics.drive": {"kind": "torque"}}))
    assert str(e.value).startswith("physics.drive.kind: computed torque") and said in str(e.value)
    with pytest.raises(ScenarioError, match=r"^physics.drive.bandwidth: a computed-torque drive has no servo gain"):
        scenario.load("arm-wall", changes={"physics.drive": {"kind": "torque", "bandwidth": 5.0}})


def test_an_environment_drives_through_the_computed_torque_as_the_run_does():
    import lyapmj.env
    s = scenario.load("arm-wall", changes={"physics.drive": {"kind": "torque", "model": "ur10e-size4"}})
    env, pol = lyapmj.env.load(s, duration=0.2), lyapmj.policy(s)
    ts, q = env.reset(), []
    q.append(ts.observation["q"])
    while not ts.last():
        ts = env.step(pol(ts))
        q.append(ts.observation["q"])
    ref = physics.simulate(s, 0.2)
    np.testing.assert_array_equal(np.array(q), ref.q)


# ------------------------------------------------------------------- delay ----
def test_a_drives_delay_of_k_steps_is_the_loops_act_delay_of_k_bit_for_bit():
    """MuJoCo's actuator delay (a zero-order hold of the servos' input, k dt)
    and physics.act_delay = k (the loop sends each u k steps late) give the
    same run, state for state, where u goes straight into the acceleration
    commands; the loop's record of u is the command before MuJoCo's delay."""
    servo = {"kind": "servo", "bandwidth": 20.0}
    a = scenario.load("arm-wall", changes={"physics.drive": servo, "physics.act_delay": 3})
    b = scenario.load("arm-wall", changes={"physics.drive": {**servo, "delay": 0.003}})
    sb = physics.Scene(b)
    assert list(sb.model.actuator_delay) == [0.003] * 3 and sb.model.nhistory > 0
    ta, tb = physics.simulate(a, 0.4), physics.simulate(b, 0.4, sb)
    for f in ("t", "q", "v"):
        np.testing.assert_array_equal(getattr(ta, f), getattr(tb, f), err_msg=f)
    for f in ("qpos", "a_real", "actuator_force"):
        np.testing.assert_array_equal(getattr(ta.physics, f), getattr(tb.physics, f), err_msg=f)
    np.testing.assert_array_equal(ta.u[3:], tb.u[:-3])                      # the same u, sent 3 steps late
    assert not np.array_equal(ta.q, physics.simulate(scenario.load("arm-wall", changes={"physics.drive": servo}), 0.4).q)


# ----------------------------------------------------------------- dcmotor ----
def test_the_dcmotor_gives_its_stall_torque_at_rest_and_none_at_its_no_load_speed(hinge):
    """MuJoCo's dcmotor, through the catalogue motor's gear on its supply:
    tau = g K (V - K g w) / R, so 3.0 N m at rest and 0 at 77 rev/min, its
    datasheet's two figures."""
    sc = _scene(hinge, {"kind": "dcmotor", "model": "xm430-w210"})
    m = sc.model
    assert int(m.actuator_gaintype[0]) == int(mujoco.mjtGain.mjGAIN_DCMOTOR) and m.actuator_gear[0, 0] == 212.6
    d = mujoco.MjData(m)
    for w, want in ((0.0, 3.0), (77 * 2 * math.pi / 60, 0.0), (-77 * 2 * math.pi / 60, 6.0)):
        d.qvel[0], d.ctrl[0] = w, 12.0
        mujoco.mj_forward(m, d)
        assert d.qfrc_actuator[0] == pytest.approx(want, abs=1e-3), w


@pytest.mark.parametrize("stall", [3.0, 0.1])
def test_a_dcmotor_realises_the_computed_torque_until_its_supply_runs_out(hinge, stall):
    """Within its curve the voltage gives the computed torque, I u, at the
    step's start; MuJoCo integrates the back-EMF's damping c = g^2 K^2 / R
    implicitly, so u is realised within dt c / I of itself, and the drive
    holds its limits. Held at its supply
    (a stall torque below the I |u| = 0.33 asked) the joint gets the curve's
    edge, tau_stall (1 - w / w_nl), and the claim fails from the first step."""
    s = scenario.load(str(hinge), changes={"physics.drive": {"kind": "dcmotor", "model": "xm430-w210",
                                                             "torque_limit": stall}})
    res = experiment.run(s, engines=("physics",), search=False)
    tr, v = res.trajectories["physics"], res.metrics["physics"]["verdicts"]["within_drive_limits"]
    a, u, w = tr.physics.a_real[:-1, 0], tr.u[:-1, 0], tr.v[:-1, 0]
    w_nl = 77 * 2 * math.pi / 60
    if stall == 3.0:
        from lyapmj.physics.drive import motor_constants
        K, R = motor_constants(s.physics.drive.common)
        c, dt = 212.6 ** 2 * K ** 2 / R, tr.physics.timestep
        assert np.all(np.abs(a - u) <= dt * c / INERTIA * np.abs(u) * 1.01 + 1e-12)
        assert np.abs(a - u).max() > 0.5 * dt * c / INERTIA * np.abs(u).max()         # (the bound is the error's size)
        gives = stall * (1 - np.sign(u) * w / w_nl)
        assert v["outcome"] == "holds" and v["value"] == pytest.approx(
            max(np.max(INERTIA * np.abs(u) / gives), np.abs(tr.v[1:, 0]).max() / w_nl), rel=1e-6)
    else:
        from lyapmj.physics.drive import motor_constants
        K, R = motor_constants(s.physics.drive.common)
        edge = stall * (np.sign(u[0]) - w[0] / w_nl)      # (its back-EMF's damping c integrated implicitly)
        assert a[0] == pytest.approx(edge / (INERTIA + tr.physics.timestep * 212.6 ** 2 * K ** 2 / R), rel=1e-9)
        assert v["outcome"] == "fails" and v["first_violation"] == tr.t[0] and v["value"] > 1


def test_a_torque_drives_speed_limit_is_judged_on_the_joints_rate(hinge):
    """Computed torque has no set point: its speed limit is not enforced (the
    joint runs past it) but judged, from the first step whose rate reaches it."""
    limit = 0.2
    s = scenario.load(str(hinge), changes={"physics.drive": {"kind": "torque", "speed_limit": limit}})
    res = experiment.run(s, engines=("physics",), search=False)
    tr, v = res.trajectories["physics"], res.metrics["physics"]["verdicts"]["within_drive_limits"]
    w = np.abs(tr.v[:, 0])
    assert w.max() > limit and v["outcome"] == "fails"
    assert v["value"] == pytest.approx(w.max() / limit) and "speed" in v["detail"]
    first = int(np.argmax(w[1:] >= limit * (1 - 1e-6)))     # (step k's rate after it, sample k + 1)
    assert v["first_violation"] == tr.t[first]


def test_what_a_delayed_run_asked_of_its_drives_is_read_at_the_delay():
    """The drive's own delay of k steps and physics.act_delay = k give the
    same run: the same forces, limits met and verdict, read from u as the
    actuator got it."""
    servo = {"kind": "servo", "model": "ur10e-size4", "bandwidth": 20.0}
    got = []
    for ch in ({"physics.drive": servo, "physics.act_delay": 3}, {"physics.drive": {**servo, "delay": 0.003}}):
        m = experiment.run(scenario.load("arm-wall", changes=ch), ("physics",), 0.4, search=False).metrics["physics"]
        got.append((m["drive"]["actuators"], m["verdicts"]["within_drive_limits"]))
    for name in got[0][0]:
        a, b = got[0][0][name], got[1][0][name]
        for k in ("torque_peak", "torque_rms", "saturated_fraction", "speed_saturated_fraction", "work", "demand"):
            assert a[k] == b[k], (name, k)
    assert got[0][1] == got[1][1]


@pytest.mark.parametrize("drive, key, said", [
    ({"kind": "servo", "gear": 10.0}, "physics.drive.gear", "only a dcmotor has a gear"),
    ({"kind": "dcmotor", "torque_limit": 1.0, "speed_limit": 1.0, "gear": 10.0}, "physics.drive.supply",
     "a dcmotor needs"),
    ({"kind": "ideal", "delay": 0.01}, "physics.drive.delay", "the ideal drive takes none"),
    ({"kind": "servo", "torque_scale": 0.0}, "physics.drive.torque_scale", "must be > 0"),
])
def test_bad_dcmotor_delay_and_scale_values_are_refused_naming_the_key(drive, key, said):
    with pytest.raises(ScenarioError) as e:
        scenario.load("arm-wall", changes={"physics.drive": drive})
    assert str(e.value).startswith(f"{key}:") and said in str(e.value)


def test_a_torque_scale_multiplies_every_limit_once_a_velocitys_own_model_too():
    d = scenario.load("arm-wall", "real-drives", changes={"physics.drive.torque_scale": 0.5}).physics.drive
    assert (d.common.torque_limit, d.of("theta2_dot").torque_limit, d.of("theta3_dot").torque_limit) == (165.0, 75.0, 28.0)


def test_drive_limits_kept_until_a_run_ends_early_are_not_shown():
    """arm-wall's real drives with every limit a hundred times the
    catalogue's: the 10 Hz servo leaves D(V) at the wall with no step beyond
    a limit, so the claim is not shown, never held."""
    s = scenario.load("arm-wall", "real-drives", changes={"physics.drive.torque_scale": 100.0})
    m = experiment.run(s, ("physics",), search=False).metrics["physics"]
    v = m["verdicts"]["within_drive_limits"]
    assert not m["completed"] and m["time_end"] < s.duration
    assert v["violation_fraction"] == 0 and v["value"] < 1
    assert v["outcome"] == "not shown" and v["ok"] is None and v["shown_until"] == pytest.approx(m["time_end"])
