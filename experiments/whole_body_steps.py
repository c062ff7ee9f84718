"""How large a fixed physics step the whole-body barriers take before one is
jumped: each whole-body variant run in MuJoCo at several time steps (the
controller updated every step), with its least margin, least clearance over
the pairs that are not intended contacts, and fixed-step headroom (the least
W_i over its decrease in one step; below 1 a step can jump a barrier).

    python experiments/whole_body_steps.py [DURATION]
"""

import sys

import numpy as np

from lyapmj.judge import metrics
from lyapmj import physics
from lyapmj.scenarios import scenario

STEPS = (0.001, 0.002, 0.005, 0.01, 0.02)      # the built-ins use 0.001


def main(T: float):
    for name in ("arm-rectangle", "arm-moving-obstacle", "dual-arm-bar"):
        s = scenario.load(name, "whole-body")
        print(f"{name} (whole-body), {T:g} units:")
        for dt in STEPS:
            scene = physics.Scene(s)
            scene.model.opt.timestep = dt
            tr = physics.simulate(s, T, scene)
            free = ~scene.intended
            d = physics.clearance(scene, scene.qpos_along(tr))[:, free].min()
            h = metrics.margin_headroom(tr, s.potential.names)
            end = ("completed" if not (tr.left_domain or tr.diverged) else
                   (tr.left_domain or tr.diverged)["reason"])
            print(f"  dt {dt:5.3f}: least margin {np.nanmin(tr.W):9.3g}, least clearance {d:8.3g}, headroom "
                  f"{h['steps'] if h else float('inf'):8.3g} steps ({h['term'] if h else '-'}); {end}")


if __name__ == "__main__":
    main(float(sys.argv[1]) if len(sys.argv) > 1 else 5.0)
