"""Sweeps: one scenario run over a grid or a random sample of changed values.

A sweep varies key paths of a scenario file (as ``lyapmj show`` prints it):
``--vary PATH=LO:HI:N`` axes make a grid (their product), ``--sample
PATH=LO:HI`` axes a random sample of ``samples`` points that depends on the
seed alone. Both together: every grid point with every sample point.

Every run is exactly ``lyapmj run SCENARIO --set PATH=VALUE ...`` (the same
loading, engines and verdicts), so a row of the table is that run's record.
Runs are cut into chunks of ``chunk_size`` in run order; each chunk is
computed in a worker process and written atomically as its own Parquet file,
so an interrupted sweep keeps every chunk it finished and ``resume`` runs
only the rest. The table is the same for any number of jobs and any chunk
size.

Output, in DIR: ``sweep.json`` (the manifest: the spec, its runs and
chunking, the versions and the machine), ``chunks/chunk-NNNNN.parquet`` and
``table.parquet`` (every row in run order: pandas, polars and DuckDB read it).
"""

from __future__ import annotations

import functools
import json
import math
import os
import platform
import re
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

import numpy as np

from lyapmj._version import __version__
from lyapmj.claims import registry as claims
from lyapmj.errors import ArgumentError, ScenarioError
from lyapmj.studies.experiment import ENGINES
from lyapmj.output.files import jsonable, write_atomic
from lyapmj.claims.registry import BUILTIN, least_clearance
from lyapmj.judge.rates import OUTCOMES, outcome
from lyapmj.studies import executor
from lyapmj.scenarios.scenario import ACTUATION, Actuation, get_path, read_dict, set_path
from lyapmj.scenarios.schema import Section

CHUNK_SIZE = 16
MAX_RUNS = 10_000_000            # a grid beyond this is refused with its size
_RANGE = re.compile(r"^\s*([^:]+):([^:]+)(?::([^:]+))?\s*$")


@dataclass(frozen=True)
class Axis:
    path: str
    lo: float
    hi: float
    n: int | None = None          # grid points; None for a sampled axis
    whole: bool = False           # the value is a whole number (a control period): rounded

    def value(self, x: float):
        return int(round(x)) if self.whole else float(x)


def parse_axis(text: str, option: str, shown: str | None = None, ordered: bool = True) -> Axis:
    """``PATH=LO:HI:N`` (``--vary``) or ``PATH=LO:HI`` (``--sample``); errors
    name ``shown`` (default: ``option``). ``ordered``: LO <= HI (a
    falsification's range may run towards negative values: not)."""
    from lyapmj.scenarios.scenario import parse_value
    from lyapmj.scenarios.schema import number
    shown = shown or option
    path, eq, rng = text.partition("=")
    m = _RANGE.match(rng) if eq else None
    grid = option == "--vary"
    if not path.strip() or not m or (m.group(3) is None) == grid:
        raise ArgumentError(shown, f"expected PATH=LO:HI{':N' if grid else ''}, got {text!r}")
    path = path.strip()
    lo = number(parse_value(m.group(1)), f"{shown} {path} LO")
    hi = number(parse_value(m.group(2)), f"{shown} {path} HI")
    if ordered and lo > hi:
        raise ArgumentError(f"{shown} {path}", f"LO {lo:g} > HI {hi:g}")
    n = None
    if grid:
        try:
            n = int(m.group(3))
        except ValueError:
            raise ArgumentError(f"{shown} {path}", f"N must be a whole number, got {m.group(3)!r}") from None
        if n < 1:
            raise ArgumentError(f"{shown} {path}", f"N must be >= 1, got {n}")
        if n == 1 and lo != hi:
            raise ArgumentError(f"{shown} {path}", f"N = 1 runs one value: give it as LO = HI "
                                                   f"({path}={lo:g}:{lo:g}:1), or N >= 2 to reach HI {hi:g}")
    return Axis(path, lo, hi, n)


@dataclass(frozen=True)
class Spec:
    """What a sweep runs: everything the table depends on (the manifest's spec)."""

    scenario: str                 # a built-in name or a .toml path
    variant: str | None = None
    vary: tuple = ()              # grid Axes
    sample: tuple = ()            # sampled Axes
    samples: int = 0
    seed: int = 0
    engine: str = "physics"       # physics, kinematic or both
    duration: float | None = None
    fixed: dict = field(default_factory=dict)   # --set values common to every run

    def __post_init__(self):
        # an axis over a whole-number setting (a control period, a noise seed) takes whole numbers
        for name in ("vary", "sample"):
            object.__setattr__(self, name, tuple(replace(a, whole=a.path in WHOLE) for a in getattr(self, name)))

    def check(self):
        """Refuse, before anything runs, what cannot be swept (one line naming the field)."""
        if self.engine not in (*ENGINES, "both"):
            raise ArgumentError("--engine", f"{self.engine!r} is not one of {(*ENGINES, 'both')}")
        if not self.vary and not self.sample:
            raise ArgumentError("--vary", "give at least one --vary or --sample axis")
        if self.sample and self.samples < 1:
            raise ArgumentError("--samples", f"a --sample axis needs --samples N >= 1, got {self.samples}")
        if not (isinstance(self.seed, int) and self.seed >= 0):
            raise ArgumentError("--seed", f"must be a whole number >= 0, got {self.seed!r}")
        if self.duration is not None and not (math.isfinite(self.duration) and self.duration > 0):
            raise ArgumentError("--duration", f"must be finite and > 0, got {self.duration}")
        paths = [a.path for a in (*self.vary, *self.sample)]
        for a in (*self.vary, *self.sample):
            if a.whole and (a.lo != int(a.lo) or a.hi != int(a.hi)):
                raise ArgumentError(a.path, f"takes whole numbers: LO and HI too, got {a.lo:g}:{a.hi:g}")
        dup = {p for p in paths if paths.count(p) > 1}
        if dup:
            raise ArgumentError("--vary", f"{sorted(dup)[0]} is an axis twice")
        data = read_dict(self.scenario, self.variant)
        for p in self.fixed:
            get_path(data, p)                    # the scenario has it, or ScenarioError naming it
        for p, v in self.fixed.items():          # (an axis may vary what a --set gives: a disturbance)
            data = set_path(data, p, v)
        for p in (*paths, *self.fixed):
            get_path(data, p)
            if self.engine == "kinematic" and p.split(".")[0] == "physics" and (
                    p.split(".")[-1] in ACTUATION or p.split(".")[:2] == ["physics", "drive"]):
                raise ArgumentError(p, "a physics axis: not with --engine kinematic")
        if self.n_runs > MAX_RUNS:
            raise ArgumentError("--vary", f"{self.n_runs:,} runs: more than {MAX_RUNS:,}")

    @property
    def n_runs(self) -> int:
        n = math.prod(a.n for a in self.vary) if self.vary else 1
        return n * (self.samples if self.sample else 1)

    def engines(self):
        return ENGINES if self.engine == "both" else (self.engine,)

    def point(self, i: int) -> dict:
        """Run i's changes (path -> value): run order is the grid's product
        (last axis fastest), each grid point with every sample point. The
        sample depends on the seed alone, not on chunks, jobs or workers."""
        S = self.samples if self.sample else 1
        g, j = divmod(i, S)
        out = dict(self.fixed)
        if self.vary:
            for a, k in zip(self.vary, np.unravel_index(g, [a.n for a in self.vary])):
                out[a.path] = a.value(a.lo if a.n == 1 else a.lo + (a.hi - a.lo) * int(k) / (a.n - 1))
        if self.sample:
            u = _draws(self.seed, self.samples, len(self.sample))[j]
            out.update({a.path: a.value(a.lo + (a.hi - a.lo) * x) for a, x in zip(self.sample, u)})
        return out

    def to_json(self) -> dict:
        d = asdict(self)
        d["vary"] = [asdict(a) for a in self.vary]
        d["sample"] = [asdict(a) for a in self.sample]
        return d


WHOLE = {f"physics.{f.name}" for f in fields(Actuation) if f.type == "int"}


def _is_whole(x):
    return isinstance(x, int) and not isinstance(x, bool)


_DRAWS = {}


def _draws(seed, n, d):
    """The sample's uniform draws (n, d), once per process."""
    key = (seed, n, d)
    if key not in _DRAWS:
        _DRAWS.clear()
        _DRAWS[key] = np.random.default_rng(seed).random((n, d))
    return _DRAWS[key]


def from_file(scenario: str, variant: str | None = None) -> dict:
    """The ``[sweep]`` table of a scenario file, as the keyword arguments of
    ``Spec`` (axes parsed): ``vary = ["PATH=LO:HI:N", ...]``, ``sample =
    ["PATH=LO:HI", ...]``, ``samples``, ``seed``, ``engine``, ``duration`` and
    ``set = { PATH = VALUE }`` (declared in ``lyapmj.scenarios.schema``). Empty where the
    file has none."""
    return from_table(read_dict(scenario, variant).get("sweep", {}))


def from_table(table) -> dict:
    """``from_file`` of a parsed ``[sweep]`` table."""
    t = Section(table, "sweep", "sweep")
    out = {key: tuple(parse_axis(a, f"--{key}") for a in t.read(key)) for key in ("vary", "sample") if t.has(key)}
    out |= {key: t.read(key) for key in ("samples", "seed", "engine", "duration") if t.has(key)}
    if t.has("set"):
        out["fixed"] = dict(t.read("set"))
    t.done()
    return out


def manifest(spec: Spec, chunk_size: int) -> dict:
    import mujoco
    import numba
    return {"spec": spec.to_json(), "runs": spec.n_runs, "chunk_size": chunk_size,
            "chunks": -(-spec.n_runs // chunk_size),
            "versions": {"lyapmj": __version__, "mujoco": mujoco.__version__, "numpy": np.__version__,
                         "numba": numba.__version__},
            "threads": {"numba": numba.config.NUMBA_NUM_THREADS, "cpus": os.cpu_count()},
            "machine": {"system": platform.system(), "machine": platform.machine(),
                        "processor": platform.processor(), "python": platform.python_version()}}


# ------------------------------------------------------------------ rows ----
SCHEMA_VERSION = 2                   # of a row's columns, beside metrics.json's (lyapmj.judge.metrics.SCHEMA_VERSION)


def claim_columns(claims) -> tuple:
    """(verdict, outcome, margin, violation) columns of these claims (lyapmj.claims):
    per claim its ok, its outcome (holds, fails, not shown, does not apply), its
    margin (positive where it holds); per claim judged along the run when a
    sample first violated it, and the share that did."""
    names = [c.name for c in claims]
    return (tuple(names), tuple(f"{k}_outcome" for k in names), tuple(f"{k}_margin" for k in names),
            tuple(x for c in claims if c.along for x in (f"{c.name}_first_violation",
                                                         f"{c.name}_violation_fraction")))


VERDICT_COLUMNS, OUTCOME_COLUMNS, MARGIN_COLUMNS, VIOLATION_COLUMNS = claim_columns(BUILTIN)


def _judged(spec) -> tuple:
    """The claims of the sweep's scenario, its own read from its file and
    ``--set``/``--claim-file`` (whatever the axes make of the rest)."""
    listed = spec.fixed.get("claim", read_dict(spec.scenario, spec.variant).get("claim", []))
    own = listed if isinstance(listed, list) else []
    return claims.BUILTIN + tuple(claims.user_claim(e["name"], e["stl"], e.get("words"), e.get("scale"), where=f"claim[{i}]")
                                  for i, e in enumerate(own))


def rows_of(run: int, changes: dict, metrics: dict, outside: bool) -> list[dict]:
    """One row per engine: the run, its changed values, every verdict as its
    own column (true, false or null), and the numbers behind them."""
    out = []
    for engine, m in metrics.items():
        ld, dv = m["left_domain"], m["diverged"]
        pair, least = least_clearance(m)
        row = {"run": run, **changes, "engine": engine, "refused": None, "schema_version": SCHEMA_VERSION}
        judged = claims.of_metrics(m)
        row.update({c.name: m["verdicts"][c.name]["ok"] for c in judged})
        row.update({f"{c.name}_outcome": m["verdicts"][c.name]["outcome"] for c in judged})
        row.update({f"{c.name}_margin": m["verdicts"][c.name]["margin"] for c in judged})
        for c in judged:
            if c.along:
                v = m["verdicts"][c.name]
                row[f"{c.name}_first_violation"], row[f"{c.name}_violation_fraction"] = (v["first_violation"],
                                                                                         v["violation_fraction"])
        row.update(final_error=m["final_error"], convergence_time=m["convergence_time"],
                   min_clearance=least, min_clearance_pair=pair,
                   left_domain_term=ld["term"] if ld else None, left_domain_time=ld["time"] if ld else None,
                   diverged=dv is not None, diverged_time=dv["time"] if dv else None,
                   outside_domain_at_start=outside,
                   time_end=m["time_end"])
        out.append(row)
    return out


def refused_rows(run: int, changes: dict, engines, why: str) -> list[dict]:
    """A point whose scenario cannot be built (its target outside D(V), say):
    a row that says so, never a stopped sweep."""
    return [{"run": run, **changes, "engine": e, "refused": why, "schema_version": SCHEMA_VERSION} for e in engines]


def _built(spec: Spec, changes: dict):
    """The scenario of a sweep's point, as ``lyapmj run --set`` builds it but
    for one thing: a start outside D(V) is judged (its row says
    outside_domain_at_start), not refused. A point whose scenario cannot be
    built at all (a target outside D(V)) gives the reason instead."""
    from lyapmj.scenarios.scenario import from_dict, set_path
    data = _parsed(spec.scenario, spec.variant)
    for p, v in changes.items():
        data = set_path(data, p, v)                 # (a copy: the parsed file stays as read)
    data = dict(data, initial=dict(data.get("initial", {}), outside_domain=True))
    try:
        s = from_dict(data, _origin(spec.scenario))
    except ScenarioError as e:
        return str(e)
    s.changes = dict(changes)
    return s


def run_point(spec: Spec, run: int, changes: dict, simulated=None, scene=None) -> list[dict]:
    """One run of the sweep: its rows. ``simulated``: its physics run, where
    the chunk stepped it in a batch (with its ``scene``)."""
    from lyapmj.studies import experiment
    if isinstance(scene, str):                   # (refused as its chunk was made ready: ``_ready``)
        return refused_rows(run, changes, spec.engines(), scene)
    s = scene.scenario if scene is not None else _built(spec, changes)
    if isinstance(s, str):
        return refused_rows(run, changes, spec.engines(), s)
    scene = scene or _ready(spec, s)
    if isinstance(scene, str):
        return refused_rows(run, changes, spec.engines(), scene)
    W0 = s.potential.values(s.q0[None])[0]
    # (no drift: no column of the table uses it, and no verdict)
    res = experiment.run(s, spec.engines(), spec.duration, search=False, drift=False,
                         scene=scene, simulated=simulated, for_verdicts_only=True)
    return rows_of(run, changes, res.metrics, bool(len(W0) and not np.all(W0 > 0)))


def _ready(spec: Spec, s):
    """The run's Scene, or why it is refused: a delay longer than the run
    (``physics.run_steps``), which only the run's steps decide."""
    from lyapmj import physics
    scene = _scene(s)
    if "physics" in spec.engines() or s.disturbances:
        try:
            physics.run_steps(scene, s.duration if spec.duration is None else spec.duration)
        except ScenarioError as e:
            return str(e)
    return scene


_LAST_SCENE = []


def _scene(s):
    """The Scene of the previous run, for this one, where nothing it was built
    from changed (the model is then not compiled again); else a new one."""
    from lyapmj import physics
    if _LAST_SCENE:
        try:
            scene = _LAST_SCENE[0].rebound(s)
        except ValueError:
            scene = physics.Scene(s)
    else:
        scene = physics.Scene(s)
    _LAST_SCENE[:] = [scene]
    return scene


@functools.lru_cache(maxsize=4)
def _origin(scenario):
    from lyapmj.scenarios.scenario import origin
    return origin(scenario)


@functools.lru_cache(maxsize=4)
def _parsed(scenario, variant):
    """The scenario file, parsed once per process (a sweep's runs differ only in their changes)."""
    return read_dict(scenario, variant)


def run_chunk(spec: Spec, k: int, chunk_size: int, batch: bool = False) -> list[dict]:
    """The rows of chunk k, each run judged as ``lyapmj run`` judges it.
    Each physics run is stepped by the compiled closed loop of ``lyapmj run``
    or, with ``batch``, the chunk's runs of a compiled law step together in
    mujoco.batch.Batch (``physics.simulate_batch``; each run state for state
    what it is alone, so the rows are the same)."""
    from lyapmj import physics
    lo, hi = k * chunk_size, min(spec.n_runs, (k + 1) * chunk_size)
    points = [(i, spec.point(i)) for i in range(lo, hi)]
    built = [_built(spec, ch) for _, ch in points]
    scenes = [s if isinstance(s, str) else _ready(spec, s) for s in built]      # (a str: why it is refused)
    simulated = [None] * len(points)
    if batch and "physics" in spec.engines():
        # (a law in Python steps alone: the batch runs compiled laws)
        ran = [j for j, sc in enumerate(scenes) if not isinstance(sc, str) and sc.scenario.controller.compiled]
        for j, tr in zip(ran, physics.simulate_batch([scenes[j].scenario for j in ran], spec.duration,
                                                     [scenes[j] for j in ran])):
            simulated[j] = tr
    # (a point that could not be built, or is refused, has its reason for a scene: run_point gives its rows)
    return [r for (i, ch), sc, tr in zip(points, scenes, simulated)
            for r in run_point(spec, i, ch, simulated=tr, scene=sc)]


# ------------------------------------------------------------ the files ----
def _chunk_path(out: Path, k: int) -> Path:
    return out / "chunks" / f"chunk-{k:05d}.parquet"


def _table(rows, paths, whole=(), text=(), judged=BUILTIN):
    """The rows as an Arrow table; ``whole``: integer columns; ``text``: columns
    of values that are lists or tables (a whole disturbance list set over the
    file), kept as their JSON; ``judged``: the claims of the sweep's scenario
    (lyapmj.claims.registry.of), a column group each."""
    import pyarrow as pa
    verdict, outcome, margin, violation = claim_columns(judged)
    cols = ["run", *paths, "engine", "refused", "schema_version", *verdict, "final_error", "convergence_time",
            "min_clearance", "min_clearance_pair", "left_domain_term", "left_domain_time", "diverged",
            "diverged_time", "outside_domain_at_start", "time_end", *violation, *margin, *outcome]
    types = {"run": pa.int64(), "engine": pa.string(), "refused": pa.string(), "min_clearance_pair": pa.string(),
             "schema_version": pa.int64(),
             "left_domain_term": pa.string(), "diverged": pa.bool_(), "outside_domain_at_start": pa.bool_(),
             **{c: pa.bool_() for c in verdict}, **{c: pa.string() for c in outcome},
             **{p: pa.int64() for p in whole}, **{p: pa.string() for p in text}}
    return pa.table({c: pa.array([json.dumps(r.get(c)) if c in text else r.get(c) for r in rows],
                                 type=types.get(c, pa.float64())) for c in cols})


def _parquet_bytes(table) -> bytes:
    import pyarrow as pa
    import pyarrow.parquet as pq
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    return sink.getvalue().to_pybytes()


def run(spec: Spec, out: Path, *, jobs: int = 1, chunk_size: int = CHUNK_SIZE, resume: bool = False,
        progress: bool = False, dask: str | None = None, batch: bool = False) -> Path:
    """The sweep into ``out``; returns the table's path. Refuses (one line, nothing
    written) a bad spec, or a folder that holds another sweep. ``dask``: the
    address of a dask.distributed scheduler to send the chunks to (its
    workers load the scenario and build their models themselves; this
    process writes each chunk once, when its result arrives). ``batch``: step
    each chunk's physics runs together in mujoco.batch.Batch (the same table;
    slower per run on the CPUs measured, see benchmarks/bench.py)."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    if chunk_size < 1:
        raise ArgumentError("--chunk-size", f"must be >= 1, got {chunk_size}")
    spec.check()
    out = Path(out)
    _check_room(out, spec)
    man = manifest(spec, chunk_size)
    _claim(out, man, resume)
    paths = [a.path for a in (*spec.vary, *spec.sample)] + [p for p in spec.fixed]
    whole = {a.path for a in (*spec.vary, *spec.sample) if a.whole} | {p for p, v in spec.fixed.items() if _is_whole(v)}
    todo = [k for k in range(man["chunks"]) if not _chunk_path(out, k).exists()]
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=spec.n_runs, initial=spec.n_runs - _runs_in(todo, chunk_size, spec.n_runs),
                   desc="runs", unit="run")

    text = {p for p, v in spec.fixed.items() if isinstance(v, (list, dict))}
    judged = _judged(spec)

    def done(k, rows):
        write_atomic(_chunk_path(out, k), _parquet_bytes(_table(rows, paths, whole, text, judged)))
        if bar:
            bar.update(_runs_in([k], chunk_size, spec.n_runs))

    try:
        tasks = [(spec, k, chunk_size, batch) for k in todo]
        for i, rows in executor.as_done(run_chunk, tasks, executor.Where(jobs, dask), keys=_chunk_keys(spec, chunk_size, todo)):
            done(todo[i], rows)
    finally:
        if bar:
            bar.close()
    table = pa.concat_tables([pq.read_table(_chunk_path(out, k)) for k in range(man["chunks"])])
    write_atomic(out / "table.parquet", _parquet_bytes(table))
    return out / "table.parquet"


def _claim(out: Path, man: dict, resume: bool):
    """Write the sweep's manifest into ``out``, or, resuming, check that the
    sweep there is this one."""
    old = out / "sweep.json"
    if not old.exists():
        write_atomic(old, json.dumps(jsonable(man), indent=2) + "\n")
        return
    if not resume:
        raise ArgumentError("--out", f"{out} holds a sweep already: --resume it, or choose another folder")
    prev = json.loads(old.read_text())
    for key in ("spec", "runs", "chunk_size"):
        if prev.get(key) != jsonable(man[key]):
            raise ArgumentError("--resume", f"the sweep in {out} differs in {key}: "
                                            f"{_first_difference(prev.get(key), jsonable(man[key]))}")


ROW_BYTES = 400         # a row in Parquet, chunk and table together, generously


def _check_room(out: Path, spec: Spec):
    """Refuse a sweep whose files would not fit on the disk, with the estimate."""
    import shutil
    p = out.absolute()
    while not p.exists():
        p = p.parent
    need = spec.n_runs * len(spec.engines()) * ROW_BYTES
    free = shutil.disk_usage(p).free
    if need > free // 2:
        raise ArgumentError("--vary", f"{spec.n_runs:,} runs need about {need / 1e9:.3g} GB of files; "
                                      f"{free / 1e9:.3g} GB free under {p}")


def _chunk_keys(spec, chunk_size, todo) -> list[str]:
    """The chunks' task keys on a cluster: the sweep (a digest of its spec,
    its chunk size and lyapmj's version: what decides a chunk's rows) and the
    chunk, so a chunk is one task, its result written here once."""
    import hashlib
    what = {"spec": jsonable(spec.to_json()), "chunk_size": chunk_size, "lyapmj": __version__}
    tag = hashlib.sha256(json.dumps(what, sort_keys=True).encode()).hexdigest()[:12]
    return [f"lyapmj-sweep-{tag}-chunk-{k:05d}" for k in todo]


def _runs_in(chunks, chunk_size, n):
    return sum(min(n, (k + 1) * chunk_size) - k * chunk_size for k in chunks)


def _first_difference(a, b, where=""):
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if a.get(k) != b.get(k):
                return _first_difference(a.get(k), b.get(k), f"{where}.{k}" if where else k)
    return f"{where or 'value'} was {a!r}, now {b!r}"


def all_refused(table_path) -> str | None:
    """Where no run of the table could be built, the first run's reason; else None."""
    import pyarrow.parquet as pq
    refused = pq.read_table(table_path, columns=["refused"]).column("refused").to_pylist()
    return refused[0] if refused and all(refused) else None


def summary(table_path) -> str:
    """One line per engine: how many runs ended in each outcome class."""
    import pyarrow.parquet as pq
    t = pq.read_table(table_path).to_pylist()
    lines = []
    for e in dict.fromkeys(r["engine"] for r in t):
        rows = [r for r in t if r["engine"] == e]
        counts = [sum(outcome(r) == o for r in rows) for o in OUTCOMES]
        lines.append(f"{e}: {len(rows)} runs: " + ", ".join(f"{c} {o}" for c, o in zip(counts, OUTCOMES) if c))
    return "\n".join(lines)


__all__ = ["Axis", "Spec", "all_refused", "parse_axis", "run", "run_point", "summary", "outcome", "OUTCOMES", "VERDICT_COLUMNS",
           "OUTCOME_COLUMNS", "MARGIN_COLUMNS", "VIOLATION_COLUMNS"]
