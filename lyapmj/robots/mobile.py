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

MODELS = {("differential", "independent"), ("differential", "wheels"),
          ("car", "independent"), ("car", "steering")}


class MobileManipulator:
    def __init__(self, links, drive: str, turning: str, mount: float,
                 axle: float | None = None, wheelbase: float | None = None):
        self.links = np.asarray(links, dtype=float)
        if self.links.shape != (2,) or not np.all(np.isfinite(self.links)) or np.any(self.links <= 0):
            raise ValueError("robot.links: need two finite link lengths > 0")
        if drive not in {d for d, _ in MODELS}:
            raise ValueError(f"robot.drive: {drive!r} is not 'differential' or 'car'")
        if (drive, turning) not in MODELS:
            raise ValueError(f"robot.turning: {turning!r} with drive {drive!r} is not one of "
                             f"{sorted(MODELS)}")
        if not np.isfinite(mount) or mount < 0:
            raise ValueError("robot.mount: must be finite and >= 0")
        self.drive, self.turning, self.mount = drive, turning, float(mount)
        self.label = "platform"
        if turning == "wheels":
            if axle is None or not np.isfinite(axle) or axle <= 0:
                raise ValueError("robot.axle: the axle length L must be finite and > 0")
        if turning == "steering":
            if wheelbase is None or not np.isfinite(wheelbase) or wheelbase <= 0:
                raise ValueError("robot.wheelbase: must be finite and > 0")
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

    def tip_offset(self, q):
        """end_effector - (x_G, y_G) at one configuration q: where the platform
        stands for a given end-effector position (NOTES: the thesis gives only x1, x2)."""
        q = np.array(q, dtype=float).reshape(1, -1)
        q[0, :2] = 0.0
        return self.points(q)[0][0, 3]

    def points(self, q):
        B = q.shape[0]
        th0, th1, th2 = q[:, 2], q[:, self._a1], q[:, self._a1 + 1]
        # Segments from the reference point: the mount along the heading, then
        # the two links at absolute angles th0 + th1 and th0 + th1 + th2.
        ang = np.stack([th0, th0 + th1, th0 + th1 + th2], axis=1)          # (B, 3)
        L = np.array([self.mount, *self.links])
        seg = L * np.stack([np.cos(ang), np.sin(ang)], axis=2).transpose(2, 0, 1)  # (2, B, 3)
        cum = np.cumsum(seg, axis=2)                                      # F, elbow1, tip
        pos = np.empty((B, 4, 2))
        pos[:, :3, 0] = cum[0] + q[:, :1]
        pos[:, :3, 1] = cum[1] + q[:, 1:2]
        pos[:, 3] = pos[:, 2]
        jac = np.zeros((B, 4, 2, self._nq))
        jac[:, :, 0, 0] = 1.0
        jac[:, :, 1, 1] = 1.0
        # d/d(angle j) of a point = the perpendicular of every segment that angle turns;
        # theta0 turns all three, theta1 the two links, theta2 the last.
        for k in range(3):                          # point index: F, elbow1, tip
            for j, col in enumerate((2, self._a1, self._a1 + 1)):
                if j > k:
                    continue
                jac[:, k, 0, col] = -seg[1, :, j:k + 1].sum(axis=1)
                jac[:, k, 1, col] = seg[0, :, j:k + 1].sum(axis=1)
        jac[:, 3] = jac[:, 2]
        return pos, jac

    def A(self, q):
        B = q.shape[0]
        c, s = np.cos(q[:, 2]), np.sin(q[:, 2])
        A = np.zeros((B, self._nq, self._nv))
        if self.drive == "differential":
            A[:, 0, 0] = A[:, 0, 1] = c / 2          # (5.1): (v_R + v_L) / 2 along the heading
            A[:, 1, 0] = A[:, 1, 1] = s / 2
            if self.turning == "independent":
                A[:, 2, 2] = 1.0                     # (5.6): dx3/dt = x8
            else:
                A[:, 2, 0], A[:, 2, 1] = 1 / self.axle, -1 / self.axle   # (v_R - v_L) / L
        else:
            A[:, 0, 0], A[:, 1, 0] = c, s           # (6.1): v along the heading
            if self.turning == "independent":
                A[:, 2, 1] = 1.0                     # (6.7): dx3/dt = x7
            else:
                A[:, 2, 0] = np.tan(q[:, 3]) / self.wheelbase            # v tan(phi) / b
                A[:, 3, 1] = 1.0                     # dphi/dt = phi_dot
        A[:, self._a1, self._b1] = A[:, self._a1 + 1, self._b1 + 1] = 1.0
        return A
