"""A planar point driven by its own accelerations: the moving circle of
Ali (2006), chapter 3, eq. (3.1): x9, x10 its centre, x11, x12 their rates,
u4, u5 its controls."""

from __future__ import annotations

import numpy as np

from lyapmj.scenarios.robots.chain import A_CONST, Chain, ChainGeometry


class PointMass(ChainGeometry):
    placed_coords = ()

    def __init__(self, name: str):
        self.name = name
        self.label = name
        self.coords = (f"{name}_x", f"{name}_y")
        self.velocities = (f"{name}_x_dot", f"{name}_y_dot")
        self.point_names = (name,)

    def chain(self):
        lin = np.eye(2)[None]                   # the point is its coordinates
        return Chain(np.zeros((0, 2)), np.zeros(0), np.zeros(0), np.zeros((1, 0)), lin, np.zeros((1, 2)))

    def a_entries(self):
        return [(0, 0, A_CONST, 0, 1.0), (1, 1, A_CONST, 0, 1.0)]
