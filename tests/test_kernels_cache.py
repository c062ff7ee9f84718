"""The compiled kernels' cache is dropped whole when any kernel file changes
(numba keys each function by its own file, and the kernels call across files),
and kept where only the files' times change (an install rewrites them all)."""

import os
import shutil

from lyapmj import _kernels


def test_a_changed_kernel_file_drops_every_cached_kernel_and_nothing_else_does(tmp_path):
    (tmp_path / "core.py").write_text("from numba import njit\n")
    (tmp_path / "robots").mkdir()
    (tmp_path / "robots" / "arm.py").write_text("import numba\n")
    (tmp_path / "report.py").write_text("# no kernels here, though it says numba\n")
    cached = [tmp_path / "__pycache__" / "physics._run-1.py311.nbi", tmp_path / "robots" / "__pycache__" / "a.nbc"]

    def cache():
        for f in cached:
            f.parent.mkdir(exist_ok=True)
            f.write_text("compiled")

    assert _kernels.kernel_sources(tmp_path) == [tmp_path / "core.py", tmp_path / "robots" / "arm.py"]
    cache()
    assert _kernels.keep_whole(tmp_path) and not any(f.exists() for f in cached)      # no stamp yet
    cache()
    assert not _kernels.keep_whole(tmp_path) and all(f.exists() for f in cached)      # nothing changed
    (tmp_path / "report.py").write_text("# edited\n")
    assert not _kernels.keep_whole(tmp_path) and all(f.exists() for f in cached)      # not a kernel file
    st = (tmp_path / "robots" / "arm.py").stat()
    os.utime(tmp_path / "robots" / "arm.py", ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    assert not _kernels.keep_whole(tmp_path) and all(f.exists() for f in cached)      # a new time, same bytes
    (tmp_path / "robots" / "arm.py").write_text("import numba  # edited\n")
    assert _kernels.keep_whole(tmp_path) and not any(f.exists() for f in cached)      # one kernel file: all go


def test_a_copy_of_the_package_keeps_its_cache(tmp_path):
    """An install: the same files, written anew elsewhere, with the cache the build left."""
    built = tmp_path / "build" / "pkg"
    built.mkdir(parents=True)
    (built / "core.py").write_text("from numba import njit\n")
    assert _kernels.keep_whole(built)
    (built / "__pycache__" / "core.f-1.py311.nbi").write_text("compiled")
    installed = tmp_path / "site-packages" / "pkg"
    shutil.copytree(built, installed)            # new times, same bytes
    assert not _kernels.cold(installed)
    assert not _kernels.keep_whole(installed) and (installed / "__pycache__" / "core.f-1.py311.nbi").exists()


def test_a_command_that_will_compile_says_so_in_one_line_and_a_refusal_does_not(monkeypatch, capsys, tmp_path):
    from lyapmj import cli
    monkeypatch.setattr(cli._kernels, "cold", lambda: True)
    assert cli.main(["run", "no-such-scenario"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "compiling" not in err
    assert cli.main(["run", "arm-wall", "--engine", "kinematic", "--duration", "0.05", "--no-figures", "--quiet",
                     "--out", str(tmp_path / "o")]) == 0
    said = [line for line in capsys.readouterr().err.splitlines() if line]
    assert len(said) == 1 and said[0].startswith("lyapmj: compiling the kernels") and "minutes" in said[0]


_CHILD = """
import fcntl
import sys
from lyapmj import _kernels
flock, said = fcntl.flock, []


def flock_telling(f, how):      # says, once, that the lock was held by another
    try:
        return flock(f, how)
    except BlockingIOError:
        if not said:
            said.append(print("waiting", flush=True))
        raise


fcntl.flock = flock_telling
_kernels.LOCK_WAIT = 60.0       # (a lock never let go: the part raises within the test's time)
_kernels._compiles_locked(sys.argv[1])
import lyapmj_locked_kernel as k
print("ready", flush=True)
k.f(1.0)
print(k.f.stats.cache_hits.get(k.f.signatures[0], 0), k.f.stats.cache_misses.get(k.f.signatures[0], 0), flush=True)
"""


def test_a_kernel_one_part_compiles_the_other_waits_for_and_loads(tmp_path):
    """compile_all's parts: while one holds a kernel's lock (compiling it), the
    other, needing it, waits (it finds the lock held), then loads what the
    first saved: one compile, not two. Without the lock, the other part
    would compile it itself (a cache miss) and never wait."""
    import fcntl
    import hashlib
    import subprocess
    import sys
    (tmp_path / "lyapmj_locked_kernel.py").write_text("from numba import njit\n\n\n@njit(cache=True)\n"
                                                      "def f(x):\n    return x + 1.0\n")
    locks = tmp_path / "locks"
    locks.mkdir()
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")]))
    sys.path.insert(0, str(tmp_path))
    child = None
    try:
        import importlib
        k = importlib.import_module("lyapmj_locked_kernel")
        index = k.f._cache._cache_file._index_path
        with open(locks / hashlib.sha256(os.fsencode(index)).hexdigest(), "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)          # "the other part", compiling f
            child = subprocess.Popen([sys.executable, "-c", _CHILD, str(locks)], cwd=tmp_path, env=env,
                                     stdout=subprocess.PIPE, text=True)
            lines = _lines(child)
            assert _line(lines, 120) == "ready"
            assert _line(lines, 60) == "waiting"
            assert k.f(1.0) == 2.0                     # compiled here and saved to the cache
        counts = _line(lines, 120)
        assert tuple(map(int, counts.split())) == (1, 0)  # (cache hits, misses) of the waiting part
        assert child.wait(timeout=60) == 0
    finally:
        if child is not None and child.poll() is None:
            child.kill()
            child.wait()
        sys.path.remove(str(tmp_path))
        sys.modules.pop("lyapmj_locked_kernel", None)



def _lines(child):
    """A queue of the child's lines on stdout, read as they come (a thread:
    a pipe's reads cannot wait with a timeout once lines are buffered)."""
    import queue
    import threading
    q = queue.Queue()
    threading.Thread(target=lambda: [q.put(line.strip()) for line in child.stdout], daemon=True).start()
    return q


def _line(lines, timeout):
    """The next line, or "" if none comes within ``timeout`` s."""
    import queue
    try:
        return lines.get(timeout=timeout)
    except queue.Empty:
        return ""


def test_a_part_that_fails_stops_the_other_and_is_named():
    import subprocess
    import sys
    import time
    began = time.monotonic()
    parts = {"reference": subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"]),
             "physics": subprocess.Popen([sys.executable, "-c", "import sys; sys.exit(3)"])}
    slow = parts["reference"]
    assert _kernels._first_failure(dict(parts)) == "physics"
    assert slow.returncode is not None and time.monotonic() - began < 30      # stopped, not waited for
    ok = {"reference": subprocess.Popen([sys.executable, "-c", "pass"])}
    assert _kernels._first_failure(ok) is None
