"""A claim's failure probability over a box of changed values, certified
from runs (``lyapmj certify``).

The box is sampled uniformly (``--sample PATH=LO:HI``, each axis
independent, the draws fixed by the seed: lyapmj.studies.sweep's sample). For a
failure probability at most ``epsilon`` with confidence ``confidence``, the
plan runs

    N = ceil(ln(1 - C) / ln(1 - E))

samples and asks for none to fail: were the probability above E, N runs
would all pass with probability (1 - E)^N <= 1 - C. This is the exact
zero-failure plan of the one-sided Clopper-Pearson bound, and of the
scenario approach; ln(1 / (1 - C)) / E is its simple upper bound.

Every run that does not show the claim holding counts as a failure: one
where it fails, one where it is not shown (the run ended before it could
be judged), one where it does not apply, one whose scenario was refused.
With no failure, the statement is "P(claim fails) <= E with confidence C
over this box"; with some, the failure rate's Clopper-Pearson interval at
C and its one-sided upper bound. Each failing sample is written as a
scenario file that replays it.
"""

from __future__ import annotations

import json
import math
import shutil
from dataclasses import dataclass
from pathlib import Path

from lyapmj.errors import ArgumentError
from lyapmj.judge.rates import clopper_pearson, upper_bound

__all__ = ["Plan", "planned_runs", "tally", "run"]


def planned_runs(epsilon: float, confidence: float) -> int:
    """N = ceil(ln(1 - C) / ln(1 - E)): the fewest runs, none failing, that
    bound the failure probability by E with confidence C."""
    return math.ceil(math.log1p(-confidence) / math.log1p(-epsilon))


@dataclass(frozen=True)
class Plan:
    """What a certification runs."""

    scenario: str
    variant: str | None
    claim: str
    sample: tuple                 # lyapmj.studies.sweep.Axis, each sampled uniformly
    epsilon: float
    confidence: float
    seed: int = 0
    engine: str = "physics"
    duration: float | None = None
    fixed: dict | None = None

    @property
    def runs(self) -> int:
        return planned_runs(self.epsilon, self.confidence)

    def check(self):
        """Refuse, before anything runs, what cannot be certified (one line naming the option)."""
        for name, x in (("--epsilon", self.epsilon), ("--confidence", self.confidence)):
            if not (isinstance(x, float) and 0.0 < x < 1.0):
                raise ArgumentError(name, f"must lie strictly between 0 and 1, got {x!r}")
        if not self.sample:
            raise ArgumentError("--sample", "give at least one axis PATH=LO:HI: the box certified over")
        if self.engine not in ("physics", "kinematic"):
            raise ArgumentError("--engine", f"one engine, 'physics' or 'kinematic', got {self.engine!r}")
        self.spec().check()
        from lyapmj.studies.falsify import Search
        known = Search(self.scenario, self.variant, self.claim, (), fixed=dict(self.fixed or {})).claim_names()
        if self.claim not in known:
            raise ArgumentError("--claim", f"{self.claim!r} is not a claim of this scenario (one of {', '.join(known)})")

    def spec(self):
        from lyapmj.studies.sweep import Spec
        return Spec(self.scenario, self.variant, sample=self.sample, samples=self.runs, seed=self.seed,
                    engine=self.engine, duration=self.duration, fixed=dict(self.fixed or {}))


def tally(plan: Plan, rows) -> dict:
    """certify.json's numbers from the sweep's rows (one per run)."""
    kinds = {"fails": 0, "not shown": 0, "does not apply": 0, "refused": 0}
    failing = []
    for r in rows:
        o = "refused" if r.get("refused") else r.get(f"{plan.claim}_outcome")
        if o != "holds":
            kinds[o if o in kinds else "refused"] += 1
            failing.append(r)
    n, k = len(rows), len(failing)
    if n and kinds["does not apply"] == n:
        raise ArgumentError("--claim", f"{plan.claim} does not apply to any run of the box: nothing to certify")
    bound = upper_bound(k, n, plan.confidence)
    lo, hi = clopper_pearson(k, n, plan.confidence)
    box = ", ".join(f"{a.path} in [{a.lo:g}, {a.hi:g}]" for a in plan.sample)
    if k == 0:                                      # (N planned: the bound is E's, to its rounding)
        said = (f"P({plan.claim} fails) <= {plan.epsilon:g} with confidence {plan.confidence:g} over {box} "
                f"({n} runs, none failed; the bound at that confidence is {bound:.3g})")
    else:
        said = (f"{plan.claim} failed in {k} of {n} runs over {box}: the failure rate lies in [{lo:.3g}, {hi:.3g}] "
                f"with confidence {plan.confidence:g} (Clopper-Pearson), at most {bound:.3g} one-sided; "
                f"not certified at {plan.epsilon:g}")
    return {"scenario": plan.scenario, "variant": plan.variant, "claim": plan.claim, "engine": plan.engine,
            "runs": n, "planned_runs": plan.runs, "failures": k, "failures_by_outcome": kinds,
            "epsilon": plan.epsilon, "confidence": plan.confidence, "certified": k == 0 and n >= plan.runs,
            "bound": bound, "interval": [lo, hi], "seed": plan.seed,
            "distribution": {"kind": "uniform over the box, each axis independent (lyapmj.studies.sweep's sample); a "
                                     "whole-number axis rounded, its two end values half as likely as the others",
                             "axes": [{"path": a.path, "lo": a.lo, "hi": a.hi} for a in plan.sample]},
            "fixed": dict(plan.fixed or {}), "duration": plan.duration, "statement": said,
            "failing": [{"run": r["run"], "outcome": r.get(f"{plan.claim}_outcome") or "refused",
                         "values": {a.path: r.get(a.path) for a in plan.sample},
                         "file": f"counterexamples/run-{r['run']:06d}.toml"} for r in failing]}


def check_folder(plan: Plan, out: Path) -> Path:
    """Refuse a folder that holds another plan's runs; the path of the runs'
    manifest (there where a certification of this plan began)."""
    from lyapmj.output.files import jsonable
    made = Path(out) / "runs" / "sweep.json"
    if made.exists() and json.loads(made.read_text()).get("spec") != jsonable(plan.spec().to_json()):
        raise ArgumentError("--out", f"{str(out)!r} holds the runs of another plan (its scenario, box, runs, seed, "
                                     "engine, duration or values set differ): choose another folder")
    return made


def run(plan: Plan, out: Path, *, jobs: int = 1, dask: str | None = None, progress: bool = False) -> dict:
    """The plan's runs (a sweep in ``out/runs``), then certify.json and a
    counterexample per failing sample in ``out``."""
    import pyarrow.parquet as pq

    from lyapmj.studies import sweep
    from lyapmj.output.files import write_atomic
    from lyapmj.scenarios.scenario import replayable
    plan.check()
    out = Path(out)
    made = check_folder(plan, out)
    # (the same plan's runs, all or some: an interrupted certification goes on; another claim reads them too)
    fresh = not made.exists()
    table = sweep.run(plan.spec(), out / "runs", jobs=jobs, progress=progress, dask=dask, resume=not fresh)
    try:
        res = tally(plan, pq.read_table(table).to_pylist())
    except ArgumentError:
        if fresh:                                   # (nothing certified: nothing left behind)
            shutil.rmtree(out / "runs", ignore_errors=True)
        raise
    shutil.rmtree(out / "counterexamples", ignore_errors=True)      # (none of another claim's stays beside it)
    for f in res["failing"]:
        note = (f"A sample of lyapmj certify where {plan.claim} did not hold ({f['outcome']}): "
                + ", ".join(f"{p} = {v}" for p, v in f["values"].items()) + f" ({plan.engine}).")
        write_atomic(out / f["file"], replayable(plan.scenario, plan.variant, dict(plan.fixed or {}) | f["values"],
                                                 plan.duration, note))
    write_atomic(out / "certify.json", json.dumps(res, indent=2) + "\n")
    return res
