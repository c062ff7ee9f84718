"""The Lyapunov controller, Ali (2006) section 2.4.1:

    V(q, v) = K(v) + P(q),   dq/dt = A(q) v,   dv/dt = u,
    dV/dt   = dK/dv . u + grad P . A(q) v,
    G(q)    = A(q)^T grad P(q),
    u       = s(v) * (-alpha * v - G),

so that dV/dt = -sum_j alpha_j v_j^2 <= 0 for both kinetic terms in the thesis:

* ``kinetic = "quadratic"``: K = 1/2 ``|v|^2`` (eq. (2.9)); s(v) = 1.
* ``kinetic = "abs"``: K = sum ``|v_j|`` (section 2.6.1, V1); dK/dv = sign(v) and
  s(v) = ``|v|``, which is the thesis's ``u_j = (-alpha_j v_j - G_j) |v_j|``.
  Along it, v_j keeps its sign (dv_j/dt vanishes with v_j).

The controller never looks at what kind of robot it drives: all it uses is
the potential and A(q). The protocol's ``u(t, q, v)`` and ``V(q, v)`` take
one state (q (nq,), v (nv,)); the built-in law's ``evaluate`` also takes a
batch (q (B, nq), v (B, nv)).

The same law descends another potential where a scenario's ``[controller]``
says so (``CONTROLLERS``): ``lbcs``, the thesis's P; ``apf``, Khatib's
artificial potential field U = k_att F + sum_i eta/2 (1/rho_i - 1/rho0)^2 on
the same attraction and margins (lyapmj.core.apf), with K = 1/2 ``|v|^2`` and the
scenario's alpha as its damping, so that only the potential differs. V is
then K + U: each controller is judged on its own Lyapunov function.
``cbf-qp`` filters the attraction's u_nom = -alpha v - A^T grad F through a
QP with one exponential barrier condition per margin (lyapmj.core.cbf); its
V is K + F, the nominal's.

``Controller`` is the protocol every judged controller implements, the
thesis's among them: a user's subclass, named ``module:Class`` or
``file.py:Class`` (``load_class``), runs in the same loop and reference and
is judged by the same verdicts (docs/controllers.md).
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from pathlib import Path

import numpy as np

from lyapmj import core
from lyapmj.errors import ScenarioError

__all__ = ["Controller", "LyapunovController", "CONTROLLERS", "load_class", "build"]

KINETIC = ("quadratic", "abs")
# the controllers a scenario's [controller] kind names: its gains, in the core's order
CONTROLLERS = {"lbcs": (), "apf": ("k_att", "eta", "rho0"), "cbf-qp": ("p",)}


class Controller:
    """The protocol of a judged controller: subclass it and give ``u``.

    lyapmj builds it from the scenario as ``Controller(potential, alpha)``:
    ``potential`` (lyapmj.scenarios.field.Potential) has the robot
    (``potential.robot``: its coordinates and velocities, A(q), the points'
    positions), the attraction F to the targets (``potential.attraction``)
    and the margins W_i of D(V) (``potential.margins``); ``alpha`` is the
    scenario's damping gains, one per velocity.

    * ``u(t, q, v)``: the accelerations (nv,) at time t for one state, q
      (nq,) and v (nv,) in the scenario's velocity coordinates, as the
      controller sees them (through the scenario's noise and delays).
    * ``V(q, v)``: the Lyapunov function it is judged on; by default the
      attraction's energy 1/2 ``|v|^2`` + F(q).

    ``compiled``: whether ``tables`` is the compiled core's form of the law,
    which the closed loop and the reference run without Python (the built-in
    controllers'). A subclass leaves it False: its ``u`` is called from Python
    at every computation of u, and ``tables`` is the judge's (the margins and
    A(q), never u). A u of the wrong shape or not finite ends the run with a
    verdict at its time.
    """

    kind = "user"
    compiled = False
    kinetic = "quadratic"

    def __init__(self, potential, alpha):
        self.potential, self.robot = potential, potential.robot
        self.alpha = _gains(alpha, self.robot)
        self.gains = {}
        self.tables = potential.tables.with_gains(self.alpha, self.kinetic)

    def u(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        raise NotImplementedError(f"{type(self).__name__} gives no u(t, q, v)")

    def V(self, q: np.ndarray, v: np.ndarray) -> float:
        F = self.potential.attraction(np.asarray(q, float)[None])[0][0]
        return 0.5 * float(np.dot(v, v)) + float(F)

    def V_along(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """V at every sample of a run, q (N, nq) and v (N, nv): ``V`` at each,
        or the default V for all of them at once."""
        if type(self).V is Controller.V:
            return 0.5 * (v * v).sum(axis=1) + self.potential.attraction(np.asarray(q, float))[0]
        return np.array([self.V(qk, vk) for qk, vk in zip(q, v)], dtype=float)

    def why_undefined(self, q, v) -> str | None:
        """Why u is not a number at a finite state, if the law knows (None: it does not say)."""
        return None

    def pieces(self, Q, Vl):
        """Optional: which smooth piece of a piecewise smooth law each state
        is on, (N, k) bool (rows equal on one piece); None: smooth everywhere,
        or the law does not say. Where the kinematic reference's two
        integrators disagree, the report counts the switches between pieces."""
        return None


def _gains(alpha, robot) -> np.ndarray:
    alpha = np.asarray(alpha, dtype=float)
    nv = len(robot.velocities)
    if alpha.shape != (nv,):
        raise ScenarioError("gains.alpha", f"need {nv} values (one per velocity {list(robot.velocities)})")
    if not np.all(np.isfinite(alpha)) or np.any(alpha <= 0):
        raise ScenarioError("gains.alpha", "every value must be finite and > 0")
    return alpha


class LyapunovController(Controller):
    """The built-in controllers (``CONTROLLERS``), the thesis's and the two
    baselines, each a compiled law of the core."""

    compiled = True

    def __init__(self, potential, alpha, kinetic: str = "quadratic", kind: str = "lbcs", gains=None):
        self.potential, self.robot = potential, potential.robot
        self.alpha = _gains(alpha, self.robot)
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

    def evaluate(self, q, v):
        """For q (B, nq), v (B, nv): dict of V (B,), u (B, nv), G (B, nv), W (B, m),
        P (B,) and A (B, nq, nv)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return core.control_batch(self.tables, q, v)

    def u(self, t, q, v):
        return self.u_one(np.asarray(q, float), np.asarray(v, float))

    def u_one(self, q, v):
        """u (nv,) for one state (q (nq,), v (nv,)): the fast path of a policy."""
        return self._one.u(q, v)

    def V(self, q, v):
        return float(self.evaluate(np.asarray(q, float)[None], np.asarray(v, float)[None])["V"][0])

    def pieces(self, Q, Vl):
        """Which smooth piece of the law each state (Q (N, nq), Vl (N, nv)) is
        on, (N, m + 1) bool: the CBF-QP's active barrier conditions (a
        multiplier above 1e-12 of the largest: its u is smooth while they
        stay the same), and last, whether the QP has no solution there (a
        piece of its own); None for a law smooth everywhere."""
        if self.kind != "cbf-qp":
            return None
        lam = core.cbf_multipliers(self.tables.F, self.tables.I, np.ascontiguousarray(Q, dtype=float),
                                   np.ascontiguousarray(Vl, dtype=float))
        none = np.isnan(lam).any(axis=1)
        lam = np.where(none[:, None], 0.0, lam)
        tiny = 1e-12 * np.maximum(np.abs(lam).max(axis=1, keepdims=True), 1e-300)
        return np.concatenate([lam > tiny, none[:, None]], axis=1)

    def why_undefined(self, q, v) -> str | None:
        """Why u is not a number at a finite state (q (nq,), v (nv,)), if this
        law says so (a CBF-QP without a solution); None otherwise."""
        if self.kind == "cbf-qp" and np.all(np.isfinite(q)) and np.all(np.isfinite(v)) \
                and not np.all(np.isfinite(self.u(0.0, q, v))):
            return "the CBF-QP has no solution: its barrier conditions conflict"
        return None


def guarded_u(controller, t, q, v, finite: bool = True) -> tuple:
    """A law in Python's u at (t, q (nq,), v (nv,)), as the runs take it:
    (u, None, None) where it is (nv,) finite numbers, else (None, why,
    traceback): u of another shape, not numbers or not finite, or the
    controller raised (its exception's type and message in ``why``, its
    traceback, for the user, in the third; a run ends there as a verdict).
    ``finite`` False: u's finiteness left to the caller (the physics loop
    checks it in compiled code)."""
    nv = len(controller.alpha)
    try:
        got = controller.u(float(t), np.array(q, float), np.array(v, float))
    except Exception as e:  # noqa: BLE001  (the user's law: whatever it raises ends the run as a verdict)
        import traceback
        return None, f"the controller raised {type(e).__name__}: {e}", traceback.format_exc()
    try:
        u = np.asarray(got, dtype=float)
    except (TypeError, ValueError) as e:
        return None, f"the controller gave u that is not numbers ({type(got).__name__}: {e})", None
    if u.shape != (nv,):
        return None, f"the controller gave u of shape {u.shape}, not ({nv},)", None
    if finite and not np.isfinite(u).all():       # (the method: a step of every run, numpy's wrapper costs more)
        return None, "the controller gave a non-finite u", None
    return u, None, None


def is_user(kind: str) -> bool:
    """Whether a ``controller.kind`` names a user's class (``module:Class``, ``file.py:Class``)."""
    return ":" in kind


def load_class(kind: str) -> type:
    """The Controller subclass ``module:Class`` or ``file.py:Class`` names (a
    module found from the working folder too, as ``python -m`` finds it)."""
    where, _, name = kind.rpartition(":")
    field = "controller.kind"
    if not where or not name.isidentifier():
        raise ScenarioError(field, f"{kind!r} is not module:Class or file.py:Class")
    try:
        if where.endswith(".py"):
            path = Path(where).resolve()
            if not path.is_file():
                raise ScenarioError(field, f"{kind!r}: no file {where}")
            spec = importlib.util.spec_from_file_location(f"lyapmj_user_{path.stem}", path)
            module = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(module)
        else:
            if "" not in sys.path and str(Path.cwd()) not in sys.path:
                sys.path.insert(0, str(Path.cwd()))
            module = importlib.import_module(where)
    except ScenarioError:
        raise
    except Exception as e:  # noqa: BLE001  (the user's module: any failure to import is bad input)
        raise ScenarioError(field, f"{kind!r} does not import: {type(e).__name__}: {e}") from None
    cls = getattr(module, name, None)
    if cls is None:
        raise ScenarioError(field, f"{kind!r}: {where} has no {name}")
    if not (isinstance(cls, type) and issubclass(cls, Controller)) or cls.u is Controller.u:
        raise ScenarioError(field, f"{kind!r} does not implement the protocol: a subclass of "
                                   "lyapmj.Controller with u(t, q, v)")
    return cls


def build(kind: str, potential, alpha, kinetic: str, gains: dict) -> Controller:
    """The controller a scenario's [controller] names, built on its potential and gains."""
    if not is_user(kind):
        return LyapunovController(potential, alpha, kinetic, kind, gains)
    cls = load_class(kind)
    try:
        c = cls(potential, alpha)
    except ScenarioError:
        raise
    except Exception as e:  # noqa: BLE001
        raise ScenarioError("controller.kind", f"{kind!r} cannot be built: {type(e).__name__}: {e}") from None
    if not all(hasattr(c, a) for a in ("potential", "robot", "alpha", "tables", "gains")):
        raise ScenarioError("controller.kind", f"{kind!r} does not call Controller.__init__(self, potential, alpha)")
    c.kind = kind
    return c
