"""How far each claim that holds in physics survives what a real robot meets:
for every thesis scenario, one falsification (lyapmj.studies.falsify) per claim and
per axis. The axes:

* ``push``: a push along x on the end effector's body, 0.05 long at a
  quarter of the run, from 0 to ``PUSH_MAX``;
* ``obs_delay``: the controller reads q and v this many physics steps late,
  from 0 to ``DELAY_MAX``;
* ``obs_noise``: white noise of this standard deviation per physics step on
  every q and v the controller reads, from 0 to ``NOISE_MAX``.

The thesis has no disturbances: the axes and their ranges are this study's
choice (a push far beyond a link's weight, a delay of a fifth of a time unit
at the models' step of 1e-3, noise of a tenth of a radian).

``study`` writes each search's folder, ``robustness.json`` and
``robustness.md`` (the smallest break found per claim and axis, linked to its
counterexample).
"""

from __future__ import annotations

import json
from pathlib import Path

from lyapmj.claims import registry
from lyapmj.studies import falsify
from lyapmj import physics
from lyapmj.studies import experiment
from lyapmj.output.files import write_atomic
from lyapmj.output import study_tables
from lyapmj.physics import load
from lyapmj.scenarios.scenario import builtin_names, variant_names

__all__ = ["AXES", "study", "claims_that_hold"]

PUSH_MAX = 1000.0      # N; the ideal velocity servos reject far more (a softer robot: physics.drive, docs/drives.md)
DELAY_MAX = 200        # physics steps
NOISE_MAX = 0.1        # per step, in the coordinates' own units
AXES = ("push", "obs_delay", "obs_noise")
# the claims a falsification may break: those judged of a physics run as a whole (Claim.searched)
CLAIMS = tuple(c.name for c in registry.BUILTIN if c.searched)


def _end_effector_body(scene) -> str:
    s = scene.scenario
    site = scene.sites[s.robot.point_names.index(s.controlled_point)]
    return scene.model.body(int(scene.model.site_bodyid[site])).name


def axis(name: str, scene, duration: float):
    """(the values set over the scenario, the axis PATH=LO:HI) of one robustness axis."""
    if name == "push":
        push = {"on": "push", "shape": "impulse", "body": _end_effector_body(scene), "force": [0.0, 0.0, 0.0],
                "start": duration / 4, "duration": 0.05}
        return {"disturbance": [push]}, f"disturbance[0].force[0]=0:{PUSH_MAX:g}"
    if name == "obs_delay":
        return {}, f"physics.obs_delay=0:{DELAY_MAX}"
    if name == "obs_noise":
        return ({"disturbance": [{"on": "observation", "shape": "white_noise", "amplitude": 0.0}]},
                f"disturbance[0].amplitude=0:{NOISE_MAX:g}")
    raise ValueError(f"no robustness axis {name!r}")


def claims_that_hold(name, variant: str | None, duration: float) -> list[str]:
    """The claims that hold of the scenario's undisturbed physics run
    (``name``: a built-in's, or the Scenario itself)."""
    s = name if not isinstance(name, str) else load(name, variant)
    m = experiment.run(s, ("physics",), duration, search=False, drift=False).metrics["physics"]
    return holding(m)


def holding(m: dict) -> list[str]:
    """The claims that hold of a physics run's metrics."""
    return [c.name for c in registry.of_metrics(m) if c.searched and m["verdicts"][c.name]["ok"] is True]


def study(out: Path, names=None, axes=AXES, budget: int = 8, duration: float | None = None, held=None,
          variants=(None,), claims=()) -> dict:
    """Every thesis scenario (``names``: some), every claim that holds, every
    axis, in each of ``variants`` a scenario has (None: its own; "real-drives":
    a push on its real drives); ``held``: (name, variant) -> the claims that
    hold, where already judged (a validation's physics runs); ``claims``: a
    user's ``[[claim]]`` tables, judged and searched where a scenario's runs
    have the signals they read."""
    out = Path(out)
    rows = []
    for name in names or builtin_names():
        for variant in variants:
            if variant is not None and variant not in variant_names(name):
                continue
            s = load(name, variant)
            scene = physics.Scene(s)
            given = experiment.claims_applying(scene, claims) if claims else []
            if given:
                s = load(name, variant, changes={"claim": given})
                scene = physics.Scene(s)
            T = s.duration if duration is None else duration
            own = [c.name for c in registry.of(s) if c.searched]
            names_held = (held or {}).get((name, s.variant))
            names_held = claims_that_hold(s, variant, T) if names_held is None else \
                [c for c in own if c in names_held]
            for ax in axes:
                runs = {}                           # one axis's runs serve every claim's search
                rows += [_one(out, s, scene, claim, ax, budget, T, runs, variant, given) for claim in names_held]
    order = [None, *[v for v in variants if v is not None]]
    rank = {}                                       # the registry's order, a scenario's own claims after
    for r in rows:
        rank.setdefault(r["claim"], len(CLAIMS) + len(rank)) if r["claim"] not in CLAIMS else None
    rows.sort(key=lambda r: (r["scenario"], order.index(None if r["own"] else r["variant"]),
                             CLAIMS.index(r["claim"]) if r["claim"] in CLAIMS else rank[r["claim"]],
                             list(axes).index(r["axis"])))
    write_atomic(out / "robustness.json", json.dumps(rows, indent=2) + "\n")
    write_atomic(out / "robustness.md", study_tables.robustness_table(rows))
    return {"rows": rows}


def _one(out, s, scene, claim, ax, budget, T, runs, variant=None, given=()) -> dict:
    fixed, text = axis(ax, scene, T)
    if given:
        fixed = fixed | {"claim": list(given)}
    search = falsify.Search(s.name, variant, claim, falsify.parse_axis(text), duration=T, fixed=fixed, budget=budget,
                            rows=runs)
    res = falsify.run(search)
    where = out / s.name / (f"{claim}-{ax}" if variant is None else f"{variant}/{claim}-{ax}")
    falsify.write(search, res, where)
    return {"scenario": s.name, "variant": s.variant, "own": variant is None, "claim": claim, "axis": ax,
            "path": search.axis.path,
            "found": res["found"], "holds_up_to": res["holds_up_to"], "fails_at": res["fails_at"],
            "hi": search.axis.hi, "runs": res["runs"], "folder": str(where.relative_to(out)),
            "sentence": falsify.sentence(res)}


