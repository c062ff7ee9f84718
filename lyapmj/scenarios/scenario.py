"""Scenarios as data: TOML files, one per thesis table (``lyapmj/scenarios/builtin/``).

A scenario names the robot (as geometry), the initial state, the target
attraction F, the avoidance functions W_i with their beta_i, the gains
alpha, the MuJoCo scene, and the intended contacts. Numbers may be written as
multiples of pi the way the thesis prints them (``"pi/3"``, ``"-2pi/3"``).
Nothing in a file is executed.

Every key is declared in ``lyapmj.scenarios.schema`` (its type, default and meaning)
and read through that declaration. Every mistake is refused with one
``ScenarioError`` whose message names the field.
"""

from __future__ import annotations

import functools
import re
import tomllib
import warnings
from dataclasses import dataclass, field, fields, replace
from importlib import resources
from pathlib import Path

import numpy as np

from lyapmj.scenarios import disturbance
from lyapmj.scenarios.catalogue import drive_model
from lyapmj.scenarios.controller import CONTROLLERS, Controller, build
from lyapmj.errors import LyapmjError, ScenarioError
from lyapmj.scenarios.field import AXES, Attraction, Bound, Circle, Potential
from lyapmj.scenarios.schema import DOC_KEYS, SECTIONS, Section, Table, Vector
from lyapmj.scenarios.robots import Composite, MobileManipulator, PlanarArm, PointMass

__all__ = ["Scenario", "ScenarioError", "load", "read_dict", "from_dict", "show", "builtin_names",
           "variant_names", "select_variant", "get_path", "set_path", "parse_assignment"]

FREE_COMPONENTS = ("", "x", "y", "yaw")     # "joint", "joint:x", ...: a hinge or slide, or part of a free joint


@functools.cache
def mjcf_dir() -> Path:
    """The MJCF models: shipped as ``lyapmj/mjcf`` in a wheel, ``mjcf/`` in a checkout."""
    here = Path(__file__).resolve().parents[1]           # the lyapmj package
    for cand in (here / "mjcf", here.parent / "mjcf"):
        if cand.is_dir():
            return cand
    raise LyapmjError("mjcf", "the models are not installed beside the lyapmj package")


@dataclass(frozen=True)
class PhysicsSettings:
    """What the scenario says about its MuJoCo model. The time step, integrator
    and servo gains live in the MJCF (one source of truth).

    * ``intended_contacts``: geom pairs meant to touch (reported apart).
    * ``q``: coordinate -> joint, ``"name"`` for a hinge or slide, or
      ``"name:x"``, ``"name:y"``, ``"name:yaw"`` for a component of a free
      joint. Default: the joint named like the coordinate.
    * ``v``: velocity -> how physics measures and drives it: ``("joint", name,
      scale)`` or ``("tendon", name, scale)`` (v = scale * the joint's or
      tendon's rate; its actuator, named alike, takes u / scale), or
      ``("internal",)``: kept by the controller, v += u dt, and realised through
      the velocity servos of the coordinates' joints (the planar base). Default:
      the joint named like the coordinate of the same index, scale 1.
    """

    intended_contacts: tuple[tuple[str, str], ...] = ()
    q: dict = field(default_factory=dict)
    v: dict = field(default_factory=dict)
    actuation: Actuation = field(default_factory=lambda: Actuation())
    drive: "Drive" = field(default_factory=lambda: Drive())


@dataclass(frozen=True)
class Actuation:
    """Real actuation, over the model's ideal one (the robustness axes of a
    sweep; absent from the built-ins, whose numbers are the MJCF's):

    * ``force_limit``: |force| at most this on every acceleration-command actuator;
    * ``servo_kv``: their gain kv (force = kv (act - qvel)) instead of the MJCF's;
    * ``control_period``: u computed every this many physics steps and held between;
    * ``timestep``: the physics step instead of the MJCF's;
    * ``obs_noise``: Gaussian noise of this standard deviation on every q and v
      the controller reads (the verdicts judge the true state), seeded by
      ``noise_seed``;
    * ``mass_scale``, ``friction_scale``: every body's mass and inertia, every
      geom's friction, times this;
    * ``obs_delay``: the controller reads q and v as measured this many physics
      steps ago (the first measurement until then);
    * ``act_delay``: the actuators get u as computed this many physics steps
      ago (no command, u = 0, until then). Both are delay lines of whole
      steps, apart from ``control_period``'s hold;
    * ``outside_domain``: what the robot does once its controller's formula
      is not defined (the state left D(V), or u is not a number): ``stop``
      the run there, ``brake`` (u = -alpha v) or ``hold`` (u = 0) to the
      end of the run."""

    force_limit: float | None = None
    servo_kv: float | None = None
    control_period: int = 1
    timestep: float | None = None
    obs_noise: float = 0.0
    noise_seed: int = 0
    mass_scale: float = 1.0
    friction_scale: float = 1.0
    obs_delay: int = 0
    act_delay: int = 0
    outside_domain: str = "stop"


ACTUATION = tuple(f.name for f in fields(Actuation))

DRIVES = ("ideal", "servo", "torque", "dcmotor")


@dataclass(frozen=True)
class DriveSpec:
    """How one actuator the loop drives realises its command (``[physics.drive]``,
    docs/drives.md). ``ideal``: the model's velocity servo as the MJCF has it
    (kv = 1e8 on the arms, no limit): a reference, not a robot. ``servo``: a
    velocity servo of finite gain, ``kv`` or from a ``bandwidth`` (Hz) on
    the joint's reflected inertia at the initial state (kv = 2 pi f I: on a
    decoupled joint, a time constant of 1 / (2 pi f)), with at most ``torque_limit`` of force
    (N m on a hinge, N on a slide), its velocity set point within
    ``speed_limit`` and the joint's ``armature``, ``damping`` and
    ``friction_loss``; a value left out is the model's. ``model``: a drive
    of the catalogue (lyapmj.scenarios.catalogue) whose values fill the keys the table
    leaves out; an ideal drive takes only its limits, to judge the run's
    demand against (``within_drive_limits``), and realises none of them.
    ``torque_continuous``: the continuous rating the run's RMS force is
    judged against. ``delay``: the actuator's transport delay (s), MuJoCo's
    own (its ``delay`` and ``nsample``, a zero-order hold). ``dcmotor``:
    MuJoCo's DC motor through a gear of ratio ``gear`` on a ``supply`` (V),
    its stall torque ``torque_limit`` and no-load speed ``speed_limit`` at
    the joint, driven by the voltage that gives the computed torque."""

    kind: str = "ideal"
    model: str | None = None
    bandwidth: float | None = None
    kv: float | None = None
    torque_limit: float | None = None
    torque_continuous: float | None = None
    speed_limit: float | None = None
    armature: float | None = None
    damping: float | None = None
    friction_loss: float | None = None
    delay: float | None = None
    gear: float | None = None
    supply: float | None = None


DRIVE_KEYS = tuple(f.name for f in fields(DriveSpec))


@dataclass(frozen=True)
class Drive:
    """The drive of every actuator the loop drives (``common``), and of the
    measured velocities whose table overrides it (``own``: name -> spec)."""

    common: DriveSpec = DriveSpec()
    own: tuple = ()             # (velocity, its DriveSpec, the keys its own table gave)

    def of(self, velocity: str | None) -> DriveSpec:
        return next((d for n, d, _ in self.own if n == velocity), self.common)

    def key(self, velocity: str | None, key: str) -> str:
        """Where a velocity's value of ``key`` was given: its own table or the common one."""
        mine = next((given for n, _, given in self.own if n == velocity), ())
        return f"physics.drive.{velocity}.{key}" if key in mine else f"physics.drive.{key}"

    @property
    def kind(self) -> str:
        """The drive's name as results show it: one kind, or "mixed"."""
        kinds = {self.common.kind, *(d.kind for _, d, _ in self.own)}
        return kinds.pop() if len(kinds) == 1 else "mixed"


@dataclass(frozen=True)
class Hold:
    """A rigid object two points hold: ``points[1]`` is meant to stay at
    ``points[0] + offset`` (the bar of chapter 4: x3 = x1 + l, x4 = x2). ``body``
    is the MuJoCo body it is (planar joints: slide x, slide y, hinge z), its
    own x axis running from the first grip to the second. ``tolerance``: how
    far a grip point may be from where it holds the object while the object
    still counts as held (the verdict holds_object)."""

    name: str
    points: tuple[str, str]
    offset: tuple[float, float]
    body: str
    tolerance: float


@dataclass
class Scenario:
    name: str
    title: str
    source: str
    variant: str
    scene: Path
    duration: float
    tolerance: float
    claimed_time: float | None
    controlled_point: str
    target: np.ndarray                            # (2,) published (p1, p2)
    q0: np.ndarray
    v0: np.ndarray
    controller: Controller
    physics: PhysicsSettings
    notes: str = ""
    claim: str = ""                                     # what the thesis says of it, in its own words
    attract: list = field(default_factory=list)
    snapshot_every: float = 1.0
    holds: tuple = ()
    other_targets: dict = field(default_factory=dict)   # point -> (2,) judged, not attracted
    trace: tuple = ()                                   # further points whose paths are drawn
    changes: dict = field(default_factory=dict)         # key path -> value set over the file (run --set, a sweep)
    disturbances: tuple = ()                            # lyapmj.scenarios.disturbance.Disturbance, in the file's order
    reading: str = "beyond"                             # "thesis": a reading of the thesis; "beyond": past it
    side_by_side: bool = False                          # the report sets it beside the file's own variant
    claims: tuple = ()                                  # its own claims (lyapmj.claims.registry.Claim), in temporal logic

    @property
    def robot(self):
        return self.controller.robot

    @property
    def potential(self):
        return self.controller.potential

    def target_error(self, q) -> np.ndarray:
        """(N,): the controlled point's distance to its target at each of N
        states q (N, nq)."""
        return np.linalg.norm(self.robot.point_path(q, self.controlled_point) - self.target, axis=1)


def _named_vector(t: Section, key: str, names, placed=()):
    """One value per named coordinate, e.g. q = { theta1 = "pi/3", ... }.
    ``placed`` coordinates are computed elsewhere and must not be given."""
    for n in placed:
        if n in t.read(key):
            raise ScenarioError(f"{t.at(key)}.{n}", "follows from the robot's end_effector; do not give it")
    vals = t.each(key, [n for n in names if n not in placed])
    return np.array([0.0 if n in placed else vals[n] for n in names])


def _circle_term(t: Section, name, beta) -> Circle:
    c = t.read("circle")
    center = c if isinstance(c, str) else Vector(2).read(c, t.at("circle"))
    # with "to", the margin is the whole link from point to "to" (its closest point)
    return Circle(name, beta, _required(t, "point"), center, _required(t, "radius"), inside=t.read("inside"),
                  offset=t.read("offset"), to=t.read("to"))


def _segment_term(t: Section, name, beta) -> Circle:
    # two capsules: the link from point to "to" and the segment between two
    # other points (another arm's link, the bar); radius = the sum of their radii
    seg = t.read("segment")
    return Circle(name, beta, _required(t, "point"), seg[0], _required(t, "radius"), to=t.read("to"),
                  center_to=seg[1])


def _bound_term(t: Section, name, beta) -> Bound:
    keys = [k for k in ("coord", "abs", "point") if t.has(k)]
    if len(keys) != 1:
        raise ScenarioError(t.where, "give exactly one of coord, abs, point (with axis), circle or segment")
    feat = t.read(keys[0])
    if keys[0] == "point":
        feat = f"{feat}.{_required(t, 'axis')}"
    sides = [k for k in ("above", "below") if t.has(k)]
    if len(sides) != 1:
        raise ScenarioError(t.where, "give exactly one of above or below")
    return Bound(name, beta, feat, +1 if sides[0] == "above" else -1, t.read(sides[0]), absolute=keys[0] == "abs")


def _required(t: Section, key):
    """A key that is optional in its section but needed by the form of this entry."""
    if not t.has(key):
        raise ScenarioError(t.at(key), "missing")
    return t.read(key)


def _avoid_term(t: Section) -> Bound | Circle:
    name, beta = t.read("name"), t.read("beta")
    if t.has("circle") and t.has("segment"):
        raise ScenarioError(t.where, "give either circle or segment")
    form = _circle_term if t.has("circle") else _segment_term if t.has("segment") else _bound_term
    return form(t, name, beta)


def _check_geometry(parts, potential, controlled, target):
    """What can be refused before a run: a target outside D(V) (a margin that
    the controlled point alone decides, at the target) or out of an arm's
    reach, and a circular obstacle over an arm's base."""
    for k, W in potential.margin_bounds({controlled: target}).items():
        if W <= 0:
            raise ScenarioError("target.position", f"outside D(V): {potential.names[k]} (avoid[{k}]) = {W:.6g} "
                                                   f"<= 0 at the target")
    terms = potential.terms
    for i, p in enumerate(parts):
        if not isinstance(p, PlanarArm):
            continue
        for k, t in enumerate(terms):
            if isinstance(t, Circle) and not t.inside and not isinstance(t.center, str) \
                    and t.point in p.point_names and np.linalg.norm(p.base - t.center) <= t.radius:
                raise ScenarioError(f"avoid[{k}]", f"{t.name}'s circle covers the base of robot[{i}] at "
                                                   f"({p.base[0]:g}, {p.base[1]:g})")
            # Walls are bounds on points, and the base may stand on or behind one
            # (the thesis's arm stands in the corner, a whole-body variant offsets
            # the walls by the capsule radius): only circles are judged here.
        if controlled in (f"{p.prefix}tip", f"{p.prefix}end_effector"):
            segs = np.append(p.links[:-1], np.hypot(*p.effector)) if controlled.endswith("end_effector") else p.links
            far, near = segs.sum(), max(0.0, 2 * segs.max() - segs.sum())
            dist = float(np.linalg.norm(target - p.base))
            if not near <= dist <= far:
                raise ScenarioError("target.position", f"out of reach of robot[{i}]: {dist:.6g} from its base, "
                                                       f"reach {near:.6g} to {far:.6g}")


# ------------------------------------------------------------- sections ----
# One reader per section of a file; ``from_dict`` is their table of contents.

@dataclass(frozen=True)
class _Head:
    name: str
    title: str
    source: str
    variant: str
    notes: str
    claim: str
    duration: float
    tolerance: float
    claimed_time: float | None
    snapshot_every: float
    kinetic: str
    reading: str
    side_by_side: bool


def _read_head(t: Section) -> _Head:
    duration = t.read("duration")
    return _Head(name=t.read("name"), title=t.read("title"), source=t.read("source"), variant=t.read("variant"),
                 notes=t.read("notes"), claim=t.read("quote"), duration=duration, tolerance=t.read("tolerance"),
                 claimed_time=t.read("claimed_time"), snapshot_every=t.read("snapshot_every", derived=duration / 20),
                 kinetic=t.read("kinetic"), reading=t.read("reading"), side_by_side=t.read("side_by_side"))


def _read_scene(t: Section, origin: Path | None) -> Path:
    """A user's file names its model relative to itself; a built-in, and any
    path written "lyapmj:...", inside the models shipped with lyapmj (mjcf/)."""
    rel = t.read("scene")
    if rel.startswith(SHIPPED) or origin is None:
        models = mjcf_dir().resolve()
        scene = (models / rel.removeprefix(SHIPPED)).resolve()
        if not scene.is_relative_to(models):
            raise ScenarioError("scene", f"{rel!r} climbs out of the models shipped with lyapmj")
    else:
        scene = (origin.parent / rel).resolve()
    if scene.is_dir():
        raise ScenarioError("scene", f"{rel!r} is a folder, not a model file")
    if not scene.is_file():
        raise ScenarioError("scene", f"model file {rel!r} not found")
    return scene


def _planar_arm(rt: Section):
    # The thesis's (x1, x2) where it is not the tip: the point of the last link
    # that is there at the initial configuration (Tables 2.2 and 3.2 print an
    # x1, x2 that the printed angles do not give).
    arm = PlanarArm(rt.read("links"), rt.read("base"), rt.read("prefix"), where=rt.where)
    return arm, rt.read("end_effector")


def _point_mass(rt: Section):
    return PointMass(rt.read("name")), None


def _mobile_manipulator(rt: Section):
    # The thesis gives the end-effector (x1, x2), not the platform: the
    # platform stands where the angles put that end-effector.
    part = MobileManipulator(rt.read("links"), rt.read("drive"), rt.read("turning"), rt.read("mount"),
                             rt.read("axle"), rt.read("wheelbase"), where=rt.where)
    return part, rt.read("end_effector")


ROBOTS = {"planar_arm": _planar_arm, "point_mass": _point_mass, "mobile_manipulator": _mobile_manipulator}
"""robot kind -> reader of its [[robot]] table: (part, end-effector position or None)."""


def _read_robots(t: Section):
    parts, effectors = [], []
    for rt in t.read("robot"):
        kind = rt.read("kind")
        rt.also(f"robot.{kind}")
        part, at = ROBOTS[kind](rt)
        rt.done()
        parts.append(part)
        effectors.append(at)
    if not parts:
        raise ScenarioError("robot", "at least one robot is needed")
    return parts, effectors


def _compose(parts):
    return Composite(parts) if len(parts) > 1 else parts[0]


def place_end_effectors(parts, q0, effectors):
    """(parts, q0) with each part's end effector where its scenario puts it
    (``effectors[i]`` or None): each robot decides what that moves (an arm's
    end-effector point, a platform's position). Pure: nothing is changed in place."""
    out, q, k = [], np.array(q0, dtype=float), 0
    for part, at in zip(parts, effectors):
        n = len(part.coords)
        if at is not None:
            part, q[k:k + n] = part.placed(q[k:k + n], at)
        out.append(part)
        k += n
    return out, q


def _read_initial(t: Section, parts, effectors):
    """q0, v0 and whether a start outside D(V) is to be judged rather than refused."""
    init = t.read("initial")
    robot = _compose(parts)
    placed = {c for p, at in zip(parts, effectors) if at is not None for c in p.placed_coords}
    q0 = _named_vector(init, "q", robot.coords, placed=placed)
    v0 = _named_vector(init, "v", robot.velocities)
    # A thesis table may start outside D(V) (Table 2.2 taken literally); a file
    # says so to have that judged rather than refused.
    outside_ok = init.read("outside_domain")
    init.done()
    return q0, v0, outside_ok


def _read_gains(t: Section, robot):
    gains = t.read("gains")
    alpha = _named_vector(gains, "alpha", robot.velocities)
    gains.done()
    return alpha


def _read_controller(t: Section):
    """(kind, its gains by name) of the ``[controller]`` table."""
    ct = t.read("controller")
    kind = ct.read("kind")
    gains = {}
    if CONTROLLERS.get(kind):
        ct.also(f"controller.{kind}")
        gains = {g: ct.read(g) for g in CONTROLLERS[kind]}
    ct.done()
    return kind, gains


def _read_attractions(t: Section):
    attract = []
    for at in t.read("attract"):
        axes = at.read("axes")
        if not axes or any(ax not in AXES for ax in axes):
            raise ScenarioError(at.at("axes"), "a list of 'x' and/or 'y'")
        attract.append(Attraction(at.read("point"), at.read("target"), tuple(AXES[ax] for ax in axes),
                                  at.read("norm")))
        at.done()
    return attract


def _read_avoid(t: Section):
    terms = []
    for at in t.read("avoid"):
        terms.append(_avoid_term(at))
        at.done()
    return terms


def _read_target(t: Section, robot):
    """The controlled point and its published target; further points whose
    targets the thesis claims are reached (the second arm of chapter 4), judged
    although V may not attract them."""
    tt = t.read("target")
    controlled = tt.read("point")
    target = np.array(tt.read("position"))
    others = {}
    for ot in tt.read("others"):
        others[ot.read("point")] = np.array(ot.read("position"))
        ot.done()
    tt.done()
    for field_name, n in [("target.point", controlled)] + [(f"target.others[{i}].point", n)
                                                            for i, n in enumerate(others)]:
        if n not in robot.point_names:
            raise ScenarioError(field_name, f"unknown point {n!r} (robot has {list(robot.point_names)})")
    return controlled, target, others


def _read_trace(t: Section, robot):
    # the thesis's "front point of the platform" of Figures 5.3 and 6.3
    trace = t.read("trace")
    for i, n in enumerate(trace):
        if n not in robot.point_names:
            raise ScenarioError(f"trace[{i}]", f"unknown point {n!r} (robot has {list(robot.point_names)})")
    return tuple(trace)


def _read_holds(t: Section, robot):
    holds = []
    for ht in t.read("hold"):
        pts = ht.read("points")
        if any(p not in robot.point_names for p in pts):
            raise ScenarioError(ht.at("points"), f"two point names of the robot {list(robot.point_names)}")
        holds.append(Hold(ht.read("name"), tuple(pts), ht.read("offset"), ht.read("body"), ht.read("tolerance")))
        ht.done()
    return tuple(holds)


def replayable(path_or_name, variant: str | None, changes: dict, duration: float | None, note: str) -> str:
    """The scenario (its variant) with ``changes`` set, as a TOML file that
    runs from anywhere (its scene by an absolute path or the shipped one):
    a counterexample to replay with ``lyapmj run FILE``; ``note`` added to
    its notes."""
    import tomli_w
    data = read_dict(path_or_name, variant)
    for p, v in changes.items():
        data = set_path(data, p, v)
    scene = Path(data["scene"])
    where = origin(path_or_name)
    data["scene"] = (SHIPPED + str(scene).removeprefix(SHIPPED) if where is None or str(scene).startswith(SHIPPED)
                     else str((where.parent / scene).resolve()))
    if duration is not None:
        data["duration"] = duration
    data["notes"] = data.get("notes", "") + f"\n{note}\n"
    return tomli_w.dumps(data)


def read_claims(path) -> list[dict]:
    """The ``[[claim]]`` tables of a claim file (``--claim-file``), as written;
    each is checked where the scenario is read with them. Refused in one line
    naming the file where it cannot be read or holds anything else."""
    p = Path(path)
    try:
        text = p.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise ScenarioError("--claim-file", f"cannot read {str(p)!r}: {getattr(e, 'strerror', None) or e}") from None
    data = _parse(text, str(p))
    other = sorted(set(data) - {"claim", *DOC_KEYS})
    if other or not isinstance(data.get("claim", []), list):
        raise ScenarioError(f"{p.name}", f"a claim file holds [[claim]] tables only, got {other[0] if other else 'claim'!r}")
    if not data.get("claim"):
        raise ScenarioError(f"{p.name}", "holds no [[claim]] table")
    from lyapmj.claims import stl
    for i, e in enumerate(data["claim"]):          # (its formulas refused here, by the file's name)
        for k in ("name", "stl"):
            if not isinstance(e.get(k), str):
                raise ScenarioError(f"{p.name}: claim[{i}].{k}", "a claim needs a name and a formula (stl)")
        stl.compile(e["stl"], f"{p.name}: claim {e['name']!r}")
    return data["claim"]


def _read_claims(t: Section):
    """A scenario's own claims (``[[claim]]``), each a registry entry (lyapmj.claims.registry.user_claim)."""
    from lyapmj.claims import registry as claims
    out = []
    for i, ct in enumerate(t.read("claim")):
        name = ct.read("name")
        where = f"claim[{i}]"
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name):
            raise ScenarioError(f"{where}.name", f"must be an identifier (letters, digits, _), got {name!r}")
        marks = {c.words.short for c in claims.BUILTIN}
        if name in claims.RESERVED or name.endswith(claims.RESERVED_SUFFIXES) or name in (c.name for c in out):
            why = ("a built-in claim" if name in claims.BY_NAME else "a built-in claim's mark" if name in marks
                   else "a claim twice" if name in (c.name for c in out)
                   else "a column of a sweep's table or a search's history, or names one")
            raise ScenarioError(f"{where}.name", f"{name!r} is {why}: choose another")
        out.append(claims.user_claim(name, ct.read("stl"), ct.read("words"), ct.read("scale"), where=where))
        ct.done()
    return tuple(out)


def _read_disturbances(t: Section, robot):
    entries = t.read("disturbance")
    out = disturbance.read(entries, robot)
    for e in entries:
        e.done()
    return out


def _read_q_map(ph: Section, robot):
    """coordinate -> (joint, component): a hinge or slide ("name"), or x, y,
    yaw of a free joint ("name:x"); default the joint named like the coordinate."""
    if not ph.has("q"):
        ph.read("q")
        return {}
    qmap = {}
    for c, j in ph.each("q", robot.coords, default=None).items():
        joint, _, comp = (j or c).partition(":")
        if not joint or comp not in FREE_COMPONENTS:
            raise ScenarioError(f"physics.q.{c}", f"a joint name, or 'name:x', 'name:y', 'name:yaw' "
                                                  f"of a free joint, got {j!r}")
        qmap[c] = (joint, comp)
    return qmap


def _read_v_map(ph: Section, robot):
    """velocity -> ("joint" | "tendon", name, scale) or ("internal",)."""
    if not ph.has("v"):
        ph.read("v")
        return {}
    vmap = {}
    for c, given in ph.each("v", robot.velocities).items():
        if given == "internal":
            vmap[c] = ("internal",)
            continue
        e = Table("physics.v.VELOCITY").read(given, f"physics.v.{c}")
        kinds = [k for k in ("joint", "tendon") if e.has(k)]
        if len(kinds) != 1:
            raise ScenarioError(f"physics.v.{c}", "'internal' or a table with one of joint, tendon")
        vmap[c] = (kinds[0], e.read(kinds[0]), e.read("scale"))
        e.done()
    return vmap


def _read_physics(t: Section, robot) -> PhysicsSettings:
    ph = t.read("physics")
    contacts = ph.read("intended_contacts")
    for i, c in enumerate(contacts):
        if not (isinstance(c, list) and len(c) == 2 and all(isinstance(g, str) for g in c)):
            raise ScenarioError(f"physics.intended_contacts[{i}]", "a [geom, geom] name pair")
    actuation, vmap = _read_actuation(ph), _read_v_map(ph, robot)
    out = PhysicsSettings(intended_contacts=tuple(tuple(c) for c in contacts), q=_read_q_map(ph, robot),
                          v=vmap, actuation=actuation, drive=_read_drive(ph, robot, actuation, vmap))
    ph.done()
    return out


def _read_actuation(ph: Section) -> Actuation:
    return Actuation(**{key: ph.read(key) for key in ACTUATION})


# the old spellings of two of the drive's keys: physics.KEY -> physics.drive.KEY
_OLD_DRIVE_KEYS = {"force_limit": "torque_limit", "servo_kv": "kv"}


def _read_drive(ph: Section, robot, actuation: Actuation, vmap: dict) -> Drive:
    """``[physics.drive]`` with its velocities' tables; ``physics.force_limit``
    and ``physics.servo_kv``, its old spellings, fold into it (a servo) with a
    warning."""
    tab = ph.read("drive")
    old = {new: getattr(actuation, k) for k, new in _OLD_DRIVE_KEYS.items() if getattr(actuation, k) is not None}
    for k, new in _OLD_DRIVE_KEYS.items():
        if getattr(actuation, k) is not None:
            if set(tab.data) - set(DOC_KEYS):
                raise ScenarioError(f"physics.{k}", f"give it as physics.drive.{new}, not beside [physics.drive]")
            warnings.warn(f"physics.{k} is physics.drive.{new} (kind = \"servo\") now", FutureWarning, stacklevel=4)
    common = {k: tab.read(k) for k in DRIVE_KEYS} | old | ({"kind": "servo"} if old else {})
    scale_read = tab.read("torque_scale")
    own = []
    for name in robot.velocities:
        if tab.has(name):
            e = Table("physics.drive.VELOCITY").read(tab.data[name], f"physics.drive.{name}")
            tab.used.add(name)
            if vmap.get(name) == ("internal",):
                raise ScenarioError(f"physics.drive.{name}", "an internal velocity: its servos take the "
                                                             "table's common drive")
            given = tuple(k for k in DRIVE_KEYS if e.has(k))
            kind = e.read("kind") if e.has("kind") else None
            mine = ({} if kind == "ideal" else common) | {k: e.read(k) for k in given}
            for gain, other in (("kv", "bandwidth"), ("bandwidth", "kv")):
                if gain in given and other not in given:       # its own gain replaces the table's
                    mine[other] = None
            if kind in ("torque", "dcmotor"):                  # (no servo gain to take from the table)
                mine.update({k: None for k in ("kv", "bandwidth") if k not in given})
            if "model" in given:                               # its own model's values beat the table's
                mine.update({k: None for k in drive_model(e.read("model"), f"physics.drive.{name}.model")
                             if k not in given})
            own.append((name, _drive_spec(mine, f"physics.drive.{name}",
                                          None if "model" in given else "physics.drive"), given))
            e.done()
    tab.done()
    scale = scale_read
    return _scaled(Drive(_drive_spec(common, "physics.drive"), tuple(own)), scale)


def _scaled(drive: Drive, scale: float) -> Drive:
    """Every torque limit and continuous rating of the drive times ``scale``
    (``physics.drive.torque_scale``: what ``lyapmj drives`` searches)."""
    if scale == 1.0:
        return drive

    def one(d: DriveSpec) -> DriveSpec:
        return replace(d, **{k: getattr(d, k) * scale for k in ("torque_limit", "torque_continuous")
                             if getattr(d, k) is not None})
    return Drive(one(drive.common), tuple((n, one(d), g) for n, d, g in drive.own))


def _drive_spec(values: dict, where: str, model_at: str | None = None) -> DriveSpec:
    """A checked ``DriveSpec``, its catalogue model's values under those the
    table gives (an ideal drive takes only the model's limits): the ideal
    drive takes no value of a real one. ``model_at``: where the model was
    named, if not at ``where``."""
    spec = DriveSpec(**values)
    if spec.kind == "ideal":
        given = [k for k in DRIVE_KEYS if k not in ("kind", "model") and getattr(spec, k) is not None]
        if given:
            raise ScenarioError(f"{where}.{given[0]}", 'the ideal drive takes none: give kind = "servo"')
    if spec.bandwidth is not None and spec.kv is not None:
        raise ScenarioError(f"{where}.kv", "give bandwidth or kv, not both")
    if spec.kind in ("torque", "dcmotor"):
        for k in ("bandwidth", "kv"):
            if getattr(spec, k) is not None:
                raise ScenarioError(f"{where}.{k}", "a computed-torque drive has no servo gain")
    if spec.model is not None:
        found = drive_model(spec.model, f"{model_at or where}.model")
        if spec.kind == "ideal":
            found = {k: found[k] for k in ("torque_limit", "torque_continuous", "speed_limit") if k in found}
        if spec.kind != "dcmotor":                # (a motor's gear and supply are a dcmotor's alone)
            found = {k: x for k, x in found.items() if k not in ("gear", "supply")}
        spec = replace(spec, **{k: x for k, x in found.items() if getattr(spec, k) is None})
    if spec.kind != "dcmotor":
        for k in ("gear", "supply"):
            if getattr(spec, k) is not None:
                raise ScenarioError(f"{where}.{k}", "only a dcmotor has a gear and a supply")
    if spec.kind == "dcmotor":
        for k in ("torque_limit", "speed_limit", "gear", "supply"):
            if getattr(spec, k) is None:
                raise ScenarioError(f"{where}.{k}", "a dcmotor needs its stall torque (torque_limit), no-load speed "
                                    "(speed_limit), gear and supply: give it, or a catalogue model that does")
    return spec


def _read(path_or_name) -> tuple[str, Path | None]:
    """The text of a scenario file by path, or of a built-in by name; and the
    file's path (None for a built-in)."""
    p = Path(path_or_name)
    if p.suffix == ".toml":
        if p.is_dir():
            raise ScenarioError("scenario", f"{str(p)!r} is a folder, not a scenario file")
        if not p.is_file():
            raise ScenarioError("scenario", f"file {str(p)!r} not found")
        raw = p.read_bytes()
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as e:
            raise ScenarioError("scenario", f"{str(p)!r} is not UTF-8 text (byte 0x{raw[e.start]:02x} at offset "
                                            f"{e.start})") from None
        if not text.strip():
            raise ScenarioError("scenario", f"{str(p)!r} is empty")
        return text, p
    names = builtin_names()
    if str(path_or_name) not in names:
        raise ScenarioError("scenario", f"unknown scenario {str(path_or_name)!r} (built-in: {', '.join(names)})")
    return (resources.files("lyapmj.scenarios.builtin") / f"{path_or_name}.toml").read_text(), None


_AT = re.compile(r"^(.*) \(at line (\d+), column (\d+)\)$")


def _parse(text, where: str):
    """The TOML of a scenario file; its errors say the line and column, and a
    key given twice is named."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        m = _AT.match(str(e))
        if not m:
            raise ScenarioError(where, f"not valid TOML: {e}") from None
        why, line, col = m.group(1), int(m.group(2)), int(m.group(3))
        if why.startswith("Cannot overwrite a value") or why.startswith("Cannot declare"):
            got = text.splitlines()[line - 1] if line <= len(text.splitlines()) else ""
            key = got.split("=")[0].strip().strip("[]").strip() if got else "?"
            why = f"duplicate key {key!r}"
        raise ScenarioError(where, f"not valid TOML at line {line}, column {col}: {why}") from None


def origin(path_or_name) -> Path | None:
    """The file a scenario comes from (its relative model path starts there); None for a built-in."""
    return _read(path_or_name)[1]


def read_dict(path_or_name, variant: str | None = None) -> dict:
    """The parsed file of a built-in (by name) or of a TOML file (by path), in
    one of its variants: what ``from_dict`` reads."""
    return select_variant(_parse(_read(path_or_name)[0], str(path_or_name)), variant)


def load(path_or_name, variant: str | None = None, *, changes: dict | None = None) -> Scenario:
    """Load a built-in scenario by name or a TOML file by path, in one of its
    variants (default: the file's own, ``thesis`` for the built-ins), with
    ``changes`` (key path -> value) set over it. Its MuJoCo model is not
    opened here: ``lyapmj.physics.load`` also checks every name the scenario
    gives it."""
    _, origin = _read(path_or_name)
    data = read_dict(path_or_name, variant)
    for path, value in (changes or {}).items():
        data = set_path(data, path, value)
    s = from_dict(data, origin)
    s.changes = dict(changes or {})
    return s


def variant_names(path_or_name) -> list[str]:
    """The variants a scenario file defines, its own first."""
    data = _parse(_read(path_or_name)[0], str(path_or_name))
    return [data.get("variant", "thesis"), *data.get("variants", {})]


def select_variant(data: dict, variant: str | None, _from: tuple = ()) -> dict:
    """The file's own variant, or one of its ``[variants.NAME]`` tables merged
    over it (a top-level table merges key by key; any other value, arrays and
    tables inside tables included, is replaced). A variant's ``extends =
    "OTHER"`` merges it over that variant instead (the real-drives variant of
    a wheeled one)."""
    variants = data.get("variants", {})
    if not isinstance(variants, dict) or not all(isinstance(v, dict) for v in variants.values()):
        raise ScenarioError("variants", "expected tables [variants.NAME]")
    base = {k: v for k, v in data.items() if k != "variants"}
    own = base.get("variant", "thesis")
    if variant is None or variant == own:
        return base
    if variant not in variants:
        raise ScenarioError("variant", f"{variant!r} is not one of {[own, *variants]}")
    parent = variants[variant].get("extends")
    if parent is not None:
        where = f"variants.{variant}.extends"
        if not isinstance(parent, str) or (parent != own and parent not in variants):
            raise ScenarioError(where, f"{parent!r} is not one of {[own, *variants]}")
        if parent in (*_from, variant):
            raise ScenarioError(where, f"variants extend each other in a circle ({' -> '.join((*_from, variant, parent))})")
        base = {k: v for k, v in select_variant(data, parent, (*_from, variant)).items()}

    # One level deep: [variants.X.gains] changes keys of [gains], but a table
    # inside it (alpha = {...}, physics.v = {...}) is replaced whole, since its
    # keys name the coordinates and a variant may change those.
    out = dict(base)
    for k, v in variants[variant].items():
        if k != "extends":
            out[k] = base[k] | v if isinstance(v, dict) and isinstance(base.get(k), dict) else v
    return out | {"variant": variant}


# ------------------------------------------------------------- key paths ----
# A key path names one value of a scenario file as ``lyapmj show`` prints it:
# tables by key, lists by index (``avoid[16].beta``), and a list of named
# tables also by name (``avoid.W17.beta``): ``initial.q.theta1``,
# ``gains.alpha.theta1_dot``, ``target.position[0]``.

_TOKEN = re.compile(r"^([^.\[\]]+)((?:\[\d+\])*)$")


def path_tokens(path: str) -> list:
    """``avoid[16].beta`` -> ["avoid", 16, "beta"] (names stay strings)."""
    out = []
    for part in path.split("."):
        m = _TOKEN.match(part)
        if not m:
            raise ScenarioError(path, "not a key path like initial.q.theta1 or avoid[16].beta")
        out.append(m.group(1))
        out += [int(i) for i in re.findall(r"\[(\d+)\]", m.group(2))]
    return out


def _step(node, key, path):
    if isinstance(node, dict):
        if key not in node:
            raise ScenarioError(path, f"the scenario has no {key!r} here (it has: {', '.join(map(str, node))})")
        return key
    if isinstance(node, list):
        if isinstance(key, int):
            if not 0 <= key < len(node):
                raise ScenarioError(path, f"index {key} out of range: the list has {len(node)} entries")
            return key
        named = [i for i, e in enumerate(node) if isinstance(e, dict) and e.get("name") == key]
        if not named:
            raise ScenarioError(path, f"no entry named {key!r} in this list")
        return named[0]
    raise ScenarioError(path, f"{key!r}: the value before it is not a table or a list")


def get_path(data: dict, path: str):
    """The value at a key path of a parsed file (the file's own variant); an
    actuation key that the file leaves at its default (``physics.force_limit``)
    is there with that default."""
    node = select_variant(data, None)
    keys = path_tokens(path)
    if _actuation_key(keys):
        return node.get("physics", {}).get(keys[1], getattr(Actuation(), keys[1]))
    if _drive_key(keys):
        tab = node.get("physics", {}).get("drive", {})
        if len(keys) == 2:
            return tab
        if keys[2:] == ["torque_scale"]:
            return tab.get("torque_scale", 1.0)
        if len(keys) == 3 and keys[2] not in DRIVE_KEYS:      # a velocity's whole table
            return tab.get(keys[2], {})
        own = tab.get(keys[2], {}) if len(keys) == 4 else {}
        return own.get(keys[-1], tab.get(keys[-1], getattr(DriveSpec(), keys[-1])))
    if _controller_key(keys):
        return node.get("controller", {}).get(keys[1], _CONTROLLER_KEYS[keys[1]])
    if keys in (["disturbance"], ["claim"], ["controller"]):
        return node.get(keys[0], {} if keys[0] == "controller" else [])
    for k in keys:
        node = node[_step(node, k, path)]
    return node


def _actuation_key(keys):
    return len(keys) == 2 and keys[0] == "physics" and keys[1] in ACTUATION


def _drive_key(keys):
    """``physics.drive``, ``physics.drive.KEY``, ``physics.drive.VELOCITY`` or
    ``physics.drive.VELOCITY.KEY`` (the file may leave them out: the ideal
    drive; a name that is no velocity is refused when the file is read)."""
    return keys[:2] == ["physics", "drive"] and (len(keys) in (2, 3) or (len(keys) == 4 and keys[-1] in DRIVE_KEYS))


# every key of a [controller] table, of any kind, with its default
_CONTROLLER_KEYS = {k.name: k.default for sec in ["controller"] + [f"controller.{c}" for c in CONTROLLERS
                                                                  if CONTROLLERS[c]] for k in SECTIONS[sec]}


def _controller_key(keys):
    return len(keys) == 2 and keys[0] == "controller" and keys[1] in _CONTROLLER_KEYS


def set_path(data: dict, path: str, value) -> dict:
    """A copy of a parsed file with the value at ``path`` replaced (the key
    must exist, or be one of the physics table's actuation keys, a key of the
    ``controller`` table, or the whole ``disturbance`` list or ``controller``
    table: a sweep or ``--set`` changes a scenario, it does not extend it
    otherwise). Only the tables and
    lists along the path are copied; the rest is shared with ``data``, which
    stays as it was (a sweep changes its parsed file thousands of times:
    a deep copy each time cost a fifth of a millisecond)."""
    out = dict(select_variant(data, None))
    keys = path_tokens(path)
    if _actuation_key(keys):                    # the file may leave these at their defaults
        out["physics"] = dict(out.get("physics", {}), **{keys[1]: value})
        return out
    if _controller_key(keys):                   # (so may these)
        out["controller"] = dict(out.get("controller", {}), **{keys[1]: value})
        return out
    if _drive_key(keys):                        # (and the drive's)
        ph = out["physics"] = dict(out.get("physics", {}))
        if len(keys) == 2:
            ph["drive"] = value
            return out
        tab = dict(ph.get("drive", {}))
        ph["drive"] = tab
        if len(keys) == 4:
            own = dict(tab.get(keys[2], {}))
            tab[keys[2]] = own
            tab = own
        tab[keys[-1]] = value
        return out
    if keys in (["disturbance"], ["claim"], ["controller"]):   # the file may have none: --set gives it whole
        if keys == ["claim"] and isinstance(out.get("claim"), str):     # (the thesis's words, as files gave
            out["quote"] = out.pop("claim")                              # them before [[claim]]: kept)
        out[keys[0]] = value
        return out
    node = out
    for k in keys[:-1]:
        key = _step(node, k, path)
        child = node[key]
        if isinstance(child, (dict, list)):
            child = node[key] = type(child)(child)
        node = child
    node[_step(node, keys[-1], path)] = value
    return out


def parse_value(text: str):
    """A value as written after PATH=: a TOML value (3.5, [1, 2], true,
    "text"), else the text itself (pi/3)."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text.strip()


def parse_assignment(text: str, option="--set") -> tuple[str, object]:
    path, eq, value = text.partition("=")
    if not eq or not path.strip():
        raise ScenarioError(option, f"expected PATH=VALUE, got {text!r}")
    return path.strip(), parse_value(value)


SHIPPED = "lyapmj:"       # a model path inside the models shipped with lyapmj


def show(name: str) -> str:
    """A built-in scenario as a file to start from: its text, with every model
    path marked as one shipped with lyapmj, so that the copy runs from anywhere."""
    text, _ = _read(name)
    if _ is not None:
        raise ScenarioError("show", f"{name!r} is a file, not a built-in scenario")
    body = re.sub(r'^(\s*scene\s*=\s*")(?!{0})([^"]+)"'.format(SHIPPED), rf'\g<1>{SHIPPED}\g<2>"',
                  text, flags=re.M)
    return (f"# The built-in scenario {name!r}, printed by `lyapmj show {name}`: copy it, change it,\n"
            f"# and run it with `lyapmj run FILE.toml`. A model path is relative to this file;\n"
            f"# '{SHIPPED}...' names a model shipped with lyapmj.\n\n" + body)


def builtin_names() -> list[str]:
    return sorted(r.name[:-5] for r in resources.files("lyapmj.scenarios.builtin").iterdir()
                  if r.name.endswith(".toml"))


def from_dict(data: dict, origin: Path | None = None) -> Scenario:
    """A Scenario from one parsed file (its own variant; ``[variants]`` are not
    applied: see ``read_dict``). ``origin``: the file, for a relative scene path.
    The model itself is not opened here (``load`` checks it)."""
    data = select_variant(data, None)
    if isinstance(data.get("claim"), str):      # (the thesis's words, as files gave them before [[claim]])
        data = {k: v for k, v in data.items() if k != "claim"} | {"quote": data["claim"]}
    t = Section(data, "", "")
    head = _read_head(t)
    scene = _read_scene(t, origin)
    parts, effectors = _read_robots(t)
    q0, v0, outside_ok = _read_initial(t, parts, effectors)
    parts, q0 = place_end_effectors(parts, q0, effectors)
    robot = _compose(parts)
    alpha = _read_gains(t, robot)
    attract = _read_attractions(t)
    terms = _read_avoid(t)
    controlled, target, others = _read_target(t, robot)
    trace = _read_trace(t, robot)
    holds = _read_holds(t, robot)
    disturbances = _read_disturbances(t, robot)
    own_claims = _read_claims(t)
    physics = _read_physics(t, robot)
    kind, gains = _read_controller(t)
    t.read("sweep")                             # a file's own sweeps: read by lyapmj.studies.sweep
    t.done()

    controller = build(kind, Potential(robot, attract, terms), alpha, head.kinetic, gains)
    _check_geometry(parts, controller.potential, controlled, target)
    _check_start(controller.potential, q0, outside_ok)
    return Scenario(name=head.name, title=head.title, source=head.source, variant=head.variant, scene=scene,
                    duration=head.duration, tolerance=head.tolerance, claimed_time=head.claimed_time,
                    controlled_point=controlled, target=target, q0=q0, v0=v0,
                    controller=controller, physics=physics, notes=head.notes, claim=head.claim,
                    attract=attract, snapshot_every=head.snapshot_every, holds=holds,
                    other_targets=others, trace=trace, disturbances=disturbances, reading=head.reading,
                    side_by_side=head.side_by_side, claims=own_claims)


def _check_start(potential, q0, outside_ok):
    W0 = potential.values(q0[None])[0]
    if len(W0) and W0.min() <= 0 and not outside_ok:
        i = int(np.argmin(W0))
        raise ScenarioError("initial", f"the initial state is outside D(V): {potential.names[i]} = {W0[i]:.6g} "
                                       f"<= 0 (set initial.outside_domain = true to have that judged)")
