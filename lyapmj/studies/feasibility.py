"""Can anything reach the target? Where a run stalls, the verdict needs to
know whether the scheme failed or the task is impossible.

* ``equilibrium``: the scheme's equilibrium puts every attracted point on its
  target (F = 0). A margin of a point, or of a link with an end, against a
  fixed or attracted centre is bounded above by its value at those targets
  (the link is at least as close as its end), so a bound <= 0 proves the
  equilibrium lies outside D(V): V has no minimum at the target, whatever the
  gains.
* ``search``: a witness of a motion to the judged target that stays in D(V),
  by a probabilistic roadmap over the coordinates (samples within pi of the
  start; straight edges checked every ``STEP``), verified afterwards against
  MuJoCo's own geometry along the whole path, ten times as finely. A straight line in q is a
  motion only where dq/dt = A(q) v can point anywhere, so the search runs
  only for robots with A(q) = I. Finding no path is not a proof that none
  exists; the result says how hard it looked.
"""

from __future__ import annotations

import math

import numpy as np

from lyapmj import core
from lyapmj.scenarios.field import Bound

STEP = 0.01          # edge check resolution, max-norm in q (rad); a witness is verified at STEP / 10
SAMPLES = 2000       # roadmap nodes in D(V)
NEIGHBOURS = 12      # edges tried from each node
MAX_DRAWS = 400_000  # samples drawn at most while looking for SAMPLES nodes in D(V)


def equilibrium(s) -> dict | None:
    """The largest possible value of each margin decidable at the targets;
    ``{"term", "bound"}`` of the smallest, or None if none is decidable."""
    targets = {a.point: np.asarray(a.target, float) for a in s.attract
               if a.axes == (0, 1) and a.norm == "quadratic"}
    bounds = s.potential.margin_bounds(targets)
    if not bounds:
        return None
    k = min(bounds, key=lambda i: (bounds[i], i))
    return {"term": s.potential.names[k], "bound": float(bounds[k])}


def _residual(s, q):
    """Judged target errors (B, k) and their Jacobian (B, k, nq)."""
    pos, jac = s.robot.points(q)
    names = s.robot.point_names
    goals = {s.controlled_point: s.target, **s.other_targets}
    idx = [names.index(p) for p in goals]
    e = pos[:, idx] - np.array(list(goals.values()))
    return e.reshape(len(q), -1), jac[:, idx].reshape(len(q), -1, q.shape[1])


def _valid(s, q):
    W = s.potential.values(q)
    return np.isfinite(W).all(axis=1) & (W > 0).all(axis=1)


def _edges_valid(s, a, b):
    """Whether the straight segments a[i] -> b[i] stay in D(V), checked every STEP."""
    return core.segments_inside(s.potential.tables, a, b, STEP)


def _goals(s, g, iters=100, step=0.02):
    """Configurations on the target inside D(V): each start projected onto the
    target (Gauss-Newton, minimum-norm steps), then moved along the target's
    null space up the gradient of its smallest margin (a redundant arm can
    slide its elbows while the tip stays); compiled, row by row."""
    names = s.robot.point_names
    goals = {s.controlled_point: s.target, **s.other_targets}
    g = core.goals(s.potential.tables, np.ascontiguousarray(g, dtype=float), [names.index(p) for p in goals],
                   np.array(list(goals.values()), dtype=float), iters, step)
    e, _ = _residual(s, g)
    return g[(np.abs(e).max(axis=1) < 1e-9) & _valid(s, g)]


def _nodes(s, q0, rng):
    """Up to SAMPLES configurations in D(V) within pi of the start, and how many were drawn.
    D(V) may be a small part of the box: they are drawn in batches until enough."""
    box = (q0 - np.pi, q0 + np.pi)
    nodes, drawn = [], 0
    while sum(map(len, nodes)) < SAMPLES and drawn < MAX_DRAWS:
        x = rng.uniform(*box, (50_000, len(q0)))
        drawn += len(x)
        nodes.append(x[_valid(s, x)])
    return np.vstack(nodes)[:SAMPLES], drawn


def _sign_fixed(s):
    """The coordinates whose sign no motion in D(V) changes: |f| > 0 margins
    (the singular configurations of (2.4), (2.6)) fix the sign of f throughout
    a connected part of D(V)."""
    return [s.robot.coords.index(t.feature) for t in s.potential.terms if isinstance(t, Bound)
            and t.absolute and t.side > 0 and t.c == 0 and t.feature in s.robot.coords]


def _roadmap(s, pts, fixed):
    """The valid edges (i, j) between near neighbours, and the shortest
    distances and predecessors from node 0 over them."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra
    from scipy.spatial import cKDTree

    _, nb = cKDTree(pts).query(pts, k=min(NEIGHBOURS + 1, len(pts)))
    i = np.repeat(np.arange(len(pts)), nb.shape[1] - 1)
    j = nb[:, 1:].ravel()
    keep = i < j
    i, j = i[keep], j[keep]
    # an edge may not change the sign of a sign-fixed coordinate between two checks
    ok = (np.sign(pts[i][:, fixed]) == np.sign(pts[j][:, fixed])).all(axis=1)
    ok[ok] = _edges_valid(s, pts[i][ok], pts[j][ok])
    i, j = i[ok], j[ok]
    w = np.linalg.norm(pts[i] - pts[j], axis=1)
    G = coo_matrix((w, (i, j)), shape=(len(pts),) * 2).tocsr()
    dist, pred = dijkstra(G, directed=False, indices=0, return_predecessors=True)
    return len(i), dist, pred


def _verified(s, scene, way) -> dict:
    """The path checked with MuJoCo's geometry, not the margins that built it,
    every STEP / 10: its least margin and clearance."""
    from lyapmj.physics import clearance

    dense = np.vstack([np.linspace(a, b, max(2, int(np.ceil(np.abs(b - a).max() / (STEP / 10))) + 1))
                       for a, b in zip(way[:-1], way[1:])])
    free = ~scene.intended
    dmin = clearance(scene, scene.qpos_of(dense))[:, free] if free.any() else np.zeros((len(dense), 0))
    worst = int(np.argmin(dmin.min(axis=0))) if dmin.size else None
    W = s.potential.margins(dense)[0]
    return {"min_margin": float(W.min()) if W.size else math.inf,          # (no margin: all of q is D(V))
            "min_clearance": float(dmin.min()) if dmin.size else None,
            "min_clearance_pair": str(np.array(scene.pair_names)[free][worst]) if worst is not None else None}


def _unsearchable(s, q0):
    A = s.robot.A(q0[None])[0]
    if A.shape != (len(q0),) * 2 or not np.allclose(A, np.eye(len(q0))):
        return "dq/dt = A(q) v is constrained: a straight path in q is not a motion"
    if not _valid(s, q0[None])[0]:
        return "the initial state is outside D(V)"
    return None


def search(s, scene, seed: int = 0) -> dict:
    """A witness path (waypoints in q) from the initial state to a configuration
    on the judged target, inside D(V); its minimum MuJoCo clearance over the
    judged pairs that are not intended contacts, sampled every STEP / 10."""
    q0 = np.asarray(s.q0, float)
    if why := _unsearchable(s, q0):
        return {"searched": False, "why": why}
    nodes, drawn = _nodes(s, q0, np.random.default_rng(seed))
    goals = _goals(s, nodes.copy())
    fixed = _sign_fixed(s)
    same = (np.sign(goals[:, fixed]) == np.sign(q0[fixed])).all(axis=1)
    out = {"searched": True, "drawn": drawn, "valid_nodes": int(len(nodes)), "goal_nodes": int(len(goals)),
           "goal_nodes_start_signs": int(same.sum()), "sign_fixed": [s.robot.coords[i] for i in fixed],
           "found": False, "box": "within pi of the initial coordinates"}
    if not same.any():
        out["why"] = (f"no configuration on the target in the start's part of D(V) "
                      f"(signs of {', '.join(out['sign_fixed']) or '-'} as at the start) among {len(nodes)} attempts; "
                      f"{len(goals)} of another sign")
        return out
    goals = goals[same]
    pts = np.vstack([q0[None], goals, nodes])
    out["edges"], dist, pred = _roadmap(s, pts, fixed)
    gi = 1 + np.arange(len(goals))
    reach = gi[np.isfinite(dist[gi])]
    if not len(reach):
        out["why"] = (f"the start and the {len(goals)} goal configurations with its signs are not connected "
                      f"by {out['edges']} valid edges among {len(nodes)} valid nodes")
        return out
    k = reach[np.argmin(dist[reach])]
    path = [k]
    while path[-1] != 0:
        path.append(pred[path[-1]])
    way = pts[path[::-1]]
    checked = _verified(s, scene, way)
    if not checked["min_margin"] > 0:
        out["why"] = f"the roadmap's path leaves D(V) between its checks (min margin {checked['min_margin']:.3g})"
        return out
    out.update(found=True, waypoints=way.tolist(), length=float(dist[k]), **checked)
    out["contact_free"] = bool(out["min_clearance"] is None or out["min_clearance"] > 0)
    return out


def judge(s, scene, reached: bool, search_path: bool = True) -> dict:
    """Both answers for one scenario; the search only where the scheme's own
    reference did not reach the target."""
    path = ({"searched": False, "why": "the target was reached"} if reached else
            search(s, scene) if search_path else {"searched": False, "why": "not asked for (--no-search)"})
    return {"equilibrium": equilibrium(s), "path": path}
