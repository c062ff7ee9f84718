"""physics.outside_domain: once the state leaves D(V) (or the law gives no
usable u) the robot is driven by the declared fallback to the end of the
run: BRAKE u = -alpha v, HOLD u = 0 (the servos then keep the velocity: the
robot coasts), from the velocities the controller sees; STOP ends the run
there. The same in a batch as alone."""

import numpy as np
import pytest

from lyapmj.judge import metrics
from lyapmj import physics
from lyapmj.scenarios import scenario


def _delayed(kind, **more):
    # one step of observation delay: arm-wall leaves D(V) at t = 0.572 (W5)
    return scenario.load("arm-wall", changes={"physics.obs_delay": 1, "physics.outside_domain": kind, **more})


@pytest.mark.parametrize("kind", ["brake", "hold"])
def test_past_the_exit_the_fallback_computes_u_from_the_velocities_seen(kind):
    s = _delayed(kind)
    tr = physics.simulate(s, 2.0)
    fb = tr.fallback
    assert fb["kind"] == kind and fb["left"] and fb["why"] == "left D(V), W5" and 0.55 < fb["time"] < 0.6
    assert tr.left_domain["term"] == "W5" and tr.diverged is None and tr.t[-1] == pytest.approx(2.0)
    k = int(np.flatnonzero(tr.t == fb["time"])[0])
    assert np.any(tr.W[k] <= 0) and np.all(tr.W[k - 1] > 0)            # the first sample outside D(V)
    seen = tr.v[k - 1:-1]                                              # one step late: the state before
    want = -s.controller.alpha * seen if kind == "brake" else np.zeros_like(seen)
    np.testing.assert_array_equal(tr.physics.computed_u[k:], want)
    before = physics.simulate(_delayed("stop"), 2.0)
    np.testing.assert_array_equal(before.q, tr.q[:k + 1])              # the same run up to the exit
    assert before.t[-1] == tr.t[k]


def test_stop_ends_the_run_at_the_exit_and_the_verdicts_read_each_way():
    stop, brake = (physics.Scene(_delayed(k)) for k in ("stop", "brake"))
    for scene, covered in ((stop, False), (brake, True)):
        tr = physics.simulate(scene.scenario, 2.0, scene)
        m = metrics.evaluate(scene, physics.measured(scene, tr), duration=2.0)
        V = m["verdicts"]
        assert V["completed"]["outcome"] == "fails" and V["V_non_increasing"]["outcome"] == "fails"
        assert V["contact_free"]["outcome"] == ("holds" if covered else "not shown")
        assert (m["fallback"] is not None) == covered and (tr.t[-1] == pytest.approx(2.0)) == covered


def test_a_batch_runs_the_fallback_as_each_run_alone():
    a, b = _delayed("brake"), _delayed("hold", **{"gains.alpha.theta1_dot": 6.0})
    together = physics.simulate_batch([a, b], 1.5)
    for s, tr in zip((a, b), together):
        alone = physics.simulate(s, 1.5)
        np.testing.assert_array_equal(tr.q, alone.q)
        np.testing.assert_array_equal(tr.physics.computed_u, alone.physics.computed_u)
        assert tr.fallback == alone.fallback and tr.fallback is not None
