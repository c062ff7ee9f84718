"""MuJoCo physics under acceleration commands."""

import ctypes

import mujoco
import numpy as np
import pytest

from lyapmj.studies import experiment
from lyapmj import physics
from lyapmj.scenarios import scenario


def test_realised_acceleration_tracks_the_command():
    s = scenario.load("arm-wall")
    tr = physics.simulate(s, 0.5)
    a, u = tr.physics.a_real[:-1], tr.u[:-1]
    rel = np.sqrt(np.mean((a - u) ** 2) / np.mean(u ** 2))
    # M / (kv dt) ~ 4e-4 for kv = 1e8 (mjcf/arm3/arm_defaults.xml)
    assert rel < 2e-3, rel


def test_physics_follows_the_kinematic_reference_before_any_contact():
    res = experiment.run("arm-wall", duration=0.5)
    m = res.metrics["physics"]
    assert m["max_deviation_from_kinematic"] < 1e-2
    assert m["deviation_compared_until"] == pytest.approx(0.5)


def test_reruns_are_bit_identical():
    s = scenario.load("arm-moving-obstacle")
    a = physics.simulate(s, 0.2)
    b = physics.simulate(s, 0.2)
    for k in ("t", "q", "v", "u", "V", "W"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k))
    np.testing.assert_array_equal(a.physics.a_real, b.physics.a_real)


def test_leaving_D_V_in_physics_is_a_verdict():
    """Table 2.2 in physics: the tip crosses W17 = 0 within the first steps; the
    run stops with the term and time, and every number before it is finite."""
    s = scenario.load("arm-rectangle")
    tr = physics.simulate(s, 1.0)
    assert tr.left_domain["term"] == "W17"
    assert tr.W[-1, s.potential.names.index("W17")] <= 0
    assert np.all(tr.W[:-1] > 0)
    assert np.all(np.isfinite(tr.q)) and np.all(np.isfinite(tr.V))


def test_judged_pairs_cover_every_moving_geom_against_every_obstacle():
    s = scenario.load("arm-moving-obstacle")
    sc = physics.Scene(s)
    names = set(sc.pair_names)
    for link in ("link1", "link2", "link3"):
        for obst in ("left_wall", "right_wall", "floor", "roof", "disc"):
            assert f"{link}|{obst}" in names
    for wall in ("left_wall", "right_wall", "floor", "roof"):
        assert f"disc|{wall}" in names              # the moving circle is judged too
    assert "link1|link2" not in names                # joined at their joint
    assert "link1|link3" in names                     # self-collision is judged


def test_a_pair_that_mujoco_does_not_collide_is_still_judged():
    """contype 1, conaffinity 0 on both: MuJoCo never makes them a contact;
    the judge measures them all the same. A child and its parent are not judged."""
    m = mujoco.MjModel.from_xml_string("""<mujoco><worldbody>
        <geom name="post" type="box" size=".1 .1 .1" contype="1" conaffinity="0"/>
        <body name="a"><joint type="hinge"/><geom name="arm" type="capsule" size=".1" fromto="0 0 0 1 0 0" contype="1" conaffinity="0"/>
          <body name="b"><joint type="hinge"/><geom name="hand" size=".1" contype="1" conaffinity="0"/></body>
        </body></worldbody></mujoco>""")
    pairs = physics.judged_pairs(m, [("hand", "post")])
    assert {p.name for p in pairs} == {"arm|post", "hand|post"}
    assert [p.intended for p in pairs if p.name == "hand|post"] == [True]


def test_metrics_of_a_rerun_are_identical():
    a = experiment.run("arm-moving-obstacle", duration=0.3).metrics
    b = experiment.run("arm-moving-obstacle", duration=0.3).metrics
    assert a == b


def test_the_literal_table_2_2_starts_outside_D_V_in_both_engines():
    """x1, x2 = (3, 3) lies inside the circle: W17 = -0.33, a verdict at t = 0."""
    res = experiment.run("arm-rectangle", variant="thesis-x1x2", duration=1.0)
    for m in res.metrics.values():
        assert m["left_domain"]["term"] == "W17" and m["left_domain"]["time"] == 0.0
        assert "initial state outside D(V)" in m["left_domain"]["reason"]
        assert m["min_margin"]["W17"] == pytest.approx(-0.33)


def test_the_compiled_loop_is_the_python_loop_step_for_step():
    """simulate runs MuJoCo's mj_step from compiled code; stepped from Python
    through the same Loop (the dm_control path), with the closed chain's
    equality rows read from MuJoCo's own arrays, every state and reading is
    the same, bit for bit."""
    s = scenario.load("dual-arm-bar")
    sc = physics.Scene(s)
    n = 50
    tr = physics.simulate(s, n * sc.model.opt.timestep, sc)
    d = sc.data_at(s.q0, s.v0)
    loop = physics.Loop(sc, s.v0)
    EQ = int(mujoco.mjtConstraint.mjCNSTR_EQUALITY)
    for k in range(n):
        q, v = loop.read(d)
        np.testing.assert_array_equal(d.qpos, tr.physics.qpos[k])
        np.testing.assert_array_equal(v, tr.v[k])
        u = s.controller.evaluate(q[None], v[None])["u"][0]
        np.testing.assert_array_equal(u, tr.u[k])
        loop.apply(d, q, v, u)
        mujoco.mj_step(sc.model, d)
        rows = d.efc_type[:d.nefc] == EQ
        assert tr.physics.equality_violation[k] == np.abs(d.efc_pos[:d.nefc][rows]).max()
        assert tr.physics.equality_force[k] == pytest.approx(np.linalg.norm(d.efc_force[:d.nefc][rows]), rel=1e-14)
    assert tr.physics.equality_violation[:n].max() > 0


CHAIN = """<mujoco><option integrator="discrete"/><worldbody>
  <body name="a"><joint type="hinge" axis="0 0 1"/><geom type="capsule" fromto="0 0 0 1 0 0" size="0.05"/>
    <site name="a_tip" pos="1 0 0"/></body>
  <body name="b" pos="2 0 0"><joint type="hinge" axis="0 0 1"/><geom type="capsule" fromto="0 0 0 -1 0.3 0" size="0.05"/>
    <site name="b_tip" pos="-1 0.3 0"/></body>
  <body name="c" pos="0 -2 0"><joint type="hinge" axis="0 0 1"/><joint type="hinge" axis="1 0 0"/>
    <geom type="capsule" fromto="0 0 0 0.5 0.5 0" size="0.05"/></body>
</worldbody><equality>
  <connect site1="a_tip" site2="b_tip"/>
  <connect body1="c" body2="b" anchor="0.5 0.5 0"/>
  <connect body1="c" anchor="0.5 0.5 0.1"/>
</equality></mujoco>"""
CHAIN_NO_SITES = """<mujoco><option integrator="discrete"/><worldbody>
  <body name="a"><joint type="hinge" axis="0 0 1"/><geom type="capsule" fromto="0 0 0 1 0 0" size="0.05"/></body>
  <body name="b" pos="2 0 0"><joint type="hinge" axis="0 0 1"/><geom type="capsule" fromto="0 0 0 -1 0.3 0" size="0.05"/></body>
</worldbody><equality>
  <connect body1="a" body2="b" anchor="1 0 0"/>
  <connect body1="b" anchor="-1 0.3 0.1"/>
</equality></mujoco>"""


def _one(chain, e):
    """Equality e of a Chain alone, for its violation (the force it reads
    is still every row's)."""
    return chain._replace(site=chain.site[e:e + 1], body=chain.body[e:e + 1], anchor=chain.anchor[e:e + 1])


@pytest.mark.parametrize("xml", [CHAIN, CHAIN_NO_SITES], ids=["sites-and-bodies", "bodies-only"])
def test_a_connect_is_measured_by_its_definition_and_its_force_read_from_mjdata(xml):
    """The loop's equality stage, on connects between two sites, two bodies'
    anchors and a body and the world, pulled apart and stepped: each
    equality's violation from its anchors' world positions is MuJoCo's own
    efc_pos for its rows (the largest |component|), bit for bit; the force
    read at mjData's efc_force field is the norm of the bindings' array."""
    from lyapmj.physics.mjc import _equality
    from lyapmj.physics.scene import chain_of
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    chain = chain_of(m, "test")
    assert chain.rows == 3 * m.neq
    d.qpos[:] = [0.3, -0.2, 0.4, 0.1][:m.nq]
    d.qvel[:] = [1.0, -2.0, 0.5, 3.0][:m.nv]
    for k in range(20):
        mujoco.mj_step(m, d)
        pos = d.efc_pos[:chain.rows].reshape(m.neq, 3)
        for e in range(m.neq):
            viol, _ = _equality(d._address, _one(chain, e), d.site_xpos, d.xpos, d.xmat)
            assert viol == np.abs(pos[e]).max() > 0.01          # (pulled apart: every row is live)
        viol, force = _equality(d._address, chain, d.site_xpos, d.xpos, d.xmat)
        assert viol == np.abs(pos).max()
        # (numpy's norm may sum in another order on another CPU: to round-off)
        assert force == pytest.approx(np.linalg.norm(d.efc_force[:chain.rows]), rel=1e-14) and force > 0


def test_a_model_with_an_equality_the_loop_cannot_measure_is_refused_naming_it():
    from lyapmj.errors import ScenarioError
    from lyapmj.physics.scene import chain_of
    m = mujoco.MjModel.from_xml_string(CHAIN.replace('<connect site1="a_tip" site2="b_tip"/>',
                                                     '<weld name="glue" body1="a" body2="b"/>'))
    with pytest.raises(ScenarioError, match=r"^test: equality 'glue' is not an active connect"):
        chain_of(m, "test")


def test_a_model_whose_equalities_are_disabled_is_refused():
    """A chain the engine does not close measures nothing: refused, not
    judged as a chain that holds."""
    from lyapmj.errors import ScenarioError
    from lyapmj.physics.scene import chain_of
    m = mujoco.MjModel.from_xml_string(CHAIN.replace("<mujoco><option integrator=\"discrete\"/>",
                                                     "<mujoco><option integrator=\"discrete\"><flag equality=\"disable\"/></option>"))
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_EQUALITY
    with pytest.raises(ScenarioError, match=r"^test: the model's equalities are disabled"):
        chain_of(m, "test")


def test_mjdata_s_layout_is_checked_against_the_bindings(monkeypatch):
    """check_layout reads each allocated array field at the offset the
    headers give; an offset one word off is caught, naming the field."""
    from lyapmj.physics import mjc
    m = mujoco.MjModel.from_xml_string(CHAIN)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    mjc.check_layout(d)
    assert ctypes.c_void_p.from_address(d._address + mjc.field_offset("efc_force")).value == d.efc_force.ctypes.data
    real = mjc.field_offset
    monkeypatch.setattr(mjc, "field_offset", lambda name, struct="mjData": real(name, struct) + (8 if name == "qvel" else 0))
    with pytest.raises(RuntimeError, match=r"mjData\.qvel is not at the offset"):
        mjc.check_layout(d)


@pytest.mark.parametrize("name, variant, T", [("arm-wall", None, 0.2), ("arm-rectangle", None, 0.2),
                                              ("dual-arm-bar", "whole-body", 0.2), ("carlike-1", "wheeled", 0.2),
                                              ("diffdrive-1", "wheeled", 0.6)])     # the last one blows up at 0.537
def test_the_pairs_judged_as_the_loop_steps_are_those_of_the_recorded_states(name, variant, T):
    """Each step's own forward pass gives its sample's clearance: the same bits
    as MuJoCo's kinematics of the recorded qpos afterwards, also where the run
    leaves D(V) (arm-rectangle at 12 ms) or MuJoCo gives up."""
    s = scenario.load(name, variant)
    sc = physics.Scene(s)
    tr = physics.simulate(s, T, sc)
    np.testing.assert_array_equal(tr.clearance, physics.clearance(sc, tr.physics.qpos))
    assert len(tr.clearance) == len(tr.t) and tr.clearance.shape[1] == len(sc.pairs)


def test_mujocos_warning_is_the_verdicts_reason_and_its_handler_is_put_back():
    """diffdrive-1 on real wheels at the published speeds: MuJoCo gives up at
    t = 0.537; its own words go into the verdict, not onto stderr, and
    whatever warning handler the user had is restored."""
    mine = []
    mujoco.set_mju_user_warning(mine.append)
    try:
        tr = physics.simulate(scenario.load("diffdrive-1", "wheeled"), 0.6)
        assert mujoco.get_mju_user_warning() is not None and mine == []
    finally:
        mujoco.set_mju_user_warning(None)
    assert tr.diverged["reason"].startswith("MuJoCo warning mjWARN_BADQACC: Nan, Inf or huge value in QACC")


def _changed(name, variant, changes):
    data = scenario.read_dict(name, variant)
    for p, v in changes.items():
        data = scenario.set_path(data, p, v)
    return scenario.from_dict(data, scenario.origin(name))


@pytest.mark.parametrize("name, variant, runs", [
    # an arm, its runs differing in gains, sensing, control period, force limit, time step and masses
    ("arm-wall", None, [{}, {"gains.alpha.theta1_dot": 120}, {"physics.obs_noise": 0.01, "physics.noise_seed": 3,
                                                               "physics.control_period": 4},
                        {"physics.drive.kind": "servo", "physics.drive.torque_limit": 5.0}, {"physics.timestep": 5e-4}, {"physics.mass_scale": 1.5},
                        {"physics.obs_delay": 3, "physics.act_delay": 5}, {"physics.act_delay": 2}]),
    ("arm-rectangle", "whole-body", [{}, {"initial.q.theta1": 1.1}]),
    ("diffdrive-1", "thesis", [{}, {"gains.alpha.theta1_dot": 40}, {"physics.act_delay": 4}]),   # the planar base
    ("carlike-1", "wheeled", [{}, {"physics.obs_noise": 1e-3}]),             # wheels
    ("diffdrive-1", "wheeled", [{}, {}, {"gains.alpha.theta1_dot": 1}]),     # MuJoCo gives up on the first two
    ("dual-arm-bar", "cooperative", [{}, {"gains.alpha.arm1_theta1_dot": 80}]),   # a closed chain: stepped alone
])
def test_runs_stepped_together_in_a_batch_are_the_runs_alone(name, variant, runs):
    """physics.simulate_batch steps the runs of one model together in one
    mujoco.batch.Batch, judging each as it steps: every record, the
    clearance, the end and its reason are those of the run alone, bit for bit."""
    ss = [_changed(name, variant, ch) for ch in runs]
    T = 0.6
    together = physics.simulate_batch(ss, T)
    assert len(together) == len(ss)
    for s, b in zip(ss, together, strict=True):
        a = physics.simulate(s, T)
        for f in ("t", "q", "v", "u", "V", "W", "clearance"):
            np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
        for f, x in a.physics.series().items():
            np.testing.assert_array_equal(x, b.physics.series()[f], err_msg=f)
        assert (a.diverged, a.left_domain) == (b.diverged, b.left_domain)
    if name == "diffdrive-1" and variant == "wheeled":
        assert all(b.diverged["reason"].startswith("MuJoCo warning mjWARN_BADQACC: Nan") for b in together[:2])
    if name == "arm-wall":
        assert len(together[4].t) == 2 * len(together[0].t) - 1          # its own time step


_SHAPES = """
<mujoco><worldbody>
  <body name="box" pos="0 0 0"><freejoint/><geom name="box" type="box" size="0.5 1.5 0.3"/></body>
  <body name="capsule"><freejoint/><geom name="capsule" type="capsule" size="0.1 0.8"/></body>
  <body name="sphere"><freejoint/><geom name="sphere" type="sphere" size="0.4"/></body>
  <body name="cylinder"><freejoint/><geom name="cylinder" type="cylinder" size="0.3 0.6"/></body>
  <body name="box2"><freejoint/><geom name="box2" type="box" size="0.2 0.7 0.4"/></body>
</worldbody></mujoco>"""


def test_a_box_bounds_every_kind_of_geom_from_below():
    """The face-plane bound never exceeds MuJoCo's distance (past rounding),
    at random poses of every kind of geom the scenes hold against a box, and
    it is MuJoCo's distance where a face of the box is nearest; nor does the
    bounding spheres' bound of any two."""
    m = mujoco.MjModel.from_xml_string(_SHAPES)
    d = mujoco.MjData(m)
    rng = np.random.default_rng(3)
    box = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "box")
    tight = 0
    for _ in range(400):
        for b in range(1, m.nbody):
            a = m.jnt_qposadr[m.body_jntadr[b]]
            d.qpos[a:a + 3] = rng.uniform(-4, 4, 3) if b > 1 else 0.0
            qt = rng.standard_normal(4)
            d.qpos[a + 3:a + 7] = qt / np.linalg.norm(qt)
        mujoco.mj_kinematics(m, d)
        for g in range(1, m.ngeom):
            lb = physics.distance._box_bound.py_func(d.geom_xpos, d.geom_xmat, m.geom_size, m.geom_type, m.geom_rbound, box, g)
            dist = mujoco.mj_geomDistance(m, d, box, g, physics.DISTMAX, None)
            assert lb <= dist + 1e-12, (m.geom(g).name, lb, dist)
            tight += lb > 0 and abs(lb - dist) < 1e-12
            for h in range(g):
                sphere = physics.distance._sphere_bound.py_func(d.geom_xpos, m.geom_rbound, g, h)
                assert sphere <= mujoco.mj_geomDistance(m, d, g, h, physics.DISTMAX, None) + 1e-12
    assert tight > 50


@pytest.mark.parametrize("name, variant, T", [("arm-wall", None, 2.0), ("arm-rectangle", "whole-body", 2.0),
                                              ("carlike-1", "wheeled", 1.0), ("dual-arm-bar", "whole-body", 1.0)])
def test_a_run_that_keeps_bounds_gives_the_verdicts_and_least_clearance_of_the_measured_run(name, variant, T):
    """``bounded_clearance`` (a sweep's runs): every contact, the least
    clearance, its pair and every verdict are those of the run whose every
    pair is measured; a kept bound is never above the distance (past
    rounding); and bounds were kept (a measured sample has the measured
    run's bits, a bound other bits)."""
    from lyapmj.judge import metrics
    s = scenario.load(name, variant)
    sc = physics.Scene(s)
    a, b = physics.simulate(s, T, sc), physics.simulate(s, T, sc, bounded_clearance=True)
    np.testing.assert_array_equal(a.q, b.q)
    assert np.all(b.clearance <= a.clearance + 1e-12)
    ma, mb = (metrics.evaluate(sc, physics.measured(sc, tr), for_verdicts_only=True) for tr in (a, b))
    assert metrics.least_clearance(ma) == metrics.least_clearance(mb)
    assert ma["contacts"] == mb["contacts"] and ma["intended_contacts"] == mb["intended_contacts"]
    assert ma["verdicts"] == mb["verdicts"]
    assert np.any(b.clearance != a.clearance)
