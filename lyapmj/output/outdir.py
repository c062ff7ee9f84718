"""An output folder (``--out``): refused before anything runs when it cannot
be written or holds another command's results, and held by one command at a
time.

What a folder holds is read from the files lyapmj writes there:
``<engine>/metrics.json`` (a run: its scenario, variant and changed values),
``report.json`` (a validation), ``sweep.json`` (a sweep). A run refuses a
folder that holds another scenario's run, a validation or a sweep; a
validation refuses one that holds a run or a sweep (each of its scenarios
has a folder of its own inside it, so two validations keep their scenarios
apart); a sweep refuses one that holds a run or a validation (and, in
lyapmj.studies.sweep, another sweep unless resumed).

The lock is an ``flock`` on ``DIR/.lyapmj.lock``: the operating system lets
it go when the process ends however it ends, so a killed command leaves no
stale lock behind. (Its worker processes, forked with it, hold it until they
end: a killed command's pool workers finish the run they were making, find
their parent gone and exit, and the folder is free again.)
"""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path

from lyapmj.errors import ArgumentError

__all__ = ["check", "lock"]

LOCK = ".lyapmj.lock"
ENGINES = ("kinematic", "physics")


def check_writable(out: Path):
    """Refuse a folder that could not be written, without creating anything:
    not a file, not a dangling link, and its nearest existing ancestor a
    writable folder."""
    if out.is_symlink() and not out.exists():
        raise ArgumentError("--out", f"{str(out)!r} is a link to {os.readlink(out)!r}, which does not exist")
    p = out.absolute()
    while not p.exists():
        p = p.parent
    if not p.is_dir():
        raise ArgumentError("--out", f"cannot write to {str(out)!r}: {str(p)!r} is not a folder")
    if not os.access(p, os.W_OK | os.X_OK):
        raise ArgumentError("--out", f"cannot write to {str(out)!r}: {str(p)!r} is not writable")


def _run_of(m: dict) -> str:
    changes = ", ".join(f"{k}={v}" for k, v in (m.get("changes") or {}).items())
    return f"the run of {m.get('scenario')} ({m.get('variant')}{'; set ' + changes if changes else ''})"


def holds(out: Path) -> tuple[str, str] | None:
    """What lyapmj results ``out`` holds: ("run", its key), ("validate", ""),
    ("sweep", ""), ("falsify", ""), ("compare", ""), ("drives", ""), ("certify", ""), or None
    (nothing of lyapmj's)."""
    if (out / "certify.json").is_file() or (out / "runs" / "sweep.json").is_file():
        return "certify", ""
    if (out / "sweep.json").is_file():
        return "sweep", ""
    for f in (out / "falsify.json", out / "parts" / "search.json"):
        if f.is_file():
            try:
                got = json.loads(f.read_text())
                return "falsify", json.dumps(got.get("search", got), sort_keys=True)
            except (ValueError, UnicodeDecodeError, AttributeError):
                return "falsify", f"a falsification whose {f.name} is not readable"
    if (out / "compare.json").is_file():
        return "compare", ""
    if (out / "drives.json").is_file():
        return "drives", ""
    if (out / "report.json").is_file():
        return "validate", ""
    for e in ENGINES:
        f = out / e / "metrics.json"
        if f.is_file():
            try:
                return "run", _run_of(json.loads(f.read_text()))
            except (ValueError, UnicodeDecodeError):
                return "run", f"a run whose {e}/metrics.json is not readable"
    return None


WHAT = {"sweep": "a sweep", "validate": "a validation report", "falsify": "a falsification",
        "compare": "a comparison of controllers", "drives": "a study of what the claims need of their drives",
        "certify": "a certification"}


def check(out: Path, kind: str, key: str = ""):
    """Refuse ``out`` for a command of ``kind`` ("run", "validate", "sweep",
    "falsify"; ``key``: a run's scenario as ``_run_of`` says it, a
    falsification's search as ``falsify_key`` does) where it cannot be
    written or holds another's results."""
    check_writable(out)
    if not out.is_dir():
        return
    got = holds(out)
    if got is None or got[0] == kind and (kind not in ("run", "falsify") or got[1] == key):
        return
    what = got[1] if got[0] == "run" else _falsification(got[1]) if got[0] == "falsify" else WHAT[got[0]]
    raise ArgumentError("--out", f"{str(out)!r} holds {what}: choose another folder")


def _falsification(key: str) -> str:
    from lyapmj.output.outdir import described
    try:
        return described(json.loads(key))
    except (ValueError, KeyError, TypeError):
        return key or WHAT["falsify"]


def run_key(scenario) -> str:
    """A run's key, as ``check`` compares it with what a folder holds."""
    return _run_of({"scenario": scenario.name, "variant": scenario.variant, "changes": scenario.changes})


@contextlib.contextmanager
def lock(out: Path):
    """Hold ``out`` for this process (creating it): a second command that
    asks for it while this one runs is refused in one line. A folder this
    made and the command left with nothing in it (a search refused once its
    first run was judged) is removed: nothing written."""
    import fcntl
    made = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    fd = os.open(out / LOCK, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            other = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
            raise ArgumentError("--out", f"{str(out)!r} is being written by another lyapmj command "
                                         f"(process {other})") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield out
    finally:
        os.close(fd)                        # (the lock goes with the descriptor)
        if made and [p.name for p in out.iterdir()] == [LOCK]:
            (out / LOCK).unlink(missing_ok=True)
            with contextlib.suppress(OSError):
                out.rmdir()


def described(k: dict) -> str:
    """A search's key in words (an output folder's refusal names it)."""
    axes = ", ".join(f"{p} {lo:g} to {hi:g}" for p, lo, hi in k["axes"])
    said = k["claim"] if isinstance(k["claim"], str) else " or ".join(k["claim"])
    again = f", repeated {k['repeat']} times with a budget of {k['budget']}" if "repeat" in k else ""
    return f"a falsification of {said} on {k['scenario']} ({axes}){again}"
