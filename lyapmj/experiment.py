"""Run a scenario in one or both engines and judge it: the API that the CLI
and the scripts in experiments/ call."""

from __future__ import annotations

import json
import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import kinematic, metrics, physics
from .scenario import Scenario, load
from .trajectory import Trajectory

ENGINES = ("kinematic", "physics")


@dataclass
class Result:
    scenario: Scenario
    trajectories: dict[str, Trajectory]
    metrics: dict[str, dict]


def run(scenario: Scenario | str, engines=ENGINES, duration: float | None = None) -> Result:
    """Every physics run gets its kinematic reference beside it, for the drift."""
    s = load(scenario) if isinstance(scenario, str) else scenario
    T = s.duration if duration is None else duration
    bad = [e for e in engines if e not in ENGINES]
    if bad:
        raise ValueError(f"engine: {bad[0]!r} is not one of {ENGINES}")
    if not (math.isfinite(T) and T > 0):
        raise ValueError(f"duration: must be finite and > 0, got {T}")
    scene = physics.Scene(s)
    trajs, out = {}, {}
    ref = kinematic.integrate(s.controller, s.q0, s.v0, T)
    if "kinematic" in engines:
        trajs["kinematic"] = ref
        out["kinematic"] = metrics.evaluate(s, ref, scene)
    if "physics" in engines:
        ph = physics.simulate(s, T, scene)
        trajs["physics"] = ph
        out["physics"] = metrics.evaluate(s, ph, scene, reference=ref)
    for m in out.values():
        m["duration"] = T
    return Result(s, trajs, out)


def run_many(names, duration=None, jobs=1) -> list[Result]:
    """Several scenarios, in ``jobs`` processes; results in the order of ``names``.
    Each run is deterministic, so the order of execution changes nothing."""
    if jobs <= 1 or len(names) <= 1:
        return [run(n, duration=duration) for n in names]
    from concurrent.futures import ProcessPoolExecutor
    with ProcessPoolExecutor(max_workers=min(jobs, len(names))) as pool:
        return list(pool.map(_run_named, names, [duration] * len(names)))


def _run_named(name, duration):
    return run(name, duration=duration)


def reproduce(name: str, out: str | Path = "results") -> Result:
    """Run one built-in scenario in both engines, write DIR/<name>/<engine>/ and
    print its verdicts: what each script in experiments/ does."""
    from .report import verdict_rows
    res = run(name)
    write_result(res, Path(out) / name)
    print(f"{res.scenario.title}  [{res.scenario.source}]")
    for engine, m in res.metrics.items():
        print(f"  {engine}:")
        for k, v in verdict_rows(m).items():
            print(f"    {k:22s} {v}")
    return res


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
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data.encode() if isinstance(data, str) else data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_result(res: Result, out: Path):
    """DIR/<engine>/metrics.json and DIR/<engine>/trajectory.npz per engine."""
    for engine, m in res.metrics.items():
        write_atomic(out / engine / "metrics.json", json.dumps(jsonable(m), indent=2) + "\n")
        tr = res.trajectories[engine]
        import io
        buf = io.BytesIO()
        np.savez_compressed(buf, t=tr.t, q=tr.q, v=tr.v, u=tr.u, V=tr.V, W=tr.W,
                            coords=np.array(res.scenario.robot.coords),
                            margins=np.array(res.scenario.potential.names),
                            **{k: v for k, v in tr.extra.items() if isinstance(v, np.ndarray)})
        write_atomic(out / engine / "trajectory.npz", buf.getvalue())
