"""Can any contact-free motion reach arm-rectangle's published target (2, 5)?

The whole-body variant of arm-rectangle stalls 2.47 from its target. This
script asks whether that is the scheme's fault (a local minimum) or the task's:

1. The target's configurations: with the tip on (2, 5) a 3-link arm has one
   degree of freedom left (theta1, and the sign of theta3). Scanned at 4001
   values of theta1, every one with the start's signs (theta2 < 0 < theta3,
   which the singularity margins W1-W4 keep throughout D(V)) has link 2 or 3
   inside the circle.
2. A roadmap over the whole configuration space, first in D(V), then with
   W1-W4 removed (so the elbow may pass a singular configuration, which no
   contact rule forbids), at a larger budget than the report's search.

    python experiments/whole_body_reach.py [SAMPLES]
"""

import sys

import numpy as np

from lyapmj.studies import feasibility
from lyapmj import physics
from lyapmj.scenarios import scenario
from lyapmj.scenarios.scenario import from_dict, read_dict


def target_curve(T=(2.0, 5.0), links=(3.0, 2.5, 2.0), n=4001):
    """Every (theta1, theta2, theta3) with the tip on T, theta1 in [0, pi/2]."""
    l1, l2, l3 = links
    rows = []
    for th1 in np.linspace(0, np.pi / 2, n):
        d = np.asarray(T) - l1 * np.array([np.cos(th1), np.sin(th1)])
        c = (d @ d - l2 ** 2 - l3 ** 2) / (2 * l2 * l3)
        if abs(c) > 1:
            continue
        for sign in (1, -1):
            th3 = sign * np.arccos(c)
            th2 = np.arctan2(d[1], d[0]) - np.arctan2(l3 * np.sin(th3), l2 + l3 * np.cos(th3)) - th1
            rows.append((th1, np.remainder(th2 + np.pi, 2 * np.pi) - np.pi, th3))
    return np.array(rows)


def main(samples: int):
    s = scenario.load("arm-rectangle", "whole-body")
    q = target_curve()
    W, _ = s.potential.margins(q)
    names = list(s.potential.names)
    same = (q[:, 1] < 0) & (q[:, 2] > 0)
    links = W[same][:, [names.index("L2"), names.index("L3")]].min(axis=1)
    inside = (W > 0).all(axis=1)
    other = (q[inside, 1] > 0) & (q[inside, 2] < 0)
    print(f"1. {len(q)} configurations on the target; {same.sum()} with the start's signs, "
          f"largest min(L2, L3) among them {links.max():.4g} (< 0: a link in the circle); "
          f"{int(inside.sum())} in D(V), {int(other.sum())} of them with theta2 > 0 > theta3")

    data = read_dict("arm-rectangle", "whole-body")
    free = dict(data, avoid=[a for a in data["avoid"] if a["name"] not in ("W1", "W2", "W3", "W4")])
    feasibility.SAMPLES, feasibility.MAX_DRAWS = samples, 300 * samples
    for label, sc in (("in D(V)", s), ("without W1-W4 (singular elbows allowed)", from_dict(free))):
        r = feasibility.search(sc, physics.Scene(sc))
        print(f"2. roadmap {label}: {r['valid_nodes']} nodes, {r['goal_nodes']} on the target, "
              f"{r.get('edges', 0)} edges: " + ("path found" if r["found"] else r["why"]))


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 12000)
