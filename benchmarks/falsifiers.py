"""Which optimiser the falsifier uses on several axes, measured (not a test).

    pip install cma           # CMA-ES is compared; lyapmj does not need it
    python benchmarks/falsifiers.py [--budget 40] [--seeds 3] [--jobs 2] [--line-seeds 20]

First, on boundaries known exactly (lines across the scaled box, no run),
how far above the true least failing change each optimiser's result lies,
over ``line-seeds`` seeds. Then, on each problem below (a thesis scenario, a claim that holds undisturbed, two
axes), each optimiser runs ``lyapmj.studies.falsify``'s search on several axes with
the same budget, objective and final bisection along the ray; only the
proposals differ:

* ``tpe``: Optuna's TPE sampler through its ask-and-tell interface (lyapmj's
  own, ``falsify.Tpe``);
* ``cma``: CMA-ES from ``cma``, from the middle of the box (sigma 0.3);
* ``random``: uniform draws over the box, the baseline both must beat.

It prints, per problem and optimiser, over the seeds: how often a failure was
found, the least change of a failing point (the search's result: the smaller,
the better), the run at which the first failure came, and the optimiser's own
time per proposal. The runs are shared through one cache per problem, so a
point two optimisers propose is run once.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from lyapmj.studies import falsify
from lyapmj.scenarios.scenario import parse_assignment

NOISE = 'disturbance=[{on = "observation", shape = "white_noise", amplitude = 0}]'
KICK = 'disturbance=[{on = "action", shape = "impulse", coords = ["v"], amplitude = 0, start = 1.0, duration = 0.1}]'
# (scenario, variant, claim, axes, what is set over the file)
PROBLEMS = [
    ("diffdrive-1", None, "reaches_target", ("disturbance[0].amplitude=0:0.1", "physics.obs_delay=0:40"), NOISE),
    ("arm-rectangle", "whole-body", "contact_free", ("physics.obs_delay=0:40", "physics.act_delay=0:40"), None),
    ("carlike-1", None, "reaches_target", ("disturbance[0].amplitude=0:40000", "physics.act_delay=0:40"), KICK),
]


class Cma:
    """CMA-ES from ``cma`` over [0, 1]^d, from the middle of the box, with Tpe's ask and tell."""

    def __init__(self, d, seed, popsize):
        import cma
        # (cma takes a seed of 0 for "from the clock")
        self.es = cma.CMAEvolutionStrategy([0.5] * d, 0.3, {"bounds": [0, 1], "seed": seed + 1, "verbose": -9,
                                                            "popsize": popsize})
        self.popsize = popsize

    def ask(self, n):
        return [np.asarray(z, float) for z in self.es.ask(n)]

    def tell(self, zs, fs):
        if len(zs) == self.popsize:        # (cma refuses a generation the budget cut short: the search ends)
            self.es.tell(zs, fs)


class Uniform:
    def __init__(self, d, seed, popsize):
        self.rng, self.d, self.popsize = np.random.default_rng(seed), d, popsize

    def ask(self, n):
        return list(self.rng.random((n, self.d)))

    def tell(self, zs, fs):
        pass


class Timed:
    """An optimiser whose ask and tell are timed."""

    def __init__(self, opt):
        self.opt, self.popsize, self.spent, self.asked = opt, opt.popsize, 0.0, 0

    def ask(self, n):
        t0 = time.perf_counter()
        zs = self.opt.ask(n)
        self.spent += time.perf_counter() - t0
        self.asked += n
        return zs

    def tell(self, zs, fs):
        t0 = time.perf_counter()
        self.opt.tell(zs, fs)
        self.spent += time.perf_counter() - t0


def make(name, d, seed):
    tpe = falsify.Tpe(d, seed)              # lyapmj's own; the others propose as many points at a time
    return {"tpe": lambda: tpe, "cma": lambda: Cma(d, seed, tpe.popsize),
            "random": lambda: Uniform(d, seed, tpe.popsize)}[name]()


def one(problem, name, seed, budget, jobs, rows):
    scenario, variant, claim, axes, setting = problem
    fixed = dict([parse_assignment(setting)]) if setting else {}
    search = falsify.Search(scenario, variant, claim, tuple(map(falsify.parse_axis, axes)), fixed=fixed,
                            budget=budget, jobs=jobs, seed=seed, rows=rows)
    opt = Timed(make(name, len(axes), seed))
    res = falsify.run(search, optimiser=opt)
    first = next((e["run"] for e in res["history"] if e["holds"] is False), None)
    return res, first, opt.spent / max(opt.asked, 1)


# Boundaries known exactly: the claim fails beyond the line z1 / a + z2 / b = 1
# of the scaled box (no run), its margin the scaled distance before it; the
# least failing change is a b / sqrt(a^2 + b^2).
LINES = [(0.3, 0.8), (0.6, 0.6), (0.9, 0.25), (0.15, 0.5)]


def on_a_line(a, b, name, seed, budget):
    def row(search, spec, point):
        z = [(p - ax.lo) / (ax.hi - ax.lo) for ax, p in zip(search.axes, point)]
        m = 1 - z[0] / a - z[1] / b
        return {"contact_free": bool(m >= 0), "contact_free_margin": float(m)}
    real, falsify._row = falsify._row, row
    try:
        axes = (falsify.parse_axis("gains.alpha.theta1_dot=10:20"), falsify.parse_axis("initial.q.theta1=0:-1"))
        search = falsify.Search("arm-wall", None, "contact_free", axes, budget=budget, seed=seed)
        res = falsify.run(search, optimiser=make(name, 2, seed))
    finally:
        falsify._row = real
    return res["change_fails"] - a * b / np.hypot(a, b)


def lines(budget, seeds):
    print(f"\nKnown boundaries (lines), {seeds} seeds each: the least failing change found minus the true least")
    print("| optimiser | " + " | ".join(f"a = {a}, b = {b}" for a, b in LINES) + " | mean |")
    print("|---|" + "---|" * (len(LINES) + 1))
    for name in ("tpe", "cma", "random"):
        gaps = [[on_a_line(a, b, name, seed, budget) for seed in range(seeds)] for a, b in LINES]
        print(f"| {name} | " + " | ".join(f"{np.mean(g):.4f}" for g in gaps) + f" | {np.mean(gaps):.4f} |")


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--budget", type=int, default=40)
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--line-seeds", type=int, default=20)
    a = p.parse_args()
    lines(a.budget, a.line_seeds)
    print(f"budget {a.budget} runs, seeds 0..{a.seeds - 1}, {a.jobs} processes")
    print("| problem | optimiser | found | least change of a failure (per seed) | mean | first failure at run "
          "| optimiser's time per proposal |")
    print("|---|---|---|---|---|---|---|")
    for problem in PROBLEMS:
        rows = {}
        t0 = time.perf_counter()
        for name in ("tpe", "cma", "random"):
            out = [one(problem, name, seed, a.budget, a.jobs, rows) for seed in range(a.seeds)]
            changes = [r["change_fails"] for r, _, _ in out]
            found = [c for c in changes if c is not None]
            firsts = [f for _, f, _ in out if f is not None]
            label = f"{problem[0]}{'/' + problem[1] if problem[1] else ''} {problem[2]}"
            print(f"| {label} | {name} | {len(found)}/{len(out)} | "
                  + ", ".join("—" if c is None else f"{c:.3f}" for c in changes)
                  + f" | {np.mean(found) if found else float('nan'):.3f} | "
                  + f"{np.mean(firsts) if firsts else float('nan'):.1f} | "
                  + f"{1e3 * np.mean([s for _, _, s in out]):.2f} ms |", flush=True)
        print(f"<!-- {problem[0]}: {len(rows)} distinct runs in {time.perf_counter() - t0:.0f} s -->", flush=True)


if __name__ == "__main__":
    main()
