"""Scenarios as data: TOML files, one per thesis table (``lyapmj/scenarios/``).

A scenario names the robot (as geometry), the initial state, the target
attraction F, the avoidance functions W_i with their beta_i, the gains
alpha, the MuJoCo scene, and the intended contacts. Numbers may be written as
multiples of pi the way the thesis prints them (``"pi/3"``, ``"-2pi/3"``).
Nothing in a file is executed.

Every mistake is refused with one ``ScenarioError`` whose message names the
field.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from .controller import KINETIC, LyapunovController
from .potential import AXES, Attraction, Bound, Circle, Potential
from .robots import Composite, MobileManipulator, PlanarArm, PointMass

ROBOT_KINDS = {"planar_arm": PlanarArm, "point_mass": PointMass, "mobile_manipulator": MobileManipulator}


class ScenarioError(ValueError):
    """A scenario that cannot be loaded; the message names the field."""


def mjcf_dir() -> Path:
    """The MJCF models: shipped as ``lyapmj/mjcf`` in a wheel, ``mjcf/`` in a checkout."""
    here = Path(__file__).resolve().parent
    for cand in (here / "mjcf", here.parent / "mjcf"):
        if cand.is_dir():
            return cand
    raise FileNotFoundError("the mjcf/ models are not installed beside the lyapmj package")


_PI = re.compile(r"^\s*([+-]?)\s*(\d*\.?\d*)\s*pi\s*(?:/\s*(\d+\.?\d*))?\s*$")


def number(x, field_name: str) -> float:
    """A finite float from a TOML number or a pi multiple like "-2pi/3"."""
    if isinstance(x, bool):
        raise ScenarioError(f"{field_name}: expected a number, got {x!r}")
    if isinstance(x, (int, float)):
        val = float(x)
    elif isinstance(x, str) and (m := _PI.match(x)):
        sign = -1.0 if m.group(1) == "-" else 1.0
        k = float(m.group(2)) if m.group(2) not in ("", ".") else 1.0
        den = float(m.group(3)) if m.group(3) else 1.0
        if den == 0:
            raise ScenarioError(f"{field_name}: division by zero in {x!r}")
        val = sign * k * math.pi / den
    else:
        raise ScenarioError(f"{field_name}: expected a number or a multiple of pi like 'pi/3', got {x!r}")
    if not math.isfinite(val):
        raise ScenarioError(f"{field_name}: must be finite, got {x!r}")
    return val


class _Table:
    """A TOML table read key by key; leftover keys are refused by ``done()``."""

    def __init__(self, data, where: str):
        if not isinstance(data, dict):
            raise ScenarioError(f"{where}: expected a table")
        self.data, self.where, self.used = data, where, set()

    def _f(self, key):
        return f"{self.where}.{key}" if self.where else key

    def _lookup(self, key, default):
        """(present, value); a key with no default must be present."""
        self.used.add(key)
        if key in self.data:
            return True, self.data[key]
        if default is ...:
            raise ScenarioError(f"{self._f(key)}: missing")
        return False, default

    def get(self, key, default=..., kind=None):
        present, val = self._lookup(key, default)
        if present and kind is not None and (not isinstance(val, kind) or (isinstance(val, bool) and kind is not bool)):
            raise ScenarioError(f"{self._f(key)}: wrong type {type(val).__name__}")
        return val

    def num(self, key, default=...):
        present, val = self._lookup(key, default)
        return number(val, self._f(key)) if present else val

    def positive(self, key, default=...):
        val = self.num(key, default)
        if val is not None and val <= 0:
            raise ScenarioError(f"{self._f(key)}: must be > 0, got {val}")
        return val

    def vector(self, key, n, default=...):
        present, val = self._lookup(key, default)
        if not present:
            return val
        if not isinstance(val, list) or len(val) != n:
            raise ScenarioError(f"{self._f(key)}: expected a list of {n} numbers")
        return tuple(number(x, f"{self._f(key)}[{i}]") for i, x in enumerate(val))

    def table(self, key, default=...):
        return _Table(self.get(key, default, dict), self._f(key))

    def done(self):
        extra = sorted(set(self.data) - self.used)
        if extra:
            raise ScenarioError(f"{self._f(extra[0])}: unknown key")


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


@dataclass(frozen=True)
class Hold:
    """A rigid object two points hold: ``points[1]`` is meant to stay at
    ``points[0] + offset`` (the bar of chapter 4: x3 = x1 + l, x4 = x2). ``body``
    is the MuJoCo body it is (planar joints: slide x, slide y, hinge z)."""

    name: str
    points: tuple[str, str]
    offset: tuple[float, float]
    body: str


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
    controller: LyapunovController
    physics: PhysicsSettings
    notes: str = ""
    attract: list = field(default_factory=list)
    snapshot_every: float = 1.0
    holds: tuple = ()
    other_targets: dict = field(default_factory=dict)   # point -> (2,) judged, not attracted
    trace: tuple = ()                                   # further points whose paths are drawn

    @property
    def robot(self):
        return self.controller.robot

    @property
    def potential(self):
        return self.controller.potential


def _named_vector(t: _Table, key: str, names, positive=False, placed=()):
    """One value per named coordinate, e.g. q = { theta1 = "pi/3", ... }.
    ``placed`` coordinates are computed elsewhere and must not be given."""
    tab = t.table(key)
    for n in placed:
        if n in tab.data:
            raise ScenarioError(f"{tab._f(n)}: follows from the robot's end_effector; do not give it")
    vals = [0.0 if n in placed else tab.positive(n) if positive else tab.num(n) for n in names]
    tab.done()
    return np.array(vals)


def _avoid_term(t: _Table) -> Bound | Circle:
    name = t.get("name", kind=str)
    beta = t.positive("beta")
    t.get("source", "", str)
    if "circle" in t.data and "segment" in t.data:
        raise ScenarioError(f"{t.where}: give either circle or segment")
    if "circle" in t.data:
        t.used.add("circle")
        c = t.data["circle"]
        center = c if isinstance(c, str) else t.vector("circle", 2)
        # with "to", the margin is the whole link from point to "to" (its closest point)
        return Circle(name, beta, t.get("point", kind=str), center, t.positive("radius"),
                      inside=t.get("inside", False, bool), offset=t.vector("offset", 2, (0.0, 0.0)),
                      to=t.get("to", None, str))
    if "segment" in t.data:
        # two capsules: the link from point to "to" and the segment between two
        # other points (another arm's link, the bar); radius = the sum of their radii
        seg = t.get("segment", kind=list)
        if len(seg) != 2 or not all(isinstance(x, str) for x in seg):
            raise ScenarioError(f"{t._f('segment')}: expected two point names")
        return Circle(name, beta, t.get("point", kind=str), seg[0], t.positive("radius"),
                      to=t.get("to", None, str), center_to=seg[1])
    keys = [k for k in ("coord", "abs", "point") if k in t.data]
    if len(keys) != 1:
        raise ScenarioError(f"{t.where}: give exactly one of coord, abs, point (with axis), circle or segment")
    feat = t.get(keys[0], kind=str)
    if keys[0] == "point":
        axis = t.get("axis", kind=str)
        if axis not in AXES:
            raise ScenarioError(f"{t._f('axis')}: must be 'x' or 'y', got {axis!r}")
        feat = f"{feat}.{axis}"
    sides = [k for k in ("above", "below") if k in t.data]
    if len(sides) != 1:
        raise ScenarioError(f"{t.where}: give exactly one of above or below")
    c = t.num(sides[0])
    return Bound(name, beta, feat, +1 if sides[0] == "above" else -1, c, absolute=keys[0] == "abs")


def _bound_at(t: Bound, xy) -> float:
    g = xy[AXES[t.feature.rsplit(".", 1)[1]]]
    return t.side * ((abs(g) if t.absolute else g) - t.c)


def _check_geometry(parts, terms, controlled, target):
    """What can be refused before a run: a target outside D(V) (a margin of the
    controlled point alone, evaluated at the target) or out of an arm's reach,
    and a circular obstacle over an arm's base."""
    for k, t in enumerate(terms):
        if isinstance(t, Bound) and t.feature.rsplit(".", 1)[0] == controlled:
            W = _bound_at(t, target)
        elif isinstance(t, Circle) and t.point == controlled and not isinstance(t.center, str):
            d2 = float(np.sum((target - np.asarray(t.center) - (np.asarray(t.offset) if t.inside else 0)) ** 2))
            W = 0.5 * ((t.radius ** 2 - d2) if t.inside else (d2 - t.radius ** 2))
        else:
            continue
        if W <= 0:
            raise ScenarioError(f"target.position: outside D(V): {t.name} (avoid[{k}]) = {W:.6g} <= 0 at the target")
    for i, p in enumerate(parts):
        if not isinstance(p, PlanarArm):
            continue
        for k, t in enumerate(terms):
            if isinstance(t, Circle) and not t.inside and not isinstance(t.center, str) \
                    and t.point in p.point_names and np.linalg.norm(p.base - t.center) <= t.radius:
                raise ScenarioError(f"avoid[{k}]: {t.name}'s circle covers the base of robot[{i}] at "
                                    f"({p.base[0]:g}, {p.base[1]:g})")
            # Walls are bounds on points, and the base may stand on or behind one
            # (the thesis's arm stands in the corner, a whole-body variant offsets
            # the walls by the capsule radius): only circles are judged here.
        if controlled in (f"{p.prefix}tip", f"{p.prefix}end_effector"):
            segs = np.append(p.links[:-1], np.hypot(*p.effector)) if controlled.endswith("end_effector") else p.links
            far, near = segs.sum(), max(0.0, 2 * segs.max() - segs.sum())
            dist = float(np.linalg.norm(target - p.base))
            if not near <= dist <= far:
                raise ScenarioError(f"target.position: out of reach of robot[{i}]: {dist:.6g} from its base, "
                                    f"reach {near:.6g} to {far:.6g}")


def _read(path_or_name) -> tuple[str, Path | None]:
    """The text of a scenario file by path, or of a built-in by name; and the
    file's path (None for a built-in)."""
    p = Path(path_or_name)
    if p.suffix == ".toml":
        if not p.is_file():
            raise ScenarioError(f"scenario file {str(p)!r} not found")
        return p.read_text(), p
    names = builtin_names()
    if str(path_or_name) not in names:
        raise ScenarioError(f"unknown scenario {str(path_or_name)!r} (built-in: {', '.join(names)})")
    return (resources.files("lyapmj.scenarios") / f"{path_or_name}.toml").read_text(), None


def _parse(text):
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"scenario file is not valid TOML: {e}") from None


def load(path_or_name, variant: str | None = None) -> Scenario:
    """Load a built-in scenario by name or a TOML file by path, in one of its
    variants (default: the file's own, ``thesis`` for the built-ins)."""
    text, origin = _read(path_or_name)
    return from_dict(select_variant(_parse(text), variant), origin)


def variant_names(path_or_name) -> list[str]:
    """The variants a scenario file defines, its own first."""
    data = _parse(_read(path_or_name)[0])
    return [data.get("variant", "thesis"), *data.get("variants", {})]


def select_variant(data: dict, variant: str | None) -> dict:
    """The file's own variant, or one of its ``[variants.NAME]`` tables merged
    over it (a top-level table merges key by key; any other value, arrays and
    tables inside tables included, is replaced)."""
    variants = data.get("variants", {})
    if not isinstance(variants, dict) or not all(isinstance(v, dict) for v in variants.values()):
        raise ScenarioError("variants: expected tables [variants.NAME]")
    base = {k: v for k, v in data.items() if k != "variants"}
    own = base.get("variant", "thesis")
    if variant is None or variant == own:
        return base
    if variant not in variants:
        raise ScenarioError(f"variant: {variant!r} is not one of {[own, *variants]}")

    # One level deep: [variants.X.gains] changes keys of [gains], but a table
    # inside it (alpha = {...}, physics.v = {...}) is replaced whole, since its
    # keys name the coordinates and a variant may change those.
    out = dict(base)
    for k, v in variants[variant].items():
        out[k] = base[k] | v if isinstance(v, dict) and isinstance(base.get(k), dict) else v
    return out | {"variant": variant}


SHIPPED = "lyapmj:"       # a model path inside the models shipped with lyapmj


def show(name: str) -> str:
    """A built-in scenario as a file to start from: its text, with every model
    path marked as one shipped with lyapmj, so that the copy runs from anywhere."""
    text, _ = _read(name)
    if _ is not None:
        raise ScenarioError(f"show: {name!r} is a file, not a built-in scenario")
    body = re.sub(r'^(\s*scene\s*=\s*")(?!{0})([^"]+)"'.format(SHIPPED), rf'\g<1>{SHIPPED}\g<2>"',
                  text, flags=re.M)
    return (f"# The built-in scenario {name!r}, printed by `lyapmj show {name}`: copy it, change it,\n"
            f"# and run it with `lyapmj run FILE.toml`. A model path is relative to this file;\n"
            f"# '{SHIPPED}...' names a model shipped with lyapmj.\n\n" + body)


def builtin_names() -> list[str]:
    return sorted(r.name[:-5] for r in resources.files("lyapmj.scenarios").iterdir()
                  if r.name.endswith(".toml"))


def from_dict(data: dict, origin: Path | None = None) -> Scenario:
    """A Scenario from one parsed file; its ``[variants]``, if any, are not applied."""
    t = _Table(select_variant(data, None), "")
    name = t.get("name", kind=str)
    title = t.get("title", kind=str)
    source = t.get("source", kind=str)
    variant = t.get("variant", "thesis", str)
    notes = t.get("notes", "", str)
    duration = t.positive("duration")
    tolerance = t.positive("tolerance")
    claimed = t.positive("claimed_time", None)
    # how often the snapshot figure draws the robot (the thesis's own figure cadence)
    snapshot_every = t.positive("snapshot_every", duration / 20)
    kinetic = t.get("kinetic", "quadratic", str)
    if kinetic not in KINETIC:
        raise ScenarioError(f"kinetic: {kinetic!r} is not one of {KINETIC}")

    scene_rel = t.get("scene", kind=str)
    # A user's file names its model relative to itself; a built-in, and any
    # path written "lyapmj:...", inside the models shipped with lyapmj (mjcf/).
    if scene_rel.startswith(SHIPPED):
        scene = mjcf_dir() / scene_rel[len(SHIPPED):]
    elif origin is not None:
        scene = (origin.parent / scene_rel).resolve()
    else:
        scene = mjcf_dir() / scene_rel
    if not scene.is_file():
        raise ScenarioError(f"scene: model file {scene_rel!r} not found")

    parts, effectors = [], {}
    robots = t.get("robot", kind=list)
    for i, r in enumerate(robots):
        rt = _Table(r, f"robot[{i}]")
        kind = rt.get("kind", kind=str)
        rt.get("source", "", str)
        if kind == "planar_arm":
            links = rt.get("links", kind=list)
            links = [number(x, f"robot[{i}].links[{j}]") for j, x in enumerate(links)]
            if not links or any(x <= 0 for x in links):
                raise ScenarioError(f"robot[{i}].links: every link length must be > 0")
            base_xy = rt.vector("base", 2, (0.0, 0.0))
            prefix = rt.get("prefix", "", str)
            # The thesis's (x1, x2) where it is not the tip: the point of the last
            # link that is here at the initial configuration (Tables 2.2 and 3.2 print
            # an x1, x2 that the printed angles do not give).
            at = rt.vector("end_effector", 2, None)
            if at is not None:
                effectors[len(parts)] = at
            parts.append(PlanarArm(links, base_xy, prefix))
        elif kind == "point_mass":
            parts.append(PointMass(rt.get("name", kind=str)))
        elif kind == "mobile_manipulator":
            links = rt.get("links", kind=list)
            links = [number(x, f"robot[{i}].links[{j}]") for j, x in enumerate(links)]
            if len(links) != 2 or any(x <= 0 for x in links):
                raise ScenarioError(f"robot[{i}].links: two link lengths > 0")
            try:
                part = MobileManipulator(links, rt.get("drive", kind=str), rt.get("turning", kind=str),
                                         rt.num("mount"), rt.positive("axle", None),
                                         rt.positive("wheelbase", None))
            except ValueError as e:
                raise ScenarioError(str(e).replace("robot.", f"robot[{i}].")) from None
            # The thesis gives the end-effector (x1, x2), not the platform: the
            # platform stands where the angles put that end-effector.
            at = rt.vector("end_effector", 2, None)
            if at is not None:
                effectors[len(parts)] = at
            parts.append(part)
        else:
            raise ScenarioError(f"robot[{i}].kind: {kind!r} is not one of {sorted(ROBOT_KINDS)}")
        rt.done()
    if not parts:
        raise ScenarioError("robot: at least one robot is needed")
    try:
        robot = Composite(parts) if len(parts) > 1 else parts[0]
    except ValueError as e:
        raise ScenarioError(str(e)) from None

    init = t.table("initial")
    placed = {c for i, p in enumerate(parts) if i in effectors and isinstance(p, MobileManipulator)
              for c in p.coords[:2]}
    q0 = _named_vector(init, "q", robot.coords, placed=placed)
    v0 = _named_vector(init, "v", robot.velocities)
    init.get("source", "", str)
    # A thesis table may start outside D(V) (Table 2.2 taken literally); a file
    # says so to have that judged rather than refused.
    outside_ok = init.get("outside_domain", False, bool)
    init.done()
    if effectors:
        k = 0
        for i, part in enumerate(parts):
            qi = q0[k:k + len(part.coords)]
            k += len(part.coords)
            if i in effectors and isinstance(part, MobileManipulator):
                q0[k - len(part.coords):k - len(part.coords) + 2] = \
                    np.asarray(effectors[i]) - part.tip_offset(qi)
            elif i in effectors:
                off = PlanarArm.effector_at(part.links, qi, effectors[i], part.base)
                parts[i] = PlanarArm(part.links, part.base, part.prefix, effector=off)
        robot = Composite(parts) if len(parts) > 1 else parts[0]

    gains = t.table("gains")
    alpha = _named_vector(gains, "alpha", robot.velocities, positive=True)
    gains.get("source", "", str)
    gains.done()

    attract = []
    for i, a in enumerate(t.get("attract", kind=list)):
        at = _Table(a, f"attract[{i}]")
        axes = at.get("axes", ["x", "y"], list)
        if not axes or any(ax not in AXES for ax in axes):
            raise ScenarioError(f"attract[{i}].axes: a list of 'x' and/or 'y'")
        norm = at.get("norm", "quadratic", str)
        if norm not in ("quadratic", "abs"):
            raise ScenarioError(f"attract[{i}].norm: 'quadratic' or 'abs', got {norm!r}")
        attract.append(Attraction(at.get("point", kind=str), at.vector("target", 2),
                                  tuple(AXES[ax] for ax in axes), norm))
        at.get("source", "", str)
        at.done()

    terms = []
    for i, a in enumerate(t.get("avoid", [], list)):
        at = _Table(a, f"avoid[{i}]")
        terms.append(_avoid_term(at))
        at.done()

    target_t = t.table("target")
    controlled = target_t.get("point", kind=str)
    target = np.array(target_t.vector("position", 2))
    target_t.get("source", "", str)
    # Further points whose targets the thesis claims are reached (the second arm
    # of chapter 4), judged although V may not attract them.
    others = {}
    for i, o in enumerate(target_t.get("others", [], list)):
        ot = _Table(o, f"target.others[{i}]")
        others[ot.get("point", kind=str)] = np.array(ot.vector("position", 2))
        ot.get("source", "", str)
        ot.done()
    target_t.done()
    for n in (controlled, *others):
        if n not in robot.point_names:
            raise ScenarioError(f"target: unknown point {n!r} (robot has {list(robot.point_names)})")
    # the thesis's "front point of the platform" of Figures 5.3 and 6.3
    trace = t.get("trace", [], list)
    for n in trace:
        if not isinstance(n, str) or n not in robot.point_names:
            raise ScenarioError(f"trace: unknown point {n!r} (robot has {list(robot.point_names)})")

    holds = []
    for i, h in enumerate(t.get("hold", [], list)):
        ht = _Table(h, f"hold[{i}]")
        pts = ht.get("points", kind=list)
        if len(pts) != 2 or any(not isinstance(p, str) or p not in robot.point_names for p in pts):
            raise ScenarioError(f"hold[{i}].points: two point names of the robot {list(robot.point_names)}")
        holds.append(Hold(ht.get("name", kind=str), tuple(pts), ht.vector("offset", 2), ht.get("body", kind=str)))
        ht.get("source", "", str)
        ht.done()

    ph = t.table("physics")
    contacts = ph.get("intended_contacts", [], list)
    if any(not (isinstance(c, list) and len(c) == 2 and all(isinstance(g, str) for g in c)) for c in contacts):
        raise ScenarioError("physics.intended_contacts: a list of [geom, geom] name pairs")
    qmap = {}
    if "q" in ph.data:
        qt = ph.table("q")
        for c in robot.coords:
            j = qt.get(c, c, str)
            joint, _, comp = j.partition(":")
            if not joint or comp not in ("", "x", "y", "yaw"):
                raise ScenarioError(f"physics.q.{c}: a joint name, or 'name:x', 'name:y', 'name:yaw' "
                                    f"of a free joint, got {j!r}")
            qmap[c] = (joint, comp)
        qt.done()
    vmap = {}
    if "v" in ph.data:
        vt = ph.table("v")
        for c in robot.velocities:
            if c not in vt.data:
                raise ScenarioError(f"physics.v.{c}: missing")
            if vt.data[c] == "internal":
                vt.used.add(c)
                vmap[c] = ("internal",)
                continue
            e = vt.table(c)
            kinds = [k for k in ("joint", "tendon") if k in e.data]
            if len(kinds) != 1:
                raise ScenarioError(f"physics.v.{c}: 'internal' or a table with one of joint, tendon")
            vmap[c] = (kinds[0], e.get(kinds[0], kind=str), e.positive("scale", 1.0))
            e.done()
        vt.done()
    physics = PhysicsSettings(intended_contacts=tuple(tuple(c) for c in contacts), q=qmap, v=vmap)
    ph.get("source", "", str)
    ph.done()
    t.done()

    try:
        potential = Potential(robot, attract, terms)
        controller = LyapunovController(potential, alpha, kinetic)
    except ValueError as e:
        raise ScenarioError(str(e)) from None
    _check_geometry(parts, terms, controlled, target)
    W0 = potential.margins(q0[None])[0][0]
    if len(W0) and W0.min() <= 0 and not outside_ok:
        i = int(np.argmin(W0))
        raise ScenarioError(f"initial: the initial state is outside D(V): {potential.names[i]} = {W0[i]:.6g} <= 0 "
                            f"(set initial.outside_domain = true to have that judged)")
    return Scenario(name=name, title=title, source=source, variant=variant, scene=scene,
                    duration=duration, tolerance=tolerance, claimed_time=claimed,
                    controlled_point=controlled, target=target, q0=q0, v0=v0,
                    controller=controller, physics=physics, notes=notes,
                    attract=attract, snapshot_every=snapshot_every, holds=tuple(holds),
                    other_targets=others, trace=tuple(trace))
