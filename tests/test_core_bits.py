"""The core gives the numbers stored in tests/data/core_bits.npz (written by
tests/core_bits.py): every built-in in every variant, the controller, the
margins, P and its derivatives, the reference's right-hand side and its
Jacobian, the points, and short runs in both engines.

This test pins numbers against an unnoticed change; it does not prove them.
What proves them: tests/test_potential.py (grad P and the Hessian against
finite differences), tests/test_core.py (the batched and one-state
controller alike, dV/dt = -alpha |v|^2), tests/test_kinematic.py (the
reference against a second integrator and its Jacobian against finite
differences), tests/test_physics.py and tests/test_actuation.py (the closed
loop against MuJoCo's own accelerations).

Bits are a contract on one machine only (a rerun gives the same bits:
tests/test_actuation.py, tests/test_disturbance.py, tests/test_sweep.py).
numba compiles for the host CPU and NumPy and MuJoCo choose their SIMD
kernels by CPU at run time, so another x86 CPU may round differently. Each
number is therefore compared within a tolerance derived for its case:

* an evaluation at a state (u, V, the margins, P and its derivatives, the
  right-hand side and its Jacobian, the points) is a closed form of at most
  about 10^3 floating-point operations, each rounding by eps / 2 at most, so
  it is within ``EVAL`` = 10^3 eps of its array's largest magnitude;
* a run amplifies a rounding as it goes: each run is compared within
  ``AMPLIFIED`` = 10^3 times how far the same run moves here when its initial
  state moves by ``NUDGE`` = 4 eps (each of its 300 steps rounds once more
  than a nudge at its start: 10^3 covers them), and at least ``EVAL``. A
  run that tips over (carlike-2/wheeled) amplifies the nudge, and its
  tolerance with it, to about 1e-10.

On the machine that wrote the file the stored numbers are met exactly. CI
runs this test a second time with numba compiling for a generic x86-64 and
NumPy's dispatched SIMD kernels off (.ci/run)."""

from pathlib import Path

import numpy as np
import pytest

from core_bits import RUNS, outputs, runs
from lyapmj.studies import experiment
from lyapmj.scenarios import scenario

STORED = np.load(Path(__file__).parent / "data" / "core_bits.npz")
EPS = np.finfo(float).eps
EVAL = 1e3 * EPS
NUDGE = 4 * EPS
AMPLIFIED = 1e3


def _stored(prefix):
    return {k[len(prefix):]: STORED[k] for k in STORED.files if k.startswith(prefix)}


def test_every_case_is_stored():
    """A case dropped from the file (or a built-in added without it) fails here."""
    cases = {"/".join(c) for c in experiment.all_cases()}
    assert {k.rsplit("/", 1)[0] for k in STORED.files if k.count("/") == 2} == cases
    assert len(cases) == len(experiment.all_cases()) >= 15


def _close(now, want, tol, key):
    assert now.shape == want.shape, f"{key}: shape {now.shape}, stored {want.shape}"
    fin = np.isfinite(want)
    assert np.array_equal(np.isfinite(now), fin) and np.array_equal(now[~fin], want[~fin]), f"{key}: not finite alike"
    gap = float(np.max(np.abs(now[fin] - want[fin]), initial=0.0))
    assert gap <= tol, f"{key}: differs by {gap:.3g} > {tol:.3g}"


@pytest.mark.parametrize("case", experiment.all_cases(), ids="/".join)
def test_the_core_gives_the_stored_numbers(case):
    s = scenario.load(*case)
    now = outputs(s)
    prefix = "/".join(case) + "/"
    stored = _stored(prefix)
    assert sorted(now) == sorted(stored)
    nudged = None
    for key, want in stored.items():
        scale = float(np.max(np.abs(want[np.isfinite(want)]), initial=0.0))
        tol = EVAL * scale
        if key in RUNS and not np.array_equal(now[key], want):
            if nudged is None:                      # only where the bits differ: a run costs
                nudged = runs(s, s.q0 + NUDGE * np.maximum(np.abs(s.q0), 1.0))
            if nudged[key].shape == now[key].shape:
                tol = max(tol, AMPLIFIED * float(np.max(np.abs(nudged[key] - now[key]), initial=0.0)))
        _close(now[key], want, tol, prefix + key)
