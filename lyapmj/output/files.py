"""Writing results: plain JSON, files that appear whole or not at all, and a
run's folder (metrics.json, trajectory.npz, figures, video)."""

from __future__ import annotations

import io
import json
import math
import os
import secrets
import zipfile
from pathlib import Path

import numpy as np

from lyapmj.judge import signals

__all__ = ["jsonable", "write_atomic", "write_result"]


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
    # created like any other file, with the user's umask (mkstemp's 0600
    # would keep results from everyone else), under a name no one else uses
    tmp = path.parent / f".{path.name}.{os.getpid()}.{secrets.token_hex(6)}"
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data.encode() if isinstance(data, str) else data)
        os.replace(tmp, path)
    except BaseException as e:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(e, OSError) and e.filename is None:       # (a failed write names no file)
            raise OSError(e.errno, e.strerror, str(path)) from e
        raise


def _npz(arrays: dict) -> bytes:
    """An .npz (numpy.load reads it) deflated at level 1: nearly as small as
    numpy's savez_compressed (level 6) for these series, in a fraction of the time."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as z:
        for k, a in arrays.items():
            with z.open(f"{k}.npy", "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(a), allow_pickle=False)
    return buf.getvalue()


def write_result(res, out: Path, figures: bool = True, video: dict | None = None) -> list[Path]:
    """DIR/<engine>/metrics.json and DIR/<engine>/trajectory.npz per engine, the
    figures in DIR/figures/, and with ``video`` (the options of render.video)
    DIR/physics/video.mp4. Returns the figure and video files.

    Everything is written into a hidden folder beside DIR first and moved
    into place once all of it is written: a write that fails (a full disk)
    or a process killed mid-way leaves no file in DIR half-written."""
    import shutil
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    for old in out.parent.glob(f".{out.name}.partial-*"):      # left by a process that was killed
        if not _alive(int(old.name.rsplit("-", 2)[1])):
            shutil.rmtree(old, ignore_errors=True)
    stage = out.parent / f".{out.name}.partial-{os.getpid()}-{secrets.token_hex(4)}"
    try:
        files = _write_result(res, stage, figures, video)
        for f in sorted(p for p in stage.rglob("*") if p.is_file()):
            dest = out / f.relative_to(stage)
            dest.parent.mkdir(parents=True, exist_ok=True)
            os.replace(f, dest)
    except OSError as e:
        # named by where the file was to go
        name = str(e.filename or "").replace(str(stage), str(out))
        raise OSError(e.errno, e.strerror, name or str(out)) from e
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return [out / f.relative_to(stage) for f in files]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass
    return True


def _write_result(res, out: Path, figures: bool, video: dict | None) -> list[Path]:
    for engine, m in res.metrics.items():
        write_atomic(out / engine / "metrics.json", json.dumps(jsonable(m), indent=2) + "\n")
        tr = res.trajectories[engine]
        arrays = dict(q=tr.q, v=tr.v, u=tr.u, W=tr.W, coords=np.array(res.scenario.robot.coords),
                      margins=np.array(res.scenario.potential.names),
                      **(tr.physics.series() if tr.physics is not None else {}),
                      pairs=np.array(res.scene.pair_names), clearances=tr.clearance,
                      **{f"violation_{k}": x for k, x in (tr.violations or {}).items()})
        arrays |= dict(signals.of_run(res.scene, tr))        # every named signal (docs/metrics.md)
        write_atomic(out / engine / "trajectory.npz", _npz(arrays))
        if tr.error:                                # a user's controller raised: its traceback, for its author
            write_atomic(out / engine / "controller-error.txt", tr.error)
    files = []
    if figures:
        from lyapmj.output import figures as fig                # matplotlib only when drawing
        files += fig.write_all(res, out / "figures", fig.formats(figures))
    if video is not None and "physics" in res.trajectories:
        from lyapmj.output import render                        # OpenGL only when rendering
        files.append(Path(render.video(res, out / "physics" / "video.mp4", **video)["path"]))
    return files
