"""A recorded run, the same for both engines: what metrics.py judges."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Trajectory:
    engine: str                 # "kinematic" or "physics"
    t: np.ndarray               # (N,)
    q: np.ndarray               # (N, nq)
    v: np.ndarray               # (N, nv)
    u: np.ndarray               # (N, nv) commanded accelerations
    V: np.ndarray               # (N,)
    W: np.ndarray               # (N, m) avoidance margins, in the potential's order
    left_domain: dict | None = None   # {"term", "time", "reason"} when the run left D(V)
    diverged: dict | None = None      # {"time", "reason"} when the run blew up
    extra: dict = field(default_factory=dict)   # engine-specific series and numbers

    def __post_init__(self):
        n = len(self.t)
        for name in ("q", "v", "u", "V", "W"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"trajectory.{name}: {len(getattr(self, name))} rows for {n} times")
