"""The command line: its outputs, and its errors as one line with nothing written."""

import json
import re
from pathlib import Path

import numpy as np
import pytest
from helpers import lyapmj, lyapmj_here

from lyapmj.claims import registry as claims
from lyapmj.scenarios import scenario
from lyapmj.output import files
from lyapmj.studies import validate as validate_study

REQUIRED = {"scenario", "variant", "engine", "duration", "target_reached", "final_error",
            "convergence_time", "final_q", "V_monotone", "V_max_increase", "left_domain",
            "min_margin", "min_clearance", "contact_free", "contacts", "peak_speed", "peak_accel", "verdicts"}
PHYSICS_ONLY = {"accel_tracking_error", "max_deviation_from_kinematic"}


# the thesis's eight scenarios (chapters 2 to 6), by the names lyapmj gives them
THESIS_SCENARIOS = ["arm-moving-obstacle", "arm-rectangle", "arm-wall", "carlike-1", "carlike-2", "diffdrive-1",
                    "diffdrive-2", "dual-arm-bar"]


def test_list_names_every_builtin_scenario_with_its_variants():
    """Against the thesis's scenarios and the variant tables of the shipped
    files themselves, read here with tomllib."""
    import tomllib
    from importlib import resources
    r = lyapmj("list", fresh=True)          # (the installed lyapmj, in a process of its own)
    assert r.returncode == 0
    lines = r.stdout.strip().splitlines()
    assert [ln.split()[0] for ln in lines] == THESIS_SCENARIOS
    for ln, name in zip(lines, THESIS_SCENARIOS, strict=True):
        data = tomllib.loads(resources.files("lyapmj.scenarios.builtin").joinpath(f"{name}.toml").read_text())
        variants = [data.get("variant", "thesis"), *data.get("variants", {})]
        assert ln.endswith(f"variants: {', '.join(variants)}]"), ln
        assert data["title"] in ln and data["source"] in ln


def test_run_writes_metrics_per_engine(tmp_path):
    r = lyapmj("run", "arm-wall", "--duration", "0.2", "--out", str(tmp_path / "o"))
    assert r.returncode == 0, r.stderr
    for engine in ("kinematic", "physics"):
        m = json.loads((tmp_path / "o" / engine / "metrics.json").read_text())
        assert REQUIRED <= m.keys()
        assert m["engine"] == engine and m["scenario"] == "arm-wall" and m["variant"] == "thesis"
        assert m["duration"] == 0.2
        assert (PHYSICS_ONLY <= m.keys()) == (engine == "physics")
        # the trajectory carries, per verdict judged along the run, its per-sample violations
        tr = np.load(tmp_path / "o" / engine / "trajectory.npz")
        masks = {k[len("violation_"):]: tr[k] for k in tr.files if k.startswith("violation_")}
        assert set(masks) == {"completed", "V_non_increasing", "contact_free", "keeps_intended_contact"}
        for k, x in masks.items():
            assert x.dtype == bool and x.shape == tr["t"].shape
            assert m["verdicts"][k]["violation_fraction"] == pytest.approx(x.mean())


def test_run_a_variant(tmp_path):
    r = lyapmj("run", "arm-rectangle", "--variant", "thesis-x1x2", "--duration", "0.1", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    m = json.loads((tmp_path / "physics" / "metrics.json").read_text())
    assert m["variant"] == "thesis-x1x2" and m["left_domain"]["time"] == 0.0


def test_run_one_engine_writes_only_that_engine(tmp_path):
    r = lyapmj("run", "arm-wall", "--engine", "kinematic", "--duration", "0.1", "--no-figures", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "kinematic" / "metrics.json").is_file()
    assert not (tmp_path / "physics").exists()


def test_a_run_that_leaves_D_V_still_exits_0_with_the_verdict(tmp_path):
    r = lyapmj("run", "arm-rectangle", "--duration", "0.5", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    m = json.loads((tmp_path / "physics" / "metrics.json").read_text())
    assert m["left_domain"]["term"] == "W17" and m["target_reached"] is False


def test_validate_writes_the_report(tmp_path):
    r = lyapmj("validate", "--duration", "0.1", "--no-search", "--no-figures", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    report = json.loads((tmp_path / "report.json").read_text())
    assert [(m["scenario"], m["variant"], m["engine"]) for m in report] == [
        (n, v, e) for n in scenario.builtin_names() for v in scenario.variant_names(n)
        for e in ("kinematic", "physics")]
    for m in report:
        assert (tmp_path / m["scenario"] / m["variant"] / m["engine"] / "metrics.json").is_file()
    md = (tmp_path / "report.md").read_text()
    for n in scenario.builtin_names():
        assert n in md
    # first the claims matrix (a row per scenario and variant), the long table (a row per run) in the details
    matrix = [ln for ln in md.split("\n## ")[0].splitlines() if ln.startswith("|")]
    table = [ln for ln in md.split("\n## Details")[1].split("\n### ")[0].splitlines() if ln.startswith("|")]
    for rows, n in ((matrix, len(report) // 2), (table, len(report))):
        cells = {len(re.split(r"(?<!\\)\|", ln)) for ln in rows}
        assert len(rows) == 2 + n and len(cells) == 1      # every row as wide as the header
    # the terminal: a line per run, its verdicts as marks, and where the report is
    out = r.stdout.splitlines()
    assert out[-1] == f"wrote {tmp_path / 'report.md'} and {tmp_path / 'report.html'}"
    assert len(out) == len(report) + 2 and out[-2].startswith("(+ holds")
    for line, m in zip(out, report, strict=False):          # (the last two lines: the key, where)
        # physics names its drive: the ideal one but in the real-drives variants
        assert line.split()[:3] == [m["scenario"], m["variant"], f"physics({m['drive']['kind']})"
                                    if m["engine"] == "physics" else m["engine"]]
        assert (m["engine"] != "physics" or (m["drive"]["kind"] == "ideal") == (m["variant"] != "real-drives"))
        marks = dict((w[:-1], w[-1]) for w in line.split()[3:])
        for k, short in ((c.name, c.words.short) for c in claims.BUILTIN):
            v = m["verdicts"][k]
            want = {"holds": "+", "fails": "-", "does not apply": None}.get(v["outcome"]) if \
                v["outcome"] != "not shown" else "?" if v["detail"].startswith("undecided") else "~"
            assert marks.get(short) == want, (line, k)


def test_validate_json_prints_the_reports_rows(tmp_path):
    r = lyapmj("validate", "arm-wall", "--duration", "0.05", "--no-search", "--no-figures", "--json",
               "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout) == json.loads((tmp_path / "report.json").read_text())


@pytest.mark.parametrize("args, says", [
    (["run", "no-such-scenario"], "unknown scenario 'no-such-scenario'"),
    (["run", "arm-wall", "--engine", "warp"], "--engine"),
    (["run", "arm-wall", "--duration", "-1"], "--duration"),
    (["run", "arm-wall", "--duration", "nan"], "--duration"),
    (["run", "missing.toml"], "not found"),
    (["frobnicate"], "invalid choice"),
    (["run", "arm-wall", "--variant", "wheeled"], "variant: 'wheeled'"),
    # a delay longer than the run (once: numpy asked for 44.7 GiB of delay line)
    (["run", "arm-wall", "--engine", "physics", "--duration", "1", "--set", "physics.obs_delay=1000000000"],
     "physics.obs_delay: 1000000000 steps is longer than the run: 1000 steps of 0.001 s in its duration 1"),
    (["run", "arm-wall", "--duration", "0.5", "--set", "physics.act_delay=501"],
     "physics.act_delay: 501 steps is longer than the run: 500 steps"),
    (["run", "arm-wall", "--set", "physics.outside_domain=coast"], "physics.outside_domain: must be one of"),
])
def test_errors_are_one_line_and_write_nothing(tmp_path, capsys, args, says):
    out = tmp_path / "out"
    rc, stdout, stderr = lyapmj_here(capsys, *args, "--out", str(out)) if args[0] == "run" else \
        lyapmj_here(capsys, *args)
    assert rc == 2
    assert stdout == ""
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("lyapmj: error:") and says in lines[0], stderr
    assert not out.exists()


def test_unwritable_output_is_refused(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    r = lyapmj("run", "arm-wall", "--duration", "0.1", "--out", str(blocker / "sub"))
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1 and "--out" in r.stderr
    assert blocker.read_text() == "not a folder"


def test_validate_in_parallel_gives_the_same_report(tmp_path):
    for jobs in ("1", "2"):
        r = lyapmj("validate", "--duration", "0.05", "--jobs", jobs, "--no-figures", "--no-search", "--out", str(tmp_path / jobs))
        assert r.returncode == 0, r.stderr
    assert (tmp_path / "1" / "report.json").read_text() == (tmp_path / "2" / "report.json").read_text()


def test_validate_named_scenarios_puts_their_variants_side_by_side(tmp_path):
    r = lyapmj("validate", "arm-moving-obstacle", "--duration", "0.2", "--no-figures", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    report = json.loads((tmp_path / "report.json").read_text())
    assert {m["scenario"] for m in report} == {"arm-moving-obstacle"}
    md = (tmp_path / "report.md").read_text()
    side = md.split("### arm-moving-obstacle: the thesis and whole-body variants side by side")[1].split("\n#")[0]
    rows = [ln for ln in side.splitlines() if ln.startswith("|")]
    assert rows[0].count("whole-body") == 2 and rows[0].count("thesis ") == 2
    # each cell says what the run's own feasibility record says (derived, not copied from an output)
    eq = _cells(next(ln for ln in rows if ln.startswith("| equilibrium in D(V) |")))
    for cell, m in zip(eq, report, strict=True):
        e = m["feasibility"]["equilibrium"]
        assert cell.startswith("yes" if e["bound"] > 0 else "**no**") and f"{e['term']} <= " in cell, cell
    path = _cells(next(ln for ln in rows if ln.startswith("| motion to target in D(V) |")))
    for cell, m in zip(path, report, strict=True):
        p = m["feasibility"]["path"]
        want = ("not searched" if not p["searched"] else "none" if not p["found"] else
                "yes, contact-free" if p["contact_free"] else "in D(V), but **not** contact-free")
        assert cell.startswith(want), (cell, want)
    # the thesis's D(V) (its real-drives variant's too) lets the circle and link 1 into the walls; the
    # whole-body D(V) does not
    assert {m["variant"] for m, c in zip(report, path) if "**not**" in c} == {"thesis", "thesis-x1x2", "real-drives"}
    pairs = [ln for ln in rows if ln.startswith("| min clearance ")]
    assert "link3\\|disc" in " ".join(pairs) and len(pairs) == len(report[0]["min_clearance"])
    bad = lyapmj("validate", "nowhere", "--out", str(tmp_path / "x"))
    assert bad.returncode == 2 and "unknown scenario 'nowhere'" in bad.stderr and not (tmp_path / "x").exists()


def _cells(row):
    """The cells of a Markdown table row after its first (the row's label); "\\|" is not a border."""
    return [c.strip() for c in re.split(r"(?<!\\)\|", row.strip())[2:-1]]


def test_run_a_user_file(tmp_path):
    control = str(Path(__file__).parent / "data" / "positive-control.toml")
    r = lyapmj("run", control, "--duration", "0.2", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    m = json.loads((tmp_path / "kinematic" / "metrics.json").read_text())
    assert m["scenario"] == "positive-control" and m["variant"] == "control"


def test_validate_writes_figures_and_a_report_whose_links_resolve(validated):
    md = (validated / "report.md").read_text()
    links = re.findall(r"\]\(([^)#]+)\)", md)
    assert links and all((validated / link).is_file() for link in links)
    names = {"snapshots_kinematic", "snapshots_physics", "controls", "lyapunov", "margins", "path"}
    pairs = [(n, v) for n in scenario.builtin_names() for v in scenario.variant_names(n)]
    for n, v in pairs:
        figs = validated / n / v / "figures"
        # the force against its limit, where the drive declares one: the real-drives variants
        assert (figs / "torques.png").exists() == (v == "real-drives"), (n, v)
        for stem in names | ({"torques"} if v == "real-drives" else set()):
            assert (figs / f"{stem}.png").stat().st_size > 1000, (n, v, stem)
            assert not (figs / f"{stem}.svg").exists()             # (SVG on request: --svg)
    page = (validated / "report.html").read_text()
    # one side-by-side clearance figure per scenario with a whole-body variant
    side = [n for n in scenario.builtin_names() if "whole-body" in scenario.variant_names(n)]
    for n in side:
        assert (validated / n / "figures" / "clearance_variants.png").stat().st_size > 1000
    # figures linked beside the page, not inside it: every run's figures in its details, its key figure
    # and its video's poster beside the claims, each clearance comparison
    srcs = re.findall(r"<img [^>]*src='([^']+)'", page)
    assert "data:" not in page and all((validated / f).stat().st_size > 1000 for f in srcs)
    assert len(srcs) == (len(names) + 2) * len(pairs) + len(side) + sum(v == "real-drives" for _, v in pairs)
    # each run's video plays in its details, and its poster beside the claims links to it
    videos = re.findall(r"<video [^>]*src='([^']+)'", page)
    hrefs = [h for h in re.findall(r"href='([^'#][^']*)'", page)]
    assert sorted(videos) == sorted(f"{n}/{v}/physics/video.mp4" for n, v in pairs)
    assert sorted(hrefs) == sorted(videos * 2) and all((validated / h).stat().st_size > 0 for h in hrefs)
    posters = re.findall(r"poster='([^']+)'", page)
    assert posters == [v.replace("video.mp4", "video-poster.png") for v in videos]


def test_show_prints_a_file_that_a_user_can_change_and_run(tmp_path):
    r = lyapmj("show", "arm-wall")
    assert r.returncode == 0 and 'scene = "lyapmj:arm3/scene_wall.xml"' in r.stdout
    mine = tmp_path / "elsewhere" / "mine.toml"
    mine.parent.mkdir()
    mine.write_text(r.stdout.replace('name = "arm-wall"', 'name = "my-arm"')
                    .replace("alpha = { theta1_dot = 80, theta2_dot = 80, theta3_dot = 80 }",
                             "alpha = { theta1_dot = 40, theta2_dot = 40, theta3_dot = 40 }"))
    r = lyapmj("run", str(mine), "--duration", "0.2", "--no-figures", "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    m = json.loads((tmp_path / "out" / "physics" / "metrics.json").read_text())
    assert m["scenario"] == "my-arm" and m["completed"]


def test_view_without_a_display_is_one_line(tmp_path):
    import os
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    r = lyapmj("view", "arm-wall", env=env)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "needs a display" in lines[0], r.stderr


def test_a_validation_killed_mid_way_leaves_nothing_that_looks_finished_and_a_rerun_completes(tmp_path):
    """SIGKILL once the first run's files are in place: no report; every
    result file there is whole; the rerun finishes every case."""
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "v"
    args = [sys.executable, "-P", "-m", "lyapmj.cli", "validate", "arm-wall", "arm-rectangle", "dual-arm-bar", "--duration",
            "0.3", "--no-search", "--no-figures", "--jobs", "1", "--quiet", "--out", str(out)]
    p = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    first = out / "arm-wall" / "thesis" / "physics" / "metrics.json"
    deadline = time.time() + 300
    while time.time() < deadline and not first.exists() and p.poll() is None:
        time.sleep(0.005)
    p.send_signal(signal.SIGKILL)
    p.wait()
    assert first.exists()
    assert not any((out / f).exists() for f in ("report.json", "report.md", "report.html"))
    for f in out.rglob("metrics.json"):
        if not any(part.startswith(".") for part in f.relative_to(out).parts):
            json.loads(f.read_text())
    for f in out.rglob("trajectory.npz"):
        if not any(part.startswith(".") for part in f.relative_to(out).parts):
            assert len(np.load(f)["t"]) > 0
    r = subprocess.run(args, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    runs = json.loads((out / "report.json").read_text())
    assert len(runs) == 2 * sum(len(scenario.variant_names(n)) for n in ("arm-wall", "arm-rectangle", "dual-arm-bar"))
    assert not [p for p in out.rglob(".*.partial-*")]           # the killed run's staging cleared


def test_validate_is_a_library_call_the_command_line_makes(tmp_path):
    """validate_study.validate, as a notebook calls it: the report's rows, in the
    report's order, and the same verdicts as `lyapmj validate`."""
    got = validate_study.validate(tmp_path / "lib", ["arm-wall"], duration=0.05, search=False, figures=False)
    assert json.loads((tmp_path / "lib" / "report.json").read_text()) == files.jsonable(got)
    assert [(m["scenario"], m["variant"], m["engine"]) for m in got] == [
        ("arm-wall", v, e) for v in ("thesis", "real-drives") for e in ("kinematic", "physics")]
    r = lyapmj("validate", "arm-wall", "--duration", "0.05", "--no-search", "--no-figures", "--json",
               "--out", str(tmp_path / "cli"))
    assert r.returncode == 0, r.stderr
    assert [m["verdicts"] for m in json.loads(r.stdout)] == [m["verdicts"] for m in files.jsonable(got)]


def test_a_free_arm_with_no_obstacle_runs_with_the_path_search(tmp_path):
    """avoid = [] is a legitimate scenario (a free arm reaching a target):
    the default run, target search included, judges it; with no margin, D(V)
    is everything and V = F decreases to its target."""
    text = (Path(__file__).parent / "data" / "positive-control.toml").read_text()
    start, end = text.index("avoid = ["), text.index("]\n", text.index("avoid = [")) + 2
    free = text[:start] + "avoid = []\n" + text[end:]
    free = free.replace('scene = "../../mjcf/arm3/scene_rectangle.xml"', 'scene = "lyapmj:arm3/scene_rectangle.xml"')
    f = tmp_path / "free.toml"
    f.write_text(free.replace("duration = 20.0", "duration = 0.5"))      # too short to arrive: the search runs
    r = lyapmj("run", str(f), "--no-figures", "--out", str(tmp_path / "out"))
    assert r.returncode == 0, r.stderr
    m = json.loads((tmp_path / "out" / "kinematic" / "metrics.json").read_text())
    assert m["min_margin"] == {} and m["verdicts"]["completed"]["outcome"] == "holds"
    assert m["verdicts"]["V_non_increasing"]["outcome"] == "holds"
    assert not m["target_reached"] and m["feasibility"]["path"]["found"]


def test_svg_on_request_beside_every_png(tmp_path):
    r = lyapmj("run", "arm-wall", "--duration", "0.05", "--no-search", "--svg", "--out", str(tmp_path / "a"))
    assert r.returncode == 0, r.stderr
    pngs = sorted(p.stem for p in (tmp_path / "a" / "figures").glob("*.png"))
    assert pngs and sorted(p.stem for p in (tmp_path / "a" / "figures").glob("*.svg")) == pngs
    assert all(p.read_text().lstrip().startswith("<?xml") for p in (tmp_path / "a" / "figures").glob("*.svg"))
