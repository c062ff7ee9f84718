"""The Lyapunov controller, Ali (2006) section 2.4.1:

    V(q, v) = K(v) + P(q),   dq/dt = A(q) v,   dv/dt = u,
    dV/dt   = dK/dv . u + grad P . A(q) v,
    G(q)    = A(q)^T grad P(q),
    u       = s(v) * (-alpha * v - G),

so that dV/dt = -sum_j alpha_j v_j^2 <= 0 for both kinetic terms in the thesis:

* ``kinetic = "quadratic"``: K = 1/2 |v|^2 (eq. (2.9)); s(v) = 1.
* ``kinetic = "abs"``: K = sum |v_j| (section 2.6.1, V1); dK/dv = sign(v) and
  s(v) = |v|, which is the thesis's ``u_j = (-alpha_j v_j - G_j) |v_j|``.
  Along it, v_j keeps its sign (dv_j/dt vanishes with v_j).

The controller never looks at what kind of robot it drives: all it uses is
the potential and A(q). Inputs carry a leading batch axis.

The same law descends another potential where a scenario's ``[controller]``
says so (``CONTROLLERS``): ``lbcs``, the thesis's P; ``apf``, Khatib's
artificial potential field U = k_att F + sum_i eta/2 (1/rho_i - 1/rho0)^2 on
the same attraction and margins (lyapmj.core.apf), with K = 1/2 |v|^2 and the
scenario's alpha as its damping, so that only the potential differs. V is
then K + U: each controller is judged on its own Lyapunov function.
``cbf-qp`` filters the attraction's u_nom = -alpha v - A^T grad F through a
QP with one exponential barrier condition per margin (lyapmj.core.cbf); its
V is K + F, the nominal's.
"""

from __future__ import annotations

import numpy as np

from . import core
from .errors import ScenarioError

KINETIC = ("quadratic", "abs")
# the controllers a scenario's [controller] kind names: its gains, in the core's order
CONTROLLERS = {"lbcs": (), "apf": ("k_att", "eta", "rho0"), "cbf-qp": ("p",)}


class LyapunovController:
    def __init__(self, potential, alpha, kinetic: str = "quadratic", kind: str = "lbcs", gains=None):
        self.potential = potential
        self.robot = potential.robot
        self.alpha = np.asarray(alpha, dtype=float)
        nv = len(self.robot.velocities)
        if self.alpha.shape != (nv,):
            raise ScenarioError("gains.alpha", f"need {nv} values (one per velocity {list(self.robot.velocities)})")
        if not np.all(np.isfinite(self.alpha)) or np.any(self.alpha <= 0):
            raise ScenarioError("gains.alpha", "every value must be finite and > 0")
        if kinetic not in KINETIC:
            raise ScenarioError("kinetic", f"{kinetic!r} is not one of {KINETIC}")
        if kind not in CONTROLLERS:
            raise ScenarioError("controller.kind", f"{kind!r} is not one of {tuple(CONTROLLERS)}")
        self.kind, self.gains = kind, dict(gains or {})
        self.kinetic = kinetic if kind == "lbcs" else "quadratic"
        # the compiled core's tables: robot, terms, gains, the potential descended
        self.tables = potential.tables.with_gains(self.alpha, self.kinetic)
        if kind != "lbcs":
            self.tables = self.tables.with_law(kind, [self.gains[g] for g in CONTROLLERS[kind]])
        self._one = core.OneState(self.tables)

    def K(self, v):
        return 0.5 * (v * v).sum(axis=1) if self.kinetic == "quadratic" else np.abs(v).sum(axis=1)

    def evaluate(self, q, v):
        """For q (B, nq), v (B, nv): dict of V (B,), u (B, nv), G (B, nv), W (B, m),
        P (B,) and A (B, nq, nv)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return core.control_batch(self.tables, q, v)

    def u(self, q, v):
        return self.evaluate(q, v)["u"]

    def u_one(self, q, v):
        """u (nv,) for one state (q (nq,), v (nv,)): the fast path of a policy."""
        return self._one.u(q, v)

    def V(self, q, v):
        return self.evaluate(q, v)["V"]

    def why_undefined(self, q, v) -> str | None:
        """Why u is not a number at a finite state (q (nq,), v (nv,)), if this
        law says so (a CBF-QP without a solution); None otherwise."""
        if self.kind == "cbf-qp" and np.all(np.isfinite(q)) and np.all(np.isfinite(v)) \
                and not np.all(np.isfinite(self.u_one(q, v))):
            return "the CBF-QP has no solution: its barrier conditions conflict"
        return None
