"""Every verdict of lyapmj.judge.metrics tested both ways: on a case constructed from
physics one can state where it must hold, one where it must fail, and "does
not apply" where it does not; for a verdict judged along the run, when it was
first violated and for what share of the samples."""

import numpy as np
import pytest

from helpers import physics_record

from lyapmj.judge import metrics
from lyapmj import physics
from lyapmj.scenarios import scenario
from lyapmj.claims import registry as claims
from lyapmj.scenarios.trajectory import Trajectory


def _kin(scene, t, q, v=None, u=None, V=None, **ends):
    """A kinematic trajectory through the configurations q, its margins those
    of the scenario's own potential; V falling unless given."""
    s = scene.scenario
    n = len(t)
    v = np.zeros((n, len(s.v0))) if v is None else v
    u = np.zeros((n, len(s.v0))) if u is None else u
    V = np.linspace(1, 0.5, n) if V is None else V
    return Trajectory("kinematic", t, q, v, u, V, s.potential.margins(q)[0], **ends,
                      integrator={"method": "test", "rtol": 0, "atol": 0, "steps": n, "rejected": 0})


def _phys(scene, t, q, v=None, qpos=None, **series):
    """A physics trajectory through q, the model's full state ``qpos``
    (default: the kinematic placement), the other series as given."""
    s = scene.scenario
    n = len(t)
    v = np.zeros((n, len(s.v0))) if v is None else v
    qpos = scene.qpos_of(q) if qpos is None else qpos
    rec = physics_record(n, len(s.v0), qpos=qpos, **series)
    return Trajectory("physics", t, q, v, np.zeros_like(v), np.linspace(1, 0.5, n), s.potential.margins(q)[0],
                      physics=rec)


def _still(s, n=11):
    return np.linspace(0, 1, n), np.repeat(s.q0[None], n, axis=0)


def _judge(scene, tr, **over):
    """The verdicts of a trajectory, with metrics overridden by ``over``; on
    the way, every verdict's margin is checked against it (each test of a
    verdict both ways tests its margin both ways)."""
    m = metrics.evaluate(scene, physics.measured(scene, tr))
    v = metrics.verdicts(dict(m, **over)) if over else m["verdicts"]
    _margins_agree(v)
    return v, m


def _margins_agree(verdicts):
    """A margin is positive where its verdict holds, negative where it fails
    (0 at the edge), and None where the verdict does not apply; a claim not
    shown may keep its covered span's. ``ok`` says what ``outcome`` says."""
    for k, v in verdicts.items():
        assert v["ok"] == {"holds": True, "fails": False}.get(v["outcome"]), (k, v)
        if v["outcome"] == "does not apply":
            assert v["margin"] is None and v["why"] is None, k
        elif v["outcome"] == "not shown":
            assert v["why"], (k, v)
        else:
            assert np.isfinite(v["margin"]) and (v["margin"] >= 0 if v["ok"] else v["margin"] <= 0), (k, v)


@pytest.fixture(scope="module")
def wall():
    return physics.Scene(scenario.load("arm-wall"))


@pytest.fixture(scope="module")
def rect():
    return physics.Scene(scenario.load("arm-rectangle"))


@pytest.fixture(scope="module")
def bar():
    return physics.Scene(scenario.load("dual-arm-bar"))


# ------------------------------------------------------------ completed ----
def test_completed_holds_inside_D_V_and_fails_where_the_run_left_it_or_diverged(wall):
    s = wall.scenario
    t, q = _still(s)
    V, _ = _judge(wall, _kin(wall, t, q))
    assert V["completed"]["ok"] is True and V["completed"]["first_violation"] is None
    assert V["completed"]["violation_fraction"] == 0.0
    # turn the base until a margin is crossed; the run stops at its first sample there
    path = s.q0 + np.linspace(0, 1.5, 61)[:, None] * np.array([1.0, 0, 0])
    W = s.potential.margins(path)[0]
    k = int(np.argmax(np.any(W <= 0, axis=1)))
    assert k > 0, "the turn crosses no margin"
    term = s.potential.names[int(np.argmin(W[k]))]
    t = np.linspace(0, 1, 61)[:k + 1]
    tr = _kin(wall, t, path[:k + 1], left_domain={"term": term, "time": float(t[k]), "reason": "test"})
    V, _ = _judge(wall, tr)
    assert V["completed"]["ok"] is False and term in V["completed"]["detail"]
    assert V["completed"]["first_violation"] == t[k]
    assert V["completed"]["violation_fraction"] == pytest.approx(1 / (k + 1))
    # a state that stops being finite
    t, q = _still(s)
    Vs = np.linspace(1, 0.5, 11)
    Vs[7:] = np.nan
    V, _ = _judge(wall, _kin(wall, t, q, V=Vs, diverged={"time": float(t[7]), "reason": "test"}))
    assert V["completed"]["ok"] is False and V["completed"]["first_violation"] == t[7]
    assert V["completed"]["violation_fraction"] == pytest.approx(4 / 11)


def test_a_run_that_ends_at_its_first_sample_can_break_a_claim_but_not_keep_one(rect):
    """One state is evidence against a claim judged along the run (the tip
    inside the circle), never for it: what would hold there is not judged."""
    s = rect.scenario
    left = {"time": 0.0, "term": "circle", "reason": "test"}
    inside = np.array([[np.pi / 3, -np.pi / 3, 2.534]])   # link 3 through the circle of Table 2.2
    V, _ = _judge(rect, _kin(rect, np.zeros(1), inside, left_domain=left))
    assert V["completed"]["outcome"] == "fails" and V["contact_free"]["outcome"] == "fails"
    assert V["V_non_increasing"]["outcome"] == "not shown" and V["V_non_increasing"]["detail"].startswith("not judged")
    V, _ = _judge(rect, _kin(rect, np.zeros(1), s.q0[None], left_domain=left))
    for k in ("V_non_increasing", "contact_free"):
        assert V[k]["outcome"] == "not shown" and V[k]["ok"] is None and V[k]["shown_until"] == 0.0, k
        assert "first sample" in V[k]["why"] and V[k]["first_violation"] is None, k
    # the same states over two samples, the run leaving D(V) at the second: the robot's claim is
    # not shown (held until then), the scheme's V is not finite past the exit: it fails
    V, _ = _judge(rect, _kin(rect, np.array([0.0, 0.001]), np.repeat(s.q0[None], 2, axis=0),
                              left_domain=dict(left, time=0.001)))
    assert V["contact_free"]["outcome"] == "not shown" and V["contact_free"]["shown_until"] == 0.001
    assert V["V_non_increasing"]["outcome"] == "fails" and "not finite" in V["V_non_increasing"]["detail"]


# ------------------------------------------------------- reaches_target ----
def test_reaches_target_holds_at_the_target_and_fails_off_it_or_when_the_run_did_not_complete(wall):
    s = wall.scenario
    t, q = _still(s)
    tip = s.robot.point_path(q[-1:], s.controlled_point)[0]
    old = s.target
    try:
        s.target = tip.copy()
        V, m = _judge(wall, _kin(wall, t, q))
        assert V["reaches_target"]["ok"] is True and V["reaches_target"]["value"] == 0.0
        s.target = tip + np.array([0.3, 0.4])                # 0.5 off: ten tolerances
        V, _ = _judge(wall, _kin(wall, t, q))
        assert V["reaches_target"]["ok"] is False and V["reaches_target"]["value"] == pytest.approx(0.5)
        # at the target, but the run left D(V): not reached
        s.target = tip.copy()
        tr = _kin(wall, t, q, left_domain={"term": "W5", "time": 1.0, "reason": "test"})
        V, _ = _judge(wall, tr)
        assert V["reaches_target"]["ok"] is False and V["completed"]["ok"] is False
    finally:
        s.target = old


def test_reaches_target_needs_the_other_arm_on_its_target_too(bar):
    """Chapter 4 claims both arms reach their targets: arm 2's end-effector,
    judged but not attracted, decides too."""
    s = bar.scenario
    t, q = _still(s)
    names = s.robot.point_names
    pts = s.robot.positions(q[-1:])[0]
    old = (s.target, dict(s.other_targets), list(s.attract))
    try:
        s.target = pts[names.index(s.controlled_point)].copy()
        s.attract = [type(a)(**{**a.__dict__, "target": tuple(s.target)}) for a in s.attract]
        s.other_targets = {"arm2_end_effector": pts[names.index("arm2_end_effector")].copy()}
        V, _ = _judge(bar, _kin(bar, t, q))
        assert V["reaches_target"]["ok"] is True
        s.other_targets = {"arm2_end_effector": pts[names.index("arm2_end_effector")] + np.array([0.0, 0.2])}
        V, m = _judge(bar, _kin(bar, t, q))
        assert V["reaches_target"]["ok"] is False and m["final_error"] == 0.0
        assert m["final_errors"]["arm2_end_effector"] == pytest.approx(0.2)
    finally:
        s.target, s.other_targets, s.attract = old[0], old[1], old[2]


# ------------------------------------------------------- time_to_target ----
def test_time_to_target_holds_within_about_the_claimed_time_and_fails_after_it_or_never(wall):
    s = wall.scenario
    t, q = _still(s)
    q[6:, 0] += 0.1                                       # settles from t = 0.6 on
    old = (s.target, s.claimed_time)
    try:
        s.target = s.robot.point_path(q[-1:], s.controlled_point)[0].copy()
        for claimed, ok in ((0.6 / metrics.ABOUT + 1e-9, True), (0.5, True), (0.6 / metrics.ABOUT - 1e-9, False),
                            (None, True)):
            s.claimed_time = claimed
            V, _ = _judge(wall, _kin(wall, t, q))
            assert V["time_to_target"]["ok"] is ok and V["time_to_target"]["value"] == pytest.approx(0.6), claimed
        s.target = s.target + np.array([0.0, 1.0])       # never settles
        s.claimed_time = 1.0
        V, _ = _judge(wall, _kin(wall, t, q))
        assert V["time_to_target"]["ok"] is False and V["time_to_target"]["value"] is None
        assert V["time_to_target"]["detail"].startswith("never")
    finally:
        s.target, s.claimed_time = old


# ------------------------------------------------------ V_non_increasing ----
def test_V_non_increasing_fails_on_a_rise_above_its_running_minimum_and_forgives_round_off(wall):
    s = wall.scenario
    t, q = _still(s, 5)
    V, _ = _judge(wall, _kin(wall, t, q, V=np.array([5.0, 3.0, 3.5, 3.2, 1.0])))
    v = V["V_non_increasing"]
    assert v["ok"] is False and v["value"] == 0.5
    assert v["first_violation"] == t[2] and v["violation_fraction"] == pytest.approx(2 / 5)
    # a rise of 1e-9 of V(0) is the integrator's, not the scheme's
    V, _ = _judge(wall, _kin(wall, t, q, V=np.array([5.0, 3.0, 3.0 + 5e-9, 2.0, 1.0])))
    assert V["V_non_increasing"]["ok"] is True and V["V_non_increasing"]["first_violation"] is None


# --------------------------------------------------------- contact_free ----
def test_contact_free_fails_while_the_tip_is_inside_the_circle(rect):
    s = rect.scenario
    t = np.array([0.0, 1.0, 2.0])
    inside = [np.pi / 3, -np.pi / 3, 2.534]               # link 3 through the circle of Table 2.2
    # (a run through the circle leaves D(V) there: its margin W_circle is negative)
    left = {"time": 1.0, "term": "circle", "reason": "test"}
    V, m = _judge(rect, _kin(rect, t, np.array([s.q0, inside, s.q0]), left_domain=left))
    v = V["contact_free"]
    assert v["ok"] is False and v["value"] < 0 and "circle" in v["detail"]
    assert v["first_violation"] == 1.0 and v["violation_fraction"] == pytest.approx(1 / 3)
    V, _ = _judge(rect, _kin(rect, t, np.array([s.q0] * 3)))
    assert V["contact_free"]["ok"] is True and V["contact_free"]["value"] > 0
    assert V["contact_free"]["first_violation"] is None


# ------------------------------------------------ keeps_intended_contact ----
def test_keeps_intended_contact_holds_on_the_wall_and_fails_once_the_tip_leaves_it(wall, rect):
    s = wall.scenario
    t, q = _still(s, 101)
    V, _ = _judge(wall, _kin(wall, t, q))
    assert V["keeps_intended_contact"]["ok"] is True and V["keeps_intended_contact"]["value"] == 1.0
    # the wall's face is on the tip's right: turning the last link so that the
    # tip moves left by 0.01 (ten times the touching gap) opens the contact
    tip = lambda x: s.robot.point_path(x[None], s.controlled_point)[0]  # noqa: E731
    away = s.q0.copy()
    while tip(s.q0)[0] - tip(away)[0] < 0.01:
        away[2] += np.sign(tip(s.q0 + [0, 0, 1e-3])[0] - tip(s.q0)[0]) * -1e-3
    q[90:] = away                                          # the last 11 samples: off the wall
    V, m = _judge(wall, _kin(wall, t, q))
    v = V["keeps_intended_contact"]
    assert v["ok"] is False and v["value"] == pytest.approx(90 / 101)
    assert v["first_violation"] == t[90] and v["violation_fraction"] == pytest.approx(11 / 101)
    # the arm in the rectangle touches nothing on purpose
    V, _ = _judge(rect, _kin(rect, *_still(rect.scenario)))
    assert V["keeps_intended_contact"]["ok"] is None and V["keeps_intended_contact"]["first_violation"] is None


# --------------------------------------------------------- holds_object ----
def test_holds_object_in_the_reference_is_the_holds_residual(bar):
    """Arm 2 turned about its base by delta moves its tip by 2 r sin(delta/2)
    (r its base-to-tip distance) off the end of the bar that arm 1 carries."""
    s = bar.scenario
    t, q = _still(s, 21)
    V, m = _judge(bar, _kin(bar, t, q))
    assert V["holds_object"]["ok"] is True and V["holds_object"]["value"] < 1e-9
    delta = 0.02
    q[10:, s.robot.coords.index("arm2_theta1")] += delta
    r = np.hypot(4.6 - 6.6, 3 * np.sqrt(3))               # arm 2's base (6.6, 0), its tip (4.6, 5.196)
    V, m = _judge(bar, _kin(bar, t, q))
    v = V["holds_object"]
    assert v["ok"] is False and v["value"] == pytest.approx(2 * r * np.sin(delta / 2), rel=1e-9)
    assert m["holds"]["bar"]["worst_grip"] == "arm2_tip" and "arm2_tip" in v["detail"]
    assert v["first_violation"] == t[10] and v["violation_fraction"] == pytest.approx(11 / 21)
    assert m["holds"]["bar"]["beyond_from"] == t[10]


def test_holds_object_in_physics_reads_the_bar_against_both_grips(bar):
    """The bar moved off both tips by 0.1 sideways, or turned about its centre
    by a (each end then 2 (l/2) sin(a/2) off its tip), is not held; where
    MuJoCo keeps it on the tips, it is."""
    s = bar.scenario
    t, q = _still(s, 11)
    hb = bar.holds[0]
    qpos = bar.qpos_of(q)
    V, m = _judge(bar, _phys(bar, t, q, qpos=qpos))
    assert V["holds_object"]["ok"] is True and V["holds_object"]["value"] < 1e-9
    moved = qpos.copy()
    moved[4:, hb.qadr[1]] += 0.1
    V, m = _judge(bar, _phys(bar, t, q, qpos=moved))
    assert V["holds_object"]["ok"] is False and V["holds_object"]["value"] == pytest.approx(0.1)
    assert m["holds"]["bar"]["grip_errors_max"] == pytest.approx({"arm1_tip": 0.1, "arm2_tip": 0.1})
    assert V["holds_object"]["first_violation"] == t[4]
    turned = qpos.copy()
    a = 0.1
    turned[:, hb.qadr[2]] += a
    V, m = _judge(bar, _phys(bar, t, q, qpos=turned))
    assert V["holds_object"]["value"] == pytest.approx(2 * 1.3 * np.sin(a / 2))
    assert V["holds_object"]["ok"] is False and V["holds_object"]["violation_fraction"] == 1.0


def test_holds_object_does_not_apply_where_nothing_is_held(wall):
    V, _ = _judge(wall, _kin(wall, *_still(wall.scenario)))
    assert V["holds_object"] == {"ok": None, "outcome": "does not apply", "value": None, "detail": "nothing held",
                                 "why": None, "shown_until": None, "margin": None,
                                 "first_violation": None, "violation_fraction": None}


# ---------------------------------------------------------- u_converged ----
def test_u_converged_fails_for_a_u_held_constant_and_holds_for_a_decaying_one(wall):
    s = wall.scenario
    t, q = _still(s, 101)
    const = np.ones((101, len(s.v0)))
    V, _ = _judge(wall, _kin(wall, t, q, u=const))
    assert V["u_converged"]["ok"] is False and V["u_converged"]["value"] == 1.0
    decaying = np.exp(-10 * t)[:, None] * const            # e^-9 of its peak over the last tenth
    V, _ = _judge(wall, _kin(wall, t, q, u=decaying))
    assert V["u_converged"]["ok"] is True and V["u_converged"]["value"] == pytest.approx(np.exp(-9))
    # decayed, but the run left D(V): not converged
    V, _ = _judge(wall, _kin(wall, t, q, u=decaying, left_domain={"term": "W5", "time": 1.0, "reason": "test"}))
    assert V["u_converged"]["ok"] is False


# --------------------------------------------------------- no_side_slip ----
def _platform_moving(scene, n=11):
    """The platform at its initial state, its velocity coordinates at their
    initial values: (t, q, v, the rates A(q) v they imply, the heading)."""
    s = scene.scenario
    t, q = _still(s, n)
    v = np.repeat(s.v0[None], n, axis=0)
    implied = np.matmul(s.robot.A(q), v[:, :, None])[:, :, 0]
    return t, q, v, implied, q[:, s.robot.coords.index(s.robot.platform[2])]


def test_no_side_slip_fails_for_a_chassis_pushed_sideways():
    scene = physics.Scene(scenario.load("diffdrive-1"))
    s = scene.scenario
    ix, iy = (s.robot.coords.index(c) for c in s.robot.platform[:2])
    t, q, v, implied, th = _platform_moving(scene)
    speed = np.hypot(implied[:, ix], implied[:, iy])
    V, m = _judge(scene, _phys(scene, t, q, v, qdot=implied))
    assert V["no_side_slip"]["ok"] is True and V["no_side_slip"]["value"] < 1e-9 * speed.max()
    # pushed across its heading at 5 % of its speed from sample 6 on
    w = 0.05 * speed.max()
    pushed = implied.copy()
    pushed[6:, ix] += -w * np.sin(th[6:])
    pushed[6:, iy] += w * np.cos(th[6:])
    V, m = _judge(scene, _phys(scene, t, q, v, qdot=pushed))
    assert V["no_side_slip"]["ok"] is False and V["no_side_slip"]["value"] == pytest.approx(w)
    assert V["no_side_slip"]["first_violation"] == t[6] and V["no_side_slip"]["violation_fraction"] == \
        pytest.approx(5 / 11)
    # the kinematic reference moves by A(q) v exactly
    V, _ = _judge(scene, _kin(scene, t, q, v=v))
    assert V["no_side_slip"]["ok"] is True
    # an arm has no platform
    wall = physics.Scene(scenario.load("arm-wall"))
    V, _ = _judge(wall, _kin(wall, *_still(wall.scenario)))
    assert V["no_side_slip"]["ok"] is None and V["no_side_slip"]["first_violation"] is None


# -------------------------------------------------------- stays_upright ----
def _tilted(scene, qpos, angle):
    """qpos with every free chassis rolled about its own x axis by ``angle``."""
    out = qpos.copy()
    for a in scene.coords.free_quat:
        w, x, y, z = out[:, a].copy(), out[:, a + 1].copy(), out[:, a + 2].copy(), out[:, a + 3].copy()
        c, sn = np.cos(angle / 2), np.sin(angle / 2)          # q * (c, sn, 0, 0)
        out[:, a], out[:, a + 1] = w * c - x * sn, x * c + w * sn
        out[:, a + 2], out[:, a + 3] = y * c + z * sn, z * c - y * sn
    return out


def test_stays_upright_fails_for_a_chassis_tilted_past_the_threshold():
    scene = physics.Scene(scenario.load("diffdrive-1", "wheeled"))
    t, q, v, implied, _ = _platform_moving(scene)
    level = scene.qpos_of(q)
    for angle, ok in ((0.1, True), (metrics.TIPPED + 0.1, False)):
        qpos = level.copy()
        qpos[5:] = _tilted(scene, level[5:], angle)
        tilt = physics.tilt_of(scene, qpos)
        np.testing.assert_allclose(tilt, np.where(np.arange(11) >= 5, angle, 0.0), atol=1e-7)
        V, m = _judge(scene, _phys(scene, t, q, v, qpos=qpos, qdot=implied, platform_tilt=tilt))
        assert V["stays_upright"]["ok"] is ok and V["stays_upright"]["value"] == pytest.approx(angle)
        assert V["stays_upright"]["first_violation"] == (None if ok else t[5])
    # the thesis's planar base cannot tilt
    planar = physics.Scene(scenario.load("diffdrive-1"))
    t, q, v, implied, _ = _platform_moving(planar)
    V, _ = _judge(planar, _phys(planar, t, q, v, qdot=implied))
    assert V["stays_upright"]["ok"] is None and V["stays_upright"]["first_violation"] is None


def test_the_loops_recorded_tilt_is_the_chassis_quaternions():
    s = scenario.load("diffdrive-1", "wheeled")
    scene = physics.Scene(s)
    tr = physics.simulate(s, 0.05, scene)
    np.testing.assert_allclose(tr.physics.platform_tilt, physics.tilt_of(scene, tr.physics.qpos), atol=1e-12)


# ---------------------------------------------------- along the run -------
def test_the_masks_of_a_run_are_its_verdicts_sample_by_sample(bar):
    """On any run, a strict verdict judged along the run fails exactly where
    some sample of its mask is set, and the mask gives its numbers."""
    s = bar.scenario
    t, q = _still(s, 21)
    q[10:, s.robot.coords.index("arm2_theta1")] += 0.02
    tr = _kin(bar, t, q)
    V, m = _judge(bar, tr)
    assert set(tr.violations) == {c.name for c in claims.BUILTIN if c.along and V[c.name]["ok"] is not None}
    for k, mask in tr.violations.items():
        assert mask.shape == t.shape and mask.dtype == bool
        assert V[k]["violation_fraction"] == mask.mean()
        assert V[k]["first_violation"] == (t[np.argmax(mask)] if mask.any() else None)
        if k != "keeps_intended_contact":                  # (kept if touching 99 % of the run)
            assert V[k]["ok"] is (not mask.any()), k
    for k in {c.name for c in claims.BUILTIN if not c.along}:
        assert V[k]["first_violation"] is None and V[k]["violation_fraction"] is None


def test_a_margin_is_the_deciding_number_against_its_threshold(wall, rect):
    """The margins descend to the verdicts' edges: the target's error against
    the tolerance, the least clearance itself, V's rise against V_RISE_TOL."""
    s = rect.scenario
    t, q = _still(s)
    v, m = _judge(rect, _kin(rect, t, q))
    assert v["reaches_target"]["margin"] == pytest.approx((m["tolerance"] - m["final_error"]) / m["tolerance"])
    assert v["contact_free"]["margin"] == metrics.least_clearance(m)[1]
    V = np.ones(len(t))
    V[5] += 3 * metrics.V_RISE_TOL                              # a rise of three times the threshold
    v, _ = _judge(rect, _kin(rect, t, q, V=V))
    assert v["V_non_increasing"]["ok"] is False
    assert v["V_non_increasing"]["margin"] == pytest.approx(-2.0)
    # a run cut short: completed's margin is below minus the share of the span not run
    v, _ = _judge(wall, _kin(wall, t, q, left_domain={"time": 0.5, "term": "W1", "reason": "test"}),
                  completed=False, time_end=0.5, duration=2.0)
    assert v["completed"]["margin"] <= -0.75


# ----------------------------------------------------------- recovers ----
def test_recovers_holds_where_the_error_settles_after_the_last_disturbance_and_fails_where_not(wall):
    """A disturbance ending at t = 0.3 of a run on its target: back within the
    tolerance at once (it never left: 0 to recover, margin 1); off the target
    to the end, it fails with the final error's margin, negative."""
    s = wall.scenario
    t, q = _still(s)
    shaken = {"disturbances": {"applied": True, "last_end": 0.3, "entries": []}}
    old = s.target
    try:
        s.target = s.robot.point_path(q[-1:], s.controlled_point)[0].copy()
        V, _ = _judge(wall, _kin(wall, t, q), **shaken)
        v = V["recovers"]
        assert v["outcome"] == "holds" and v["value"] == 0.0 and v["margin"] == pytest.approx(1.0)
        s.target = s.target + np.array([0.0, 2 * s.tolerance])
        V, _ = _judge(wall, _kin(wall, t, q), **shaken)
        v = V["recovers"]
        assert v["outcome"] == "fails" and v["margin"] == pytest.approx(-1.0)
        # undisturbed: it does not apply
        V, _ = _judge(wall, _kin(wall, t, q))
        assert V["recovers"]["outcome"] == "does not apply" and V["recovers"]["margin"] is None
        # on the target again, but the run ended early (left D(V) at 0.5): it did not recover, it fails
        s.target = s.robot.point_path(q[-1:], s.controlled_point)[0].copy()
        V, _ = _judge(wall, _kin(wall, t[:6], q[:6], left_domain={"term": "W5", "time": 0.5, "reason": "test"}),
                      **shaken)
        assert V["recovers"]["outcome"] == "fails" and V["recovers"]["margin"] < 0
        # a disturbed reference whose integrator gave up: undecided, as every verdict that hangs on it
        V, _ = _judge(wall, _kin(wall, t, q, diverged={"time": 1.0, "reason": "test", "gave_up": True}), **shaken)
        assert V["recovers"]["outcome"] == "not shown" and V["recovers"]["detail"].startswith("undecided")
    finally:
        s.target = old


# ------------------------------------------------ a run that ended early ----
LEFT = {"term": "W5", "time": 0.5, "reason": "test"}


def test_the_robots_claims_kept_until_a_run_ended_early_are_not_shown_and_broken_ones_fail(rect):
    """The arm still, the run leaving D(V) at t = 0.5 of its 1: contact_free
    held until then, not over the run: not shown, with when and why. A
    collision before the end fails it. The same run carried on to its end
    by a fallback is judged over the whole run: it holds."""
    s = rect.scenario
    t, q = _still(s)
    V, m = _judge(rect, _kin(rect, t[:6], q[:6], left_domain=LEFT))
    v = V["contact_free"]
    assert v["outcome"] == "not shown" and v["ok"] is None and v["shown_until"] == 0.5
    assert "left D(V), W5" in v["why"] and v["detail"].startswith("not shown: held until t = 0.5")
    assert v["margin"] == pytest.approx(metrics.least_clearance(m)[1]) and v["margin"] > 0
    inside = q[:6].copy()
    inside[2] = [np.pi / 3, -np.pi / 3, 2.534]          # link 3 through the circle of Table 2.2
    V, _ = _judge(rect, _kin(rect, t[:6], inside, left_domain=LEFT))
    assert V["contact_free"]["outcome"] == "fails" and V["contact_free"]["first_violation"] == t[2]
    carried = {"kind": "brake", "time": 0.5, "why": "left D(V), W5", "left": True}
    V, _ = _judge(rect, _kin(rect, t, q, left_domain=LEFT, fallback=carried))
    assert V["contact_free"]["outcome"] == "holds"
    # the scheme's own claims still fail at the exit
    assert V["completed"]["outcome"] == "fails" and "brake fallback" in V["completed"]["detail"]
    assert V["V_non_increasing"]["outcome"] == "fails" and V["u_converged"]["outcome"] == "fails"
    # diverged under the fallback: cut there
    V, _ = _judge(rect, _kin(rect, t[:9], q[:9], left_domain=LEFT, fallback=carried,
                             diverged={"time": 0.8, "reason": "test"}))
    assert V["contact_free"]["outcome"] == "not shown" and V["contact_free"]["shown_until"] == 0.8


def test_under_a_fallback_V_is_judged_over_the_controllers_own_run(rect):
    """The law gave no usable u at t = 0.5 and the brake carried the run on:
    V rising after that is the brake's, not the controller's: V's claim is
    not shown (it did not rise until then), its largest rise the one before."""
    s = rect.scenario
    t, q = _still(s)
    V = np.linspace(1, 0.5, 11)
    V[8:] = [0.9, 1.2, 1.5]                          # rising after the hand-over at t = 0.5
    gone = {"kind": "brake", "time": 0.5, "why": "no usable u: test", "left": False}
    v, m = _judge(rect, _kin(rect, t, q, V=V, fallback=gone))
    assert v["V_non_increasing"]["outcome"] == "not shown" and v["V_non_increasing"]["shown_until"] == 0.5
    assert m["V_max_increase"] == 0.0 and v["V_non_increasing"]["first_violation"] is None
    assert v["completed"]["outcome"] == "fails" and v["contact_free"]["outcome"] == "holds"


def test_an_intended_contact_open_too_long_before_the_end_fails_else_it_is_not_shown(wall):
    """A run of 10 ended at t = 0.5: open 10 % of that (0.05) is less than
    1 - KEPT of 10 (0.1), so it may yet be kept; open half of it (0.25) is not."""
    s = wall.scenario
    t, q = _still(s)
    V, m = _judge(wall, _kin(wall, t[:6], q[:6], left_domain=LEFT))
    assert V["keeps_intended_contact"]["outcome"] == "not shown"
    pair = next(iter(m["intended_contacts"]))
    for share, outcome in ((0.9, "not shown"), (0.5, "fails")):
        V, _ = _judge(wall, _kin(wall, t[:6], q[:6], left_domain=LEFT), duration=10.0,
                      intended_contacts={pair: {"max_gap": 0.01, "touching_fraction": share}})
        assert V["keeps_intended_contact"]["outcome"] == outcome, share


def test_a_grip_a_slip_and_a_tilt_before_the_end_fail_and_kept_ones_are_not_shown(bar):
    t, q = _still(bar.scenario)
    V, m = _judge(bar, _kin(bar, t[:6], q[:6], left_domain=LEFT))
    assert V["holds_object"]["outcome"] == "not shown" and V["holds_object"]["shown_until"] == 0.5
    lost = {n: dict(h, grip_error_max=2 * h["tolerance"], beyond_from=0.2, beyond_fraction=0.5)
            for n, h in m["holds"].items()}
    V, _ = _judge(bar, _kin(bar, t[:6], q[:6], left_domain=LEFT), holds=lost)
    assert V["holds_object"]["outcome"] == "fails"
    planar = physics.Scene(scenario.load("diffdrive-1"))
    t, q = _still(planar.scenario)
    tr = _kin(planar, t[:6], q[:6], left_domain=LEFT)
    slid = {"lateral_slip_max": 0.5, "platform_speed_max": 1.0}
    tipped = {"platform_can_tilt": True, "platform_tipped": True, "platform_tilt_max": 1.0,
              "platform_tipped_time": 0.3}
    kept = {"platform_can_tilt": True, "platform_tipped": False, "platform_tilt_max": 0.01}
    V, _ = _judge(planar, tr, **slid, **tipped)
    assert V["no_side_slip"]["outcome"] == "fails" and V["stays_upright"]["outcome"] == "fails"
    V, _ = _judge(planar, tr, **kept)
    assert V["no_side_slip"]["outcome"] == "not shown" and V["stays_upright"]["outcome"] == "not shown"


def test_a_run_of_one_sample_keeps_no_claim_along_the_run_even_completed(wall):
    """A duration shorter than half a step: one sample, no exit; one state
    keeps no claim judged along the run."""
    s = wall.scenario
    V, _ = _judge(wall, _kin(wall, np.zeros(1), s.q0[None]))
    for k in ("completed", "V_non_increasing", "contact_free", "keeps_intended_contact"):
        assert V[k]["outcome"] == "not shown" and "one sample" in V[k]["why"], k


def test_the_schemes_claims_fail_where_its_run_ended_early(wall):
    """On its target from the start, the run leaving D(V) at t = 0.5: a
    settling time before the exit is no evidence (time_to_target fails, as
    reaches_target does), V is not finite past the exit (it fails); where
    only the law gave no usable u, V's claim is not shown."""
    s = wall.scenario
    t, q = _still(s)
    old = (s.target, s.claimed_time)
    try:
        s.target = s.robot.point_path(q[-1:], s.controlled_point)[0].copy()
        s.claimed_time = 1.0
        V, _ = _judge(wall, _kin(wall, t, q))
        assert V["time_to_target"]["outcome"] == "holds" and V["V_non_increasing"]["outcome"] == "holds"
        V, m = _judge(wall, _kin(wall, t[:6], q[:6], left_domain=LEFT))
        assert m["convergence_time"] == 0.0
        for k in ("reaches_target", "time_to_target", "V_non_increasing", "u_converged"):
            assert V[k]["outcome"] == "fails" and V[k]["margin"] <= 0, k
            assert V[k]["detail"].startswith("the controller's run ended at t = 0.5 (left D(V), W5)"), k
        undefined = {"time": 0.5, "reason": "the CBF-QP has no solution", "undefined": True}
        V, _ = _judge(wall, _kin(wall, t[:6], q[:6], diverged=undefined))
        v = V["V_non_increasing"]
        assert v["outcome"] == "not shown" and "no usable u" in v["why"] and v["shown_until"] == 0.5
        assert V["time_to_target"]["outcome"] == "fails" and V["completed"]["outcome"] == "fails"
    finally:
        s.target, s.claimed_time = old
