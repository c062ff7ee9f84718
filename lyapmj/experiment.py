"""Run a scenario in one or both engines and judge it: the API that the CLI
and the scripts in experiments/ call."""

from __future__ import annotations

import io
import json
import math
import os
import secrets
import sys
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import feasibility, kinematic, metrics, physics, signals
from .errors import ArgumentError
from .scenario import Scenario, builtin_names, load, variant_names
from .trajectory import Trajectory

ENGINES = ("kinematic", "physics")


@dataclass
class Result:
    """One scenario's runs: the Scene they ran in (compiled once: figures,
    video and metrics all use it), the trajectories and the metrics per engine."""

    scene: physics.Scene
    trajectories: dict[str, Trajectory]
    metrics: dict[str, dict]
    files: list = field(default_factory=list)     # what write_result wrote, where run_many wrote it
    cost: dict | None = None                      # the physics run's cost per control step (lyapmj.compare.cost)

    @property
    def scenario(self) -> Scenario:
        return self.scene.scenario


def run(scenario: Scenario | str, engines=ENGINES, duration: float | None = None,
        variant: str | None = None, search: bool = True, drift: bool = True,
        scene: physics.Scene | None = None, simulated: Trajectory | None = None,
        for_verdicts_only: bool = False) -> Result:
    """Every physics run gets its kinematic reference beside it, for the drift
    (``drift=False``: not, when only physics is asked for and no drift wanted;
    no verdict depends on it). ``search``: where the target is not reached,
    look for a motion that reaches it (lyapmj.feasibility; seconds per scenario).
    ``scene``: the scenario's Scene, if one is at hand (else it is compiled).
    ``simulated``: the physics run, where it was already stepped (a sweep's
    batch, ``physics.simulate_batch``), to be judged here.
    ``for_verdicts_only``: metrics without the parts no verdict reads (a
    sweep's row), physics's far pairs bounded rather than measured
    (``physics.simulate``'s ``bounded_clearance``)."""
    s = load(scenario, variant) if isinstance(scenario, str) else scenario
    T = s.duration if duration is None else duration
    bad = [e for e in engines if e not in ENGINES]
    if bad:
        raise ArgumentError("engine", f"{bad[0]!r} is not one of {ENGINES}")
    if not (math.isfinite(T) and T > 0):
        raise ArgumentError("duration", f"must be finite and > 0, got {T}")
    scene = scene if scene is not None and scene.scenario is s else physics.Scene(s)
    check_claims(scene)
    if "physics" in engines or s.disturbances:
        physics.run_steps(scene, T)             # a delay longer than the run: refused before anything runs
    trajs, out = {}, {}
    # the reference meets the run's observation and action disturbances, sampled on physics's steps
    dt = scene.model.opt.timestep
    sig = physics.signals_of(scene, int(round(T / dt))) if s.disturbances else None
    ref = kinematic.integrate(s.controller, s.q0, s.v0, T, signals=sig) \
        if drift or "kinematic" in engines else None
    if "kinematic" in engines:
        trajs["kinematic"] = ref
    if "physics" in engines:
        trajs["physics"] = simulated if simulated is not None else \
            physics.simulate(s, T, scene, bounded_clearance=for_verdicts_only and not _reads_clearance(s))
    for e, tr in trajs.items():
        # both engines judged by one geometry: MuJoCo's signed distances
        if tr.clearance is None:                 # (physics judges its pairs as it steps)
            tr.clearance = physics.clearance(scene, scene.qpos_along(tr))
        out[e] = metrics.evaluate(scene, tr, reference=ref if e == "physics" else None, duration=T,
                                  for_verdicts_only=for_verdicts_only)
    if "kinematic" in out:
        _second_opinion(s, ref, out["kinematic"], T)
    # whether anything could reach the target: a fact of the scenario, not of an engine
    feas = feasibility.judge(s, scene, reached=any(m["target_reached"] for m in out.values()),
                             search_path=search)
    for m in out.values():
        m["feasibility"] = feas
    return Result(scene, trajs, out)


def _second_opinion(s, ref, m, T):
    """A verdict that hangs on the reference gets a second, independent
    integration; where the two disagree, why, in numbers (m's verdicts
    decided again)."""
    # (LSODA integrates the undisturbed flow: no second opinion of a disturbed reference)
    why = kinematic.needs_check(ref, T, m["final_error"], s.tolerance) if ref.disturbed is None else None
    other = kinematic.second_opinion(s.controller, s.q0, s.v0, T, times=ref.t) if why else None
    check = metrics.reference_check(s, ref, m, other, why) if why else None
    if check and not check["agree"]:               # why they may disagree, with the numbers
        check["paths_apart"] = metrics.paths_apart(ref, *other["path"], other["rtol"], other["atol"])
        check["law_switches"] = kinematic.law_switches(s.controller, ref)
        # where the first of the two ended (LSODA's exit names its margin)
        other_first = other["end_time"] < ref.t[-1] and other["left_domain"]
        check["margin_unresolved"] = kinematic.margin_unresolved(
            s.controller, ref, until=min(other["end_time"], float(ref.t[-1])),
            term=other["left_domain"]["term"] if other_first else None)
    metrics.with_reference_check(m, check)


def _reads_clearance(s) -> bool:
    """Whether a claim of the scenario's own reads a clearance signal: then
    every pair's distance is measured at every step, never only bounded
    (a bound keeps the least clearance exact, not a window's)."""
    from . import stl
    return any(n.startswith("clearance") for c in s.claims for n in stl.compile(c.formula).signals)


def claims_applying(scene, entries) -> list:
    """The ``[[claim]]`` tables whose formulas read only signals the scene's runs have."""
    from . import stl
    known = set(signals.names(scene))
    return [e for e in entries if set(stl.compile(e["stl"]).signals) <= known]


def check_claims(scene):
    """Refuse, before anything runs, a claim of the scenario whose formula
    names a signal its runs lack (one line naming the claim)."""
    from . import stl
    known = signals.names(scene)
    for i, c in enumerate(scene.scenario.claims):
        stl.check_signals(stl.compile(c.formula), known, f"claim {c.name!r}")


def run_many(cases, duration=None, jobs=1, progress=False, search=True, out=None, figures=True,
             claims=()) -> list[Result]:
    """Several (scenario, variant) cases, or (scenario, variant, controller),
    in ``jobs`` processes; results in the order given. Each run is
    deterministic, so the order of execution changes nothing. With ``out``,
    each process also writes its runs' files (and figures) under
    ``out/<scenario>/<variant>/`` (``-<controller>`` after the variant for
    another controller than the thesis's: ``Result.files``). A case with its
    controller named also gets its cost (lyapmj.compare.cost).
    ``progress`` shows a bar on stderr. ``claims``: a user's ``[[claim]]``
    tables (``--claim-file``) judged of every case whose runs have the
    signals they read."""
    cases = list(cases)
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=len(cases), desc="runs", unit="run", file=sys.stderr)
    args = (duration, search, out, figures, tuple(claims))
    try:
        if jobs <= 1 or len(cases) <= 1:
            res = []
            for c in cases:
                res.append(_run_case(c, *args))
                bar and bar.update()
            return res
        from concurrent.futures import ProcessPoolExecutor
        with ProcessPoolExecutor(max_workers=min(jobs, len(cases))) as pool:
            futures = [pool.submit(_run_case, c, *args) for c in cases]
            for f in futures:
                f.add_done_callback(lambda _: bar and bar.update())
            return [f.result() for f in futures]
    finally:
        if bar:
            bar.close()


def _run_case(case, duration, search=True, out=None, figures=True, claims=()):
    from . import compare
    name, variant, *controller = case
    other = controller and controller[0] != "lbcs"
    changes = ({"controller.kind": controller[0]} if other else {}) | ({"claim": list(claims)} if claims else {})
    s = load(name, variant, changes=changes or None)
    scene = physics.Scene(s)
    if claims:                                  # (each claim where the case's runs have what it reads)
        names = {e["name"] for e in claims_applying(scene, claims)}
        s.claims = tuple(c for c in s.claims if c.name in names)
    res = run(s, duration=duration, search=search, scene=scene)
    if controller:
        res.cost = compare.cost(res)
    if out is not None:
        res.files = write_result(res, Path(out) / name / folder(res), figures=figures)
    return res


def folder(res: Result) -> str:
    """A case's folder under its scenario's: its variant, and its controller
    where that is not the thesis's."""
    from .compare import folder as named
    kind = res.scenario.controller.kind
    return res.scenario.variant + ("" if kind == "lbcs" else f"-{named(kind)}")


@dataclass(frozen=True)
class Studies:
    """What ``validate`` studies beside the claims matrix: ``robustness``, a
    budget per search of the robustness study (lyapmj.robustness) of every
    scenario validated; ``controllers``, other controllers judged on every
    case (lyapmj.compare.parse's list, the thesis's first); ``drives``, a
    budget per search of lyapmj.drive_needs on every scenario's real-drives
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
    from . import outdir, report
    out = Path(out)
    outdir.check(out, "validate")
    robustness, controllers, claims = studies.robustness, studies.controllers, list(studies.claims)
    if robustness is not None and robustness < 3:
        from .errors import ArgumentError
        raise ArgumentError("--robustness", f"a search needs at least 3 runs (LO, HI and one between), got {robustness}")
    if video is not None:
        from .render import check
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
    from . import robustness
    from .scenario import load
    names = list(dict.fromkeys(r.scenario.name for r in results))
    own = {n: load(n).variant for n in names}
    held = {(r.scenario.name, r.scenario.variant): robustness.holding(r.metrics["physics"]) for r in results
            if r.scenario.variant in (own[r.scenario.name], "real-drives")}
    # (its own variant, and on its real drives: a push there meets torque limits)
    return robustness.study(out / "robustness", names, budget=budget, duration=duration, held=held,
                            variants=(None, "real-drives"), claims=claims)["rows"]


def _drive_needs(results, out: Path, duration, budget: int) -> list[dict]:
    """What each claim of every scenario validated needs of its real drives
    (lyapmj.drive_needs), each study's files in ``out/drives/SCENARIO``."""
    from . import drive_needs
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
    from . import figures as fig
    from . import report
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
        from . import render
        sub = out / res.scenario.name / folder(res)
        files.append(Path(render.video(res, sub / "physics" / "video.mp4", **video)["path"]))
    rel = [str(f.relative_to(out)) for f in files]
    return {"figures": [f for f in rel if not f.endswith(".mp4")], "videos": [f for f in rel if f.endswith(".mp4")]}


def _comparison_figures(results, all_m, out: Path, figures=True) -> dict:
    """Per scenario with several variants to compare: its clearance figures."""
    from . import figures as figures_mod, report
    compare = {}
    for name, _, _ in report.comparison(all_m):
        runs = [r for r in results if r.scenario.name == name]
        compare[name] = [str(f.relative_to(out)) for f in
                         figures_mod.clearance_variants(runs, out / name / "figures", figures_mod.formats(figures))]
    return compare


def all_cases(names=None):
    """Every built-in scenario in every variant it defines."""
    return [(n, v) for n in (names or builtin_names()) for v in variant_names(n)]


def reproduce(name: str, out: str | Path = "results") -> list[Result]:
    """Run one built-in scenario in both engines and every variant, write
    DIR/<name>/<variant>/<engine>/ and print the verdicts: what each script in
    experiments/ does."""
    from .report import verdict_rows
    results = run_many(all_cases([name]))
    for res in results:
        write_result(res, Path(out) / name / res.scenario.variant)
        print(f"{res.scenario.title} -- variant {res.scenario.variant}  [{res.scenario.source}]")
        for engine, m in res.metrics.items():
            print(f"  {engine}:")
            for k, v in verdict_rows(m).items():
                print(f"    {k:22s} {v}")
    return results


def jsonable(x):
    """Plain JSON: numpy scalars to Python, NaN and infinities to null."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, (np.integer, int)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(x) else None
    return x


def write_atomic(path: Path, data: bytes | str):
    """Write to a temporary file beside ``path`` and rename it into place, so an
    interrupted write never leaves a file that looks finished."""
    path.parent.mkdir(parents=True, exist_ok=True)
    # created like any other file, with the user's umask (mkstemp's 0600
    # would keep results from everyone else), under a name no one else uses
    tmp = path.parent / f".{path.name}.{os.getpid()}.{secrets.token_hex(6)}"
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data.encode() if isinstance(data, str) else data)
        os.replace(tmp, path)
    except BaseException as e:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(e, OSError) and e.filename is None:       # (a failed write names no file)
            raise OSError(e.errno, e.strerror, str(path)) from e
        raise


def _npz(arrays: dict) -> bytes:
    """An .npz (numpy.load reads it) deflated at level 1: nearly as small as
    numpy's savez_compressed (level 6) for these series, in a fraction of the time."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as z:
        for k, a in arrays.items():
            with z.open(f"{k}.npy", "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(a), allow_pickle=False)
    return buf.getvalue()


def write_result(res: Result, out: Path, figures: bool = True, video: dict | None = None) -> list[Path]:
    """DIR/<engine>/metrics.json and DIR/<engine>/trajectory.npz per engine, the
    figures in DIR/figures/, and with ``video`` (the options of render.video)
    DIR/physics/video.mp4. Returns the figure and video files.

    Everything is written into a hidden folder beside DIR first and moved
    into place once all of it is written: a write that fails (a full disk)
    or a process killed mid-way leaves no file in DIR half-written."""
    import shutil
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    for old in out.parent.glob(f".{out.name}.partial-*"):      # left by a process that was killed
        if not _alive(int(old.name.rsplit("-", 2)[1])):
            shutil.rmtree(old, ignore_errors=True)
    stage = out.parent / f".{out.name}.partial-{os.getpid()}-{secrets.token_hex(4)}"
    try:
        files = _write_result(res, stage, figures, video)
        for f in sorted(p for p in stage.rglob("*") if p.is_file()):
            dest = out / f.relative_to(stage)
            dest.parent.mkdir(parents=True, exist_ok=True)
            os.replace(f, dest)
    except OSError as e:
        # named by where the file was to go
        name = str(e.filename or "").replace(str(stage), str(out))
        raise OSError(e.errno, e.strerror, name or str(out)) from e
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return [out / f.relative_to(stage) for f in files]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass
    return True


def _write_result(res: Result, out: Path, figures: bool, video: dict | None) -> list[Path]:
    for engine, m in res.metrics.items():
        write_atomic(out / engine / "metrics.json", json.dumps(jsonable(m), indent=2) + "\n")
        tr = res.trajectories[engine]
        arrays = dict(q=tr.q, v=tr.v, u=tr.u, W=tr.W, coords=np.array(res.scenario.robot.coords),
                      margins=np.array(res.scenario.potential.names),
                      **(tr.physics.series() if tr.physics is not None else {}),
                      pairs=np.array(res.scene.pair_names), clearances=tr.clearance,
                      **{f"violation_{k}": x for k, x in (tr.violations or {}).items()})
        arrays |= dict(signals.of_run(res.scene, tr))        # every named signal (docs/metrics.md)
        write_atomic(out / engine / "trajectory.npz", _npz(arrays))
        if tr.error:                                # a user's controller raised: its traceback, for its author
            write_atomic(out / engine / "controller-error.txt", tr.error)
    files = []
    if figures:
        from . import figures as fig                # matplotlib only when drawing
        files += fig.write_all(res, out / "figures", fig.formats(figures))
    if video is not None and "physics" in res.trajectories:
        from . import render                        # OpenGL only when rendering
        files.append(Path(render.video(res, out / "physics" / "video.mp4", **video)["path"]))
    return files
