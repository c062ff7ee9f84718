"""``lyapmj validate``: every built-in scenario in every variant and both
engines, the studies beside them, and the claims matrix (report.json,
report.md, report.html)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from lyapmj.output.files import jsonable, write_atomic, write_result
from lyapmj.studies.experiment import ENGINES, Result, all_cases, folder, run_many

__all__ = ["Studies", "validate", "reproduce"]


@dataclass(frozen=True)
class Studies:
    """What ``validate`` studies beside the claims matrix: ``robustness``, a
    budget per search of the robustness study (lyapmj.studies.robustness) of every
    scenario validated; ``controllers``, other controllers judged on every
    case (lyapmj.studies.compare.parse's list, the thesis's first); ``drives``, a
    budget per search of lyapmj.studies.drive_needs on every scenario's real-drives
    variant; ``claims``, a user's ``[[claim]]`` tables judged of every case
    whose runs have the signals they read, and searched by the robustness
    study."""
    robustness: int | None = None
    controllers: tuple | None = None
    drives: int | None = None          # a budget per search of what each claim needs of its drives (lyapmj drives)
    claims: tuple = ()


def validate(out: str | Path = "results", names=None, *, duration=None, jobs=1, search=True, figures=True,
             video: dict | None = None, standalone=False, progress=False, studies: Studies = Studies()) -> list[dict]:
    """``lyapmj validate``: every built-in scenario (or those ``names``) in
    every variant and both engines, each run's files under
    ``out/<scenario>/<variant>/`` (written by the ``jobs`` processes that run
    them), with ``video`` (render.video's options) a video of every physics
    run, the figures comparing a scenario's variants, then report.json,
    report.md and report.html. ``studies``: the robustness study, in
    ``out/robustness``, its table in the report; other controllers, judged
    on each case, rows of its scenario in the claims matrix, with their
    paths' figure and their cost per control step; a user's claims. Returns every run's
    metrics, in the report's order. The report of an earlier validation in
    ``out`` goes first: killed mid-way, this one leaves no report that looks
    finished."""
    from lyapmj.output import outdir, report
    out = Path(out)
    outdir.check(out, "validate")
    robustness, controllers, claims = studies.robustness, studies.controllers, list(studies.claims)
    if robustness is not None and robustness < 3:
        from lyapmj.errors import ArgumentError
        raise ArgumentError("--robustness", f"a search needs at least 3 runs (LO, HI and one between), got {robustness}")
    if video is not None:
        from lyapmj.output.render import check
        check()                                  # before anything runs
    with outdir.lock(out):
        for f in ("report.json", "report.md", "report.html"):
            (out / f).unlink(missing_ok=True)
        cases = [c + (k,) for c in all_cases(names) for k in controllers] if controllers else all_cases(names)
        results = run_many(cases, duration=duration, jobs=jobs, search=search, progress=progress,
                           out=out, figures=figures, claims=claims)
        all_m = [res.metrics[e] for res in results for e in ENGINES]
        assets = {(res.scenario.name, report.row_of(res.metrics["physics"])): _assets(res, out, video)
                  for res in results}
        thesis = [r for r in results if r.scenario.controller.kind == "lbcs"]
        compare = _comparison_figures(thesis, [m for m in all_m if m["controller"]["kind"] == "lbcs"], out,
                                      figures) if figures else {}
        rob = None if robustness is None else _robustness(thesis, out, duration, robustness, claims)
        needs = None if studies.drives is None else _drive_needs(thesis, out, duration, studies.drives)
        side = _controllers_side_by_side(results, out, figures) if controllers else None
        write_atomic(out / "report.json", json.dumps(jsonable(all_m), indent=2) + "\n")
        write_atomic(out / "report.md", report.markdown(all_m, assets, compare, rob, side, needs))
        write_atomic(out / "report.html", report.html(all_m, assets, out, compare, standalone, rob, side, needs))
    return all_m


def _robustness(results, out: Path, duration, budget: int, claims=()) -> list[dict]:
    """The robustness study of the scenarios validated, in their own variant
    and their real-drives variant, from the claims that held in those
    variants' physics runs here."""
    from lyapmj.studies import robustness
    from lyapmj.physics import load
    names = list(dict.fromkeys(r.scenario.name for r in results))
    own = {n: load(n).variant for n in names}
    held = {(r.scenario.name, r.scenario.variant): robustness.holding(r.metrics["physics"]) for r in results
            if r.scenario.variant in (own[r.scenario.name], "real-drives")}
    # (its own variant, and on its real drives: a push there meets torque limits)
    return robustness.study(out / "robustness", names, budget=budget, duration=duration, held=held,
                            variants=(None, "real-drives"), claims=claims)["rows"]


def _drive_needs(results, out: Path, duration, budget: int) -> list[dict]:
    """What each claim of every scenario validated needs of its real drives
    (lyapmj.studies.drive_needs), each study's files in ``out/drives/SCENARIO``."""
    from lyapmj.studies import drive_needs
    names = list(dict.fromkeys(r.scenario.name for r in results))
    out_all = []
    for n in names:
        res = drive_needs.run(drive_needs.Study(n, "real-drives", budget=budget, duration=duration), out / "drives" / n)
        drive_needs.write(res, out / "drives" / n)
        out_all.append(res)
    return out_all


def _controllers_side_by_side(results, out: Path, figures: bool) -> dict:
    """The report's controllers: per scenario the paths' figure of each of its
    variants, and every run's cost per control step."""
    from lyapmj.output import figures as fig
    from lyapmj.output import report
    by = {}
    for r in results:
        by.setdefault((r.scenario.name, r.scenario.variant), []).append(r)
    drawn = {}
    for (name, variant), rs in by.items():
        if figures and len(rs) > 1:
            paths = fig.controller_paths(rs, out / name / "figures", f"controllers-{variant}", fig.formats(figures))
            drawn.setdefault(name, []).extend(str(f.relative_to(out)) for f in paths)
    cost = [(r.scenario.name, report.row_of(r.metrics["physics"]), r.cost and r.cost["step_us"],
             r.cost["ratio"] if r.cost else len(r.trajectories["physics"].t) - 1) for r in results]
    return {"figures": drawn, "cost": cost}


def _assets(res: Result, out: Path, video: dict | None) -> dict:
    """One case's figures and (rendered here, one renderer in one process)
    video, as paths relative to the report."""
    files = list(res.files)
    if video is not None:
        from lyapmj.output import render
        sub = out / res.scenario.name / folder(res)
        files.append(Path(render.video(res, sub / "physics" / "video.mp4", **video)["path"]))
    rel = [str(f.relative_to(out)) for f in files]
    return {"figures": [f for f in rel if not f.endswith(".mp4")], "videos": [f for f in rel if f.endswith(".mp4")]}


def _comparison_figures(results, all_m, out: Path, figures=True) -> dict:
    """Per scenario with several variants to compare: its clearance figures."""
    from lyapmj.output import figures as figures_mod, report
    compare = {}
    for name, _, _ in report.comparison(all_m):
        runs = [r for r in results if r.scenario.name == name]
        compare[name] = [str(f.relative_to(out)) for f in
                         figures_mod.clearance_variants(runs, out / name / "figures", figures_mod.formats(figures))]
    return compare


def reproduce(name: str, out: str | Path = "results") -> list[Result]:
    """Run one built-in scenario in both engines and every variant, write
    DIR/<name>/<variant>/<engine>/ and print the verdicts: what each script in
    experiments/ does."""
    from lyapmj.output.report import verdict_rows
    results = run_many(all_cases([name]))
    for res in results:
        write_result(res, Path(out) / name / res.scenario.variant)
        print(f"{res.scenario.title} -- variant {res.scenario.variant}  [{res.scenario.source}]")
        for engine, m in res.metrics.items():
            print(f"  {engine}:")
            for k, v in verdict_rows(m).items():
                print(f"    {k:22s} {v}")
    return results
