"""A recorded run, the same for both engines: what metrics.py judges.

Every run has the state, the commands, V and the margins at its samples, and
how it ended. A physics run also has a ``PhysicsRecord`` (what MuJoCo did
beside the state); the kinematic reference has its integrator's account.
Code asks whether a trajectory has a physics record, never for an engine's name.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

__all__ = ["Trajectory", "PhysicsRecord"]

import numpy as np


@dataclass
class PhysicsRecord:
    """What MuJoCo did at each sample of a physics run."""

    a_real: np.ndarray              # (N, nv) realised accelerations (qvel' - qvel) / dt; NaN where none
    qpos: np.ndarray                # (N, model nq) the full state, held bodies and wheels included
    qdot: np.ndarray                # (N, nq) the coordinates' rates as MuJoCo moves them
    platform_tilt: np.ndarray       # (N,) a free chassis's z axis from the vertical (rad)
    actuator_force: np.ndarray      # (N, nv) the force of each measured velocity's actuator
    equality_violation: np.ndarray  # (N,) largest |violation| of an equality row (closed chains)
    equality_force: np.ndarray      # (N,) norm of the equality constraint forces
    computed_u: np.ndarray          # (N, nv) u as the controller computed it (u, the commanded, is this
    #                                 physics.act_delay steps later)
    timestep: float
    integrator: str                 # MuJoCo's integrator, by name
    drive: object = None            # what the drives did over the steps (lyapmj.physics.drive.DriveRecord)

    def series(self) -> dict:
        """The per-sample arrays by name (for trajectory.npz)."""
        return {f.name: getattr(self, f.name) for f in fields(self) if isinstance(getattr(self, f.name), np.ndarray)}


@dataclass
class Trajectory:
    """A run of either engine at its N samples: nq coordinates, nv
    velocities, m margins, and the scene's judged pairs once judged."""

    engine: str                 # "kinematic" or "physics": a label for the report
    t: np.ndarray               # (N,)
    q: np.ndarray               # (N, nq)
    v: np.ndarray               # (N, nv)
    u: np.ndarray               # (N, nv) the accelerations commanded to the actuators
    V: np.ndarray               # (N,)
    W: np.ndarray               # (N, m) avoidance margins, in the potential's order
    left_domain: dict | None = None   # {"term", "time", "reason"} when the run left D(V)
    diverged: dict | None = None      # {"time", "reason"} when the run blew up
    physics: PhysicsRecord | None = None   # a physics run's record
    integrator: dict | None = None    # the kinematic reference's account of its integration
    clearance: np.ndarray | None = None    # (N, pairs) MuJoCo's signed distances, once judged
    violations: dict | None = None         # verdict -> (N,) bool, True where a sample violates it, once judged
    disturbed: dict | None = None          # {"seeds", "last_end"} of a disturbed run (lyapmj.scenarios.disturbance)
    # {"kind", "time", "why", "left"} where a physics run's fallback (physics.outside_domain: brake,
    # hold) took over from the controller and carried the run on
    fallback: dict | None = None
    error: str | None = None               # the traceback of a law in Python that raised, for the user

    def __post_init__(self):
        n = len(self.t)
        for name in ("q", "v", "u", "V", "W"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"trajectory.{name}: {len(getattr(self, name))} rows for {n} times")
