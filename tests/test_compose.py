"""The models compose: every MJCF file loads through dm_control's MJCF
library to the model MuJoCo's own loader gives, and each robot, attached
into a model of someone else's with ``mjcf.attach``, steps without warnings
and is driven by lyapmj's controller through its prefixed names, state for
state as in its own scene."""

from pathlib import Path

import mujoco
import numpy as np
import pytest
from dm_control import mjcf

from lyapmj import physics
from lyapmj.scenarios import scenario

MJCF = Path(__file__).resolve().parents[1] / "mjcf"
FILES = sorted(MJCF.glob("*/*.xml"))

NAMED = {"body": "nbody", "geom": "ngeom", "joint": "njnt", "actuator": "nu", "site": "nsite", "tendon": "ntendon",
         "equality": "neq", "light": "nlight"}
SAME = ("body_pos", "body_quat", "body_mass", "body_inertia", "geom_size", "geom_type", "geom_friction",
        "geom_contype", "geom_conaffinity", "jnt_type", "jnt_axis", "dof_damping", "actuator_gainprm",
        "actuator_biasprm", "actuator_dyntype", "actuator_actearly", "eq_data", "tendon_range")
OPTIONS = ("timestep", "integrator", "cone", "solver", "iterations", "tolerance", "gravity")


def _names(m, kind):
    return [getattr(m, kind)(i).name for i in range(getattr(m, NAMED[kind]))]


def test_every_model_file_is_tested():
    assert len(FILES) >= 16 and {f.name for f in FILES} >= {"scene_dual_bar.xml", "dual_arm_bar.xml", "car_wheeled.xml"}


@pytest.mark.parametrize("path", FILES, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_dm_control_compiles_every_file_to_the_model_mujoco_gives(path):
    """Both loaders, one model: the same sizes, names, numbers and options
    (an option set twice with different values is refused by dm_control)."""
    a = mujoco.MjModel.from_xml_path(str(path))
    b = mjcf.Physics.from_mjcf_model(mjcf.from_path(str(path))).model.ptr
    for size in ("nq", "nv", "nu", "na", "nbody", "ngeom", "njnt", "nsite", "ntendon", "neq", "nlight", "nmat"):
        assert getattr(a, size) == getattr(b, size), size
    for kind in NAMED:
        assert _names(a, kind) == _names(b, kind), kind
    for field in SAME:
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)
    for opt in OPTIONS:
        np.testing.assert_array_equal(getattr(a.opt, opt), getattr(b.opt, opt), err_msg=opt)


# each robot on its own, the scenario that drives it, and the world it needs
# (arms move in the plane above the ground; wheels need a floor to roll on)
ROBOTS = [
    ("arm3/arm_table23.xml", "arm-wall", None, "ground"),
    ("arm3/arm_table22.xml", "arm-rectangle", "whole-body", "ground"),
    ("arm3/dual_arm_bar.xml", "dual-arm-bar", None, "ground"),
    ("mobile/diffdrive_planar.xml", "diffdrive-1", "thesis", "floor"),
    ("mobile/diffdrive_wheeled.xml", "diffdrive-1", "wheeled", "floor"),
    ("mobile/car_planar.xml", "carlike-1", "thesis", "floor"),
    ("mobile/car_wheeled.xml", "carlike-1", "wheeled", "floor"),
]


def _arena_with(robot_file, world):
    """An arena of one's own, a plain one, with the robot attached; a free
    joint goes on the attachment frame, as dm_control's convention has it,
    and the frame where its body was (so the joint turns about that point)."""
    arena = mjcf.RootElement(model="my_arena")
    if world == "ground":
        arena.worldbody.add("geom", name="my_ground", type="plane", pos=[0, 0, -0.35], size=[20, 20, 0.1],
                            contype=0, conaffinity=0)
    else:
        arena.worldbody.add("geom", name="my_floor", type="plane", size=[50, 50, 0.1],
                            friction=[1, 0.005, 0.0001], solref=[0.002, 1])
    arena.worldbody.add("light", pos=[0, 0, 30], dir=[0, 0, -1], directional=True)
    robot = mjcf.from_path(str(MJCF / robot_file))
    free = [j for j in robot.worldbody.find_all("joint") if j.tag == "freejoint"]
    moved = [(j.name, j.parent) for j in free]
    for j in free:
        j.remove()
    frame = arena.attach(robot)
    for name, body in moved:
        frame.pos, body.pos = body.pos, None
        frame.add("freejoint", name=name)
    return arena, robot.model + "/"


@pytest.mark.parametrize("robot_file, name, variant, world", ROBOTS, ids=[r[0] for r in ROBOTS])
def test_an_attached_robot_is_driven_by_lyapmj_through_its_prefixed_names(robot_file, name, variant, world):
    arena, prefix = _arena_with(robot_file, world)
    model = mjcf.Physics.from_mjcf_model(arena).model.ptr
    s = scenario.load(name, variant)
    scene = physics.Scene(s, model=model, prefix=prefix)
    # every name the run uses is the robot's, under its prefix
    act = [model.actuator(int(a)).name for a in scene.velocities.act_meas]
    assert act and all(a.startswith(prefix) for a in act)
    assert all(model.joint(int(j)).name.startswith(prefix) or model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE
               for j in scene.coords.joint)
    T = 0.3
    tr = physics.simulate(s, T, scene)
    assert tr.diverged is None and tr.left_domain is None, (tr.diverged, tr.left_domain)
    assert len(tr.t) == round(T / model.opt.timestep) + 1
    own = physics.simulate(s, T)                   # the robot in its own scene
    np.testing.assert_allclose(tr.q, own.q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(tr.v, own.v, rtol=0, atol=1e-9)
    np.testing.assert_allclose(tr.u, own.u, rtol=1e-9, atol=1e-9)
    assert abs(tr.V[-1] - tr.V[0]) > 0                 # it moved under the controller


def test_the_prefix_is_needed_where_the_names_carry_one():
    arena, prefix = _arena_with("arm3/arm_table23.xml", "ground")
    model = mjcf.Physics.from_mjcf_model(arena).model.ptr
    with pytest.raises(scenario.ScenarioError, match="physics.q.theta1"):
        physics.Scene(scenario.load("arm-wall"), model=model)
