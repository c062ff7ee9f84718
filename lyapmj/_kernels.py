"""The compiled kernels' cache kept whole.

numba's ``cache=True`` keys a compiled function by its own source file alone,
but lyapmj's kernels inline one another across files (the physics loop
inlines the core's control, the core inlines the closest pair): after an edit
of core.py, the cached physics loop would still run the old core. So where any
file that defines kernels has changed since the cache was written, every
cached kernel of lyapmj's goes, and each compiles again on first use. An
installed copy changes only as a whole (its files are all rewritten), so this
matters where the code is edited; a folder that cannot be written is left."""

from __future__ import annotations

import re
from pathlib import Path

HERE = Path(__file__).resolve().parent
STAMP = "lyapmj-kernels.stamp"
_USES_NUMBA = re.compile(r"^(from numba import|import numba)", re.M)


def kernel_sources(root: Path = HERE) -> list[Path]:
    """The files that define compiled kernels."""
    return sorted(p for p in root.rglob("*.py") if _USES_NUMBA.search(p.read_text(encoding="utf-8")))


def keep_whole(root: Path = HERE) -> bool:
    """Drop every cached kernel under ``root`` if a kernel file changed since
    the cache was written; True where it did."""
    stamp = "\n".join(f"{p.relative_to(root)} {p.stat().st_mtime_ns} {p.stat().st_size}"
                      for p in kernel_sources(root))
    mark = root / "__pycache__" / STAMP
    try:
        if mark.read_text() == stamp:
            return False
    except OSError:
        pass
    try:
        for f in root.rglob("__pycache__/*.nb[ic]"):
            f.unlink(missing_ok=True)
        mark.parent.mkdir(exist_ok=True)
        mark.write_text(stamp)
    except OSError:
        return False
    return True


def cold(root: Path = HERE) -> bool:
    """No compiled kernel of lyapmj's is cached under ``root`` (a fresh
    install, or a cache just dropped): the next command compiles them."""
    return not any(root.rglob("__pycache__/*.nbi"))
