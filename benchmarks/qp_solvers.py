"""Which QP solver the CBF-QP uses, measured (not a test).

    pip install qpsolvers proxsuite osqp clarabel quadprog daqp
    python benchmarks/qp_solvers.py [--states 200]

The problems are the CBF-QP's own: at random states in D(V) of the arm
scenes, with random velocities, minimise |u - u_nom|^2 subject to one
barrier condition per margin (built as tests/test_cbf.py builds them, from
the margins' gradients, A(q) and finite differences). Per solver: the mean
time per solve called from Python, the failures (no solution, or one more
than 1e-6 from quadprog's where quadprog finds one), and, for lyapmj's own
compiled dual active-set solver (lyapmj.core.qp), the time per solve called
from compiled code, as the closed loop calls it.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np
from numba import njit

from lyapmj.core.qp import solve

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from helpers import random_states_in_domain  # noqa: E402
from test_cbf import _cbf, _conditions  # noqa: E402

SCENES = [("arm-rectangle", "thesis"), ("arm-rectangle", "whole-body"), ("dual-arm-bar", "whole-body")]
LIBRARIES = ("proxqp", "osqp", "clarabel", "quadprog", "daqp")


def problems(case, n, seed=0):
    s = _cbf(case)
    rng = np.random.default_rng(seed)
    out = []
    for q in random_states_in_domain(s, n, rng):
        v = rng.uniform(-1, 1, len(s.v0))
        out.append(_conditions(s, q, v))
    return out


@njit(cache=True)
def _many(Gs, bs, u0s, reps, x, lam):
    fails = 0
    for _ in range(reps):
        for k in range(len(Gs)):
            if solve(Gs[k], bs[k], u0s[k], x, lam) != 0:
                fails += 1
    return fails


def failures(got, ref):
    return sum((g is None) != (r is None) or (g is not None and np.abs(g - r).max() > 1e-6)
               for g, r in zip(got, ref))


def timed(fn, probs):
    t0 = time.perf_counter()
    out = [fn(*p) for p in probs]
    return (time.perf_counter() - t0) / len(probs), out


def main():
    import qpsolvers
    ap = argparse.ArgumentParser()
    ap.add_argument("--states", type=int, default=200)
    a = ap.parse_args()
    warnings.simplefilter("ignore")                   # (the libraries' notes on sparse matrices and infeasibility)
    print(f"qpsolvers {qpsolvers.__version__}; {a.states} states per scene")
    print("| scene (unknowns x conditions) | solver | time per solve | failures |")
    print("|---|---|---|---|")
    for case in SCENES:
        probs = problems(case, a.states)
        n, m = len(probs[0][2]), len(probs[0][1])
        _, ref = timed(lambda G, b, u0: qpsolvers.solve_qp(np.eye(len(u0)), -u0, -G, -b, solver="quadprog"), probs)
        label = f"{case[0]}/{case[1]} ({n} x {m}; {sum(r is None for r in ref)} infeasible)"
        for lib in LIBRARIES:
            # each at tolerances near quadprog's exact active-set answer
            kw = {"osqp": {"eps_abs": 1e-9, "eps_rel": 1e-9}, "proxqp": {"eps_abs": 1e-9, "eps_rel": 0.0},
                  "clarabel": {"tol_feas": 1e-9, "tol_gap_abs": 1e-9, "tol_gap_rel": 1e-9}}.get(lib, {})
            fn = lambda G, b, u0, lib=lib, kw=kw: qpsolvers.solve_qp(np.eye(len(u0)), -u0, -G, -b, solver=lib, **kw)  # noqa: E731
            timed(fn, probs[:5])                                          # (warm up)
            t, got = timed(fn, probs)
            print(f"| {label} | {lib} (from Python) | {t * 1e6:.1f} us | {failures(got, ref)} |", flush=True)

        def own(G, b, u0):
            x, lam = np.empty(len(u0)), np.empty(len(b))
            return x if solve(G, b, u0, x, lam) == 0 else None
        timed(own, probs[:5])
        t, got = timed(own, probs)
        bad = failures(got, ref)
        print(f"| {label} | lyapmj.core.qp (from Python) | {t * 1e6:.1f} us | {bad} |")
        Gs, bs, u0s = (np.array([p[i] for p in probs]) for i in range(3))
        x, lam = np.empty(n), np.empty(m)
        _many(Gs[:2], bs[:2], u0s[:2], 1, x, lam)
        reps = 50
        t0 = time.perf_counter()
        _many(Gs, bs, u0s, reps, x, lam)
        per = (time.perf_counter() - t0) / (reps * len(probs))
        print(f"| {label} | lyapmj.core.qp (compiled, as the loop calls it) | {per * 1e6:.2f} us | {bad} |", flush=True)


if __name__ == "__main__":
    main()
