"""The built-in studies: what the thesis chose by trial, swept.

1. The region of attraction of arm-rectangle (thesis and whole-body) over
   (theta1, theta2) at the published theta3: from which starts the scheme
   reaches the target, and without contact.
2. arm-wall over its gains alpha_1, alpha_2 (alpha_3 as published).
3. Every wheeled variant against real actuation: a torque limit on its
   drives (servos of the model's gain) and a control period (u held for k physics steps).

    python experiments/sweeps.py [N] [--jobs J]      # N: grid points per axis (default 13)

Each writes results/sweeps/<study>/ (table.parquet, report.md, report.html,
figures) through lyapmj.studies.sweep, and prints its counts.
"""

import os
import sys
from pathlib import Path

from lyapmj.studies import sweep
from lyapmj.output import sweep_report


def study(out, name, variant, axes, engine="physics", duration=None, jobs=os.cpu_count() or 1, fixed=None):
    spec = sweep.Spec(name, variant, vary=tuple(sweep.parse_axis(a, "--vary") for a in axes), engine=engine,
                      duration=duration, fixed=fixed or {})
    out = Path("results") / "sweeps" / out
    table = sweep.run(spec, out, jobs=jobs, resume=(out / "sweep.json").exists())
    sweep_report.write(out, table)
    print(f"{out}:\n  " + sweep.summary(table).replace("\n", "\n  "))


def main(n, jobs):
    # theta1 within W9, W10 (0 < theta1 < pi/2), theta2 across its range
    for variant in ("thesis", "whole-body"):
        study(f"roa-arm-rectangle-{variant}", "arm-rectangle", variant,
              [f"initial.q.theta1=0.1:1.47:{n}", f"initial.q.theta2=-3.0:-0.15:{n}"], jobs=jobs)
    study("gains-arm-wall", "arm-wall", None,
          [f"gains.alpha.theta1_dot=10:200:{n}", f"gains.alpha.theta2_dot=10:200:{n}"], jobs=jobs)
    for name in ("diffdrive-1", "diffdrive-2", "carlike-1", "carlike-2"):
        study(f"actuation-{name}-wheeled", name, "wheeled",
              ["physics.drive.torque_limit=10:1000:5", "physics.control_period=1:21:5"], jobs=jobs,
              fixed={"physics.drive.kind": "servo"})   # (the model's gain: a limit clamps its explicit force)


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--jobs")]
    jobs = next((int(a.split("=")[1]) for a in sys.argv[1:] if a.startswith("--jobs=")), os.cpu_count() or 1)
    main(int(args[0]) if args else 13, jobs)
