"""The compiled Lyapunov core: every number the scheme needs, from tables.

Robots as tables, terms as tables (``tables``); one kernel per concept:

    tables       the packed layout, declared once, and ``unpack``
    geometry     the chain's points, their Jacobians and Hessians
    kinematics   A(q) of dq/dt = A(q) v, and its derivatives
    closest      the closest pair of two segments (every distance margin)
    margins      the margins W_i and the barrier S = 1 + sum beta_i / W_i
    potential    F and P = F S with grad P (reverse mode through the points)
    hessian      the Hessian of P, analytic
    control      u = s(v) (-alpha v - A^T grad P) and V
    rhs          the kinematic reference's right-hand side and its Jacobian
    goals        configurations that put points on their targets
    batch        all of these for many states, from Python

Derivatives are analytic; tests/test_core.py checks them against finite
differences. Every kernel is compiled once (and cached on disk, built into
the wheel at install: lyapmj._kernels) and serves every scenario.
"""

from lyapmj.core.batch import (attraction_batch, control_batch, geometry, hessian_batch, margin_values, point_path,
                               positions, potential_batch, segments_inside)
from lyapmj.core.control import OneState, Work, cbf_multipliers, control, flat_size, flat_work, work
from lyapmj.core.goals import goals
from lyapmj.core.kinematics import A_of, dA_terms
from lyapmj.core.rhs import rhs, rhs_jacobian, rhs_one, rhs_scratch, velocities, velocity
from lyapmj.core.tables import A_CONST, A_COS, A_SIN, A_TAN, KINETIC_CODE, SIZES, TABLES, Tab, Tables, unpack

__all__ = ["A_CONST", "A_COS", "A_SIN", "A_TAN", "KINETIC_CODE", "OneState", "SIZES", "TABLES", "Tab", "Tables", "Work",
           "A_of", "attraction_batch", "cbf_multipliers", "control", "control_batch", "dA_terms", "flat_size", "flat_work",
           "geometry", "goals", "hessian_batch", "margin_values", "point_path", "positions", "potential_batch",
           "rhs", "rhs_jacobian", "rhs_one", "rhs_scratch", "segments_inside", "unpack", "velocities", "velocity",
           "work"]
