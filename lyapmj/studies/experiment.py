"""Run a scenario in one or both engines and judge it: the API that the CLI
and the scripts in experiments/ call."""

from __future__ import annotations

import time
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path


from lyapmj.studies import feasibility
from lyapmj.reference import integrate as kinematic
from lyapmj.judge import metrics, signals
from lyapmj import physics
from lyapmj.errors import ArgumentError
from lyapmj.physics import load
from lyapmj.scenarios.scenario import Scenario, builtin_names, variant_names
from lyapmj.scenarios.trajectory import Trajectory
from lyapmj.output.files import write_result
from lyapmj.studies import executor

__all__ = ["ENGINES", "Result", "run", "run_many", "all_cases", "cost", "check_claims", "claims_applying"]

ENGINES = ("kinematic", "physics")
MIN_TIMED = 100                # steps: a shorter run is not timed (cost)


@dataclass
class Result:
    """One scenario's runs: the Scene they ran in (compiled once: figures,
    video and metrics all use it), the trajectories and the metrics per engine."""

    scene: physics.Scene
    trajectories: dict[str, Trajectory]
    metrics: dict[str, dict]
    files: list = field(default_factory=list)     # what write_result wrote, where run_many wrote it
    cost: dict | None = None                      # the physics run's cost per control step (``cost``)

    @property
    def scenario(self) -> Scenario:
        return self.scene.scenario


def run(scenario: Scenario | str, engines=ENGINES, duration: float | None = None,
        variant: str | None = None, search: bool = True, drift: bool = True,
        scene: physics.Scene | None = None, simulated: Trajectory | None = None,
        for_verdicts_only: bool = False) -> Result:
    """One scenario in its engines, each run judged.

    Args:
        scenario: a Scenario, or a built-in's name or a file's path (loaded
            with its model's names checked, in ``variant``).
        engines: a subset of ENGINES, ("kinematic", "physics").
        duration: the time to run (default: the scenario's).
        variant: the variant of a scenario given by name or path.
        search: where the target is not reached, look for a motion that
            reaches it (lyapmj.studies.feasibility; seconds per scenario).
        drift: every physics run gets its kinematic reference beside it, for
            the drift (False: not, when only physics is asked for and no
            drift wanted; no verdict depends on it).
        scene: the scenario's Scene, if one is at hand (else it is compiled).
        simulated: the physics run, where it was already stepped (a sweep's
            batch, ``physics.simulate_batch``), to be judged here.
        for_verdicts_only: metrics without the parts no verdict reads (a
            sweep's row), physics's far pairs bounded rather than measured
            (``physics.simulate``'s ``bounded_clearance``).

    Returns:
        Result: the Scene, a Trajectory per engine (t (N,), q (N, nq), v
        (N, nv), ...) and the metrics per engine (lyapmj.judge.metrics).
    """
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
    # the engines run first, the judge reads what they gave: the reference's
    # second look, then physics, then every pair's clearance
    opinion = kinematic.second_look(s, ref, T) if "kinematic" in engines else None
    if "kinematic" in engines:
        trajs["kinematic"] = ref
    if "physics" in engines:
        trajs["physics"] = simulated if simulated is not None else \
            physics.simulate(s, T, scene, bounded_clearance=for_verdicts_only and not _reads_clearance(s))
    for e, tr in trajs.items():
        # both engines judged by one geometry: MuJoCo's signed distances
        # (physics measures its pairs as it steps)
        physics.measured(scene, tr)
        out[e] = metrics.evaluate(scene, tr, reference=ref if e == "physics" else None, duration=T,
                                  for_verdicts_only=for_verdicts_only)
    if "kinematic" in out:
        metrics.judge_reference(s, ref, out["kinematic"], opinion)
    # whether anything could reach the target: a fact of the scenario, not of an engine
    feas = feasibility.judge(s, scene, reached=any(m["target_reached"] for m in out.values()),
                             search_path=search)
    for m in out.values():
        m["feasibility"] = feas
    return Result(scene, trajs, out)


def _reads_clearance(s) -> bool:
    """Whether a claim of the scenario's own reads a clearance signal: then
    every pair's distance is measured at every step, never only bounded
    (a bound keeps the least clearance exact, not a window's)."""
    from lyapmj.claims import stl
    return any(n.startswith("clearance") for c in s.claims for n in stl.compile(c.formula).signals)


def claims_applying(scene, entries) -> list:
    """The ``[[claim]]`` tables whose formulas read only signals the scene's runs have."""
    from lyapmj.claims import stl
    known = set(signals.names(scene))
    return [e for e in entries if set(stl.compile(e["stl"]).signals) <= known]


def check_claims(scene):
    """Refuse, before anything runs, a claim of the scenario whose formula
    names a signal its runs lack (one line naming the claim)."""
    from lyapmj.claims import stl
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
    controller named also gets its cost (``cost``).
    ``progress`` shows a bar on stderr. ``claims``: a user's ``[[claim]]``
    tables (``--claim-file``) judged of every case whose runs have the
    signals they read. A case that raises ends them all (lyapmj.studies.executor):
    in processes, the first error to arrive is raised and the cases not
    started are dropped."""
    cases = list(cases)
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=len(cases), desc="runs", unit="run", file=sys.stderr)
    args = (duration, search, out, figures, tuple(claims))
    try:
        return executor.in_order(_run_case, [(c, *args) for c in cases], executor.Where(jobs),
                                 each=bar.update if bar else None)
    finally:
        if bar:
            bar.close()


def _run_case(case, duration, search=True, out=None, figures=True, claims=()):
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
        res.cost = cost(res)
    if out is not None:
        res.files = write_result(res, Path(out) / name / folder(res), figures=figures)
    return res


def folder(res: Result) -> str:
    """A case's folder under its scenario's: its variant, and its controller
    where that is not the thesis's."""
    kind = res.scenario.controller.kind
    return res.scenario.variant + ("" if kind == "lbcs" else f"-{controller_folder(kind)}")


def all_cases(names=None):
    """Every built-in scenario in every variant it defines."""
    return [(n, v) for n in (names or builtin_names()) for v in variant_names(n)]


def cost(res) -> dict | None:
    """The physics run's cost per control step beside a bare mj_step along
    its own motion: the run timed again (the same run; best of three), less
    a run of one step (what a run costs whatever its length: its records,
    the clearance of its last sample), over its steps. None for a run of
    fewer than MIN_TIMED steps."""
    tr = res.trajectories.get("physics")
    if tr is None:
        return None
    s, scene = res.scenario, res.scene
    T, dt = res.metrics["physics"]["duration"], scene.model.opt.timestep
    steps = len(tr.t) - 1
    if steps < MIN_TIMED:
        return None
    whole, one = _timed(lambda: physics.simulate(s, T, scene)), _timed(lambda: physics.simulate(s, dt, scene))
    step = max(whole - one, 0.0) / (steps - 1)
    bare = physics.bare_cost(scene, tr)
    return {"step_us": 1e6 * step, "bare_us": 1e6 * bare, "ratio": step / bare}


def _timed(fn, repeat=3) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def controller_folder(kind: str) -> str:
    """A controller's folder name: its kind, a user's class by its class name
    and the file or module it comes from (``my_controller.py-Saturated``)."""
    where, _, name = kind.rpartition(":")
    return kind if not where else f"{Path(where).name}-{name}"
