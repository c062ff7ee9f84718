"""A planar point driven by its own accelerations: the moving circle of
Ali (2006), chapter 3, eq. (3.1): x9, x10 its centre, x11, x12 their rates,
u4, u5 its controls."""

from __future__ import annotations

import numpy as np


class PointMass:
    def __init__(self, name: str):
        self.name = name
        self.label = name
        self.coords = (f"{name}_x", f"{name}_y")
        self.velocities = (f"{name}_x_dot", f"{name}_y_dot")
        self.point_names = (name,)

    def points(self, q):
        jac = np.zeros((q.shape[0], 1, 2, 2))
        jac[:, 0, 0, 0] = jac[:, 0, 1, 1] = 1.0
        return q[:, None, :].copy(), jac

    def A(self, q):
        return _I2                 # constant, batch axis of 1 (broadcasts)


_I2 = np.eye(2)[None]
