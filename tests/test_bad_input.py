"""Bad input: every mistake in a scenario file is one line on stderr naming the
field and the reason, status 2, nothing written; random mutations of valid
files either load or give such a line, never a traceback."""

import copy
import math
import re
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from helpers import lyapmj, lyapmj_here

from lyapmj import LyapmjError, ModelMapError, physics
from lyapmj.scenarios import scenario
from lyapmj.scenarios.scenario import from_dict
from lyapmj.output import files

DATA = Path(__file__).parent / "data"
CONTROL = (DATA / "positive-control.toml").read_text()


def edited(old, new):
    assert old in CONTROL, old
    return CONTROL.replace(old, new, 1)


CASES = [
    ("unknown key", edited('tolerance = 0.05', 'tolerance = 0.05\ncolour = "red"'), "colour: unknown key"),
    ("wrong type", edited('duration = 20.0', 'duration = "long"'), "duration: expected a number"),
    ("wrong vector length", edited('position = [3.0, 1.8]', 'position = [3.0, 1.8, 0.0]'),
     "target.position: expected a list of 2 numbers"),
    ("non-finite number", edited('duration = 20.0', 'duration = inf'), "duration: must be finite"),
    ("alpha <= 0", edited('theta1_dot = 5, theta2_dot = 5', 'theta1_dot = 0, theta2_dot = 5'),
     "gains.alpha.theta1_dot: must be > 0"),
    ("beta <= 0", edited('above = 0,    beta = 0.01 },\n  { name = "W2"', 'above = 0,    beta = -1 },\n  { name = "W2"'),
     "avoid[0].beta: must be > 0"),
    ("link length <= 0", edited('links = [3, 2.5, 2]', 'links = [3, 0, 2]'), "robot[0].links"),
    ("missing model file", edited('scene = "../../mjcf/arm3/scene_rectangle.xml"', 'scene = "nowhere.xml"'),
     "scene: model file 'nowhere.xml' not found"),
    ("initial state outside D(V)", edited('theta2 = "-2pi/3"', 'theta2 = 0'),
     "initial: the initial state is outside D(V): W1 = 0 <= 0"),
    ("target outside D(V)", edited('position = [3.0, 1.8]', 'position = [5.0, 1.8]'),
     "target.position: outside D(V): W6 (avoid[4]) = -0.5 <= 0 at the target"),
    ("target out of reach", edited('position = [3.0, 1.8]\n', 'position = [3.0, 1.8]\n').replace(
        'below = 4.5', 'below = 9.5').replace('position = [3.0, 1.8]', 'position = [9.0, 1.8]', 1),
     "target.position: out of reach of robot[0]: 9.17824 from its base, reach 0 to 7.5"),
    ("obstacle over the base", edited('{ name = "W6"', '{ name = "W17", point = "tip", circle = [0.2, 0.1], radius = 0.5, beta = 1 },\n  { name = "W6"'),
     "avoid[4]: W17's circle covers the base of robot[0] at (0, 0)"),
    ("a joint the model lacks", edited('[physics]', '[physics]\nq = { theta1 = "shoulder" }'),
     "physics.q.theta1: no joint 'shoulder'"),
    ("not TOML", "name = ", ".bad-not-TOML.toml: not valid TOML"),
]


def _shipped(text):
    """A file's text with its model named inside lyapmj's own models: it runs from any folder."""
    return text.replace('scene = "../../mjcf/', 'scene = "lyapmj:')


@pytest.mark.parametrize("what, text, says", CASES, ids=[c[0] for c in CASES])
def test_each_mistake_is_one_line_naming_the_field(tmp_path, capsys, what, text, says):
    f = tmp_path / f".bad-{what.replace(' ', '-')}.toml"
    out = tmp_path / "out"
    f.write_text(_shipped(text))
    rc, stdout, stderr = lyapmj_here(capsys, "run", str(f), "--out", str(out))
    assert rc == 2 and stdout == ""
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("lyapmj: error: "), stderr
    assert says in lines[0], lines[0]
    assert not out.exists()


def test_a_published_state_outside_D_V_is_judged_when_the_file_says_so():
    s = scenario.load("arm-rectangle", "thesis-x1x2")
    assert s.potential.margins(s.q0[None])[0].min() < 0


# ------------------------------------------------------------ properties ----
def _bases():
    arm = tomllib.loads(CONTROL)
    arm["scene"] = str((DATA / arm["scene"]).resolve())
    mobile = scenario.read_dict("diffdrive-1", "wheeled")
    # link-against-link and link-against-bar margins, a held bar, an inside circle
    dual = scenario.read_dict("dual-arm-bar", "whole-body")
    return [arm, mobile, dual]


BASES = _bases()


def _paths(d, prefix=()):
    """Every key path of a parsed file, into tables and lists."""
    out = []
    items = d.items() if isinstance(d, dict) else enumerate(d) if isinstance(d, list) else []
    for k, v in items:
        out.append(prefix + (k,))
        out += _paths(v, prefix + (k,))
    return out


VALUES = st.one_of(
    st.integers(-10, 10), st.floats(allow_nan=True, allow_infinity=True), st.booleans(),
    st.sampled_from(["pi/3", "-2pi/3", "", "pi/0", "theta1", "x", "internal", "chassis:yaw", "lyapmj:none.xml",
                     "arm2_tip"]),
    st.lists(st.floats(-5, 5), max_size=4), st.lists(st.sampled_from(["arm1_tip", "elbow1", "knee"]), max_size=3),
    st.dictionaries(st.sampled_from(["a", "joint", "scale"]), st.integers(), max_size=2),
    st.just(KeyError),
)


@st.composite
def mutation(draw):
    base = copy.deepcopy(draw(st.sampled_from(BASES)))
    for _ in range(draw(st.integers(1, 3))):
        paths = _paths(base)
        path = draw(st.sampled_from(paths))
        target = base
        for k in path[:-1]:
            target = target[k]
        value = draw(VALUES)
        if value is KeyError:
            if isinstance(target, dict):
                del target[path[-1]]
            elif len(target) > 1:
                target.pop(path[-1])
        else:
            target[path[-1]] = value
    return base


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutation())
def test_a_mutated_file_loads_or_is_refused_in_one_line(data):
    try:
        s = from_dict(data, DATA / "mutant.toml")
        physics.check_model(s)
    except LyapmjError as e:                 # a scenario or model-map error; anything else is a bug
        assert "\n" not in str(e) and e.detail, str(e)
        # the field is a key path, and its first key is one of the file's sections
        assert FIELD.match(e.field), str(e)
        assert e.field.split(".")[0].split("[")[0] in SECTIONS, str(e)
        return
    assert math.isfinite(s.duration)


FIELD = re.compile(r"^[a-z_]\w*(\[\d+\])?(\.\w+(\[\d+\])?)*( \(default: .*\))?$")
SECTIONS = {k for b in BASES for k in b} | {"robot", "avoid", "attract", "hold", "trace", "physics", "kinetic"}


# ----------------------------------------------------- runs that go wrong ----
def test_a_run_that_blows_up_ends_in_a_verdict_with_complete_metrics(tmp_path):
    """Gains far beyond what a 1 ms step can hold (alpha dt = 3: the sampled loop is unstable): the physics
    run diverges; it ends with `diverged` and its time, and metrics.json is
    complete (every key of a healthy run) and valid JSON."""
    import json
    bad = edited("theta1_dot = 5, theta2_dot = 5, theta3_dot = 5", "theta1_dot = 3000, theta2_dot = 3000, theta3_dot = 3000")
    f = tmp_path / ".blows-up.toml"
    f.write_text(_shipped(bad))
    r = lyapmj("run", str(f), "--engine", "physics", "--duration", "1", "--no-figures", "--out", str(tmp_path / "bad"))
    good = lyapmj("run", str(DATA / "positive-control.toml"), "--engine", "physics", "--duration", "0.05",
                  "--no-figures", "--out", str(tmp_path / "good"))
    assert r.returncode == 0 and good.returncode == 0, r.stderr
    m = json.loads((tmp_path / "bad" / "physics" / "metrics.json").read_text())
    ok = json.loads((tmp_path / "good" / "physics" / "metrics.json").read_text())
    assert m["diverged"] and 0 < m["diverged"]["time"] < 1 and not m["completed"]
    assert "MuJoCo warning" in m["diverged"]["reason"] or "non-finite" in m["diverged"]["reason"]
    assert set(m) == set(ok)
    assert "diverged at t =" in r.stdout


def test_an_interrupted_write_leaves_no_file_that_looks_finished(tmp_path, monkeypatch):
    import os
    target = tmp_path / "metrics.json"

    def boom(src, dst):
        raise KeyboardInterrupt
    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(KeyboardInterrupt):
        files.write_atomic(target, "{}")
    assert list(tmp_path.iterdir()) == []


# ----------------------------------------------------------- typed errors ----
def test_load_checks_the_model_so_a_library_user_is_refused_before_anything_runs(tmp_path):
    """The 3-link arm's scenario pointed at the platform's model, which has no third arm joint."""
    text = scenario.show("arm-wall").replace('scene = "lyapmj:arm3/scene_wall.xml"',
                                             'scene = "lyapmj:mobile/scene_diffdrive_planar.xml"')
    (tmp_path / "mine.toml").write_text(text)
    with pytest.raises(ModelMapError) as e:
        physics.load(tmp_path / "mine.toml")
    assert e.value.field == "physics.q.theta3" and "no joint 'theta3'" in e.value.detail
    assert isinstance(e.value, ValueError)
    scenario.load(tmp_path / "mine.toml")      # the file itself is fine: its model is not opened


def test_a_bug_is_not_posed_as_bad_input(monkeypatch):
    """Only lyapmj's own errors become the one-line status 2; a ValueError from
    anywhere else is a bug and keeps its traceback."""
    from lyapmj import cli

    def broken(*a, **k):
        raise ValueError("not a user's mistake")
    monkeypatch.setattr(cli, "load", broken)
    with pytest.raises(ValueError, match="not a user's mistake"):
        cli.main(["run", "arm-wall"])


def test_results_are_written_with_the_users_umask(tmp_path):
    import os
    from lyapmj.output.files import write_atomic
    old = os.umask(0o022)
    try:
        write_atomic(tmp_path / "metrics.json", "{}")
    finally:
        os.umask(old)
    assert (tmp_path / "metrics.json").stat().st_mode & 0o777 == 0o644
    assert [p.name for p in tmp_path.iterdir()] == ["metrics.json"]        # no temporary left


# ------------------------------------------- the command line, every field ----
def _cli(capsys, *args):
    return lyapmj_here(capsys, *args)


def _refused(capsys, args, says, out=None):
    """One line naming the field, status 2, nothing on stdout, ``out`` (if
    given) not created."""
    rc, stdout, stderr = _cli(capsys, *args)
    lines = stderr.strip().splitlines()
    assert rc == 2 and stdout == "" and len(lines) == 1, (rc, stdout, stderr)
    assert lines[0].startswith("lyapmj: error: ") and says in lines[0], lines[0]
    assert out is None or not out.exists()
    return lines[0]


def _show_with_scene(scene):
    return scenario.show("arm-wall").replace('scene = "lyapmj:arm3/scene_wall.xml"', f'scene = "{scene}"')


BAD_FILES = [
    ("duplicate key", lambda d: (d / "f.toml").write_text('name = "a"\nname = "b"\n'),
     "not valid TOML at line 2, column 11: duplicate key 'name'"),
    ("not UTF-8", lambda d: (d / "f.toml").write_bytes(b'name = "\xff\xfe"\n'),
     "is not UTF-8 text (byte 0xff at offset 8)"),
    ("empty", lambda d: (d / "f.toml").write_text("  \n"), "scenario: "),
    ("a folder", lambda d: (d / "f.toml").mkdir(), "is a folder, not a scenario file"),
    ("TOML syntax", lambda d: (d / "f.toml").write_text('name = "a\ntitle = 1\n'),
     "not valid TOML at line 1, column 10: Illegal character"),
    ("MJCF not XML", lambda d: ((d / "m.xml").write_text("<mujoco><worldbody>"),
                                (d / "f.toml").write_text(_show_with_scene("m.xml"))),
     "scene: MuJoCo refuses"),
    ("MJCF MuJoCo refuses", lambda d: ((d / "m.xml").write_text(
        '<mujoco><worldbody><geom type="box" size="1"/></worldbody></mujoco>'),
        (d / "f.toml").write_text(_show_with_scene("m.xml"))), "size 1 must be positive in geom"),
    ("shipped path climbing out", lambda d: (d / "f.toml").write_text(_show_with_scene("lyapmj:../x.xml")),
     "scene: 'lyapmj:../x.xml' climbs out of the models shipped with lyapmj"),
    ("shipped path to a folder", lambda d: (d / "f.toml").write_text(_show_with_scene("lyapmj:arm3")),
     "scene: 'lyapmj:arm3' is a folder, not a model file"),
]


@pytest.mark.parametrize("what, make, says", BAD_FILES, ids=[c[0] for c in BAD_FILES])
def test_a_bad_scenario_file_is_one_line(tmp_path, capsys, what, make, says):
    make(tmp_path)
    line = _refused(capsys, ["run", tmp_path / "f.toml", "--out", tmp_path / "out"], says, tmp_path / "out")
    if what == "empty":
        assert line.endswith("is empty")
    if what.startswith("MJCF"):
        assert str(tmp_path / "m.xml") in line              # MuJoCo's message, with the file


BAD_VALUES = [
    (["run", "arm-wall", "--set", "gains.alpha.theta1_dot=nan"], "gains.alpha.theta1_dot: must be finite, got nan"),
    (["run", "arm-wall", "--set", "initial.q.theta1=-inf"], "initial.q.theta1: must be finite, got -inf"),
    (["sweep", "arm-wall", "--vary", "gains.alpha.theta1_dot=nan:2:3"], "--vary gains.alpha.theta1_dot LO: must be finite"),
    (["sweep", "arm-wall", "--vary", "gains.alpha.theta1_dot=1:inf:3"], "--vary gains.alpha.theta1_dot HI: must be finite"),
    (["sweep", "arm-wall", "--sample", "initial.q.theta1=nan:1", "--samples", "2"],
     "--sample initial.q.theta1 LO: must be finite"),
    (["run", "arm-wall", "--duration", "0"], "--duration: must be finite and > 0, got '0'"),
    (["run", "arm-wall", "--duration", "inf"], "--duration: must be finite and > 0, got 'inf'"),
    (["validate", "--jobs", "0"], "--jobs: must be >= 1, got '0'"),
    (["sweep", "arm-wall", "--vary", "gains.alpha.theta1_dot=1:2:2", "--chunk-size", "0"],
     "--chunk-size: must be >= 1, got '0'"),
    (["run", "arm-wall", "--video", "--video-size", "10x10"], "--video-size: each side from 16 to 4096, got '10x10'"),
    (["run", "arm-wall", "--video", "--video-size", "640x"], "--video-size: expected WIDTHxHEIGHT, got '640x'"),
    (["run", "arm-wall", "--set", "physics.timestep=0"], "physics.timestep: must be > 0, got 0"),
    (["run", "arm-wall", "--set", "physics.timestep=-1e-3"], "physics.timestep: must be > 0, got -0.001"),
    (["run", "arm-wall", "--set", "physics.mass_scale=0"], "physics.mass_scale: must be > 0, got 0"),
    (["run", "arm-wall", "--set", "physics.friction_scale=-1"], "physics.friction_scale: must be >= 0, got -1"),
    (["run", "arm-wall", "--set", "physics.drive.kv=0"], "physics.drive.kv: must be > 0, got 0"),
    (["run", "arm-wall", "--set", "physics.noise_seed=1.5"], "physics.noise_seed: must be a whole number >= 0, got 1.5"),
    (["run", "arm-wall", "--set", "physics.noise_seed=-1"], "physics.noise_seed: must be a whole number >= 0, got -1"),
    (["run", "arm-wall", "--set", "physics.obs_delay=-2"], "physics.obs_delay: must be a whole number >= 0, got -2"),
    (["run", "arm-wall", "--set", 'disturbance=[{on = "gravity", shape = "step", amplitude = 1}]'],
     "disturbance[0].on: must be one of 'observation', 'action', 'force', 'push', got 'gravity'"),
    (["run", "arm-wall", "--set", 'disturbance=[{on = "push", shape = "kick", body = "link3"}]'],
     "disturbance[0].shape: must be one of"),
    (["run", "arm-wall", "--set", 'disturbance=[{on = "push", shape = "step", body = "link9"}]'],
     "disturbance[0].body: no body 'link9'"),
    (["run", "arm-wall", "--set", 'disturbance=[{on = "force", shape = "step", amplitude = 1, coords = ["x"]}]'],
     "disturbance[0].coords: 'x' is not one of"),
    (["run", "arm-wall", "--set",
      'disturbance=[{on = "action", shape = "impulse", amplitude = 1, duration = -1}]'],
     "disturbance[0].duration: must be > 0, got -1"),
    (["falsify", "arm-wall", "--claim", "contact_free", "--vary", "physics.colour=0:1"], "physics.colour"),
]


@pytest.mark.parametrize("args, says", BAD_VALUES, ids=[" ".join(a[2:]) for a, _ in BAD_VALUES])
def test_a_bad_value_is_one_line_naming_it(tmp_path, capsys, args, says):
    _refused(capsys, [*args, "--out", tmp_path / "out"], says, tmp_path / "out")


def test_friction_scale_zero_is_a_frictionless_model_not_a_mistake():
    s = scenario.load("arm-wall", changes={"physics.friction_scale": 0})
    assert s.physics.actuation.friction_scale == 0.0
    assert not physics.Scene(s).model.geom_friction.any()


# ------------------------------------------------------------- the output ----
def test_an_out_that_is_a_file_or_a_dangling_link_is_refused(tmp_path, capsys):
    f = tmp_path / "a-file"
    f.write_text("mine")
    _refused(capsys, ["run", "arm-wall", "--out", f / "sub"], "is not a folder", f / "sub")
    _refused(capsys, ["run", "arm-wall", "--out", f], "is not a folder")     # (the file is kept, below)
    assert f.read_text() == "mine"
    link = tmp_path / "link"
    link.symlink_to(tmp_path / "gone")
    _refused(capsys, ["run", "arm-wall", "--out", link], "is a link to", tmp_path / "gone")


def test_an_out_holding_another_commands_results_is_refused_and_left_as_it_was(tmp_path, capsys):
    """A run refuses a folder with another scenario's run (or the same
    scenario with other values set), a validation's report or a sweep; a
    validation and a sweep refuse a run's folder."""
    import json
    out = tmp_path / "out"
    (out / "physics").mkdir(parents=True)
    theirs = {"scenario": "arm-rectangle", "variant": "thesis"}
    (out / "physics" / "metrics.json").write_text(json.dumps(theirs))
    before = sorted(p.relative_to(out) for p in out.rglob("*"))
    for args in (["run", "arm-wall"], ["validate", "arm-wall"],
                 ["sweep", "arm-wall", "--vary", "gains.alpha.theta1_dot=1:2:2"]):
        rc, _, err = _cli(capsys, *args, "--out", out)
        assert rc == 2 and "holds the run of arm-rectangle (thesis): choose another folder" in err, err
    (out / "physics" / "metrics.json").write_text(json.dumps(dict(theirs, scenario="arm-wall",
                                                                  changes={"gains.alpha.theta1_dot": 40})))
    rc, _, err = _cli(capsys, "run", "arm-wall", "--out", out)
    assert rc == 2 and "holds the run of arm-wall (thesis; set gains.alpha.theta1_dot=40)" in err
    assert sorted(p.relative_to(out) for p in out.rglob("*")) == before
    for marker, what in (("sweep.json", "a sweep"), ("report.json", "a validation report")):
        other = tmp_path / marker
        other.mkdir()
        (other / marker).write_text("{}")
        rc, _, err = _cli(capsys, "run", "arm-wall", "--out", other)
        assert rc == 2 and f"holds {what}" in err


def test_a_second_command_on_the_same_out_is_refused_while_the_first_writes(tmp_path, capsys):
    from lyapmj.output import outdir
    out = tmp_path / "out"
    with outdir.lock(out):                   # another command holds it (flock: per open file, in any process)
        rc, stdout, err = _cli(capsys, "run", "arm-wall", "--duration", "0.01", "--no-figures", "--out", out)
        assert rc == 2 and stdout == "" and len(err.strip().splitlines()) == 1
        assert f"is being written by another lyapmj command (process {__import__('os').getpid()})" in err
        assert [p.name for p in out.iterdir()] == [outdir.LOCK]
    rc, _, err = _cli(capsys, "run", "arm-wall", "--duration", "0.01", "--no-figures", "--no-search", "--out", out)
    assert rc == 0, err                       # once it is let go


def test_a_write_the_disk_refuses_is_one_line_and_leaves_no_file(tmp_path):
    """The files a process may write capped at 20 kB (RLIMIT_FSIZE: writes
    past it fail with EFBIG as on a full disk): one line, status 2, and no
    result file in the folder, whole or half."""
    import resource
    import signal
    import subprocess
    import sys

    def small_disk():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-P", "-m", "lyapmj.cli", "run", "arm-wall", "--duration", "0.5", "--no-figures",
                        "--no-search", "--quiet", "--out", str(out)], capture_output=True, text=True,
                       preexec_fn=small_disk, timeout=600)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert lines[0].startswith(f"lyapmj: error: --out: cannot write {out}") and "File too large" in lines[0]
    assert not out.exists()                        # the folder it made, left empty, is removed with its lock
    assert list(tmp_path.iterdir()) == []          # and no staging folder is left beside it
