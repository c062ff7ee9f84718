"""One executor for every study's runs: a validation's cases, a sweep's
chunks, a falsification's scan or generation, a certification's samples.

A task is a call ``fn(*args)``. They run in this process (``jobs`` 1), in
``jobs`` worker processes (concurrent.futures), or on a dask.distributed
scheduler (``dask``, its address). Failures are handled here, once:

* dask.distributed not installed, or no scheduler at the address: refused
  in one line naming ``--dask`` (ArgumentError), before any task is sent;
* a task that raises: its error is raised where its result is taken, and
  the tasks not started yet are dropped (also on Ctrl-C), not run first;
* on a cluster, a task that failed, its worker lost or its code raising, is
  run again by the scheduler, twice at most (``RETRIES``), before its error
  is raised here; a task given a key is one task under that key (a sweep's
  chunk: two clients asking for it get one run).

Every run is deterministic, so where a task runs changes none of its
numbers; only the order in which ``as_done`` hands results back does.
"""

from __future__ import annotations

from dataclasses import dataclass

from lyapmj.errors import ArgumentError

__all__ = ["Where", "as_done", "in_order"]

RETRIES = 2               # a failed task, run again by the scheduler
CONNECT_TIMEOUT = 30      # seconds to reach a scheduler before --dask is refused


@dataclass(frozen=True)
class Where:
    """Where tasks run: ``jobs`` processes on this machine, or the
    dask.distributed scheduler at ``dask`` (then ``jobs`` is not read)."""
    jobs: int = 1
    dask: str | None = None


def as_done(fn, tasks, where: Where = Where(), keys=None):
    """``(i, fn(*tasks[i]))`` for every task, as each finishes (in order
    where they run here). ``keys``: a key per task for the scheduler (dask
    only)."""
    tasks = [tuple(t) for t in tasks]
    if keys is not None and (len(keys) != len(tasks) or len(set(keys)) != len(keys)):
        raise ValueError(f"executor: {len(keys)} keys for {len(tasks)} tasks, or a key twice")
    if where.dask is not None:
        if not tasks:
            client(where.dask).close()          # (refused as with tasks: the address is checked)
            return
        yield from _on_dask(fn, tasks, where.dask, keys)
    elif where.jobs <= 1 or len(tasks) <= 1:
        for i, args in enumerate(tasks):
            yield i, fn(*args)
    else:
        yield from _in_processes(fn, tasks, where.jobs)


def in_order(fn, tasks, where: Where = Where(), each=None) -> list:
    """Every task's result, in the order given; ``each()`` after each one
    finishes (a progress bar's update)."""
    tasks = list(tasks)
    out = [None] * len(tasks)
    for i, r in as_done(fn, tasks, where):
        out[i] = r
        if each is not None:
            each()
    return out


def _in_processes(fn, tasks, jobs):
    from concurrent.futures import ProcessPoolExecutor, as_completed
    pool = ProcessPoolExecutor(max_workers=min(jobs, len(tasks)))
    try:
        futures = {pool.submit(fn, *args): i for i, args in enumerate(tasks)}
        for f in as_completed(futures):
            yield futures[f], f.result()
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def client(address: str):
    """A dask.distributed Client of the scheduler at ``address``, or a
    one-line refusal naming --dask."""
    try:
        from distributed import Client
    except ImportError:
        raise ArgumentError("--dask", "needs dask.distributed: pip install \"lyapmj[dask]\"") from None
    try:
        return Client(address, timeout=CONNECT_TIMEOUT)
    except (OSError, TimeoutError, ValueError) as e:
        raise ArgumentError("--dask", f"no scheduler at {address!r}: {e}") from None


def _on_dask(fn, tasks, address, keys):
    from distributed import as_completed
    with client(address) as c:
        futures = {c.submit(fn, *args, key=None if keys is None else keys[i], pure=keys is not None,
                            retries=RETRIES): i for i, args in enumerate(tasks)}
        for f in as_completed(futures):
            yield futures[f], f.result()
