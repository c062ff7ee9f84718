"""What each claim needs of its drives (``lyapmj drives SCENARIO``).

For a scenario's variant with real drives (default ``real-drives``; a
variant that declares none takes its scenario's real-drives drive), every
claim that holds in physics on the ideal drive (the same variant with
``[physics.drive]`` replaced by the ideal one) is searched, with the
falsifier (lyapmj.studies.falsify, one axis in ratios), for

* the least torque limit at which it still holds, as one factor on every
  limit of the variant's drive (``physics.drive.torque_scale``), from a
  factor that covers the ideal run's peak force (twice it; at least 2)
  down to a thousandth of the catalogue's limits or of that factor,
  whichever is less;
* where the drive is a servo, the least bandwidth (``physics.drive.bandwidth``),
  from the time step's Nyquist frequency over 4 down to a thousandth of it,
  at that covering torque factor, so that the gain alone decides.

Outcomes need not be monotone in either: each search reports the boundary
nearest the covering end (the span over which every value tried held), its
bracket, the runs that decided it, and a counterexample file that
``lyapmj run`` replays. A claim that fails at the covering end fails there
(one run), at a torque that covers twice what the ideal drive gave: the
servo's lag, its speed limits, its armature or damping may break it, or a
demand above that.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from lyapmj.claims import registry as claims
from lyapmj.studies import experiment, falsify, sweep
from lyapmj.output.files import write_atomic
from lyapmj.output import study_tables
from lyapmj.errors import ArgumentError
from lyapmj.physics import load
from lyapmj.scenarios.scenario import read_dict, variant_names

__all__ = ["Study", "run", "write"]

# the claims searched: those judged of a physics run as a whole (the robustness study's), but the
# drive's own (the study varies the drive)
CLAIMS = tuple(c.name for c in claims.BUILTIN if c.searched and not c.of_drive)
BUDGET = 12              # runs a search
SPAN = 1e-3              # each search goes down to this share of where it starts


@dataclass(frozen=True)
class Study:
    scenario: str
    variant: str = "real-drives"
    budget: int = BUDGET
    duration: float | None = None
    jobs: int = 1
    dask: str | None = None


def covering_scale(scenario, ideal_metrics) -> float:
    """The torque factor at which every limit of the scenario's drive covers
    twice the ideal run's peak force on its joint (at least 2)."""
    drive, need = scenario.physics.drive, 2.0
    for name, e in ideal_metrics["drive"]["actuators"].items():
        limit = drive.of(name).torque_limit
        if limit and e["torque_peak"] is not None:
            need = max(need, 2.0 * e["torque_peak"] / limit)
    return need


def drive_of(study: Study) -> dict:
    """The drive searched: the variant's own, where any velocity's is a real
    one; else its scenario's real-drives variant's (``{}``: the variant's
    own). Refused in one line where there is none to take."""
    s = load(study.scenario, study.variant)
    if any(s.physics.drive.of(n).kind != "ideal" for n in s.robot.velocities):
        return {}
    borrowed = None
    if "real-drives" in variant_names(study.scenario):
        borrowed = read_dict(study.scenario, "real-drives").get("physics", {}).get("drive")
    real = borrowed and any(load(study.scenario, study.variant, changes={"physics.drive": borrowed})
                            .physics.drive.of(n).kind != "ideal" for n in s.robot.velocities)
    if not real:
        raise ArgumentError("--variant", f"{s.name} ({s.variant}) runs on the ideal drive and has no real-drives "
                                         "variant whose drive to search: give a variant with a [physics.drive]")
    return {"physics.drive": borrowed}


def run(study: Study, out: Path | None = None) -> dict:
    """The study: which claims hold on the ideal drive, and per claim what it
    needs of the torque (and a servo's bandwidth); each search's files under
    ``out/CLAIM-torque_scale``, ``out/CLAIM-bandwidth`` where ``out`` is given."""
    borrowed = drive_of(study)
    s = load(study.scenario, study.variant, changes=borrowed)
    ideal = experiment.run(load(study.scenario, study.variant, changes={"physics.drive": {"kind": "ideal"}}),
                           ("physics",), study.duration, search=False).metrics["physics"]
    searched = [c.name for c in claims.of_metrics(ideal) if c.searched and not c.of_drive]
    holding = [c for c in searched if ideal["verdicts"][c]["outcome"] == "holds"]
    scale = covering_scale(s, ideal)
    kinds = {s.physics.drive.of(n).kind for n in s.robot.velocities}
    nyquist = 1.0 / (2.0 * (s.physics.actuation.timestep or _timestep(s)))
    out_claims = {}
    for claim in holding:
        low = SPAN                                # (a thousandth of the catalogue's limits: the start is at least 2)
        entry = {"torque": _search(study, claim, "physics.drive.torque_scale", scale, low, borrowed, out)}
        t = entry["torque"]
        if "servo" in kinds and (t["fails_at_start"] or t.get("refused")):
            # the servo's own bandwidth breaks it at any torque: the torque it needs at the top bandwidth
            entry["torque_at_top_bandwidth"] = _search(
                study, claim, "physics.drive.torque_scale", scale, low,
                {**borrowed, "physics.drive.bandwidth": nyquist / 4}, out, "torque_scale-top_bandwidth")
        if "servo" in kinds:
            entry["bandwidth"] = _search(study, claim, "physics.drive.bandwidth", nyquist / 4, nyquist / 4 * SPAN,
                                         {**borrowed, "physics.drive.torque_scale": scale}, out)
        out_claims[claim] = entry
    return {"scenario": s.name, "variant": s.variant, "drive": s.physics.drive.kind,
            "drive_from": "real-drives" if borrowed else s.variant,
            "ideal": {c: ideal["verdicts"][c]["outcome"] for c in searched}, "holds_on_ideal": holding,
            "covering_torque_scale": scale, "claims": out_claims}


def _timestep(s) -> float:
    from lyapmj import physics
    return float(physics.Scene(s).model.opt.timestep)


def _search(study: Study, claim, path, lo, hi, fixed, out, folder=None) -> dict:
    search = falsify.Search(study.scenario, study.variant, claim, (sweep.Axis(path, lo, hi),),
                            duration=study.duration, fixed=fixed, budget=study.budget, jobs=study.jobs,
                            dask=study.dask, log=True)
    try:
        res = falsify.run(search)
    except falsify.NotShownAtStart as e:      # (its start's run ended before the claim could be judged)
        return {"path": path, "from": lo, "to": hi, "fixed": fixed, "refused": str(e), "runs": 1, "found": False,
                "fails_at_start": False, "least_holding": None, "fails_at": None}
    if out is not None:
        falsify.write(search, res, Path(out) / f"{claim}-{folder or path.rsplit('.', 1)[-1]}")
    decided = [e["run"] for e in res["history"] if e["value"] in (res["holds_up_to"], res["fails_at"])]
    return {"path": path, "from": lo, "to": hi, "fixed": fixed, "least_holding": res["holds_up_to"],
            "fails_at": res["fails_at"], "not_shown_from": res["not_shown_from"],
            "found": res["found"], "fails_at_start": res["found"] and res["holds_up_to"] is None,
            "runs": res["runs"], "decided_by": decided, "outcomes": res["outcomes"], "sentence": falsify.sentence(res)}


def write(res: dict, out: Path) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    write_atomic(out / "drives.json", json.dumps(res, indent=2) + "\n")
    write_atomic(out / "drives.md", f"# What each claim of {res['scenario']} needs of its drives\n\n" + study_tables.drives_table(res))
    return [out / "drives.json", out / "drives.md"]
