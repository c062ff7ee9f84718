"""The falsifier: the smallest change under which a claim fails.

``lyapmj falsify SCENARIO --claim VERDICT --vary PATH=LO:HI [--vary ...]``
searches from LO, the side of every axis where the claim holds, towards HI.

**One axis** (a disturbance's magnitude, a delay, an initial value, a model
scale): the change is ``|x - LO|`` along it. The search

1. judges LO (the claim must hold there: else LO itself is the counterexample)
   and HI (where the claim holds at HI too, none is found and HI is the largest
   change tried);
2. scans a third of the budget's runs evenly over (LO, HI) (all of them, in
   ``jobs`` processes) and keeps the first that fails, so that a failure
   nearer LO than a later boundary is missed only where it is narrower than
   the scan's step;
3. bisects between the last value that held and the first that failed.

With ``log`` (an axis of one sign: a scale, a bandwidth), the scan is evenly
spaced in ratios and each halving takes the geometric mean.

**Several axes**: each is scaled to [0, 1] (``z = (x - LO) / (HI - LO)``) and
the change is the ``norm`` (1, 2 or inf) of z. Optuna's TPE sampler (chosen
over CMA-ES and random draws on a measured comparison, benchmarks/falsifiers.py
and docs/choices.md) minimises an objective that ranks every failing point
below every holding one: the change of a failing point, and for a holding one
the largest change plus a term that grows with the claim's margin (the
verdict's distance from its edge, ``lyapmj.judge.metrics``). A generation's runs are
made together (``jobs`` processes or a dask.distributed cluster). Once a
failure is found, the last ``budget // 5`` runs (at least 3) bisect the ray
from LO to the failing point of least change, so that the result is a
bracket on that ray.

Every run is a sweep's point (``sweep.run_point``): the same scenario, the
same verdicts as ``lyapmj run --set PATH=x``. The verdict decides a failure;
one that does not apply to a run (None) is not one. The counterexample is
written as a scenario file that ``lyapmj run`` replays to the same failure.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from lyapmj.errors import ArgumentError
from lyapmj.output.outdir import described
from lyapmj.studies import executor
from lyapmj.output.files import write_atomic
from lyapmj.claims import registry as claims

__all__ = ["Search", "NotShownAtStart", "BUDGET", "parse_axis", "run", "sentence", "write", "counterexample",
           "repeat", "repeat_sentence", "simulations_to_falsify", "simulations_to_least"]

NORMS = {"1": 1, "2": 2, "inf": np.inf}
BUDGET = {1: 12, "several": 40}         # the default budgets: one axis, several


@dataclass(frozen=True)
class Search:
    """What a falsification searches: the scenario, the claim, the axes, the runs."""

    scenario: str
    variant: str | None
    claim: str
    axes: tuple                         # sweep.Axis each (PATH=LO:HI); one Axis is taken as one axis
    engine: str = "physics"
    duration: float | None = None
    fixed: dict = field(default_factory=dict)
    budget: int | None = None           # default: BUDGET
    jobs: int = 1                       # processes for a scan or a generation (the result is the same for any)
    dask: str | None = None             # a dask.distributed scheduler's address, instead of jobs
    seed: int = 0                       # the sampler's (several axes)
    norm: str = "2"                     # several axes: the norm of the scaled change
    log: bool = False                   # one axis of one sign: scanned and halved in ratios, not differences
    drawn: bool = False                 # one axis: the scan's values drawn from ``seed``, one per stratum (--repeat)
    scale_of: dict = field(default_factory=dict, compare=False, repr=False)    # several claims: Search.scales, once
    # the runs already made at each point, with these settings: every verdict is
    # in a run's row, so searches of several claims share them (a study)
    rows: dict = field(default_factory=dict, compare=False, repr=False)
    # where each run is kept as it finishes (``_made``), so that a search killed
    # mid-way loses none and ``--resume`` replays it over them
    parts: Path | None = field(default=None, compare=False, repr=False)

    def __post_init__(self):
        from lyapmj.studies import sweep
        if not isinstance(self.claim, str) and len(self.claim) == 1:
            object.__setattr__(self, "claim", self.claim[0])
        if isinstance(self.axes, sweep.Axis):
            object.__setattr__(self, "axes", (self.axes,))
        if self.budget is None:
            object.__setattr__(self, "budget", BUDGET[1] if len(self.axes) == 1 else BUDGET["several"])

    @property
    def axis(self):
        """The axis of a one-axis search."""
        return self.axes[0]

    @property
    def claims(self) -> tuple:
        """The claims searched: one (``claim`` a name), or several (a tuple:
        the search looks for the change that breaks any of them)."""
        return (self.claim,) if isinstance(self.claim, str) else tuple(self.claim)

    @property
    def said(self) -> str:
        return " or ".join(self.claims)

    def scales(self) -> dict:
        """Each claim's scale (lyapmj.claims.registry.Claim.scale): its margin over it
        is what the search over several compares."""
        from lyapmj.physics import load
        s = load(self.scenario, self.variant, changes=dict(self.fixed) or None)
        return {c.name: c.scale for c in claims.of(s) if c.name in self.claims}

    def check(self):
        known = self.claim_names()
        for c in self.claims:
            if c not in known:
                raise ArgumentError("--claim", f"{c!r} is not a claim of this scenario (one of {', '.join(known)})")
        if len(set(self.claims)) < len(self.claims) or not self.claims:
            raise ArgumentError("--claim", "give each claim once")
        if self.engine not in ("physics", "kinematic"):
            raise ArgumentError("--engine", f"one engine, 'physics' or 'kinematic', got {self.engine!r}")
        if not self.axes:
            raise ArgumentError("--vary", "give at least one axis PATH=LO:HI")
        if len({a.path for a in self.axes}) < len(self.axes):
            raise ArgumentError("--vary", "an axis is given twice")
        for a in self.axes:
            if a.lo == a.hi:
                raise ArgumentError(f"--vary {a.path}", f"LO equals HI ({a.lo:g}): nothing to search")
        least = 3 if len(self.axes) == 1 else 8
        if self.budget < least:
            raise ArgumentError("--budget", f"at least {least} runs for {len(self.axes)} "
                                f"ax{'is' if len(self.axes) == 1 else 'es'}, got {self.budget}")
        if not (isinstance(self.seed, int) and self.seed >= 0):
            raise ArgumentError("--seed", f"must be a whole number >= 0, got {self.seed!r}")
        if self.norm not in NORMS:
            raise ArgumentError("--norm", f"one of {', '.join(NORMS)}, got {self.norm!r}")
        if self.log and (len(self.axes) > 1 or self.axis.lo * self.axis.hi <= 0):
            raise ArgumentError("--vary", "a search in ratios takes one axis whose LO and HI have one sign")
        self.spec().check()
        self._numeric_axes()

    def claim_names(self) -> list[str]:
        """The claims the scenario's runs are judged by: the built-ins and its own ``[[claim]]``."""
        from lyapmj.scenarios.scenario import read_dict
        listed = (self.fixed or {}).get("claim", read_dict(self.scenario, self.variant).get("claim", []))
        own = [e.get("name") for e in listed if isinstance(e, dict)]
        return [c.name for c in claims.BUILTIN] + [n for n in own if isinstance(n, str)]

    def _numeric_axes(self):
        """Each axis varies a number: a text setting (controller.kind) has no LO to HI."""
        from lyapmj.errors import ScenarioError
        from lyapmj.scenarios.scenario import get_path, read_dict, set_path
        from lyapmj.scenarios.schema import number
        data = read_dict(self.scenario, self.variant)
        for p, v in self.fixed.items():
            data = set_path(data, p, v)
        for a in self.axes:
            v = get_path(data, a.path)
            try:
                ok = v is None or (not isinstance(v, bool) and number(v, a.path) is not None)
            except ScenarioError:
                ok = False
            if not ok:
                raise ArgumentError(f"--vary {a.path}", f"not a number (the scenario gives {v!r}): a "
                                                        "falsification varies a number from LO to HI")

    def spec(self):
        from lyapmj.studies import sweep
        return sweep.Spec(self.scenario, self.variant,
                          vary=tuple(sweep.Axis(a.path, a.lo, a.hi, 1) for a in self.axes),
                          engine=self.engine, duration=self.duration, fixed=dict(self.fixed))


def key(search: Search) -> dict:
    """What makes two searches the same: everything a run's row and the order
    of the runs depend on, but the budget (a resumed search may be given
    more: the runs it kept stay valid) and where the runs are made."""
    return {"scenario": search.scenario, "variant": search.variant,
            "claim": search.claim if isinstance(search.claim, str) else list(search.claim),
            "axes": [[a.path, a.lo, a.hi] for a in search.axes], "engine": search.engine,
            "duration": search.duration, "fixed": dict(search.fixed),
            # (one axis: no sampler, no norm; the same search whatever they are given)
            "seed": search.seed if len(search.axes) > 1 else None, "norm": search.norm if len(search.axes) > 1 else None,
            **({"log": True} if search.log else {}), **({"drawn": search.seed} if search.drawn else {})}


PARTS = "parts"              # the folder, in a search's output, of the runs kept as they finish


def _part_name(point) -> str:
    import hashlib
    return "run-" + hashlib.sha1(json.dumps(list(point)).encode()).hexdigest()[:16] + ".json"


def _made(search: Search, point, row):
    """A run finished: into the search's rows, and onto disk where it keeps its parts."""
    search.rows[point] = row
    if search.parts is not None:
        write_atomic(search.parts / _part_name(point),
                     json.dumps({"point": list(point), "row": row}, default=_plain, allow_nan=True))


def _plain(x):
    return x.item() if hasattr(x, "item") else str(x)


def start_parts(search: Search, out: Path, resume: bool) -> Search:
    """The search with its parts kept in ``out/parts``: a fresh start clears
    what an earlier search left in ``out`` (nothing of it stays beside the
    new results); ``resume`` takes the runs kept there, refused where they
    are another search's. Its rows are those runs."""
    import shutil
    parts = out / PARTS
    mine = key(search)
    if resume:
        given = parts / "search.json"
        if not given.is_file():
            raise ArgumentError("--resume", f"{str(out)!r} holds no falsification to resume")
        theirs = json.loads(given.read_text())
        if theirs != json.loads(json.dumps(mine)):
            raise ArgumentError("--resume", f"{str(out)!r} holds {described(theirs)}, not this search")
        rows = {}
        for f in sorted(parts.glob("run-*.json")):
            got = json.loads(f.read_text())
            rows[tuple(float(x) for x in got["point"])] = got["row"]
    else:
        shutil.rmtree(parts, ignore_errors=True)
        for f in ("falsify.json", "history.parquet", "report.md", "counterexample.toml"):
            (out / f).unlink(missing_ok=True)
        rows = {}
        write_atomic(parts / "search.json", json.dumps(mine, indent=2) + "\n")
    return replace(search, rows=rows, parts=parts)


def parse_axis(text: str):
    """``PATH=LO:HI``, LO where the claim holds; HI may be below LO (a search
    towards negative values)."""
    from lyapmj.studies import sweep
    return sweep.parse_axis(text, "--sample", shown="--vary", ordered=False)


# ------------------------------------------------------------------ runs ----
def _point(spec, x) -> tuple:
    """The values set at x (a number per axis), whole axes rounded."""
    return tuple(float(a.value(xi)) for a, xi in zip(spec.vary, np.atleast_1d(x)))


def _row(search: Search, spec, point) -> dict:
    """The sweep row of the run at the point."""
    from lyapmj.studies import sweep
    changes = dict(search.fixed) | {a.path: a.value(p) for a, p in zip(spec.vary, point)}
    return sweep.run_point(spec, 0, changes)[0]


def change(search: Search, point) -> float:
    """How far the point is from LO: ``|x - LO|`` on one axis; on several, the
    norm of the change scaled by each axis's range."""
    z = np.array([(p - a.lo) / (a.hi - a.lo) for a, p in zip(search.axes, point)])
    return float(abs(point[0] - search.axis.lo)) if len(z) == 1 else float(np.linalg.norm(z, NORMS[search.norm]))


def _entry(search: Search, spec, history, x) -> dict:
    """History's next entry: the row at x (run now, or already in ``search.rows``),
    the values, the change, the claim's verdict and margin."""
    p = _point(spec, x)
    if p not in search.rows:
        _made(search, p, _row(search, spec, p))
    row = search.rows[p]
    values = {"value": p[0]} if len(p) == 1 else dict(zip((a.path for a in search.axes), p))
    if len(search.claims) == 1:
        outcome = "refused" if row.get("refused") else row.get(f"{search.claim}_outcome")
        return row | {"run": len(history), **values, "change": change(search, p), "holds": row.get(search.claim),
                      "outcome": outcome, "margin": row.get(f"{search.claim}_margin")}
    outcome, margin, broke = _any_of(search, row)
    return row | {"run": len(history), **values, "change": change(search, p), "holds": {"holds": True,
                  "fails": False}.get(outcome), "outcome": outcome, "margin": margin, "broke": broke}


def _any_of(search: Search, row) -> tuple:
    """(outcome, margin, the claims broken) of several claims at one run, as
    one claim, "some of them fails": it fails where any fails; it is not
    shown where none fails and some is not shown; it holds where every one
    that applies holds. Its margin is the least of theirs, each over its
    scale (``Search.scales``)."""
    if row.get("refused"):
        return "refused", None, []
    scales = search.scale_of or search.scales()
    got = {c: row.get(f"{c}_outcome") for c in search.claims}
    broke = [c for c, o in got.items() if o == "fails"]
    outcome = ("fails" if broke else "not shown" if "not shown" in got.values()
               else "holds" if "holds" in got.values() else "does not apply")
    margins = [row[f"{c}_margin"] / scales.get(c, 1.0) for c in search.claims if row.get(f"{c}_margin") is not None]
    return outcome, (min(margins) if margins else None), broke


def _judge(search: Search, spec, x, history) -> str:
    """The claim's outcome at x (holds, fails, not shown, does not apply, or
    refused: the run could not be built), its row kept in ``history``."""
    history.append(_entry(search, spec, history, x))
    return history[-1]["outcome"]


def ended(e) -> str:
    """How a history entry's run ended early, in words."""
    if e.get("diverged") and (e.get("left_domain_time") is None or e["diverged_time"] > e["left_domain_time"]):
        return f"the run ends at t = {e['diverged_time']:.4g} (it diverged or its controller gave no usable u)"
    if e.get("left_domain_term") is not None:
        return f"the run ends at t = {e['left_domain_time']:.4g}, leaving D(V) ({e['left_domain_term']})"
    return "the reference's integrators leave it undecided"


class NotShownAtStart(ArgumentError):
    """LO's run ended before the claim could be judged: the search has no start."""


def _starts(search: Search, e):
    """LO must be a run that shows the claim, held or failed: else the search
    has nothing to start from (one line naming what)."""
    at = ", ".join(f"{a.path} = {a.lo:g}" for a in search.axes)
    o = e["outcome"]
    if o == "refused":
        raise ArgumentError("--vary", f"at LO ({at}) no run can be built: {e['refused']}")
    if o == "does not apply":
        raise ArgumentError("--claim", f"{search.said} does not apply to {search.scenario} at LO ({at}): "
                                       "nothing to falsify")
    if o == "not shown":
        raise NotShownAtStart("--vary", f"at LO ({at}) {ended(e)}, before {search.said} can be judged: "
                                        "start from a LO where it is shown")


def _fill(search: Search, spec, points):
    """Make the runs of the points not made yet: in ``search.jobs`` processes,
    or on the dask.distributed cluster at ``search.dask``."""
    todo = list(dict.fromkeys(p for p in points if p not in search.rows))
    bare = replace(search, rows={}, parts=None)
    tasks = [(bare, spec, p) for p in todo]
    for i, row in executor.as_done(_row, tasks, executor.Where(search.jobs, search.dask)):
        _made(search, todo[i], row)                   # each kept as it finishes


def _scan(search: Search, spec, xs, history) -> list:
    """The verdicts at every x, in order; the runs not made yet made together (``_fill``)."""
    _fill(search, spec, [_point(spec, x) for x in xs])
    return [_judge(search, spec, x, history) for x in xs]


# --------------------------------------------------------------- one axis ----
def _tried(history, lo) -> list:
    """(x, outcome) of every value tried on one axis, in order of distance from LO."""
    seen = {}
    for e in history:
        seen.setdefault(e["value"], e["outcome"])
    return sorted(seen.items(), key=lambda kv: abs(kv[0] - lo))


def _closed(a, b, whole) -> bool:
    return abs(b - a) <= 1 if whole else abs(b - a) <= 1e-9 * max(1.0, abs(b))


def _next_value(tried, whole, log=False):
    """Where the next run goes: halving the gap before the first failure
    (the boundary, nearest LO); else before the first run not shown (where
    runs start to end early); else the widest gap left (nearest LO first: a
    failure narrower than the scan's step, a claim that is not monotone in
    the axis); None where every gap is closed."""
    xs = [x for x, _ in tried]
    for kind in ("fails", "not shown"):
        i = next((i for i, (_, o) in enumerate(tried) if o == kind), None)
        if i is not None and not _closed(xs[i - 1], xs[i], whole):
            return xs[i - 1], xs[i]
    last = next((i for i, (_, o) in enumerate(tried) if o == "fails"), len(xs) - 1)
    width = (lambda a, b: abs(math.log(b / a))) if log else (lambda a, b: abs(b - a))
    gaps = [(width(xs[i], xs[i + 1]), -i) for i in range(last) if not _closed(xs[i], xs[i + 1], whole)]
    if not gaps:
        return None
    i = -max(gaps)[1]
    return xs[i], xs[i + 1]


def _bisected(search: Search, spec, history) -> dict:
    """One axis: LO; HI and a scan of (budget - 2) // 3 values over (LO, HI)
    together; then the rest of the budget where ``_next_value`` says,
    whatever LO and HI gave."""
    lo, hi, whole = search.axis.lo, search.axis.hi, spec.vary[0].whole
    if _judge(search, spec, lo, history) == "fails":
        return _result(search, history, None, (lo,))
    _starts(search, history[-1])
    spaced = np.geomspace if search.log else np.linspace
    xs = spaced(lo, hi, max(1, (search.budget - 2) // 3) + 2)
    if search.drawn:                     # one value drawn from the seed in each of n strata of (LO, HI)
        n = len(xs) - 2
        k = (np.arange(n) + np.random.default_rng(search.seed).random(n)) / n
        inner = lo * (hi / lo) ** k if search.log else lo + k * (hi - lo)
        xs = np.r_[lo, inner, hi]
    xs = [float(round(x)) if whole else float(x) for x in xs]
    xs = [x for x in dict.fromkeys(xs[1:-1]) if x not in (lo, hi)]
    _scan(search, spec, [hi] + xs, history)
    while len(history) < search.budget:
        gap = _next_value(_tried(history, lo), whole, search.log)
        if gap is None:
            break
        mid = float(round((gap[0] + gap[1]) / 2)) if whole else \
            math.copysign(math.sqrt(gap[0] * gap[1]), gap[0]) if search.log else (gap[0] + gap[1]) / 2
        if mid in gap:
            break
        _judge(search, spec, mid, history)
    tried = _tried(history, lo)
    bad = next((x for x, o in tried if o == "fails"), None)
    good = None
    for x, o in tried:                   # the span from LO over which every value tried held
        if o != "holds":
            break
        good = x
    return _result(search, history, (good,), None if bad is None else (bad,))


# ----------------------------------------------------------- several axes ----
class Tpe:
    """Optuna's TPE sampler over [0, 1]^d, seeded: ``ask(n)`` points, ``tell``
    their objectives. It proposes ``popsize`` points at a time (a generation,
    whose runs are made together): 4 + 3 ln d, as CMA-ES's default, so that
    the search is the same for any number of processes."""

    def __init__(self, d: int, seed: int):
        import optuna
        optuna.logging.set_verbosity(optuna.logging.WARNING)
        self.study = optuna.create_study(sampler=optuna.samplers.TPESampler(seed=seed))
        self.d, self.popsize, self.trials = d, 4 + int(3 * np.log(d)), []

    def ask(self, n: int) -> list:
        self.trials = [self.study.ask() for _ in range(n)]
        return [np.array([t.suggest_float(f"z{i}", 0.0, 1.0) for i in range(self.d)]) for t in self.trials]

    def tell(self, zs, fs):
        for t, f in zip(self.trials, fs):
            self.study.tell(t, f)


def objective(search: Search, entry) -> float:
    """What the optimiser minimises: the change of a failing point; above
    every possible change, for a holding point, a term in (0, 2) that grows
    with its margin (2 where the claim does not apply)."""
    most = change(search, [a.hi for a in search.axes])
    o, m = entry["outcome"], entry["margin"]
    if o == "fails":
        return entry["change"]
    if o in ("holds", "not shown") and m is not None and not math.isnan(m):   # (not shown: the span covered's)
        return most + 1.0 + m / (1.0 + abs(m))
    return most + 2.0


def _x(search: Search, z) -> np.ndarray:
    return np.array([a.lo + zi * (a.hi - a.lo) for a, zi in zip(search.axes, z)])


def _optimised(search: Search, spec, history, optimiser=None) -> dict:
    """Several axes: the optimiser's generations, then bisection along the ray
    from LO to the failing point of least change."""
    lo = tuple(a.lo for a in search.axes)
    if _judge(search, spec, lo, history) == "fails":
        return _result(search, history, None, _point(spec, lo))
    _starts(search, history[-1])
    opt = optimiser or Tpe(len(search.axes), search.seed)
    reserve = 0                          # kept for the bisection once a failure is found
    while len(history) < search.budget - reserve:
        zs = opt.ask(min(opt.popsize, search.budget - reserve - len(history)))
        _scan(search, spec, [_x(search, z) for z in zs], history)
        opt.tell(zs, [objective(search, e) for e in history[-len(zs):]])
        if any(e["outcome"] == "fails" for e in history):
            reserve = max(3, search.budget // 5)
    failed = [e for e in history if e["outcome"] == "fails"]
    if not failed:
        widest = max((e for e in history if e["outcome"] == "holds"), key=lambda e: e["change"],
                     default=history[0])
        return _result(search, history, _point(spec, [widest[a.path] for a in search.axes]), None)
    worst = min(failed, key=lambda e: e["change"])
    base = np.array(lo)
    far = np.array([worst[a.path] for a in search.axes])

    def on_ray(t):                       # the point lo + t (far - lo), whole axes rounded
        return _point(spec, base + t * (far - base))
    good, bad = 0.0, 1.0
    while len(history) < search.budget:
        mid = (good + bad) / 2
        p = on_ray(mid)
        if p in (on_ray(good), on_ray(bad)):
            break                        # whole axes: the ray has no point between
        o = _judge(search, spec, np.array(p), history)
        if o == "fails":
            bad = mid
        elif o == "holds":
            good = mid
        else:                            # runs not shown on the ray: the bracket holds what was shown
            break
    return _result(search, history, on_ray(good), on_ray(bad))


def run(search: Search, optimiser=None) -> dict:
    """The search; returns {found, holds_up_to, fails_at, change_holds,
    change_fails, runs, history}: on one axis the values, on several the
    points ({path: value}); ``optimiser``: another with Tpe's ask and tell
    (a comparison's)."""
    search.check()
    if len(search.claims) > 1 and not search.scale_of:
        search.scale_of.update(search.scales())
    spec = search.spec()
    history = []
    return _bisected(search, spec, history) if len(search.axes) == 1 else \
        _optimised(search, spec, history, optimiser)


def _result(search, history, good, bad) -> dict:
    paths = [a.path for a in search.axes]

    def shown(p):
        return None if p is None else p[0] if len(p) == 1 else dict(zip(paths, p))
    norm = (f"|x - {search.axis.lo:g}| along {search.axis.path}" if len(paths) == 1 else
            f"the {search.norm}-norm of (x - LO) / (HI - LO) over " + ", ".join(paths))
    return {"claim": search.said, "claims": list(search.claims), **_which_broke(search, history),
            "path": ", ".join(paths), "axes": [[a.path, a.lo, a.hi] for a in search.axes],
            "lo": shown([a.lo for a in search.axes]), "hi": shown([a.hi for a in search.axes]),
            "found": bad is not None, "holds_up_to": shown(good), "fails_at": shown(bad),
            "change_holds": None if good is None or good[0] is None else change(search, good),
            "change_fails": None if bad is None else change(search, bad),
            "runs": len(history), "norm": norm, "seed": search.seed if len(paths) > 1 else None,
            "outcomes": {o: sum(e["outcome"] == o for e in history) for o in OUTCOMES},
            "not_shown_from": _not_shown_from(search, history), "history": history}


OUTCOMES = ("holds", "fails", "not shown", "does not apply", "refused")


def _which_broke(search, history) -> dict:
    """Several claims: for each, the least change tried at which it failed
    (and where), and the claim that broke at the least change; {} for one."""
    if len(search.claims) == 1:
        return {}
    least = {}
    for e in history:
        for c in e.get("broke") or ():
            if c not in least or e["change"] < least[c]["change"]:
                at = e["value"] if len(search.axes) == 1 else {a.path: e[a.path] for a in search.axes}
                least[c] = {"change": e["change"], "at": at}
    first = min(least, key=lambda c: (least[c]["change"], search.claims.index(c))) if least else None
    return {"broken": {c: least.get(c) for c in search.claims}, "broke_first": first}


def _not_shown_from(search, history) -> dict | None:
    """A finding of its own: the least change tried at which the claim was
    not shown (the run ended before it could be judged), how the run ended
    there, and how many runs were not shown; None where every run showed it."""
    unshown = [e for e in history if e["outcome"] == "not shown"]
    if not unshown:
        return None
    e = min(unshown, key=lambda e: (e["change"], e["run"]))
    at = e["value"] if len(search.axes) == 1 else {a.path: e[a.path] for a in search.axes}
    return {"at": at, "change": e["change"], "why": ended(e), "runs": len(unshown)}


# ---------------------------------------------------------------- output ----
def _shown(x) -> str:
    return f"{x:g}" if not isinstance(x, dict) else "(" + ", ".join(f"{p} = {v:g}" for p, v in x.items()) + ")"


def sentence(res: dict) -> str:
    """The margin found, in one line; and where runs ended before the claim
    could be judged, from which change on; of several claims, the one that
    broke at the least change, and where."""
    first = res.get("broke_first")
    if not first:
        return _sentence(res)
    b = res["broken"][first]
    return _sentence(res) + f"; {first} breaks at the least change ({b['change']:.3g}, at {_shown(b['at'])})"


def _sentence(res: dict) -> str:
    c, p = res["claim"], res["path"]
    one = not isinstance(res["hi"], dict)
    at = (lambda x: f"{p} = {x:g}") if one else _shown
    ns = res.get("not_shown_from")
    unshown = (f"; from {at(ns['at'])} {ns['why']}, before {c} can be judged ({ns['runs']} of {res['runs']} runs "
               "not shown)") if ns else ""
    if not res["found"]:
        if ns:
            held = (f"it holds up to {at(res['holds_up_to'])}" if res["holds_up_to"] is not None
                    else "it holds at LO")
            return f"no failure of {c} found in {res['runs']} runs; {held}" + unshown
        o = res.get("outcomes") or {}
        gaps = ", ".join(f"{o[k]} {k}" for k in ("does not apply", "refused") if o.get(k))
        if one and (gaps or res["holds_up_to"] != res["hi"]):
            return (f"no failure of {c} found in {res['runs']} runs; it holds up to {at(res['holds_up_to'])}"
                    + (f" ({gaps})" if gaps else ""))
        tried = f"{p} up to {res['hi']:g}, the largest value tried" if one else \
            f"every point tried, up to a change of {res['change_holds']:.3g} at {_shown(res['holds_up_to'])}"
        return f"{c} survives {tried}: no failure found in {res['runs']} runs" + (f" ({gaps})" if gaps else "")
    if res["holds_up_to"] is None:
        return f"{c} fails already at {at(res['fails_at'])} (the axes' LO), in {res['runs']} runs"
    if one:
        return (f"{c} survives {p} up to {res['holds_up_to']:g}; {p} = {res['fails_at']:g} breaks it "
                f"({res['runs']} runs)" + unshown)
    return (f"{c} survives {_shown(res['holds_up_to'])} (change {res['change_holds']:.3g}); "
            f"{_shown(res['fails_at'])} (change {res['change_fails']:.3g}) breaks it ({res['runs']} runs)" + unshown)


def _values(search: Search, res) -> dict:
    x = res["fails_at"]
    return {search.axis.path: x} if not isinstance(x, dict) else x


def counterexample(search: Search, res: dict) -> str:
    """The scenario with the failing values set, as a TOML file that runs from anywhere."""
    from lyapmj.scenarios.scenario import replayable
    spec = search.spec()
    failing = {a.path: a.value(v) for a, v in zip(spec.vary, _values(search, res).values())}
    note = ("A counterexample found by lyapmj falsify: " + ", ".join(f"{p} = {v:g}" for p, v in failing.items())
            + f" breaks {res.get('broke_first') or search.said} ({search.engine}).")
    return replayable(search.scenario, search.variant, dict(search.fixed) | failing, search.duration, note)


def write(search: Search, res: dict, out: Path) -> list[Path]:
    """history.parquet, falsify.json, report.md and, where a failure was
    found, counterexample.toml in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    files = [out / "history.parquet"]
    write_atomic(out / "history.parquet", _history_bytes(search, res["history"]))
    if res["found"]:
        write_atomic(out / "counterexample.toml", counterexample(search, res))
        files.append(out / "counterexample.toml")
    else:                                    # (never one left from an earlier search)
        (out / "counterexample.toml").unlink(missing_ok=True)
    summary = {k: v for k, v in res.items() if k != "history"} | {"search": key(search), "engine": search.engine,
                                                                   "scenario": search.scenario,
                                                                   "variant": search.variant,
                                                                   "duration": search.duration,
                                                                   "fixed": search.fixed}
    write_atomic(out / "falsify.json", json.dumps(summary, indent=2) + "\n")
    write_atomic(out / "report.md", _report(search, res))
    return files + [out / "falsify.json", out / "report.md"]


# ---------------------------------------------------------- repeated ----
def simulations_to_falsify(res) -> int | None:
    """The runs a search made up to and with its first failing one (None where none failed)."""
    return next((e["run"] + 1 for e in res["history"] if e["outcome"] == "fails"), None)


def simulations_to_least(res) -> int | None:
    """The runs a search made up to and with the one that gave its result's
    failing end (the least change that broke the claim): on one axis, where
    HI fails, the first failure is always the second run, and this is what
    the search's seed changes."""
    at = res["fails_at"]
    if not res["found"]:
        return None
    axes = [a[0] for a in res["axes"]]
    same = (lambda e: e["value"] == at) if len(axes) == 1 else (lambda e: all(e[p] == at[p] for p in axes))
    return next((e["run"] + 1 for e in res["history"] if e["outcome"] == "fails" and same(e)), None)


REPEAT_COLUMNS = ["scenario", "claim", "axes", "seed", "simulations", "simulations_to_least", "robustness",
                  "falsified", "falsified_at", "broke_first"]


def repeat_key(search: Search, times: int) -> dict:
    """What makes two repeated searches the same: the search's key, how
    many times, and the budget (the rate depends on it)."""
    return {"repeat": times, "budget": search.budget, **key(search)}


def repeat(search: Search, times: int, out: Path) -> dict:
    """``times`` independent searches, seeds ``search.seed`` on (one axis: its
    scan drawn from the seed, ``Search.drawn``), each written into
    ``out/repeats/seed-S``; then ``out/repeats.csv`` (a row per search:
    scenario, claim, axes, seed, the simulations to the first failure or all
    it made, the least robustness met, whether it falsified, the input that
    broke it) and ``out/falsify.json``: the falsification rate over the
    searches and the mean, median, min and max of simulations to falsify,
    as the falsification competitions report them."""
    import csv
    import io
    import shutil
    shutil.rmtree(out / "repeats", ignore_errors=True)          # (nothing of an earlier one stays beside it)
    for f in ("falsify.json", "repeats.csv"):
        (out / f).unlink(missing_ok=True)
    write_atomic(out / PARTS / "search.json", json.dumps(repeat_key(search, times), indent=2) + "\n")  # (marked)
    rows, results = [], []
    for k in range(times):
        one = replace(search, seed=search.seed + k, rows={}, parts=None, scale_of=dict(search.scale_of),
                      drawn=len(search.axes) == 1)
        res = run(one)
        write(one, res, out / "repeats" / f"seed-{one.seed}")
        results.append(res)
        margins = [e["margin"] for e in res["history"] if e.get("margin") is not None]
        rows.append({"scenario": search.scenario, "claim": search.said,
                     "axes": "; ".join(f"{a.path}={a.lo:g}:{a.hi:g}" for a in search.axes), "seed": one.seed,
                     "simulations": simulations_to_falsify(res) or res["runs"],
                     "simulations_to_least": simulations_to_least(res),
                     "robustness": min(margins) if margins else None, "falsified": res["found"],
                     "falsified_at": json.dumps(res["fails_at"]) if res["found"] else "",
                     "broke_first": res.get("broke_first") or (search.said if res["found"] else "")})
    buf = io.StringIO()
    w = csv.DictWriter(buf, REPEAT_COLUMNS, lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    write_atomic(out / "repeats.csv", buf.getvalue())
    sims = [r["simulations"] for r in rows if r["falsified"]]
    least = [r["simulations_to_least"] for r in rows if r["falsified"]]

    def spread(x):
        return None if not x else {"mean": float(np.mean(x)), "median": float(np.median(x)),
                                   "min": int(min(x)), "max": int(max(x))}
    found = [r["fails_at"] for r in results if r["found"]]
    summary = {"search": repeat_key(search, times), "repeats": times, "seeds": [r["seed"] for r in rows],
               "falsified": len(sims), "falsification_rate": len(sims) / times,
               "simulations_to_falsify": spread(sims), "simulations_to_least": spread(least),
               "fails_at": {"least": min(found), "most": max(found)} if found and len(search.axes) == 1 else None,
               "budget": search.budget, "rows": rows}
    write_atomic(out / "falsify.json", json.dumps(summary, indent=2) + "\n")
    return summary


def repeat_sentence(got: dict) -> str:
    s = got["simulations_to_falsify"]
    said = got["search"]["claim"] if isinstance(got["search"]["claim"], str) else " or ".join(got["search"]["claim"])
    head = f"{said} falsified in {got['falsified']} of {got['repeats']} searches (rate {got['falsification_rate']:.3g})"
    return head + ("" if s is None else f"; simulations to falsify: mean {s['mean']:.3g}, median {s['median']:.3g}, "
                                        f"min {s['min']}, max {s['max']}")


def _columns(search: Search) -> list[str]:
    values = ["value"] if len(search.axes) == 1 else [a.path for a in search.axes]
    return ["run", *values, "change", "outcome", "holds", "margin"]


def _history_bytes(search: Search, hist) -> bytes:
    import pyarrow as pa
    import pyarrow.parquet as pq
    cols = _columns(search) + ["engine", "final_error", "min_clearance", "time_end", *search.claims]
    table = pa.table({c: [r.get(c) for r in hist] for c in dict.fromkeys(cols)})
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    return sink.getvalue().to_pybytes()


def _report(search: Search, res: dict) -> str:
    cols = _columns(search)
    how = ("" if len(search.axes) == 1 else
           f"The optimiser is Optuna's TPE (seed {search.seed}), then bisection along the ray from LO to the failing "
           "point of least change: the bracket holds on that ray. ")
    lines = [f"# Falsifying {search.said} on {search.scenario}", "", sentence(res) + ".", "",
             f"The change is {res['norm']}. {how}" + ("Replay the failure: `lyapmj run counterexample.toml "
                                                      f"--engine {search.engine}`." if res["found"] else ""), "",
             "| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(_cell(r.get(c)) for c in cols) + " |" for r in res["history"]]
    return "\n".join(lines) + "\n"


def _cell(x) -> str:
    return "—" if x is None else f"{x:.4g}" if isinstance(x, float) else str(x)


def falsify_key(search) -> str:
    """A falsification's key, as ``check`` compares it with what a folder holds."""
    from lyapmj.studies.falsify import key
    return json.dumps(json.loads(json.dumps(key(search))), sort_keys=True)
