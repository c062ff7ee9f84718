"""The keys of a scenario file, declared once.

Each section of a file (the top level, ``[initial]``, every ``[[avoid]]``
entry, ...) is a list of ``Key``: its name, its type, its default and what it
means. The readers of ``lyapmj.scenarios.scenario`` and ``lyapmj.studies.sweep`` read a section
only through ``Section.read``, which takes the type and the default from here,
so a key cannot be read that is not declared, and the reference in the
documentation (docs/scenario-file.md) is this table, printed by
``python -m lyapmj.scenarios.schema > docs/scenario-file.md`` (a test fails where the
page and the declaration differ).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from lyapmj.scenarios.disturbance import ON, SHAPES
from lyapmj.errors import ScenarioError
from lyapmj.scenarios.robots.mobile import MODELS

__all__ = ["SECTIONS", "Key", "Section", "reference", "number"]

REQUIRED = object()
DOC_KEYS = ("source",)                  # where a table's numbers come from: documentation, never read

_PI = re.compile(r"^\s*([+-]?)\s*(\d*\.?\d*)\s*pi\s*(?:/\s*(\d+\.?\d*))?\s*$")


def number(x, field_name: str) -> float:
    """A finite float from a TOML number or a pi multiple like "-2pi/3"."""
    if isinstance(x, bool):
        raise ScenarioError(field_name, f"expected a number, got {x!r}")
    if isinstance(x, (int, float)):
        val = float(x)
    elif isinstance(x, str) and (m := _PI.match(x)):
        sign = -1.0 if m.group(1) == "-" else 1.0
        k = float(m.group(2)) if m.group(2) not in ("", ".") else 1.0
        den = float(m.group(3)) if m.group(3) else 1.0
        if den == 0:
            raise ScenarioError(field_name, f"division by zero in {x!r}")
        val = sign * k * math.pi / den
    else:
        raise ScenarioError(field_name, f"expected a number or a multiple of pi like 'pi/3', got {x!r}")
    if not math.isfinite(val):
        raise ScenarioError(field_name, f"must be finite, got {x!r}")
    return val


def _wrong_type(f, val):
    return ScenarioError(f, f"wrong type {type(val).__name__}")


# ---------------------------------------------------------------- types ----
# A type checks a value as written and gives it as read; ``doc`` is how the
# reference names it.

@dataclass(frozen=True)
class Text:
    doc = "text"

    def read(self, val, f):
        if not isinstance(val, str):
            raise _wrong_type(f, val)
        return val


@dataclass(frozen=True)
class ControllerKind:
    """A built-in controller's name, or a user's class as ``module:Class`` or ``file.py:Class``."""
    options: tuple

    @property
    def doc(self):
        return " or ".join(f'`"{o}"`' for o in self.options) + ' or `"module:Class"`'

    def read(self, val, f):
        if Text().read(val, f) not in self.options and ":" not in val:
            raise ScenarioError(f, f"must be one of {', '.join(map(repr, self.options))} or module:Class, got {val!r}")
        return val


@dataclass(frozen=True)
class Flag:
    doc = "true or false"

    def read(self, val, f):
        if not isinstance(val, bool):
            raise _wrong_type(f, val)
        return val


@dataclass(frozen=True)
class Choice:
    options: tuple

    @property
    def doc(self):
        return " or ".join(f'`"{o}"`' for o in self.options)

    def read(self, val, f):
        if Text().read(val, f) not in self.options:
            raise ScenarioError(f, f"must be one of {', '.join(map(repr, self.options))}, got {val!r}")
        return val


@dataclass(frozen=True)
class Number:
    """A number, or a multiple of pi (``"-2pi/3"``); ``above``: it must be
    greater than this; ``least``: at least this."""
    above: float | None = None
    least: float | None = None

    @property
    def doc(self):
        bound = f" > {self.above:g}" if self.above is not None else f" >= {self.least:g}" if self.least is not None else ""
        return "number" + bound

    def read(self, val, f):
        x = number(val, f)
        if self.above is not None and x <= self.above:
            raise ScenarioError(f, f"must be > {self.above:g}, got {x:g}")
        if self.least is not None and x < self.least:
            raise ScenarioError(f, f"must be >= {self.least:g}, got {x:g}")
        return x


POSITIVE = Number(above=0)


@dataclass(frozen=True)
class Whole:
    least: int | None = None

    @property
    def doc(self):
        return "whole number" + (f" >= {self.least}" if self.least is not None else "")

    def read(self, val, f):
        ok = isinstance(val, int) and not isinstance(val, bool)
        if self.least is None and not ok:
            raise ScenarioError(f, f"a whole number, got {val!r}")
        if self.least is not None and (not ok or val < self.least):
            raise ScenarioError(f, f"must be a whole number >= {self.least}, got {val!r}")
        return val


@dataclass(frozen=True)
class Vector:
    n: int

    @property
    def doc(self):
        return f"[{', '.join(['number'] * self.n)}]"

    def read(self, val, f):
        if not isinstance(val, list) or len(val) != self.n:
            raise ScenarioError(f, f"expected a list of {self.n} numbers")
        return tuple(number(x, f"{f}[{i}]") for i, x in enumerate(val))


@dataclass(frozen=True)
class Numbers:
    doc = "list of numbers"

    def read(self, val, f):
        if not isinstance(val, list):
            raise _wrong_type(f, val)
        return [number(x, f"{f}[{j}]") for j, x in enumerate(val)]


@dataclass(frozen=True)
class Texts:
    """A list of text; ``n``: exactly this many; ``item``: what each is."""
    item: str = "text"
    n: int | None = None

    @property
    def doc(self):
        return f"list of {self.n or ''} {self.item}".replace("  ", " ")

    def read(self, val, f):
        if not isinstance(val, list) or not all(isinstance(x, str) for x in val) \
                or (self.n is not None and len(val) != self.n):
            raise ScenarioError(f, f"expected a list of {self.n or ''} {self.item}".replace("  ", " "))
        return list(val)


@dataclass(frozen=True)
class Free:
    """A value its reader checks itself (several forms, names that depend on
    the robot); ``doc`` says what it may be."""
    doc: str
    kind: type = object

    def read(self, val, f):
        if not isinstance(val, self.kind):
            raise ScenarioError(f, "expected a table" if self.kind is dict else f"wrong type {type(val).__name__}")
        return val


@dataclass(frozen=True)
class Table:
    """A table whose keys are declared in ``SECTIONS[section]``."""
    section: str

    @property
    def doc(self):
        return f"table: {_anchor(self.section)}"

    def read(self, val, f):
        return Section(val, f, self.section)


@dataclass(frozen=True)
class Tables:
    """A list of tables, each declared in ``SECTIONS[section]``."""
    section: str

    @property
    def doc(self):
        return f"list of tables: {_anchor(self.section)}"

    def read(self, val, f):
        if not isinstance(val, list):
            raise _wrong_type(f, val)
        return [Section(e, f"{f}[{i}]", self.section) for i, e in enumerate(val)]


@dataclass(frozen=True)
class PerName:
    """A table with one value of ``of`` for each of the robot's ``names``
    (its coordinates or velocities): the reader gives the names."""
    names: str
    of: object

    @property
    def doc(self):
        return f"table: one {self.of.doc} per {self.names}"

    def read(self, val, f):
        if not isinstance(val, dict):
            raise ScenarioError(f, "expected a table")
        return val


@dataclass(frozen=True)
class Key:
    name: str
    type: object
    meaning: str
    default: object = REQUIRED          # REQUIRED, a value, or Derived(how)


@dataclass(frozen=True)
class Derived:
    """A default that follows from other keys; ``how`` says how (the reader computes it)."""
    how: str


# ------------------------------------------------------------- sections ----

_VEL = "velocity coordinate"

# [physics.drive]: the keys a drive takes, the table's and each velocity's own (lyapmj.scenarios.scenario.DriveSpec)
_TORQUE_SCALE = Key("torque_scale", Number(above=0), "every torque limit and continuous rating of the drive times "
                    "this, a catalogue model's included (`lyapmj drives` searches it)", 1.0)
_DRIVE = [
    Key("kind", Choice(("ideal", "servo", "torque", "dcmotor")), "`\"ideal\"`: the model's servos as the MJCF has them, a "
        "reference, not a robot; `\"servo\"`: a velocity servo of finite gain and limits; `\"torque\"`: computed "
        "torque, M(q) u + bias into a motor, set inside each step (its speed limit judged, not enforced); "
        "`\"dcmotor\"`: MuJoCo's DC motor, driven by the voltage that gives the computed torque, within its supply",
        "ideal"),
    Key("model", Text(), "a drive of the catalogue (docs/drives.md lists them, each value with its "
                         "source): its values fill every key this table leaves out; an ideal drive takes only its "
                         "limits, to judge the run's demand against (the verdict `within_drive_limits`)", None),
    Key("bandwidth", Number(above=0), "a servo's bandwidth f (Hz): kv = 2 pi f I on the joint's reflected inertia "
                                      "I at the initial state (on a decoupled joint, the time constant 1 / (2 pi "
                                      "f)); at most the time step's Nyquist frequency 1 / (2 dt)",
        Derived("the model's gain, or `kv`")),
    Key("kv", Number(above=0), "a servo's gain (force = kv (set point - rate)), instead of a bandwidth",
        Derived("the model's")),
    Key("torque_limit", Number(above=0), "|force| at most this (N m on a hinge, N on a slide); a dcmotor's stall "
                                         "torque at the joint", None),
    Key("torque_continuous", Number(above=0), "the drive's continuous rating: the run's RMS force is judged "
                                              "against it (`within_drive_limits`)", None),
    Key("speed_limit", Number(above=0), "the servo's velocity set point kept within +-this (rad/s, m/s); a "
                                        "dcmotor's no-load speed at the joint", None),
    Key("armature", Number(least=0), "the joint's armature (rotor inertia reflected through the gear)",
        Derived("the model's")),
    Key("damping", Number(least=0), "the joint's viscous damping", Derived("the model's")),
    Key("friction_loss", Number(least=0), "the joint's dry friction (MuJoCo's frictionloss)",
        Derived("the model's")),
    Key("gear", Number(above=0), "a dcmotor's gear ratio (motor turns per joint turn)", None),
    Key("supply", Number(above=0), "a dcmotor's supply voltage (V): the voltage it is driven by stays within +-this",
        None),
    Key("delay", Number(above=0), "the actuator's transport delay (s): MuJoCo's own actuator delay, a zero-order "
                                  "hold of its input (`physics.act_delay` delays u in the loop instead)", None),
]
SECTIONS: dict[str, list[Key]] = {
    "": [
        Key("name", Text(), "the scenario's name, as the command line and the report call it"),
        Key("title", Text(), "one line saying what it is"),
        Key("source", Text(), "where it comes from in the thesis"),
        Key("variant", Text(), "the variant this file is; `[variants.NAME]` tables define more", "thesis"),
        Key("reading", Choice(("thesis", "beyond")), "`\"thesis\"` where this variant reads the thesis (its "
            "published model and values, a table taken literally); `\"beyond\"` where it corrects or extends it "
            "(the report marks its rows beyond the thesis)", "beyond"),
        Key("side_by_side", Flag(), "the report sets this variant beside the file's own, pair by pair (the "
                                    "whole-body variants)", False),
        Key("notes", Text(), "how every gap of the thesis was filled, for the report", ""),
        Key("quote", Text(), "what the thesis claims of it, in its own words (shown by the report; a file that "
                             "gives it as `claim = \"...\"`, as files did before `[[claim]]`, is read the same)", ""),
        Key("duration", POSITIVE, "time to run, in the thesis's units of time"),
        Key("tolerance", POSITIVE, "how close to its target the controlled point must end to have reached it"),
        Key("claimed_time", POSITIVE, "the time by which the thesis says the target is reached (judged)", None),
        Key("snapshot_every", POSITIVE, "how often the snapshot figure draws the robot", Derived("duration / 20")),
        Key("kinetic", Choice(("quadratic", "abs")), "K(v): sum v_j^2 / 2, or sum |v_j| (section 2.6.1's V1)",
            "quadratic"),
        Key("scene", Text(), "the MuJoCo model: a path relative to the file, or `lyapmj:...` for a shipped one"),
        Key("robot", Tables("robot"), "the robots, in the order of their coordinates"),
        Key("initial", Table("initial"), "the initial state"),
        Key("gains", Table("gains"), "the convergence parameters alpha"),
        Key("attract", Tables("attract"), "the terms of the attraction F"),
        Key("avoid", Tables("avoid"), "the avoidance functions W_i with their beta_i", []),
        Key("target", Table("target"), "the point judged and its target"),
        Key("trace", Texts("point names"), "further points whose paths the figures draw", []),
        Key("hold", Tables("hold"), "rigid objects held by two points, judged by their grip", []),
        Key("disturbance", Tables("disturbance"), "what the robot meets: on its observation, its action, the "
                                                  "generalized forces or a body (lyapmj.scenarios.disturbance)", []),
        Key("claim", Tables("claim"), "the scenario's own claims, in Signal Temporal Logic over its runs' "
                                      "signals (docs/metrics.md), judged beside the built-in ones", []),
        Key("physics", Table("physics"), "what the scenario says of its MuJoCo model"),
        Key("controller", Table("controller"), "the controller judged: the thesis's unless it says otherwise", {}),
        Key("sweep", Table("sweep"), "the file's own sweep (`lyapmj sweep FILE`)", {}),
    ],
    "controller": [
        Key("kind", ControllerKind(("lbcs", "apf", "cbf-qp")), "`\"lbcs\"`: the thesis's, u = s(v) (-alpha v - A^T grad P); "
            "`\"apf\"`: Khatib's artificial potential field U = k_att F + sum_i eta/2 (1/rho_i - 1/rho0)^2 on "
            "the same attraction and margins (rho_i: W_i's clearance), u = -alpha v - A^T grad U; `\"cbf-qp\"`: "
            "u = argmin |u - u_nom|^2, u_nom = -alpha v - A^T grad F, subject to an exponential barrier condition "
            "of relative degree two per margin W_i; the keys below for its kind; `\"module:Class\"` or `\"file.py:Class\"`: "
            "a user's subclass of lyapmj.Controller (docs/controllers.md)", "lbcs"),
    ],
    "controller.cbf-qp": [
        Key("p", POSITIVE, "where both poles of each barrier's dynamics lie, at -p (k1 = 2 p, k0 = p^2 in "
                           "d2W/dt2 + k1 dW/dt + k0 W >= 0; reconstruction: the thesis has no barrier "
                           "functions of this kind)", 2.0),
    ],
    "controller.apf": [
        Key("k_att", POSITIVE, "the attraction's gain on the thesis's F (reconstruction: F as the thesis weighs "
                               "it)", 1.0),
        Key("eta", POSITIVE, "the repulsion's gain (reconstruction: the thesis has no such field)", 1.0),
        Key("rho0", POSITIVE, "the influence distance: a margin repels within it, in the margin's own units "
                              "(reconstruction: half the shortest link of the thesis's arms, l3 = 1 of Table 2.3)", 0.5),
    ],
    "robot": [
        Key("kind", Choice(("planar_arm", "point_mass", "mobile_manipulator")),
            "the robot; the keys below for its kind"),
    ],
    "robot.planar_arm": [
        Key("links", Numbers(), "link lengths l_1, l_2, ..., each > 0"),
        Key("base", Vector(2), "where the first joint stands", (0.0, 0.0)),
        Key("prefix", Text(), "put before every point and coordinate name (a second arm: `arm2_`)", ""),
        Key("end_effector", Vector(2), "the thesis's (x1, x2) where it is not the tip: the end-effector is "
                                       "the point of the last link that is there at the initial angles", None),
    ],
    "robot.point_mass": [
        Key("name", Text(), "its point's name; its coordinates are NAME_x, NAME_y"),
    ],
    "robot.mobile_manipulator": [
        Key("links", Numbers(), "the arm's two link lengths, each > 0"),
        Key("drive", Choice(tuple(sorted({d for d, _ in MODELS}))), "the platform"),
        Key("turning", Choice(tuple(sorted({t for _, t in MODELS}))),
            "how it turns: `independent` (the thesis's omega as its own state), `wheels` "
            "(differential: (v_R - v_L)/L), `steering` (car: v tan(phi)/b)"),
        Key("mount", Number(least=0), "how far ahead of the reference point along the heading the arm stands"),
        Key("axle", POSITIVE, "the axle length L (`turning = \"wheels\"`)", None),
        Key("wheelbase", POSITIVE, "the wheelbase b (`turning = \"steering\"`)", None),
        Key("end_effector", Vector(2), "the thesis's (x1, x2): the platform stands where the angles put it "
                                       "there", None),
    ],
    "initial": [
        Key("q", PerName("coordinate", Number()), "q0; a coordinate a robot's `end_effector` places is not given"),
        Key("v", PerName(_VEL, Number()), "v0"),
        Key("outside_domain", Flag(), "a start outside D(V) is judged, not refused (a thesis table taken "
                                      "literally)", False),
    ],
    "gains": [
        Key("alpha", PerName(_VEL, POSITIVE), "the damping alpha_j of u = -alpha v - A(q)^T grad P"),
    ],
    "attract": [
        Key("point", Text(), "the point attracted"),
        Key("target", Vector(2), "where to"),
        Key("axes", Texts('"x" or "y"'), "the components attracted", ["x", "y"]),
        Key("norm", Choice(("quadratic", "abs")), "(x - p)^2 or |x - p| per component", "quadratic"),
    ],
    "avoid": [
        Key("name", Text(), "W_i's name (the thesis's: W1, W2, ...)"),
        Key("beta", POSITIVE, "its weight beta_i in P = F (1 + sum beta_i / W_i)"),
        Key("coord", Text(), "a bound on this coordinate: W = q - c (`above`) or c - q (`below`)", None),
        Key("abs", Text(), "a bound on |coordinate|", None),
        Key("point", Text(), "a bound on this point's `axis` component; or, with `circle` or `segment`, "
                             "the point kept away", None),
        Key("axis", Choice(("x", "y")), "the component of `point` bounded", None),
        Key("above", Number(), "the bound c that the value stays above", None),
        Key("below", Number(), "the bound c that the value stays below", None),
        Key("circle", Free("[number, number], or the name of a point (a moving centre)"),
            "a circle: W = |point - centre|^2 - radius^2", None),
        Key("segment", Texts("point names", 2), "two points: the segment between them is kept away from the "
                                                "link from `point` to `to` (capsules)", None),
        Key("radius", POSITIVE, "the circle's radius; for a segment, the sum of the two capsules' radii", None),
        Key("to", Text(), "with `circle` or `segment`: the whole link from `point` to this point, by its "
                          "closest point", None),
        Key("inside", Flag(), "the point stays inside the circle", False),
        Key("offset", Vector(2), "the circle's centre is this far from the named point", (0.0, 0.0)),
    ],
    "target": [
        Key("point", Text(), "the controlled point, judged by `final_error`"),
        Key("position", Vector(2), "its published target (p1, p2)"),
        Key("others", Tables("target.others"), "further points whose targets the thesis claims are reached "
                                               "(judged although V may not attract them)", []),
    ],
    "target.others": [
        Key("point", Text(), "the point"),
        Key("position", Vector(2), "its target"),
    ],
    "hold": [
        Key("name", Text(), "the object's name"),
        Key("points", Texts("point names", 2), "the two grip points: the second stays at the first + `offset`"),
        Key("offset", Vector(2), "where the second grip is from the first"),
        Key("body", Text(), "the MuJoCo body the object is (slide x, slide y, hinge z)"),
        Key("tolerance", POSITIVE, "how far a grip may be from where it holds the object while it still "
                                   "counts as held"),
    ],
    "claim": [
        Key("name", Text(), "the claim's name: an identifier (letters, digits, _), not a built-in claim's"),
        Key("stl", Text(), "its formula, e.g. `\"eventually[0:3] (always (error < 0.02))\"` (rtamt's "
                           "discrete-time STL over the signals; intervals in the scenario's time unit)"),
        Key("words", Text(), "the claim in words, as the claims matrix shows it", Derived("its name")),
        Key("scale", POSITIVE, "the unit of its robustness, to set it beside other claims' in a search over "
                               "several", Derived("its formula's first threshold, else 1")),
    ],
    "disturbance": [
        Key("on", Choice(ON), "what it disturbs: the q and v the controller reads, the u the actuators get, "
                              "generalized forces on coordinates (physics only), or a push on a body (physics only)"),
        Key("shape", Choice(SHAPES), "its shape in time s(t): 1 on [start, start + duration) (`impulse`), 1 from "
                                     "start (`step`), U(-1, 1) or N(0, 1) per physics step and coordinate, "
                                     "sin(2 pi frequency (t - start) + phase) (`periodic`)"),
        Key("amplitude", Number(), "the disturbance is amplitude s(t) (not for a push)", None),
        Key("coords", Texts("coordinate or velocity names"), "which: for `observation` the robot's coordinates "
                                                             "and velocities, for `action` its velocities, for "
                                                             "`force` its coordinates (not for a push)",
            Derived("all of them")),
        Key("start", Number(least=0), "when it starts", 0.0),
        Key("duration", POSITIVE, "how long it lasts (an impulse needs one)", Derived("to the end of the run")),
        Key("decay", POSITIVE, "`impulse`: s(t) = exp(-(t - start) / decay) while it lasts", None),
        Key("frequency", POSITIVE, "`periodic`: cycles per unit of time", None),
        Key("phase", Number(), "`periodic`: its phase", Derived("drawn from the seed, once per run")),
        Key("body", Text(), "`push`: the MuJoCo body pushed", None),
        Key("force", Vector(3), "`push`: its force (world frame), times s(t)", (0.0, 0.0, 0.0)),
        Key("torque", Vector(3), "`push`: its torque (world frame), times s(t)", (0.0, 0.0, 0.0)),
        Key("point", Vector(3), "`push`: where the force acts, in the body's frame", Derived("the body's centre "
                                                                                           "of mass")),
        Key("every", POSITIVE, "`push`: it repeats with this period from its start", None),
        Key("random_start", Vector(2), "`push`: its start drawn in [lo, hi] from the seed", None),
        Key("seed", Whole(0), "its random draws' seed (written to metrics.json)", Derived("from "
                                                                                           "physics.noise_seed and "
                                                                                           "the entry's index")),
    ],
    "physics": [
        Key("intended_contacts", Free("list of [geom, geom] name pairs", list),
            "geom pairs meant to touch (reported apart from collisions)", []),
        Key("q", PerName("coordinate", Text()), "the joint of each coordinate: `\"name\"` for a hinge or "
                                                "slide, `\"name:x\"`, `\"name:y\"`, `\"name:yaw\"` for a "
                                                "component of a free joint", Derived("the joint named like "
                                                                                     "the coordinate")),
        Key("v", PerName(_VEL, Free('`"internal"` or a velocity\'s table')),
            "how physics measures and drives each velocity: `\"internal\"` (kept by the controller, realised "
            "through the velocity servos of its coordinates' joints), or a table",
            Derived("the joint named like the coordinate of the same index, scale 1")),
        Key("drive", Table("physics.drive"), "how every actuator the loop drives realises its command "
                                             "(docs/drives.md); a measured velocity's own table in it, by the "
                                             "velocity's name, overrides its keys for that velocity", {}),
        Key("force_limit", POSITIVE, "the old spelling of `physics.drive.torque_limit` (a servo; warns)", None),
        Key("servo_kv", POSITIVE, "the old spelling of `physics.drive.kv` (a servo; warns)", None),
        Key("control_period", Whole(1), "u computed every this many physics steps and held between", 1),
        Key("timestep", POSITIVE, "the physics time step instead of the model's", None),
        Key("obs_noise", Number(least=0), "standard deviation of Gaussian noise on every q and v the "
                                          "controller reads (the verdicts judge the true state)", 0.0),
        Key("noise_seed", Whole(0), "the noise's seed", 0),
        Key("mass_scale", POSITIVE, "every body's mass and inertia, times this", 1.0),
        Key("friction_scale", Number(least=0), "every geom's friction, times this", 1.0),
        Key("obs_delay", Whole(0), "the controller reads q and v (its own internal velocities included) as "
                                   "measured this many physics steps ago (the first measurement until then)", 0),
        Key("act_delay", Whole(0), "the actuators get u as computed this many physics steps ago (u = 0 until "
                                   "then)", 0),
        Key("outside_domain", Choice(("stop", "brake", "hold")),
            "what the robot does once its controller's formula is not defined (the state left D(V), or u is "
            "not a number): `\"stop\"` the run there, `\"brake\"` (u = -alpha v) or `\"hold\"` (u = 0) to "
            "the end of the run, its claims judged over the whole run (docs/metrics.md)", "stop"),
    ],
    # (and, by a measured velocity's name, that velocity's own table: its keys override these)
    "physics.drive": _DRIVE + [_TORQUE_SCALE],
    "physics.drive.VELOCITY": _DRIVE,
    "physics.v.VELOCITY": [
        Key("joint", Text(), "v = scale times this joint's rate; its actuator, named alike, takes u / scale",
            None),
        Key("tendon", Text(), "v = scale times this tendon's rate (give `joint` or `tendon`)", None),
        Key("scale", POSITIVE, "see `joint`", 1.0),
    ],
    "sweep": [
        Key("vary", Texts("`PATH=LO:HI:N`"), "grid axes, as `lyapmj sweep --vary`", []),
        Key("sample", Texts("`PATH=LO:HI`"), "sampled axes, as `--sample`", []),
        Key("samples", Whole(), "how many samples", None),
        Key("seed", Whole(0), "the sampling seed", None),
        Key("engine", Text(), "as `--engine`", None),
        Key("duration", Number(), "as `--duration`", None),
        Key("set", Free("table of PATH = VALUE", dict), "values set over the file in every run, as `--set`",
            {}),
    ],
}


def _anchor(section):
    """How the reference names a section."""
    if not section:
        return "the top level"
    if section.startswith("robot."):
        return f'`[[robot]]` with kind = "{section.removeprefix("robot.")}"'
    if section == "physics.v.VELOCITY":
        return "a velocity's table in `physics.v`"
    if section == "physics.drive.VELOCITY":
        return "a velocity's table in `physics.drive`"
    listed = any(isinstance(k.type, Tables) and k.type.section == section for ks in SECTIONS.values() for k in ks)
    return f"`[[{section}]]`" if listed else f"`[{section}]`"


class Section:
    """One table of a file, read key by key through its declaration; a key the
    file gives that no reader asked for is refused by ``done()``. Documentation
    keys (``DOC_KEYS``) may stand in any table and must be text."""

    def __init__(self, data, where: str, section: str):
        if not isinstance(data, dict):
            raise ScenarioError(where, "expected a table")
        self.data, self.where, self.used = data, where, set()
        self.keys = {k.name: k for k in SECTIONS[section]}
        for k in DOC_KEYS:
            if k in data and where:             # (the top level's source is the scenario's own)
                self.used.add(k)
                Text().read(data[k], self.at(k))

    def also(self, section: str):
        """Declare a further section's keys here (a robot's by its kind)."""
        self.keys |= {k.name: k for k in SECTIONS[section]}

    def at(self, key):
        return f"{self.where}.{key}" if self.where else key

    def has(self, key) -> bool:
        return key in self.data

    def read(self, key, derived=None):
        """The value of a declared key, checked by its type; its default where
        the file leaves it out (``derived``: the value of a ``Derived`` default)."""
        k = self.keys[key]                      # a KeyError: a reader asked for an undeclared key
        self.used.add(key)
        if key in self.data:
            return k.type.read(self.data[key], self.at(key))
        if k.default is REQUIRED:
            raise ScenarioError(self.at(key), "missing")
        default = derived if isinstance(k.default, Derived) else k.default
        return k.type.read(default, self.at(key)) if isinstance(k.type, (Table, Tables)) else default

    def each(self, key, names, default=REQUIRED) -> dict:
        """A ``PerName`` key: name -> value for each of ``names``, checked by
        its type; a name left out takes ``default`` (or is missing), a name
        beyond ``names`` is unknown."""
        of, tab, where = self.keys[key].type.of, self.read(key), self.at(key)
        out = {}
        for n in names:
            if n in tab:
                out[n] = of.read(tab[n], f"{where}.{n}")
            elif default is REQUIRED:
                raise ScenarioError(f"{where}.{n}", "missing")
            else:
                out[n] = default
        extra = sorted(set(tab) - set(names))
        if extra:
            raise ScenarioError(f"{where}.{extra[0]}", "unknown key")
        return out

    def done(self):
        extra = sorted(set(self.data) - self.used)
        if extra:
            raise ScenarioError(self.at(extra[0]), "unknown key")


# ------------------------------------------------------------ reference ----

def _default_doc(k: Key) -> str:
    if k.default is REQUIRED:
        return "required"
    if isinstance(k.default, Derived):
        return k.default.how
    if k.default is None:
        return "none"
    if isinstance(k.default, (bool, str, list, tuple, dict)):
        s = {True: "true", False: "false"}.get(k.default) if isinstance(k.default, bool) else None
        return f"`{s or _toml(k.default)}`"
    return f"`{k.default:g}`"


def _toml(v):
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml(x) if isinstance(x, str) else f"{x:g}" for x in v) + "]"
    return "{}" if v == {} else str(v)


def reference() -> str:
    """Every key of a scenario file, section by section: the documentation's
    scenario-file reference (Markdown), printed from ``SECTIONS``."""
    out = ["# Scenario file reference", "",
           "Every key a scenario file may hold, section by section: its type, its default (\"required\" "
           "where it has none) and what it means. The page is printed from the readers' own declaration "
           "(`lyapmj.scenarios.schema.SECTIONS`, by `python -m lyapmj.scenarios.schema`), so it lists exactly what they read. Any table may also hold a "
           "`source` (text): where its numbers come from, never read. A number may be written as a "
           "multiple of pi (`\"pi/3\"`, `\"-2pi/3\"`). A table `[variants.NAME]` holds any of the top level's keys: "
           "variant NAME is the file with them merged over it (a top-level table key by key); with `extends = "
           "\"OTHER\"` it is merged over variant OTHER instead.", ""]
    for section, keys in SECTIONS.items():
        out += [f"## {_anchor(section)[0].upper()}{_anchor(section)[1:]}", "", "| key | type | default | meaning |", "|---|---|---|---|"]
        out += ["| " + " | ".join(c.replace("|", "\\|") for c in (f"`{k.name}`", k.type.doc, _default_doc(k), k.meaning))
                + " |" for k in keys]
        out.append("")
    return "\n".join(out)


if __name__ == "__main__":
    print(reference(), end="")
