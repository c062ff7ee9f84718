"""A positive control: where theory says the scheme works, the judge must say
so in both engines. Every thesis scenario fails some verdict; this one shows
that a pass is possible and is recognised."""

from pathlib import Path

import pytest

from lyapmj.studies import experiment

CONTROL = Path(__file__).parent / "data" / "positive-control.toml"


@pytest.fixture(scope="module")
def result():
    return experiment.run(str(CONTROL))


@pytest.mark.parametrize("engine", ["kinematic", "physics"])
def test_reaches_the_target_with_V_decreasing_and_no_contact(result, engine):
    m = result.metrics[engine]
    assert m["completed"] and m["left_domain"] is None and m["diverged"] is None
    assert m["target_reached"] and m["final_error"] < 0.2 * m["tolerance"]
    assert 0 < m["convergence_time"] < 8
    assert m["V_monotone"] and m["V_final"] < 1e-3 * m["V_initial"]
    assert m["contact_free"] and min(m["min_clearance"].values()) > 0
    assert m["u_converged"]


def test_physics_follows_the_reference(result):
    m = result.metrics["physics"]
    assert m["max_deviation_from_kinematic"] < 2e-3
    assert m["accel_tracking_error"] < 2e-3
    k = result.metrics["kinematic"]
    assert abs(m["convergence_time"] - k["convergence_time"]) < 0.05
