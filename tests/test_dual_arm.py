"""Chapter 4: the reconstruction puts both tips on the bar's ends, the bar
closes the chain in MuJoCo, and what it costs is measured, never assumed."""

import numpy as np
import pytest

from lyapmj.studies import experiment
from lyapmj import physics
from lyapmj.scenarios import scenario
from lyapmj.claims import registry as claims
from test_potential import fd_grad

BAR_ENDS = np.array([[2.0, 5.196], [4.6, 5.196]])       # Table 4.1's x1, x2 and x3, x4


def test_reconstructed_angles_and_d_put_the_tips_on_the_bar_ends():
    s = scenario.load("dual-arm-bar")
    pts = s.robot.points(s.q0[None])[0][0]
    names = s.robot.point_names
    tips = pts[[names.index("arm1_tip"), names.index("arm2_tip")]]
    # Table 4.1 prints 5.196 for 3 sqrt(3): agree to its three decimals
    np.testing.assert_allclose(tips, BAR_ENDS, atol=5e-4)
    assert tips[1, 0] - tips[0, 0] == pytest.approx(2.6)      # l of Table 4.1


def test_mujoco_puts_the_bar_ends_on_the_tips_at_t0():
    s = scenario.load("dual-arm-bar")
    sc = physics.Scene(s)
    d = sc.data_at(s.q0)
    for end, tip in (("bar_end1", "arm1_tip"), ("bar_end2", "arm2_tip")):
        np.testing.assert_allclose(d.site(end).xpos, d.site(tip).xpos, atol=1e-12)
    # the kinematic placement of the bar (the thesis's assumption) agrees at t = 0
    np.testing.assert_allclose(sc.qpos_of(s.q0)[0], d.qpos, atol=1e-12)


def test_the_bar_margin_gradient_matches_finite_differences():
    s = scenario.load("dual-arm-bar", "cooperative")
    rng = np.random.default_rng(0)
    q = s.q0 + 0.002 * rng.standard_normal((6, len(s.q0)))    # stay inside the 0.05 tube
    W, dW = s.potential.margins(q)
    assert np.all(W > 0)
    np.testing.assert_allclose(dW, fd_grad(lambda x: s.potential.margins(x)[0], q), atol=1e-7)
    _, g, _ = s.potential.evaluate(q)
    fd = fd_grad(lambda x: s.potential.evaluate(x)[0], q)
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())


@pytest.fixture(scope="module")
def both():
    return {v: experiment.run("dual-arm-bar", variant=v, duration=2.0, search=False).metrics
            for v in ("thesis", "cooperative")}


def test_the_thesis_scheme_does_not_keep_the_bar(both):
    k, p = both["thesis"]["kinematic"], both["thesis"]["physics"]
    assert k["holds"]["bar"]["residual_max"] > 0.1                         # arm 2 is not driven along
    assert p["equality_violation_max"] > 0.01                  # measured, not assumed zero
    # (how much force the chain carries is judged against the cooperative variant below)
    # reported for the two arms; it discriminates only over the full run (0.88 at
    # 20 units), not over these 2, so the force above is what this test judges
    assert "actuators_opposed_fraction" in p and set(p["actuator_work"]) == {"arm1", "arm2"}


def test_the_cooperative_variant_keeps_it_with_less_force(both):
    t, c = both["thesis"], both["cooperative"]
    for engine in ("kinematic", "physics"):
        assert c[engine]["holds"]["bar"]["residual_max"] < 0.05             # the margin's radius
        assert c[engine]["holds"]["bar"]["residual_max"] < t[engine]["holds"]["bar"]["residual_max"] / 10
    assert c["physics"]["constraint_force_max"] < t["physics"]["constraint_force_max"]
    assert c["physics"]["equality_violation_max"] < t["physics"]["equality_violation_max"] / 10
    assert c["physics"]["holds"]["bar"]["tilt_max"] < 0.01 and c["physics"]["holds"]["bar"]["body_tilt_max"] < 0.01


def test_the_contact_free_verdict_names_the_closest_pair_that_is_not_held(both):
    """The tips hold the bar (negative distance by design): the verdict's
    number is the least clearance of every other pair."""
    from lyapmj.output.report import verdict_rows
    for m in both["thesis"].values():
        held = set(m["intended_contacts"])
        assert held == {"arm1_link3|bar", "arm2_link3|bar"}
        free = {p: d for p, d in m["min_clearance"].items() if p not in held}
        pair, d = min(free.items(), key=lambda kv: kv[1])
        cell = verdict_rows(m)["contact-free"]
        assert cell.startswith("yes") and pair in cell and f"{d:.3g}" in cell


def test_touching_is_not_holding(both):
    """The thesis's V does not drive arm 2 along with the bar: in physics both
    tips keep touching it while the bar slides out of their grips. The
    contact verdict says touching; the verdict that the bar is held reads the
    grips, and says no."""
    p = both["thesis"]["physics"]
    assert p["verdicts"]["keeps_intended_contact"]["ok"] is True
    h = p["verdicts"]["holds_object"]
    assert h["ok"] is False and h["value"] > p["holds"]["bar"]["tolerance"]
    assert h["first_violation"] is not None and h["violation_fraction"] > 0.5
    # MuJoCo's own measure of the same grips: each connect row is a component of a grip's gap
    assert p["holds"]["bar"]["equality_violation_max"] <= h["value"] * (1 + 1e-9) + 1e-3
    assert both["thesis"]["kinematic"]["verdicts"]["holds_object"]["ok"] is False
    # the video's caption and the claims matrix say so
    from lyapmj.output import render, report
    assert "held-" in render.verdict_caption(p).split() and "contact+" in render.verdict_caption(p).split()
    cols, rows = report.claims_matrix(list(both["thesis"].values()))
    at = [label for label, _ in cols].index(claims.BY_NAME["holds_object"].words.claim)
    assert [mark for mark, _, _ in rows[0][3][at]] == ["no", "no"]


def test_the_cooperative_variant_holds_the_bar_in_both_engines(both):
    for m in both["cooperative"].values():
        h = m["verdicts"]["holds_object"]
        assert h["ok"] is True and h["first_violation"] is None and h["violation_fraction"] == 0.0
