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

**Several axes**: each is scaled to [0, 1] (``z = (x - LO) / (HI - LO)``) and
the change is the ``norm`` (1, 2 or inf) of z. Optuna's TPE sampler (chosen
over CMA-ES and random draws on a measured comparison, benchmarks/falsifiers.py
and docs/performance.md) minimises an objective that ranks every failing point
below every holding one: the change of a failing point, and for a holding one
the largest change plus a term that grows with the claim's margin (the
verdict's distance from its edge, ``lyapmj.metrics``). A generation's runs are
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
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .errors import ArgumentError
from .experiment import write_atomic
from .metrics import VERDICTS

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
    # the runs already made at each point, with these settings: every verdict is
    # in a run's row, so searches of several claims share them (a study)
    rows: dict = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self):
        from . import sweep
        if isinstance(self.axes, sweep.Axis):
            object.__setattr__(self, "axes", (self.axes,))
        if self.budget is None:
            object.__setattr__(self, "budget", BUDGET[1] if len(self.axes) == 1 else BUDGET["several"])

    @property
    def axis(self):
        """The axis of a one-axis search."""
        return self.axes[0]

    def check(self):
        if self.claim not in VERDICTS:
            raise ArgumentError("--claim", f"{self.claim!r} is not a verdict (one of {', '.join(VERDICTS)})")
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
        if self.norm not in NORMS:
            raise ArgumentError("--norm", f"one of {', '.join(NORMS)}, got {self.norm!r}")
        self.spec().check()

    def spec(self):
        from . import sweep
        return sweep.Spec(self.scenario, self.variant,
                          vary=tuple(sweep.Axis(a.path, a.lo, a.hi, 1) for a in self.axes),
                          engine=self.engine, duration=self.duration, fixed=dict(self.fixed))


def parse_axis(text: str):
    """``PATH=LO:HI``, LO where the claim holds; HI may be below LO (a search
    towards negative values)."""
    from . import sweep
    try:
        return sweep.parse_axis(text, "--sample")
    except ArgumentError as e:
        if "> HI" not in e.detail:
            raise ArgumentError("--vary", f"expected PATH=LO:HI, got {text!r}") from None
    path, _, rng = text.partition("=")
    lo, _, hi = rng.partition(":")
    a = sweep.parse_axis(f"{path}={hi}:{lo}", "--sample")
    return replace(a, lo=a.hi, hi=a.lo)


# ------------------------------------------------------------------ runs ----
def _point(spec, x) -> tuple:
    """The values set at x (a number per axis), whole axes rounded."""
    return tuple(float(a.value(xi)) for a, xi in zip(spec.vary, np.atleast_1d(x)))


def _row(search: Search, spec, point) -> dict:
    """The sweep row of the run at the point."""
    from . import sweep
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
        search.rows[p] = _row(search, spec, p)
    row = search.rows[p]
    values = {"value": p[0]} if len(p) == 1 else dict(zip((a.path for a in search.axes), p))
    return row | {"run": len(history), **values, "change": change(search, p), "holds": row.get(search.claim),
                  "margin": row.get(f"{search.claim}_margin")}


def _judge(search: Search, spec, x, history) -> bool | None:
    """The claim's verdict at x (True, False or None), its row kept in ``history``."""
    history.append(_entry(search, spec, history, x))
    return history[-1]["holds"]


def _fill(search: Search, spec, points):
    """Make the runs of the points not made yet: in ``search.jobs`` processes,
    or on the dask.distributed cluster at ``search.dask``."""
    todo = list(dict.fromkeys(p for p in points if p not in search.rows))
    bare = replace(search, rows={})
    if search.dask is not None and todo:
        rows = _on_dask(search.dask, bare, spec, todo)
    elif search.jobs > 1 and len(todo) > 1:
        from concurrent.futures import ProcessPoolExecutor
        with ProcessPoolExecutor(max_workers=min(search.jobs, len(todo))) as pool:
            rows = list(pool.map(_row, [bare] * len(todo), [spec] * len(todo), todo))
    else:
        return
    search.rows.update(zip(todo, rows))


def _on_dask(address, search, spec, points) -> list[dict]:
    try:
        from distributed import Client
    except ImportError:
        raise ArgumentError("--dask", "needs dask.distributed: pip install \"lyapmj[dask]\"") from None
    try:
        client = Client(address, timeout=30)
    except (OSError, TimeoutError, ValueError) as e:
        raise ArgumentError("--dask", f"no scheduler at {address!r}: {e}") from None
    with client:
        futures = client.map(_row, [search] * len(points), [spec] * len(points), points, retries=2, pure=False)
        return client.gather(futures)


def _scan(search: Search, spec, xs, history) -> list:
    """The verdicts at every x, in order; the runs not made yet made together (``_fill``)."""
    _fill(search, spec, [_point(spec, x) for x in xs])
    return [_judge(search, spec, x, history) for x in xs]


# --------------------------------------------------------------- one axis ----
def _bisected(search: Search, spec, history) -> dict:
    lo, hi, whole = search.axis.lo, search.axis.hi, spec.vary[0].whole
    if _judge(search, spec, lo, history) is False:
        return _result(search, history, None, (lo,))
    if _judge(search, spec, hi, history) is not False:
        return _result(search, history, (hi,), None)
    good, bad = lo, hi
    xs = [float(round(x)) if whole else float(x) for x in np.linspace(lo, hi, max(1, (search.budget - 2) // 3) + 2)]
    xs = [x for x in dict.fromkeys(xs[1:-1]) if x not in (lo, hi)]
    for x, holds in zip(xs, _scan(search, spec, xs, history)):
        if holds is False:
            bad = x
            break
        good = x
    while len(history) < search.budget and (abs(bad - good) > 1 if whole else
                                            abs(bad - good) > 1e-9 * max(1.0, abs(bad))):
        mid = float(round((good + bad) / 2)) if whole else (good + bad) / 2
        if mid in (good, bad):
            break
        if _judge(search, spec, mid, history) is False:
            bad = mid
        else:
            good = mid
    return _result(search, history, (good,), (bad,))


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
    if entry["holds"] is False:
        return entry["change"]
    m = entry["margin"]
    return most + (2.0 if entry["holds"] is None or m is None else 1.0 + m / (1.0 + abs(m)))


def _x(search: Search, z) -> np.ndarray:
    return np.array([a.lo + zi * (a.hi - a.lo) for a, zi in zip(search.axes, z)])


def _optimised(search: Search, spec, history, optimiser=None) -> dict:
    """Several axes: the optimiser's generations, then bisection along the ray
    from LO to the failing point of least change."""
    lo = tuple(a.lo for a in search.axes)
    if _judge(search, spec, lo, history) is False:
        return _result(search, history, None, _point(spec, lo))
    opt = optimiser or Tpe(len(search.axes), search.seed)
    reserve = 0                          # kept for the bisection once a failure is found
    while len(history) < search.budget - reserve:
        zs = opt.ask(min(opt.popsize, search.budget - reserve - len(history)))
        _scan(search, spec, [_x(search, z) for z in zs], history)
        opt.tell(zs, [objective(search, e) for e in history[-len(zs):]])
        if any(e["holds"] is False for e in history):
            reserve = max(3, search.budget // 5)
    failed = [e for e in history if e["holds"] is False]
    if not failed:
        widest = max((e for e in history if e["holds"]), key=lambda e: e["change"], default=history[0])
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
        if _judge(search, spec, np.array(p), history) is False:
            bad = mid
        else:
            good = mid
    return _result(search, history, on_ray(good), on_ray(bad))


def run(search: Search, optimiser=None) -> dict:
    """The search; returns {found, holds_up_to, fails_at, change_holds,
    change_fails, runs, history}: on one axis the values, on several the
    points ({path: value}); ``optimiser``: another with Tpe's ask and tell
    (a comparison's)."""
    search.check()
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
    return {"claim": search.claim, "path": ", ".join(paths), "axes": [[a.path, a.lo, a.hi] for a in search.axes],
            "lo": shown([a.lo for a in search.axes]), "hi": shown([a.hi for a in search.axes]),
            "found": bad is not None, "holds_up_to": shown(good), "fails_at": shown(bad),
            "change_holds": None if good is None else change(search, good),
            "change_fails": None if bad is None else change(search, bad),
            "runs": len(history), "norm": norm, "seed": search.seed if len(paths) > 1 else None,
            "history": history}


# ---------------------------------------------------------------- output ----
def _shown(x) -> str:
    return f"{x:g}" if not isinstance(x, dict) else "(" + ", ".join(f"{p} = {v:g}" for p, v in x.items()) + ")"


def sentence(res: dict) -> str:
    """The margin found, in one line."""
    c, p = res["claim"], res["path"]
    one = not isinstance(res["hi"], dict)
    at = (lambda x: f"{p} = {x:g}") if one else _shown
    if not res["found"]:
        tried = f"{p} up to {res['hi']:g}, the largest value tried" if one else \
            f"every point tried, up to a change of {res['change_holds']:.3g} at {_shown(res['holds_up_to'])}"
        return f"{c} survives {tried}: no failure found in {res['runs']} runs"
    if res["holds_up_to"] is None:
        return f"{c} fails already at {at(res['fails_at'])} (the axes' LO), in {res['runs']} runs"
    if one:
        return f"{c} survives {p} up to {res['holds_up_to']:g}; {p} = {res['fails_at']:g} breaks it ({res['runs']} runs)"
    return (f"{c} survives {_shown(res['holds_up_to'])} (change {res['change_holds']:.3g}); "
            f"{_shown(res['fails_at'])} (change {res['change_fails']:.3g}) breaks it ({res['runs']} runs)")


def _values(search: Search, res) -> dict:
    x = res["fails_at"]
    return {search.axis.path: x} if not isinstance(x, dict) else x


def counterexample(search: Search, res: dict) -> str:
    """The scenario with the failing values set, as a TOML file that runs from anywhere."""
    import tomli_w

    from .scenario import SHIPPED, origin, read_dict, set_path
    data = read_dict(search.scenario, search.variant)
    spec = search.spec()
    failing = {a.path: a.value(v) for a, v in zip(spec.vary, _values(search, res).values())}
    for p, v in (dict(search.fixed) | failing).items():
        data = set_path(data, p, v)
    scene = Path(data["scene"])
    where = origin(search.scenario)
    data["scene"] = (SHIPPED + str(scene).removeprefix(SHIPPED) if where is None or str(scene).startswith(SHIPPED)
                     else str((where.parent / scene).resolve()))
    if search.duration is not None:
        data["duration"] = search.duration
    data["notes"] = (data.get("notes", "") + "\nA counterexample found by lyapmj falsify: "
                     + ", ".join(f"{p} = {v:g}" for p, v in failing.items())
                     + f" breaks {search.claim} ({search.engine}).\n")
    return tomli_w.dumps(data)


def write(search: Search, res: dict, out: Path) -> list[Path]:
    """history.parquet, falsify.json, report.md and, where a failure was
    found, counterexample.toml in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    files = [out / "history.parquet"]
    write_atomic(out / "history.parquet", _history_bytes(search, res["history"]))
    if res["found"]:
        write_atomic(out / "counterexample.toml", counterexample(search, res))
        files.append(out / "counterexample.toml")
    summary = {k: v for k, v in res.items() if k != "history"} | {"engine": search.engine,
                                                                   "scenario": search.scenario,
                                                                   "variant": search.variant,
                                                                   "duration": search.duration,
                                                                   "fixed": search.fixed}
    write_atomic(out / "falsify.json", json.dumps(summary, indent=2) + "\n")
    write_atomic(out / "report.md", _report(search, res))
    return files + [out / "falsify.json", out / "report.md"]


def _columns(search: Search) -> list[str]:
    values = ["value"] if len(search.axes) == 1 else [a.path for a in search.axes]
    return ["run", *values, "change", "holds", "margin"]


def _history_bytes(search: Search, hist) -> bytes:
    import pyarrow as pa
    import pyarrow.parquet as pq
    cols = _columns(search) + ["engine", "final_error", "min_clearance", "time_end", search.claim]
    table = pa.table({c: [r.get(c) for r in hist] for c in dict.fromkeys(cols)})
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    return sink.getvalue().to_pybytes()


def _report(search: Search, res: dict) -> str:
    cols = _columns(search)
    how = ("" if len(search.axes) == 1 else
           f"The optimiser is Optuna's TPE (seed {search.seed}), then bisection along the ray from LO to the failing "
           "point of least change: the bracket holds on that ray. ")
    lines = [f"# Falsifying {search.claim} on {search.scenario}", "", sentence(res) + ".", "",
             f"The change is {res['norm']}. {how}" + ("Replay the failure: `lyapmj run counterexample.toml "
                                                      f"--engine {search.engine}`." if res["found"] else ""), "",
             "| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(_cell(r.get(c)) for c in cols) + " |" for r in res["history"]]
    return "\n".join(lines) + "\n"


def _cell(x) -> str:
    return "—" if x is None else f"{x:.4g}" if isinstance(x, float) else str(x)
