"""Scenario files: every built-in loads, numbers parse as the thesis prints
them, and a bad value is refused with a message naming its field."""

import math
import shutil

import numpy as np
import pytest
from helpers import builtin_dict

from lyapmj.scenarios import scenario
from lyapmj.scenarios.scenario import ScenarioError, from_dict
from lyapmj.scenarios.schema import number


@pytest.mark.parametrize("text, value", [("pi/3", math.pi / 3), ("-2pi/3", -2 * math.pi / 3),
                                         ("pi", math.pi), ("pi/180", math.pi / 180), (4.5, 4.5), (2, 2.0)])
def test_numbers_as_the_thesis_prints_them(text, value):
    assert number(text, "x") == pytest.approx(value, rel=1e-15)


@pytest.mark.parametrize("text, says", [("pie", "multiple of pi"), ("3pi/", "multiple of pi"),
                                        ("1e400", "multiple of pi"), ("nan", "multiple of pi"),
                                        (True, "expected a number"), ("pi/0", "division by zero")])
def test_bad_numbers_are_refused(text, says):
    with pytest.raises(ScenarioError, match=f"^x: .*{says}"):
        number(text, "x")


@pytest.mark.parametrize("value", [math.inf, -math.inf, math.nan, 1e400, "1" + "0" * 400 + "pi"])
def test_non_finite_numbers_are_refused_as_such(value):
    """TOML's inf and nan (and a float literal past the range) are numbers, refused for not being finite."""
    with pytest.raises(ScenarioError, match="^x: must be finite"):
        number(value, "x")


def test_every_builtin_loads_with_the_thesis_variant():
    for name in scenario.builtin_names():
        s = scenario.load(name)
        assert s.name == name and s.variant == "thesis"
        assert s.source.startswith("Ali (2006)")


def mutate(path, value, name="arm-rectangle", variant=None):
    """A built-in's parsed file (in one of its variants) with one value changed
    (KeyError: removed)."""
    d = builtin_dict(name, variant)
    target = d
    for key in path[:-1]:
        target = target[key]
    if value is KeyError:
        del target[path[-1]]
    else:
        target[path[-1]] = value
    return d


@pytest.mark.parametrize("path, value, field", [
    (("colour",), "red", "colour: unknown key"),
    (("duration",), -1, "duration: must be > 0"),
    (("duration",), "ten", "duration: expected a number"),
    (("tolerance",), KeyError, "tolerance: missing"),
    (("kinetic",), "cubic", "kinetic:"),
    (("robot", 0, "links"), [3, 0, 2], "robot[0].links"),
    (("robot", 0, "kind"), "hexapod", "robot[0].kind"),
    (("initial", "q", "theta4"), 1.0, "initial.q.theta4: unknown key"),
    (("initial", "v"), {"theta1_dot": 0}, "initial.v.theta2_dot: missing"),
    (("gains", "alpha", "theta2_dot"), 0, "gains.alpha.theta2_dot: must be > 0"),
    (("avoid", 3, "beta"), -0.01, "avoid[3].beta: must be > 0"),
    (("avoid", 5, "point"), "knee", "unknown point 'knee'"),
    (("avoid", 5, "axis"), "z", "avoid[5].axis"),
    (("target", "position"), [1, 2, 3], "target.position: expected a list of 2 numbers"),
    (("scene",), "arm3/nowhere.xml", "scene: model file"),
    (("physics", "intended_contacts"), [["link3"]], "physics.intended_contacts"),
])
def test_a_bad_value_names_its_field(path, value, field):
    with pytest.raises(ScenarioError) as e:
        from_dict(mutate(path, value))
    assert field in str(e.value)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("path, value, field", [
    (("avoid", 20, "segment"), ["elbow2"], "avoid[20].segment: expected a list of 2 point names"),
    (("avoid", 20, "segment"), "elbow2", "avoid[20].segment: expected a list of 2 point names"),
    (("avoid", 20, "segment"), ["elbow2", "knee"], "avoid[20].segment: unknown point 'knee'"),
    (("avoid", 20, "circle"), [1, 1], "avoid[20]: give either circle or segment"),
    (("avoid", 18, "to"), "knee", "avoid[18].to: unknown point 'knee'"),
    (("avoid", 18, "inside"), True, "avoid[18].inside: a link (to) can only be kept outside a circle"),
])
def test_a_bad_link_margin_names_its_field(path, value, field):
    """The whole-body variant's link terms: 18 is link 2 against the circle,
    20 link 1 against link 3."""
    good = builtin_dict("arm-rectangle", "whole-body")
    assert good["avoid"][18]["name"] == "L2" and good["avoid"][20]["name"] == "S13"
    with pytest.raises(ScenarioError) as e:
        from_dict(mutate(path, value, variant="whole-body"))
    assert field in str(e.value)
    assert "\n" not in str(e.value)


def test_unknown_builtin_lists_the_known_ones():
    with pytest.raises(ScenarioError, match="arm-rectangle"):
        scenario.load("arm-rectangel")


def test_a_user_file_resolves_its_scene_next_to_itself(tmp_path):
    shutil.copytree(scenario.mjcf_dir() / "arm3", tmp_path / "models")
    text = scenario.show("arm-wall").replace('scene = "lyapmj:arm3/scene_wall.xml"', 'scene = "models/scene_wall.xml"')
    (tmp_path / "mine.toml").write_text(text)
    s = scenario.load(tmp_path / "mine.toml")
    assert s.scene == (tmp_path / "models" / "scene_wall.xml").resolve()


def test_variants_of_a_builtin():
    assert scenario.variant_names("arm-rectangle") == ["thesis", "thesis-x1x2", "whole-body", "real-drives"]
    assert scenario.variant_names("arm-wall") == ["thesis", "real-drives"]


def test_the_literal_variant_changes_only_the_end_effector():
    a = scenario.load("arm-rectangle")
    b = scenario.load("arm-rectangle", "thesis-x1x2")
    assert b.variant == "thesis-x1x2"
    pa, pb = a.robot.points(a.q0[None])[0][0], b.robot.points(b.q0[None])[0][0]
    ee = a.robot.point_names.index("end_effector")
    np.testing.assert_allclose(pb[ee], [3.0, 3.0], atol=1e-12)          # x1, x2 as printed
    others = [i for i in range(len(pa)) if i != ee]
    np.testing.assert_allclose(pa[others], pb[others])                   # elbows, tip and base unchanged
    np.testing.assert_array_equal(a.q0, b.q0)
    np.testing.assert_array_equal(a.potential.beta, b.potential.beta)
    np.testing.assert_array_equal(a.controller.alpha, b.controller.alpha)


def test_unknown_variant_names_the_known_ones():
    with pytest.raises(ScenarioError, match=r"variant: 'cooperative' is not one of \['thesis', 'thesis-x1x2', 'whole-body', 'real-drives'\]"):
        scenario.load("arm-rectangle", "cooperative")


def mutate_mobile(path, value, variant=None):
    return mutate(path, value, "diffdrive-1", variant)


@pytest.mark.parametrize("path, value, variant, field", [
    (("robot", 0, "turning"), "sideways", None, "robot[0].turning"),
    (("robot", 0, "drive"), "hover", None, "robot[0].drive"),
    (("robot", 0, "turning"), "steering", None, "robot[0].turning: 'steering' with drive 'differential'"),
    (("robot", 0, "mount"), -1, None, "robot[0].mount"),
    (("robot", 0, "links"), [2, 2, 2], None, "robot[0].links"),
    (("robot", 0, "axle"), KeyError, "wheeled", "robot[0].axle"),
    (("robot", 0, "axle"), 0, "wheeled", "robot[0].axle: must be > 0"),
    (("initial", "q", "x_G"), 1.0, None, "initial.q.x_G: follows from the robot's end_effector"),
    (("trace",), ["nose"], None, "trace[0]: unknown point 'nose'"),
    (("physics", "q", "x_G"), "base_x:z", None, "physics.q.x_G"),
    (("physics", "v", "v_R"), {"spring": "x"}, None, "physics.v.v_R"),
    (("physics", "v", "omega"), KeyError, None, "physics.v.omega: missing"),
    (("physics", "v", "v_R"), {"joint": "wheel_right", "scale": -0.5}, "wheeled", "physics.v.v_R.scale: must be > 0"),
])
def test_mobile_mistakes_name_their_field(path, value, variant, field):
    with pytest.raises(ScenarioError) as e:
        from_dict(mutate_mobile(path, value, variant))
    assert str(e.value).startswith(field), str(e.value)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("path, value, field", [
    (("physics", "v", "v_R"), {"joint": "wheel_rigth", "scale": 0.5}, "physics.v.v_R: no joint 'wheel_rigth'"),
    (("physics", "q", "x_G"), "chassis", "physics.q.x_G: joint 'chassis' needs a component"),
    (("physics", "q", "theta1"), "theta1:yaw", "physics.q.theta1: joint 'theta1' needs to be a free joint"),
])
def test_a_map_that_does_not_fit_the_model_is_refused_naming_the_field(path, value, field):
    from lyapmj import physics
    d = mutate_mobile(path, value, "wheeled")
    d["scene"] = str(scenario.mjcf_dir() / d["scene"])
    with pytest.raises(ValueError) as e:
        physics.Scene(from_dict(d, None))
    assert str(e.value).startswith(field), str(e.value)


def test_a_variant_may_extend_another_and_bad_extensions_are_refused():
    data = scenario._parse(scenario._read("diffdrive-1")[0], "diffdrive-1")      # (every variant's table)
    rd = scenario.select_variant(data, "real-drives")
    wheeled = scenario.select_variant(data, "wheeled")
    assert rd["scene"] == wheeled["scene"] and rd["physics"]["v"] == wheeled["physics"]["v"]
    assert rd["physics"]["drive"]["model"] == "xm430-w210" and "drive" not in wheeled["physics"]
    assert "extends" not in rd and rd["variant"] == "real-drives"
    bad = {**data, "variants": {**data["variants"], "real-drives": {**data["variants"]["real-drives"], "extends": "nope"}}}
    with pytest.raises(ScenarioError, match=r"^variants.real-drives.extends: 'nope' is not one of \['thesis', 'wheeled', 'real-drives'\]"):
        scenario.select_variant(bad, "real-drives")
    loop = {**data, "variants": {"a": {"extends": "b"}, "b": {"extends": "a"}}}
    with pytest.raises(ScenarioError, match=r"^variants.b.extends: variants extend each other in a circle \(a -> b -> a\)"):
        scenario.select_variant(loop, "a")
