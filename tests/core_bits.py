"""The core's numbers on every built-in, to pin them across a rewrite of the kernels.

    python tests/core_bits.py tests/data/core_bits.npz

writes, for every built-in scenario in every variant, what the core computes
at a few states drawn near q0 (u, V, G, W, P, A of the batched and the
one-state controller; W and grad W; P, grad P and the Hessian of P; the
reference's right-hand side and its Jacobian; every point and its Jacobian),
a short kinematic reference and a short physics run. tests/test_core_bits.py
checks that today's kernels give these bits; a change of the scheme's
numbers (not of how they are computed) regenerates the file."""

from __future__ import annotations

import copy
import sys

import numpy as np

from lyapmj import core, physics
from lyapmj.studies import experiment
from lyapmj.reference import integrate as kinematic
from lyapmj.scenarios import scenario

STATES = 8
DURATION = 0.3


def states(s, rng):
    """q near q0 with every margin > 0 (the first STATES of rounds of 256
    draws), and v near v0."""
    qs = np.empty((0, len(s.q0)))
    while len(qs) < STATES:
        q = s.q0 + 0.02 * rng.standard_normal((256, len(s.q0)))
        qs = np.concatenate([qs, q[np.all(s.potential.values(q) > 0, axis=1)]])
    return qs[:STATES], s.v0 + 0.1 * rng.standard_normal((STATES, len(s.v0)))


def outputs(s) -> dict:
    """Every number the core gives at this scenario's states, by name."""
    rng = np.random.default_rng(7)
    c, pot, tab = s.controller, s.potential, s.controller.tables
    Q, Vl = states(s, rng)
    out = {"q": Q, "v": Vl}
    out.update({f"control.{k}": x for k, x in c.evaluate(Q, Vl).items()})
    out["u_one"] = np.array([c.u_one(q, v) for q, v in zip(Q, Vl)])
    out["margins.W"], out["margins.dW"] = pot.margins(Q)
    out["values"] = pot.values(Q)
    out["attraction.F"], out["attraction.gF"] = pot.attraction(Q)
    out["potential.P"], out["potential.gP"], out["potential.W"] = pot.evaluate(Q)
    out["hessian.P"], out["hessian.gP"], out["hessian.HP"] = pot.hessian(Q)
    pos, jac, A, _, _ = core.geometry(tab, Q)
    out["points.pos"], out["points.jac"], out["points.A"] = pos, jac, A
    rhs, jacs = [], []
    for q, v in zip(Q, Vl):
        mode = kinematic.sign_modes(c, v)
        z = np.concatenate([q, kinematic.to_state(mode, v)])
        dz, u, W = np.empty_like(z), np.empty(len(v)), np.empty(tab.m)
        core.rhs_one(tab.F, tab.I, mode, z, dz, u, W, core.rhs_scratch(tab))
        J = np.empty((len(z), len(z)))
        kinematic._jac_one(tab.F, tab.I, mode, z, J)
        rhs.append(dz)
        jacs.append(J)
    out["rhs"], out["rhs_jacobian"] = np.array(rhs), np.array(jacs)
    out.update(runs(s))
    return out


RUNS = tuple(f"{e}.{k}" for e in ("kinematic", "physics") for k in ("t", "q", "v", "V"))


def runs(s, q0=None) -> dict:
    """A short kinematic reference and a short physics run from q0 (default:
    the scenario's), every tenth sample and the last, by name (``RUNS``)."""
    if q0 is not None:
        s = copy.copy(s)
        s.q0 = q0
    out = {}
    for engine, run in (("kinematic", kinematic.integrate(s.controller, s.q0, s.v0, DURATION)),
                        ("physics", physics.simulate(s, DURATION))):
        every = np.r_[0:len(run.t):10, len(run.t) - 1]      # a run's bits, every tenth sample and its last
        for k in ("t", "q", "v", "V"):
            out[f"{engine}.{k}"] = getattr(run, k)[every]
    return out


def all_outputs() -> dict:
    return {f"{name}/{variant}/{k}": x for name, variant in experiment.all_cases()
            for k, x in outputs(scenario.load(name, variant)).items()}


if __name__ == "__main__":
    np.savez_compressed(sys.argv[1], **all_outputs())
