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


# compile_all's two parts: each run in a process of its own where the machine
# has two cores. Each compiles the core's law it calls; the calls of both are
# those of one process running them in turn
PARTS = ("reference", "physics")


def compile_all(jobs: int | None = None) -> None:
    """Compile every kernel a command uses, in the types it uses them with,
    by running what the commands run, briefly (``compile_part``): its parts
    in ``jobs`` processes at once (default: one per part, up to the cores;
    one where the system has no ``fcntl`` locks)."""
    import os
    import subprocess
    import sys
    import tempfile
    try:
        import fcntl  # noqa: F401
    except ImportError:
        jobs = 1
    keep_whole()                  # (before either part writes, so that neither drops what the other wrote)
    jobs = min(len(PARTS), os.cpu_count() or 1) if jobs is None else jobs
    if jobs <= 1:
        for part in PARTS:
            compile_part(part)
        return
    with tempfile.TemporaryDirectory(prefix="lyapmj-locks-") as locks:
        parts = {part: subprocess.Popen([sys.executable, "-c", "from lyapmj._kernels import compile_part; "
                                         f"compile_part({part!r}, {locks!r})"]) for part in PARTS}
        failed = _first_failure(parts)
    if failed:
        raise RuntimeError(f"compiling the kernels: the {failed} part failed (its error above)")


def _first_failure(parts: dict) -> str | None:
    """Wait for every part's process; at the first that fails, stop the
    others (their work would be dropped with it) and return its name."""
    import time
    while parts:
        for part, p in list(parts.items()):
            if p.poll() is None:
                continue
            del parts[part]
            if p.returncode != 0:
                for other in parts.values():
                    other.terminate()
                    other.wait()
                return part
        time.sleep(0.2)
    return None


def compile_part(part: str, locks: str | None = None) -> None:
    """One of ``PARTS``: ``"reference"`` runs every built-in scenario in
    every variant in the kinematic engine, with the feasibility search, and
    one with a disturbance; ``"physics"`` runs each in physics (also as a
    sweep's row), a sweep's batch of physics runs, the batched controller,
    the one-state controller, the potential's calls from Python, the
    environments' loop (also under a computed-torque drive) and their
    per-state cost, and a law in Python in physics. (The results are dropped.) ``locks``: a
    folder the parts running at once share, so that a kernel one of them is
    compiling the other waits for and loads from the cache
    (``_compiles_locked``: for a process of its own, which it changes)."""
    if part not in PARTS:
        raise ValueError(f"part: {part!r} is not one of {PARTS}")
    import sys
    import time
    if locks is not None:
        _compiles_locked(locks)
    began = time.perf_counter()
    _compile(part)
    print(f"lyapmj: the {part} part's kernels in {time.perf_counter() - began:.0f} s", file=sys.stderr)


def _compile(part: str) -> None:
    from lyapmj.physics import load
    from lyapmj.scenarios import scenario
    from lyapmj.studies import experiment
    cases = experiment.all_cases()
    if part == "reference":
        for name, variant in cases:
            experiment.run(name, variant=variant, duration=0.3, search=True, engines=("kinematic",))
        # a disturbance the reference meets (its check of the first sample)
        first = scenario.load(*cases[0]).robot.velocities[0]
        kick = {"on": "action", "shape": "impulse", "amplitude": 1.0, "coords": [first], "duration": 0.1}
        experiment.run(load(*cases[0], changes={"disturbance": [kick]}), duration=0.3, search=False,
                       engines=("kinematic",))
        return
    from lyapmj import core, physics
    s = load(*cases[0])          # any one: the kernels' types are the same for every scenario
    c = s.controller
    # first two kernels the reference's part calls too, later (a batch of the
    # potential, its Hessian): compiled here first, the reference's part
    # loads them, and the two parts take about as long
    s.potential.evaluate(s.q0[None])
    s.potential.hessian(s.q0[None])
    for name, variant in cases:
        experiment.run(name, variant=variant, duration=0.3, engines=("physics",), drift=False, search=False)
        experiment.run(name, variant=variant, duration=0.3, engines=("physics",), drift=False, search=False,
                       for_verdicts_only=True)
    physics.simulate_batch([s, s], 0.3)
    c.evaluate(s.q0[None], s.v0[None])
    core.cbf_multipliers(c.tables.F, c.tables.I, s.q0[None], s.v0[None])    # (a CBF-QP's pieces)
    c.u_one(s.q0, s.v0)
    for fn in (s.potential.evaluate, s.potential.hessian, s.potential.attraction, s.potential.margins,
               s.potential.values, s.potential.features):
        fn(s.q0[None])
    scene = physics.Scene(s)
    physics.tilt_of(scene, scene.qpos_of(s.q0[None]))
    _environment_step(s)
    # the environments' step under a computed-torque drive
    _environment_step(load("arm-rectangle", "whole-body", changes={"physics.drive": {"kind": "torque"}}))
    # a law in Python (lyapmj.Controller) in physics: its own loop
    s.controller = _Brake(s.potential, c.alpha)
    experiment.run(s, duration=0.3, engines=("physics",), drift=False, search=False)



def _environment_step(s) -> None:
    """One step of the environments' loop (physics.Loop) of scenario ``s``."""
    from lyapmj import physics
    scene = physics.Scene(s)
    loop, d = physics.Loop(scene, s.v0), scene.data_at(s.q0, s.v0)
    q, v = loop.read(d)
    loop.apply(d, q, v, s.controller.u_one(q, v))


def _Brake(potential, alpha):
    """A law in Python, u = -alpha v, as a user's class is (the protocol's
    Controller is imported here, not where this module is)."""
    from lyapmj.scenarios.controller import Controller

    class Brake(Controller):
        def u(self, t, q, v):
            return -self.alpha * v
    return Brake(potential, alpha)


# how long a part waits for a kernel the other is compiling before it gives
# up (far longer than any kernel takes): a circle of calls between kernels
# would otherwise wait for ever
LOCK_WAIT = 1800.0


def _compiles_locked(locks: str) -> None:
    """A cached kernel's own compilation done by one part only: a part
    compiling one holds an exclusive lock (a file in ``locks`` named for the
    kernel's cache index) until it has compiled it and saved it to the
    cache. A part that needs it meanwhile waits, then loads it from the cache
    rather than compiling it again; and two parts never write one index at
    once (numba's save reads the index, adds its entry and writes it back:
    two at once could each drop the other's). A kernel inlined into its
    callers (``inline="always"``) is compiled within each caller, as it
    would be in one process. A kernel compiling another holds both: the
    locks a part holds follow a chain of calls, and calls between kernels go
    round no circle, so a part waits only on one that is compiling (at
    most ``LOCK_WAIT`` seconds, then it raises)."""
    import fcntl
    import hashlib
    import os
    import time
    from numba.core import caching, dispatcher, sigutils
    compile = dispatcher.Dispatcher.compile
    held = set()                    # (a lock is taken once per process: flock is not reentrant)

    def locked(self, sig):
        cache = getattr(self, "_cache", None)
        args, _ = sigutils.normalize_signature(sig)
        if isinstance(cache, caching.NullCache) or tuple(args) in self.overloads:
            return compile(self, sig)              # not cached, or compiled here already
        index = getattr(getattr(cache, "_cache_file", None), "_index_path", None)
        if index is None:
            raise RuntimeError(f"numba's cache of {self.py_func.__qualname__} has no index path here "
                               f"(another numba's layout): compile the kernels in one process")
        if index in held:
            return compile(self, sig)
        with open(os.path.join(locks, hashlib.sha256(os.fsencode(index)).hexdigest()), "w") as f:
            waited = time.monotonic()
            while True:
                try:
                    fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    break
                except BlockingIOError:
                    if time.monotonic() - waited > LOCK_WAIT:
                        raise RuntimeError(f"waited {LOCK_WAIT:.0f} s for the other part to compile "
                                           f"{self.py_func.__qualname__}") from None
                    time.sleep(0.05)
            held.add(index)
            try:
                return compile(self, sig)
            finally:
                held.discard(index)

    dispatcher.Dispatcher.compile = locked
