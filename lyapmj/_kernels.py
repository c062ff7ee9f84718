"""The compiled kernels: their cache kept whole, and built once, at install.

numba's ``cache=True`` keys a compiled function by its own source file alone,
but lyapmj's kernels call one another across files (the physics loop runs the
core's control, the core the closest pair), and the caller's compiled code
holds its callees': after an edit of the core, the cached physics loop would
still run the old core. So where any file that defines kernels differs from
the one the cache was written for (its bytes, numba's version, this CPU),
every cached kernel of lyapmj's goes, and each compiles again on first use.

``pip install .`` builds the wheel with every kernel already compiled into
``__pycache__`` (setup.py runs ``compile_all`` on the copy it packs): numba
keys its cache by the source's bytes, not its path or time, so the installed
copy loads them, and a first command waits for no compiler. Where the
installed copy meets another numba or another CPU, the stamp differs, the
cache goes, and the kernels compile on first use as they would without it."""

from __future__ import annotations

import hashlib
import re
from pathlib import Path

HERE = Path(__file__).resolve().parent
STAMP = "lyapmj-kernels.stamp"
_USES_NUMBA = re.compile(r"^(from numba import|import numba)", re.M)


def kernel_sources(root: Path = HERE) -> list[Path]:
    """The files that define compiled kernels."""
    return sorted(p for p in root.rglob("*.py") if _USES_NUMBA.search(p.read_text(encoding="utf-8")))


def stamp(root: Path = HERE) -> str:
    """What the cache was compiled for: numba's version, the CPU, and each
    kernel file's bytes (not its time: an install rewrites every file)."""
    import numba
    from llvmlite import binding
    lines = [f"numba {numba.__version__}", f"cpu {binding.get_host_cpu_name()}"]
    lines += [f"{p.relative_to(root).as_posix()} {hashlib.sha256(p.read_bytes()).hexdigest()}"
              for p in kernel_sources(root)]
    return "\n".join(lines)


def keep_whole(root: Path = HERE) -> bool:
    """Drop every cached kernel under ``root`` if the stamp differs from the
    one the cache was written with; True where it did."""
    now = stamp(root)
    mark = root / "__pycache__" / STAMP
    try:
        if mark.read_text() == now:
            return False
    except OSError:
        pass
    try:
        for f in root.rglob("__pycache__/*.nb[ic]"):
            f.unlink(missing_ok=True)
        mark.parent.mkdir(exist_ok=True)
        mark.write_text(now)
    except OSError:
        return False
    return True


def cold(root: Path = HERE) -> bool:
    """No compiled kernel of lyapmj's is cached under ``root`` (a cache just
    dropped, or a copy not built by an install): the next command compiles."""
    return not any(root.rglob("__pycache__/*.nbi"))


def compile_all() -> None:
    """Compile every kernel a command uses, in the types it uses them with,
    by running what the commands run, briefly: every built-in scenario in
    every variant and both engines (with the feasibility search), a sweep's
    batch of physics runs, the batched controller, the one-state controller,
    the potential's calls from Python, the environments' loop and their
    per-state cost. (The results are dropped.)"""
    from lyapmj.studies import experiment
    from lyapmj import physics
    from lyapmj.physics import load
    for name, variant in experiment.all_cases():
        experiment.run(name, variant=variant, duration=0.3, search=True)
        experiment.run(name, variant=variant, duration=0.3, engines=("physics",), drift=False,
                       for_verdicts_only=True)
    s = load(*experiment.all_cases()[0])          # any one: the kernels' types are the same for every scenario
    physics.simulate_batch([s, s], 0.3)
    c = s.controller
    c.evaluate(s.q0[None], s.v0[None])
    from lyapmj import core
    core.cbf_multipliers(c.tables.F, c.tables.I, s.q0[None], s.v0[None])    # (a CBF-QP's pieces)
    c.u_one(s.q0, s.v0)
    for fn in (s.potential.evaluate, s.potential.hessian, s.potential.attraction, s.potential.margins,
               s.potential.values, s.potential.features):
        fn(s.q0[None])
    scene = physics.Scene(s)
    physics.tilt_of(scene, scene.qpos_of(s.q0[None]))
    loop, d = physics.Loop(scene, s.v0), scene.data_at(s.q0, s.v0)
    q, v = loop.read(d)
    loop.apply(d, q, v, c.u_one(q, v))
