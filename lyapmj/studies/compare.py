"""Controllers side by side (``lyapmj compare``): one scenario run with each
controller, in both engines, judged by the same verdicts; every
controller's path over the scene in one figure; the cost of each control
step against a bare mj_step along that controller's own motion."""

from __future__ import annotations

import json
from pathlib import Path

from lyapmj.studies import experiment
from lyapmj.studies.experiment import controller_folder, cost
from lyapmj.output import report
from lyapmj.output.files import jsonable, write_atomic, write_result
from lyapmj.scenarios.controller import CONTROLLERS, is_user
from lyapmj.errors import ArgumentError
from lyapmj.physics import load

__all__ = ["DEFAULT", "parse", "scenarios", "run", "run_built", "table", "write"]

DEFAULT = ("lbcs", "cbf-qp", "apf")
# a physics run shorter than this is not timed: its fixed costs would be most of what is measured
MIN_TIMED = experiment.MIN_TIMED


def parse(text: str, option: str = "--controllers") -> list[str]:
    """A comma-separated list of controllers (built-in names, ``module:Class``,
    ``file.py:Class``), the thesis's first where it is named."""
    names = [c.strip() for c in text.split(",")]
    for c in names:
        if not c:
            raise ArgumentError(option, f"an empty name in {text!r}")
        if c not in CONTROLLERS and not is_user(c):
            raise ArgumentError(option, f"{c!r} is not one of {', '.join(CONTROLLERS)} or module:Class")
    twice = [c for i, c in enumerate(names) if c in names[:i]]
    if twice:
        raise ArgumentError(option, f"{twice[0]!r} is named twice")
    return sorted(names, key=lambda c: c != "lbcs")


def scenarios(scenario, controllers, variant=None, changes=None):
    """The scenario with each controller: all built (so a controller that does
    not import or build is refused) before anything runs."""
    return [load(scenario, variant, changes={**(changes or {}), "controller.kind": c}) for c in controllers]


def run(scenario, controllers=DEFAULT, *, variant=None, duration=None, search=True, changes=None):
    """Each controller's Result (its ``cost`` set), in the order given."""
    return run_built(scenarios(scenario, controllers, variant, changes), duration=duration, search=search)


def run_built(built, *, duration=None, search=True, each=None):
    """``run`` of the scenarios ``scenarios`` built; ``each(kind)`` after each run."""
    out = []
    for s in built:
        res = experiment.run(s, duration=duration, search=search)
        res.cost = cost(res)
        out.append(res)
        if each:
            each(s.controller.kind)
    return out


def table(results) -> str:
    """The verdicts of every controller and engine, one row each, and each
    controller's cost per control step, as Markdown."""
    rows = [(res, e, m) for res in results for e, m in res.metrics.items()]
    labels = list(report.verdict_rows(rows[0][2]))
    head = ["controller", "engine", *labels, "µs per control step (× bare mj_step)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for res, e, m in rows:
        c = getattr(res, "cost", None)
        spent = "" if e != "physics" else f"{c['step_us']:.3g} ({c['ratio']:.2f} ×)" if c else \
            f"— (ends after {len(res.trajectories[e].t) - 1} steps)"
        cells = [res.scenario.controller.kind, e, *report.verdict_rows(m).values(), spent]
        lines.append("| " + " | ".join(str(x).replace("|", "\\|") for x in cells) + " |")
    return "\n".join(lines) + "\n"


def write(results, out: Path, figures: bool = True) -> list[Path]:
    """Each controller's run under ``out/<controller>/`` (as ``lyapmj run``
    writes one), the paths' figure, compare.json and compare.md."""
    from lyapmj.output import figures as fig
    files = []
    for res in results:
        files += write_result(res, out / controller_folder(res.scenario.controller.kind), figures=figures)
    if figures:
        files += fig.controller_paths(results, out / "figures", kinds=fig.formats(figures))
    rows = [{"controller": res.scenario.controller.kind, "engine": e, "cost": getattr(res, "cost", None)
             if e == "physics" else None, "verdicts": m["verdicts"]} for res in results for e, m in res.metrics.items()]
    write_atomic(out / "compare.json", json.dumps(jsonable(rows), indent=2) + "\n")
    s = results[0].scenario
    md = (f"# {s.name} ({s.variant}): controllers side by side\n\n{table(results)}\n"
          + ("![paths](figures/controllers.png)\n" if figures else ""))
    write_atomic(out / "compare.md", md)
    return files + [out / "compare.json", out / "compare.md"]


