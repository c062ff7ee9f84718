"""A 2-link arm on a wheeled platform, Ali (2006) chapters 5 and 6.

Coordinates q: the platform's reference point ``x_G, y_G`` (the axle midpoint
G of section 5.2; the rear axle midpoint of section 6.2), its heading
``theta0``, for a steered car the steering angle ``phi``, and the arm's
relative joint angles ``theta1, theta2`` (the thesis's x3, x4, x5).

The thesis carries the end-effector (x1, x2) as two states and leaves the
platform's position out. Its rows for dx1/dt, dx2/dt in (5.6) and (6.7) are the
velocity of the arm's tip when the platform's reference point moves as below,
so here (x1, x2) is the point ``end_effector`` computed from the platform pose
and the angles (tests/test_mobile.py integrates (5.6) and (6.7) literally and
compares), and (x_G, y_G) follows from the published (x1, x2) and the angles.

The platform models, each with its velocity coordinates v and dq/dt = A(q) v:

* ``drive="differential", turning="independent"``: system (5.6) as published.
  v = (v_R, v_L, omega, theta1_dot, theta2_dot): the reference point moves at
  (v_R + v_L) / 2 along the heading and the turning rate omega is its own state
  (x8, with its own control u3), not (v_R - v_L) / L.
* ``drive="differential", turning="wheels"``: the consistent differential
  drive, v = (v_R, v_L, theta1_dot, theta2_dot), dtheta0/dt = (v_R - v_L) / L
  (section 5.2) with L the axle length.
* ``drive="car", turning="independent"``: system (6.7) as published,
  v = (v, omega, theta1_dot, theta2_dot): speed v along the heading, omega its
  own state (x7), no steering angle ((6.8) writes dx3/dt = x6/l tan(x3) = x7,
  taking the heading for the steering angle).
* ``drive="car", turning="steering"``: the consistent car, q with ``phi``,
  v = (v, phi_dot, theta1_dot, theta2_dot), dtheta0/dt = v tan(phi) / b
  (section 6.2, b the wheelbase).

In every model the reference point has no lateral velocity,
dx_G/dt sin(theta0) - dy_G/dt cos(theta0) = 0 ((5.1), (6.1)).

Points: ``F`` (the arm's attachment point, ``mount`` ahead of the reference
point along the heading), ``elbow1``, ``tip`` and ``end_effector`` (= tip).
"""

from __future__ import annotations

import numpy as np

from lyapmj.errors import ScenarioError
from lyapmj.scenarios.robots.chain import A_CONST, A_COS, A_SIN, A_TAN, Chain, ChainGeometry

MODELS = {("differential", "independent"), ("differential", "wheels"),
          ("car", "independent"), ("car", "steering")}


class MobileManipulator(ChainGeometry):
    def __init__(self, links, drive: str, turning: str, mount: float,
                 axle: float | None = None, wheelbase: float | None = None, where: str = "robot"):
        self.links = np.asarray(links, dtype=float)
        if self.links.shape != (2,) or not np.all(np.isfinite(self.links)) or np.any(self.links <= 0):
            raise ScenarioError(f"{where}.links", "need two finite link lengths > 0")
        if drive not in {d for d, _ in MODELS}:
            raise ScenarioError(f"{where}.drive", f"{drive!r} is not 'differential' or 'car'")
        if (drive, turning) not in MODELS:
            raise ScenarioError(f"{where}.turning", f"{turning!r} with drive {drive!r} is not one of "
                             f"{sorted(MODELS)}")
        if not np.isfinite(mount) or mount < 0:
            raise ScenarioError(f"{where}.mount", "must be finite and >= 0")
        self.drive, self.turning, self.mount = drive, turning, float(mount)
        self.label = "platform"
        if turning == "wheels":
            if axle is None or not np.isfinite(axle) or axle <= 0:
                raise ScenarioError(f"{where}.axle", "the axle length L must be finite and > 0")
        if turning == "steering":
            if wheelbase is None or not np.isfinite(wheelbase) or wheelbase <= 0:
                raise ScenarioError(f"{where}.wheelbase", "must be finite and > 0")
        self.axle, self.wheelbase = axle, wheelbase
        steer = ("phi",) if turning == "steering" else ()
        self.coords = ("x_G", "y_G", "theta0", *steer, "theta1", "theta2")
        base_v = {("differential", "independent"): ("v_R", "v_L", "omega"),
                  ("differential", "wheels"): ("v_R", "v_L"),
                  ("car", "independent"): ("v", "omega"),
                  ("car", "steering"): ("v", "phi_dot")}[drive, turning]
        self.velocities = (*base_v, "theta1_dot", "theta2_dot")
        self.point_names = ("F", "elbow1", "tip", "end_effector")
        # The pose coordinates of the platform, for the slip metrics.
        self.platform = ("x_G", "y_G", "theta0")
        self._nq, self._nv = len(self.coords), len(self.velocities)
        self._a1 = self.coords.index("theta1")        # first arm coordinate
        self._b1 = self.velocities.index("theta1_dot")

    @property
    def placed_coords(self):
        """The coordinates that placing the end effector decides: (x_G, y_G)."""
        return self.coords[:2]

    def placed(self, q, at):
        """(robot, q) with the end effector at ``at``: the platform stands where
        the angles put it there (the thesis gives x1, x2, not the platform)."""
        q = np.array(q, dtype=float)
        q[:2] = np.asarray(at, float) - self.tip_offset(q)
        return self, q

    def tip_offset(self, q):
        """end_effector - (x_G, y_G) at one configuration q: where the platform
        stands for a given end-effector position (NOTES: the thesis gives only x1, x2)."""
        q = np.array(q, dtype=float).reshape(1, -1)
        q[0, :2] = 0.0
        return self.positions(q)[0, 3]

    def chain(self):
        # Segments from the reference point: the mount along the heading, then
        # the two links at absolute angles th0 + th1 and th0 + th1 + th2.
        nq = self._nq
        T = np.zeros((3, nq))
        T[:, 2] = 1.0
        T[1:, self._a1] = 1.0
        T[2, self._a1 + 1] = 1.0
        L = np.array([self.mount, *self.links])
        S = np.array([[1, 0, 0], [1, 1, 0], [1, 1, 1], [1, 1, 1]], dtype=float)   # F, elbow1, tip, end_effector
        lin = np.zeros((4, 2, nq))
        lin[:, 0, 0] = lin[:, 1, 1] = 1.0              # every point moves with (x_G, y_G)
        return Chain(T, np.zeros(3), L, S, lin, np.zeros((4, 2)))

    def a_entries(self):
        e = []
        if self.drive == "differential":
            # (5.1): (v_R + v_L) / 2 along the heading
            e += [(0, 0, A_COS, 2, 0.5), (0, 1, A_COS, 2, 0.5), (1, 0, A_SIN, 2, 0.5), (1, 1, A_SIN, 2, 0.5)]
            if self.turning == "independent":
                e.append((2, 2, A_CONST, 0, 1.0))                      # (5.6): dx3/dt = x8
            else:
                e += [(2, 0, A_CONST, 0, 1 / self.axle), (2, 1, A_CONST, 0, -1 / self.axle)]  # (v_R - v_L) / L
        else:
            e += [(0, 0, A_COS, 2, 1.0), (1, 0, A_SIN, 2, 1.0)]        # (6.1): v along the heading
            if self.turning == "independent":
                e.append((2, 1, A_CONST, 0, 1.0))                      # (6.7): dx3/dt = x7
            else:
                e += [(2, 0, A_TAN, 3, 1 / self.wheelbase),           # v tan(phi) / b
                      (3, 1, A_CONST, 0, 1.0)]                         # dphi/dt = phi_dot
        e += [(self._a1, self._b1, A_CONST, 0, 1.0), (self._a1 + 1, self._b1 + 1, A_CONST, 0, 1.0)]
        return e
