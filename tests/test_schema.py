"""The scenario file's declared keys are exactly what the readers read: every
declared key is read (a bad value there is refused as that key, not as an
unknown one), every undeclared key is refused, and the defaults the code keeps
elsewhere agree with the declaration. The documentation's reference is printed
from the same declaration."""

import copy

import pytest

from lyapmj.scenarios import controller, scenario, schema
from lyapmj.studies import sweep
from lyapmj.errors import ScenarioError
from lyapmj.scenarios.schema import SECTIONS, PerName, Table, Tables


def _instances(data, section="", path=()):
    """(section, key path, table) of every table of a parsed file that a section declares."""
    yield section, path, data
    for k in SECTIONS[section]:
        val = data.get(k.name)
        if isinstance(k.type, Table) and isinstance(val, dict):
            yield from _instances(val, k.type.section, path + (k.name,))
        if isinstance(k.type, Tables) and isinstance(val, list):
            for i, e in enumerate(val):
                yield from _instances(e, k.type.section, path + (k.name, i))
                if k.type.section == "robot":
                    yield from _instances(e, f"robot.{e['kind']}", path + (k.name, i))
    if section == "controller" and f"controller.{data.get('kind')}" in SECTIONS:
        yield from _instances(data, f"controller.{data['kind']}", path)
    if section == "physics":
        for n, e in data.get("v", {}).items():
            if isinstance(e, dict):
                yield from _instances(e, "physics.v.VELOCITY", path + ("v", n))
    if section == "physics.drive":
        for n, e in data.items():
            if isinstance(e, dict):
                yield from _instances(e, "physics.drive.VELOCITY", path + (n,))


def _field(path):
    return "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in path).lstrip(".")


# No built-in is disturbed: a file that gives every key of a disturbance, in the forms that read them
DISTURBED = [{"on": "push", "shape": "impulse", "body": "link3", "force": [1, 0, 0], "torque": [0, 0, 0.1],
              "point": [0.1, 0, 0], "start": 0.1, "duration": 0.05, "decay": 0.01, "every": 0.5,
              "random_start": [0, 0.1], "seed": 3},
             {"on": "action", "shape": "periodic", "amplitude": 0.1, "coords": ["theta1_dot"], "frequency": 1.0,
              "phase": 0.2}]


def _files():
    for name in scenario.builtin_names():
        for variant in scenario.variant_names(name):
            data = scenario.read_dict(name, variant)
            yield f"{name}/{variant}", data | {"sweep": data.get("sweep", {})}
    yield "arm-wall, disturbed", scenario.read_dict("arm-wall") | {"disturbance": DISTURBED, "sweep": {}}
    # nor does any built-in name another controller: one that gives every key of each
    yield "arm-rectangle, apf", scenario.read_dict("arm-rectangle") | {
        "controller": {"kind": "apf", "k_att": 1.0, "eta": 1.0, "rho0": 0.5}, "sweep": {}}
    yield "arm-rectangle, cbf-qp", scenario.read_dict("arm-rectangle") | {
        "controller": {"kind": "cbf-qp", "p": 2.0}, "sweep": {}}
    # nor a claim of its own in STL: one that gives every key of it
    yield "arm-wall, a claim of its own", scenario.read_dict("arm-wall") | {"sweep": {}, "claim": [
        {"name": "settles", "stl": "eventually[0:3] (always (error < 0.02))", "words": "settles", "scale": 0.02}]}
    # nor a real drive: one that gives every key of the table, and a velocity's own
    data = scenario.read_dict("arm-wall")
    yield "arm-wall, servo drive", data | {"sweep": {}, "physics": data["physics"] | {"drive": {
        "kind": "servo", "bandwidth": 20.0, "torque_limit": 150.0, "speed_limit": 3.0, "armature": 0.1,
        "damping": 0.5, "friction_loss": 0.2,
        "theta3_dot": {"kind": "servo", "kv": 400.0, "torque_limit": 28.0, "speed_limit": 3.0,
                       "armature": 0.1, "damping": 0.5, "friction_loss": 0.2}}}}


def _where_declared():
    """Every declared (section, key): a file and the path of a table of that
    section, one that gives the key where any built-in does."""
    found = {}
    for label, data in _files():
        for section, path, table in _instances(data):
            for k in SECTIONS[section]:
                have = found.get((section, k.name))
                if have is None or (k.name in table and not have[3]):
                    found[(section, k.name)] = (label, data, path, k.name in table)
    return found


WHERE = _where_declared()
DECLARED = [(s, k.name) for s, ks in SECTIONS.items() for k in ks]


def _read(data):
    """What the readers make of a parsed file: the scenario, and its sweep."""
    scenario.from_dict(data)
    sweep.from_table(data.get("sweep", {}))


def _bad_value(key):
    # a number where a table is expected, a table where anything else is
    return 7 if isinstance(key.type, (Table, PerName)) or getattr(key.type, "kind", None) is dict else {"bad": 1}


def _set(data, path, value):
    out = copy.deepcopy(data)
    node = out
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = value
    return out


def test_every_declared_section_appears_in_a_file():
    assert {s for s, _ in WHERE} == set(SECTIONS)


@pytest.mark.parametrize("section, key", DECLARED, ids=[f"{s or 'top'}.{k}" for s, k in DECLARED])
def test_a_declared_key_is_read(section, key):
    """A bad value is refused as that key: its reader read it. (Were it
    declared and never read, the file would be refused for an unknown key.)"""
    label, data, path, _ = WHERE[(section, key)]
    decl = {k.name: k for k in SECTIONS[section]}[key]
    with pytest.raises(ScenarioError) as e:
        _read(_set(data, path + (key,), _bad_value(decl)))
    assert e.value.field.startswith(_field(path + (key,))), (label, str(e.value))
    assert e.value.detail != "unknown key", (label, str(e.value))


@pytest.mark.parametrize("section", list(SECTIONS), ids=lambda s: s or "top")
def test_an_undeclared_key_is_refused(section):
    label, data, path, _ = WHERE[(section, SECTIONS[section][0].name)]
    with pytest.raises(ScenarioError, match=r": unknown key$") as e:
        _read(_set(data, path + ("colour",), 1.0))
    assert e.value.field == _field(path + ("colour",)), label


def test_the_code_s_own_defaults_and_choices_agree_with_the_declaration():
    physics = {k.name: k for k in SECTIONS["physics"]}
    assert scenario.Actuation() == scenario.Actuation(**{f: physics[f].default for f in scenario.ACTUATION})
    kinds = {k.name: k for k in SECTIONS["robot"]}["kind"].type.options
    assert set(kinds) == set(scenario.ROBOTS) and all(f"robot.{k}" in SECTIONS for k in kinds)
    assert {k.name: k for k in SECTIONS[""]}["kinetic"].type.options == controller.KINETIC
    kinds = {k.name: k for k in SECTIONS["controller"]}["kind"].type.options
    assert set(kinds) == set(controller.CONTROLLERS)
    for kind, gains in controller.CONTROLLERS.items():
        assert tuple(k.name for k in SECTIONS.get(f"controller.{kind}", [])) == gains


def test_a_reader_cannot_read_an_undeclared_key():
    t = schema.Section({}, "initial", "initial")
    with pytest.raises(KeyError):
        t.read("colour")


def test_the_reference_lists_every_declared_key_once_per_section():
    text = schema.reference()
    for section, keys in SECTIONS.items():
        body = text.split(f"## {schema._anchor(section)[0].upper()}{schema._anchor(section)[1:]}\n", 1)[1]
        body = body.split("\n## ", 1)[0]
        rows = [line.split(" | ")[0].removeprefix("| ") for line in body.splitlines() if line.startswith("| `")]
        assert rows == [f"`{k.name}`" for k in keys], section
    assert all(row.count(" | ") == 3 for row in text.splitlines() if row.startswith("| `")), \
        "a cell holds an unescaped |"



def _bound(t):
    """(an out-of-range value, the range's words) of a ranged type, None for others."""
    if isinstance(t, schema.Number) and t.above is not None:
        return t.above, f"must be > {t.above:g}"
    if isinstance(t, schema.Number) and t.least is not None:
        return t.least - 1, f"must be >= {t.least:g}"
    if isinstance(t, schema.Whole) and t.least is not None:
        return t.least - 1, f"must be a whole number >= {t.least}"
    return None


RANGED = [(s, k) for s, k in DECLARED
          if _bound({x.name: x for x in SECTIONS[s]}[k].type) or
          (isinstance({x.name: x for x in SECTIONS[s]}[k].type, PerName)
           and _bound({x.name: x for x in SECTIONS[s]}[k].type.of))]


@pytest.mark.parametrize("section, key", RANGED, ids=[f"{s or 'top'}.{k}" for s, k in RANGED])
def test_a_key_with_a_range_refuses_a_value_out_of_it_naming_the_key_and_the_range(section, key):
    label, data, path, _ = WHERE[(section, key)]
    t = {k.name: k for k in SECTIONS[section]}[key].type
    if isinstance(t, PerName):
        bad, words = _bound(t.of)
        node = data
        for p in path + (key,):
            node = node[p] if isinstance(node, (dict, list)) and (isinstance(p, int) or p in node) else {}
        names = list(node) if isinstance(node, dict) and node else None
        assert names, (label, key)
        value, field = {**node, names[0]: bad}, _field(path + (key, names[0]))
    else:
        (value, words), field = _bound(t), _field(path + (key,))
    with pytest.raises(ScenarioError) as e:
        _read(_set(data, path + (key,), value))
    assert e.value.field.startswith(field), (label, str(e.value))
    assert words in e.value.detail, (label, str(e.value))


def test_every_range_is_tried():
    """A ranged key each kind: a positive gain, a whole count, a least bound."""
    assert len(RANGED) >= 20 and {("physics", "obs_delay"), ("physics", "control_period"), ("gains", "alpha")} <= \
        set(RANGED)
