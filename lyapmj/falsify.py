"""The falsifier: the smallest change along an axis under which a claim fails.

``lyapmj falsify SCENARIO --claim VERDICT --vary PATH=LO:HI`` searches one
axis (a disturbance's magnitude, a delay, an initial value, a model scale)
from LO, the side where the claim holds, towards HI. The change is measured
as ``|x - LO|`` on that axis. The search:

1. judges LO (the claim must hold there: else LO itself is the counterexample)
   and HI (where the claim holds at HI too, none is found and HI is the largest
   change tried);
2. scans a third of the budget's runs evenly over (LO, HI) (all of them, in
   ``jobs`` processes) and keeps the first that fails, so that a failure
   nearer LO than a later boundary is missed only where it is narrower than
   the scan's step;
3. bisects between the last value that held and the first that failed.

Every run is a sweep's point (``sweep.run_point``): the same scenario, the
same verdicts as ``lyapmj run --set PATH=x``. A verdict that does not apply
to a run (None) does not count as a failure. The counterexample is written as
a scenario file that ``lyapmj run`` replays to the same failure.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import ArgumentError
from .experiment import write_atomic
from .metrics import VERDICTS


@dataclass(frozen=True)
class Search:
    """What a falsification searches: the scenario, the claim, the axis, the runs."""

    scenario: str
    variant: str | None
    claim: str
    axis: object                        # sweep.Axis (PATH=LO:HI)
    engine: str = "physics"
    duration: float | None = None
    fixed: dict = field(default_factory=dict)
    budget: int = 12
    jobs: int = 1                       # processes for the scan (the result is the same for any)
    # the runs already made at each value of this axis, with these settings: every
    # verdict is in a run's row, so searches of several claims share them (a study)
    rows: dict = field(default_factory=dict, compare=False, repr=False)

    def check(self):
        if self.claim not in VERDICTS:
            raise ArgumentError("--claim", f"{self.claim!r} is not a verdict (one of {', '.join(VERDICTS)})")
        if self.engine not in ("physics", "kinematic"):
            raise ArgumentError("--engine", f"one engine, 'physics' or 'kinematic', got {self.engine!r}")
        if self.budget < 3:
            raise ArgumentError("--budget", f"at least 3 runs (LO, HI and one between), got {self.budget}")
        self.spec().check()

    def spec(self):
        from . import sweep
        return sweep.Spec(self.scenario, self.variant, vary=(sweep.Axis(self.axis.path, self.axis.lo, self.axis.hi, 1),),
                          engine=self.engine, duration=self.duration, fixed=dict(self.fixed))


def parse_axis(text: str):
    """``PATH=LO:HI``, LO where the claim holds; HI may be below LO (a search
    towards negative values)."""
    from dataclasses import replace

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


def _row(search: Search, spec, x) -> dict:
    """The sweep row of the run at x on the axis."""
    from . import sweep
    changes = dict(search.fixed) | {search.axis.path: spec.vary[0].value(x)}
    return sweep.run_point(spec, 0, changes)[0]


def _entry(search: Search, spec, history, x) -> dict:
    """History's next entry: the row at x (run now, or already in ``search.rows``),
    the value, and whether the claim held."""
    v = float(spec.vary[0].value(x))
    if v not in search.rows:
        search.rows[v] = _row(search, spec, x)
    return search.rows[v] | {"run": len(history), "value": v, "holds": search.rows[v].get(search.claim)}


def _judge(search: Search, spec, x, history) -> bool | None:
    """The claim's verdict at x on the axis (True, False or None), its row kept in ``history``."""
    history.append(_entry(search, spec, history, x))
    return history[-1]["holds"]


def _scan(search: Search, spec, xs, history) -> list:
    """The verdicts at every x of the scan, in order; the runs not made yet in
    ``search.jobs`` processes."""
    todo = [x for x in xs if float(spec.vary[0].value(x)) not in search.rows]
    if search.jobs > 1 and len(todo) > 1:
        from concurrent.futures import ProcessPoolExecutor
        with ProcessPoolExecutor(max_workers=min(search.jobs, len(todo))) as pool:
            for x, row in zip(todo, pool.map(_row, [search] * len(todo), [spec] * len(todo), todo)):
                search.rows[float(spec.vary[0].value(x))] = row
    return [_judge(search, spec, x, history) for x in xs]


def run(search: Search) -> dict:
    """The search; returns {found, holds_up_to, fails_at, runs, history}."""
    search.check()
    spec = search.spec()
    lo, hi, whole = search.axis.lo, search.axis.hi, spec.vary[0].whole
    history = []
    at_lo = _judge(search, spec, lo, history)
    if at_lo is False:
        return _result(search, history, None, lo)
    if _judge(search, spec, hi, history) is not False:
        return _result(search, history, hi, None)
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
    return _result(search, history, good, bad)


def _result(search, history, good, bad) -> dict:
    return {"claim": search.claim, "path": search.axis.path, "lo": search.axis.lo, "hi": search.axis.hi,
            "found": bad is not None, "holds_up_to": good, "fails_at": bad, "runs": len(history),
            "norm": f"|x - {search.axis.lo:g}| along {search.axis.path}", "history": history}


def sentence(res: dict) -> str:
    """The margin found, in one line."""
    c, p = res["claim"], res["path"]
    if not res["found"]:
        return (f"{c} survives {p} up to {res['hi']:g}, the largest value tried: no failure found in "
                f"{res['runs']} runs")
    if res["holds_up_to"] is None:
        return f"{c} fails already at {p} = {res['fails_at']:g} (the axis's LO), in {res['runs']} runs"
    return (f"{c} survives {p} up to {res['holds_up_to']:g}; {p} = {res['fails_at']:g} breaks it "
            f"({res['runs']} runs)")


def counterexample(search: Search, value) -> str:
    """The scenario with the failing value set, as a TOML file that runs from anywhere."""
    import tomli_w

    from .scenario import SHIPPED, origin, read_dict, set_path
    data = read_dict(search.scenario, search.variant)
    for p, v in (dict(search.fixed) | {search.axis.path: search.spec().vary[0].value(value)}).items():
        data = set_path(data, p, v)
    scene = Path(data["scene"])
    where = origin(search.scenario)
    data["scene"] = (SHIPPED + str(scene).removeprefix(SHIPPED) if where is None or str(scene).startswith(SHIPPED)
                     else str((where.parent / scene).resolve()))
    if search.duration is not None:
        data["duration"] = search.duration
    data["notes"] = (data.get("notes", "") + f"\nA counterexample found by lyapmj falsify: {search.axis.path} = "
                     f"{value:g} breaks {search.claim} ({search.engine}).\n")
    return tomli_w.dumps(data)


def write(search: Search, res: dict, out: Path) -> list[Path]:
    """history.parquet, falsify.json, report.md and, where a failure was
    found, counterexample.toml in ``out``."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    out.mkdir(parents=True, exist_ok=True)
    files = []
    hist = res["history"]
    cols = ["run", "value", "holds", "engine", "final_error", "min_clearance", "time_end", search.claim]
    table = pa.table({c: [r.get(c) for r in hist] for c in dict.fromkeys(cols)})
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    write_atomic(out / "history.parquet", sink.getvalue().to_pybytes())
    files.append(out / "history.parquet")
    if res["found"]:
        write_atomic(out / "counterexample.toml", counterexample(search, res["fails_at"]))
        files.append(out / "counterexample.toml")
    summary = {k: v for k, v in res.items() if k != "history"} | {"engine": search.engine,
                                                                   "scenario": search.scenario,
                                                                   "variant": search.variant,
                                                                   "duration": search.duration,
                                                                   "fixed": search.fixed}
    write_atomic(out / "falsify.json", json.dumps(summary, indent=2) + "\n")
    lines = [f"# Falsifying {search.claim} on {search.scenario}", "", sentence(res) + ".", "",
             f"The change is {res['norm']}. " + ("Replay the failure: `lyapmj run counterexample.toml --engine "
                                                 f"{search.engine}`." if res["found"] else ""), "",
             "| run | value | holds |", "|---|---|---|"]
    lines += [f"| {r['run']} | {r['value']:g} | {r['holds']} |" for r in hist]
    write_atomic(out / "report.md", "\n".join(lines) + "\n")
    return files + [out / "falsify.json", out / "report.md"]
