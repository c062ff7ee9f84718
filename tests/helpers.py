"""What several test modules share: the command line run as a user runs it,
a built-in's parsed file, finite differences, and states drawn inside D(V)."""

from __future__ import annotations

import contextlib
import io
import subprocess
import sys
import warnings

import numpy as np

from lyapmj.scenarios import scenario


def lyapmj(*args, cwd=None, env=None, fresh=False):
    """``lyapmj ARGS`` as a user runs it: its CompletedProcess (returncode,
    stdout, stderr). It runs the command line's main in this process, the
    same installed lyapmj, for a fresh process costs a second or two of
    start-up each; Python's warnings go to its stderr as they would. It
    runs in a process of its own where a test asks for what only that shows
    (``fresh``), for a working directory or an environment of its own, and
    where the command starts workers of its own (``--jobs`` above 1,
    ``--dask``): a pool forked from a test's process (threads and all) is
    not the command's, and may hang. ``-P`` there: the installed lyapmj, not
    the checkout that is the working directory (whose kernels an install did
    not compile)."""
    args = [str(a) for a in args]
    pooled = "--dask" in args or any(a == "--jobs" and nxt != "1" for a, nxt in zip(args, args[1:]))
    if fresh or pooled or cwd is not None or env is not None:
        return subprocess.run([sys.executable, "-P", "-m", "lyapmj.cli", *args], capture_output=True,
                              text=True, cwd=cwd, env=env, timeout=600)
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), \
            warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("default")           # Python's own filters, as a fresh process has them
        for quiet in (DeprecationWarning, PendingDeprecationWarning, ImportWarning, ResourceWarning):
            warnings.simplefilter("ignore", quiet)
        rc = _main_here(args)
    for w in said:
        err.write(warnings.formatwarning(w.message, w.category, w.filename, w.lineno))
    return subprocess.CompletedProcess(["lyapmj", *args], rc, out.getvalue(), err.getvalue())


def _main_here(argv):
    """cli.main in this process. It puts back sys.path (a user's controller
    file extends it) and the kernels' check (a fresh process of the
    installed lyapmj passes it); what else a command leaves (modules it
    imported, the sweep's parsed files) stays, as it would in a session
    that calls lyapmj's functions."""
    from lyapmj import _kernels, cli
    path, cold = list(sys.path), _kernels.cold
    _kernels.cold = lambda *a, **k: False
    try:
        return cli.main(argv)
    except SystemExit as e:                        # argparse's --help
        return e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
    finally:
        sys.path[:] = path
        _kernels.cold = cold


def lyapmj_here(capsys, *args):
    """``lyapmj ARGS`` in this process: (status, stdout, stderr)."""
    rc = _main_here([str(a) for a in args])
    out, err = capsys.readouterr()
    return rc, out, err


def builtin_dict(name, variant=None):
    """A built-in scenario's parsed file, in one of its variants."""
    return scenario.read_dict(name, variant)


def fd_gradient(fun, x, h=1e-6):
    """Central differences of fun (R^n -> R^k, or a scalar) at x: (k, n) or (n,)."""
    x = np.asarray(x, float)
    cols = []
    for i in range(len(x)):
        e = np.zeros_like(x)
        e[i] = h
        cols.append((np.asarray(fun(x + e)) - np.asarray(fun(x - e))) / (2 * h))
    return np.stack(cols, axis=-1)


MAX_DRAWS = 20000


def random_states_in_domain(s, n, rng, spread=0.3, max_draws=MAX_DRAWS):
    """Configurations near the initial one, kept where every W_i > 0 and away from
    the kinks of |.| (where a derivative is one-sided). Where the domain is thin
    (a margin that holds a tip within 0.05 of the bar) the spread halves every
    200 draws; after ``max_draws`` the test fails instead of looping on."""
    out = []
    W0 = s.potential.margins(s.q0[None])[0][0]
    kinks = s.potential.kink_features              # features inside an |.|
    floor = np.minimum(1e-2, 0.5 * W0)
    for tries in range(1, max_draws + 1):
        q = s.q0 + spread * rng.standard_normal(len(s.q0))
        W = s.potential.margins(q[None])[0][0]
        X, _ = s.potential.features(q[None])
        if np.all(W > floor) and np.all(np.abs(X[0, kinks]) > 1e-3):
            out.append(q)
            if len(out) == n:
                return np.array(out)
        if tries % 200 == 0:
            spread /= 2
    raise AssertionError(f"{s.name}/{s.variant}: {len(out)} of {n} states in D(V) after {max_draws} draws")


def physics_record(n, nv, timestep=1e-3, **series):
    """A PhysicsRecord of n samples, zero but for the series given: for
    synthetic physics trajectories whose answers are known."""
    from lyapmj.scenarios.trajectory import PhysicsRecord
    base = dict(a_real=np.zeros((n, nv)), qpos=np.zeros((n, 1)), qdot=np.zeros((n, nv)), platform_tilt=np.zeros(n),
                actuator_force=np.zeros((n, nv)), equality_violation=np.zeros(n), equality_force=np.zeros(n),
                computed_u=np.zeros((n, nv)))
    return PhysicsRecord(**(base | series), timestep=timestep, integrator="test")
