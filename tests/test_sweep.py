"""Sweeps: the grid and the sample, a row equal to `lyapmj run --set`, the
table the same for any jobs and chunking, resuming, and bad input refused
before anything is written."""

import copy
import json
import os

import numpy as np
import pyarrow.parquet as pq
import pytest
from helpers import lyapmj, lyapmj_here

from lyapmj import ArgumentError
from lyapmj.studies import experiment, sweep
from lyapmj.scenarios import scenario
from lyapmj.claims import registry as claims
from lyapmj.judge import rates


def _spec(**kw):
    base = dict(scenario="arm-wall", vary=(sweep.parse_axis("gains.alpha.theta1_dot=20:80:3", "--vary"),
                                          sweep.parse_axis("initial.q.theta1=0.9:1.1:2", "--vary")),
                duration=0.1)
    return sweep.Spec(**(base | kw))


def test_the_grid_is_the_product_of_its_axes_last_fastest():
    s = _spec()
    pts = [s.point(i) for i in range(s.n_runs)]
    assert s.n_runs == 6 and pts[0] == {"gains.alpha.theta1_dot": 20.0, "initial.q.theta1": 0.9}
    assert [p["initial.q.theta1"] for p in pts] == [0.9, 1.1] * 3
    assert [p["gains.alpha.theta1_dot"] for p in pts] == [20.0, 20.0, 50.0, 50.0, 80.0, 80.0]


def test_the_sample_depends_on_the_seed_alone():
    ax = (sweep.parse_axis("initial.q.theta1=0.9:1.1", "--sample"),)
    a = sweep.Spec("arm-wall", sample=ax, samples=50, seed=3)
    b = sweep.Spec("arm-wall", sample=ax, samples=50, seed=4)
    pa = [a.point(i) for i in range(50)]
    assert pa == [a.point(i) for i in reversed(range(50))][::-1]          # any order of asking
    assert all(0.9 <= p["initial.q.theta1"] <= 1.1 for p in pa)
    assert pa != [b.point(i) for i in range(50)]
    grid = sweep.Spec("arm-wall", vary=_spec().vary[:1], sample=ax, samples=4, seed=3)
    assert grid.n_runs == 12 and grid.point(5)["initial.q.theta1"] == pa[1]["initial.q.theta1"]


def test_the_table_is_the_same_for_any_jobs_and_chunking_stepped_alone_or_in_a_batch(tmp_path):
    s = _spec()
    tables = [pq.read_table(sweep.run(s, tmp_path / f"{j}-{c}-{b}", jobs=j, chunk_size=c, batch=b))
              for j, c, b in ((1, 6, False), (2, 1, False), (2, 4, False), (1, 6, True), (2, 4, True))]
    assert tables[0].num_rows == 6 and tables[0]["run"].to_pylist() == list(range(6))
    assert all(t.equals(tables[0]) for t in tables[1:])
    man = json.loads((tmp_path / "2-4-False" / "sweep.json").read_text())
    assert man["runs"] == 6 and man["chunks"] == 2 and man["spec"]["vary"][0]["path"] == "gains.alpha.theta1_dot"
    assert {"lyapmj", "mujoco", "numpy"} <= set(man["versions"])


@pytest.mark.parametrize("name, variant, axis", [
    ("arm-wall", None, "gains.alpha.theta2_dot=40:120:2"),                    # an arm
    ("dual-arm-bar", "cooperative", "gains.alpha.arm1_theta1_dot=80:120:2"),   # the closed chain
    ("diffdrive-1", "thesis", "target.position[0]=2.5:3:2"),                  # the planar base
    ("carlike-1", "wheeled", "gains.alpha.theta1_dot=50:100:2"),              # wheels
    ("arm-wall", None, "physics.act_delay=0:8:2"),                            # a delay line, in whole steps
])
def test_a_row_is_the_run_with_those_values_set(tmp_path, name, variant, axis):
    s = sweep.Spec(name, variant, vary=(sweep.parse_axis(axis, "--vary"),), engine="both", duration=0.1)
    rows = pq.read_table(sweep.run(s, tmp_path, chunk_size=1)).to_pylist()
    i = int(np.random.default_rng(len(name)).integers(s.n_runs))
    res = experiment.run(scenario.load(name, variant, changes=s.point(i)), duration=0.1, search=False)
    assert len(rows) == 2 * s.n_runs and [r["run"] for r in rows] == [k for k in range(s.n_runs) for _ in "ab"]
    mine = [r for r in rows if r["run"] == i]
    assert [r["engine"] for r in mine] == ["kinematic", "physics"]
    for r in mine:
        m = res.metrics[r["engine"]]
        assert r["final_error"] == m["final_error"] and r["time_end"] == m["time_end"]
        assert all(r[k] == m["verdicts"][k]["ok"] for k in sweep.VERDICT_COLUMNS)
        for k in (c.name for c in claims.BUILTIN if c.along):
            v = m["verdicts"][k]
            assert (r[f"{k}_first_violation"], r[f"{k}_violation_fraction"]) == (v["first_violation"],
                                                                                v["violation_fraction"])


def test_the_command_line_run_set_gives_the_row(tmp_path):
    s = _spec(vary=(sweep.parse_axis("gains.alpha.theta1_dot=20:80:2", "--vary"),))
    row = pq.read_table(sweep.run(s, tmp_path / "sw")).to_pylist()[1]
    r = lyapmj("run", "arm-wall", "--set", "gains.alpha.theta1_dot=80", "--engine", "physics", "--duration", "0.1",
               "--no-figures", "--no-search", "--out", str(tmp_path / "run"))
    assert r.returncode == 0, r.stderr
    m = json.loads((tmp_path / "run" / "physics" / "metrics.json").read_text())
    assert m["changes"] == {"gains.alpha.theta1_dot": 80} and m["final_error"] == row["final_error"]


def test_resume_runs_only_what_is_missing_and_checks_the_spec(tmp_path):
    s = _spec()
    table = pq.read_table(sweep.run(s, tmp_path, chunk_size=2))
    chunks = sorted((tmp_path / "chunks").iterdir())
    kept = {p: p.stat().st_mtime_ns for p in chunks[1:]}
    chunks[0].unlink()                                  # an interrupted sweep: one chunk never written
    with pytest.raises(ArgumentError, match="holds a sweep already"):
        sweep.run(s, tmp_path, chunk_size=2)
    assert pq.read_table(sweep.run(s, tmp_path, chunk_size=2, resume=True)).equals(table)
    assert all(p.stat().st_mtime_ns == t for p, t in kept.items())          # complete chunks untouched
    with pytest.raises(ArgumentError, match=r"^--resume: .*differs in spec: duration was 0.1, now 0.2"):
        sweep.run(_spec(duration=0.2), tmp_path, chunk_size=2, resume=True)


def test_a_start_outside_D_V_is_a_row_not_an_error(tmp_path):
    s = sweep.Spec("arm-rectangle", "thesis-x1x2", vary=(sweep.parse_axis("gains.alpha.theta1_dot=1:2:2", "--vary"),),
                   engine="both", duration=0.05)
    rows = pq.read_table(sweep.run(s, tmp_path)).to_pylist()
    assert len(rows) == 4 and all(r["outside_domain_at_start"] and r["left_domain_term"] == "W17" for r in rows)


@pytest.mark.parametrize("args, says", [
    (["--vary", "gains.alpha.nope=1:2:3"], "gains.alpha.nope: the scenario has no 'nope'"),
    (["--vary", "gains.alpha.theta1_dot=2:1:3"], "--vary gains.alpha.theta1_dot: LO 2 > HI 1"),
    (["--vary", "gains.alpha.theta1_dot=1:2:0"], "--vary gains.alpha.theta1_dot: N must be >= 1"),
    (["--vary", "gains.alpha.theta1_dot=1:2"], "--vary: expected PATH=LO:HI:N"),
    (["--sample", "gains.alpha.theta1_dot=1:2"], "--samples: a --sample axis needs --samples N >= 1"),
    ([], "--vary: give at least one --vary or --sample axis"),
    (["--vary", "physics.drive.torque_limit=10:100:3", "--engine", "kinematic"],
     "physics.drive.torque_limit: a physics axis: not with --engine kinematic"),
    (["--vary", "gains.alpha.theta1_dot=1:2:100000", "--vary", "gains.alpha.theta2_dot=1:2:100000"],
     "--vary: 10,000,000,000 runs"),
    (["--sample", "gains.alpha.theta1_dot=1:2", "--samples", "2", "--seed", "-1"], "--seed: must be >= 0, got '-1'"),
    (["--vary", "gains.alpha.theta1_dot=1:2:1"], "--vary gains.alpha.theta1_dot: N = 1 runs one value: give it as "
                                                 "LO = HI (gains.alpha.theta1_dot=1:1:1), or N >= 2 to reach HI 2"),
])
def test_bad_sweeps_are_one_line_and_write_nothing(tmp_path, capsys, args, says):
    out = tmp_path / "out"
    rc, stdout, stderr = lyapmj_here(capsys, "sweep", "arm-wall", *args, "--out", str(out))
    assert rc == 2 and stdout == ""
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0] == f"lyapmj: error: {lines[0][len('lyapmj: error: '):]}" and says in lines[0]
    assert not out.exists()


def test_a_delay_longer_than_the_run_is_a_refused_row_not_the_sweeps_end(tmp_path):
    """1000 steps in the run: a delay of 500 runs, one of 1500 is refused
    with its reason, alone and in a batch alike."""
    spec = sweep.Spec("arm-wall", vary=(sweep.parse_axis("physics.obs_delay=500:1500:2", "--vary"),), duration=1.0)
    for batch in (False, True):
        rows = sweep.run_chunk(spec, 0, 2, batch=batch)
        assert [r["refused"] is None for r in rows] == [True, False], batch
        assert "physics.obs_delay: 1500 steps is longer than the run: 1000 steps" in rows[1]["refused"]


def test_a_sweep_whose_every_run_is_refused_says_so_with_status_2(tmp_path):
    r = lyapmj("sweep", "arm-wall", "--vary", "controller.kind=0:1:2", "--duration", "0.05", "--no-figures",
               "--out", str(tmp_path / "out"))
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("lyapmj: error: sweep: no run could be built"), r.stderr
    assert "controller.kind" in lines[0]
    # one axis value of N = 1 given as LO = HI runs it
    r = lyapmj("sweep", "arm-wall", "--vary", "gains.alpha.theta1_dot=7:7:1", "--duration", "0.05", "--no-figures",
               "--out", str(tmp_path / "one"))
    assert r.returncode == 0 and "physics: 1 runs" in r.stdout, r.stderr


def test_a_sweep_from_the_command_line_writes_its_files(tmp_path):
    r = lyapmj("sweep", "arm-wall", "--vary", "initial.q.theta1=0.9:1.1:2", "--duration", "0.05",
               "--jobs", "1", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    assert "physics: 2 runs" in r.stdout and (tmp_path / "table.parquet").is_file()
    mode = (tmp_path / "table.parquet").stat().st_mode & 0o777
    um = os.umask(0)
    os.umask(um)
    assert mode == 0o666 & ~um


def test_the_report_counts_every_run_once_and_its_links_resolve(tmp_path):
    import re
    from lyapmj.output import sweep_report
    s = sweep.Spec("arm-rectangle", vary=(sweep.parse_axis("initial.q.theta1=0.8:1.3:3", "--vary"),
                                          sweep.parse_axis("initial.q.theta2=-2.2:-1.9:2", "--vary")),
                   engine="both", duration=0.1)
    table = sweep.run(s, tmp_path)
    files = sweep_report.write(tmp_path, table)
    rows = pq.read_table(table).to_pylist()
    md = (tmp_path / "report.md").read_text()
    for e in ("kinematic", "physics"):
        counts = [sum(sweep_report.outcome(r) == o for r in rows if r["engine"] == e) for o in sweep_report.OUTCOMES]
        line = next(ln for ln in md.splitlines() if ln.startswith(f"| {e} |"))
        assert line.split(" | ")[1:1 + len(counts)] == [str(c) for c in counts] and sum(counts) == 6
    links = re.findall(r"\]\(([^)]+)\)", md)
    assert len(links) == 2 + 2 * 3 and all((tmp_path / f).is_file() for f in links)
    assert all(f.is_file() for f in files)
    page = (tmp_path / "report.html").read_text()
    assert page.count("data:image/png;base64,") == len(links)


def test_wilson_intervals_are_the_textbook_ones():
    from lyapmj.judge.rates import wilson
    lo, hi = wilson(0, 7)
    assert lo == 0.0 and hi == pytest.approx(1.959964 ** 2 / (7 + 1.959964 ** 2), rel=1e-6)
    z, n, p = 1.959964, 10, 0.5                     # Wilson (1927): centre and half-width
    c = (p + z * z / (2 * n)) / (1 + z * z / n)
    h = z / (1 + z * z / n) * (p * (1 - p) / n + z * z / (4 * n * n)) ** 0.5
    assert wilson(5, 10) == pytest.approx((c - h, c + h), rel=1e-6)


def test_a_sweep_on_a_dask_cluster_gives_the_local_table(tmp_path):
    import distributed                              # part of the test extra
    s = _spec()
    local = pq.read_table(sweep.run(s, tmp_path / "local", chunk_size=2))
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        remote = pq.read_table(sweep.run(s, tmp_path / "dask", chunk_size=2, dask=cl.scheduler_address))
    assert remote.equals(local)


def test_a_killed_sweep_leaves_complete_chunks_and_resumes_to_the_same_table(tmp_path):
    """SIGKILL mid-sweep (no chance to clean up): what is left are whole chunk
    files, and --resume finishes the table a sweep run at once gives."""
    import signal
    import subprocess
    import sys
    import time
    args = [sys.executable, "-P", "-m", "lyapmj.cli", "sweep", "arm-wall", "--vary", "gains.alpha.theta1_dot=20:120:12",
            "--duration", "0.5", "--jobs", "1", "--chunk-size", "1", "--no-figures", "--quiet"]
    p = subprocess.Popen(args + ["--out", str(tmp_path / "killed")], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    chunks = tmp_path / "killed" / "chunks"
    deadline = time.time() + 120
    while time.time() < deadline and len(list(chunks.glob("chunk-*.parquet"))) < 3:
        time.sleep(0.02)
    p.send_signal(signal.SIGKILL)
    p.wait()
    done = sorted(chunks.glob("chunk-*.parquet"))
    assert 3 <= len(done) < 12 and all(pq.read_table(f).num_rows == 1 for f in done)
    assert not (tmp_path / "killed" / "table.parquet").exists()
    r = subprocess.run(args + ["--out", str(tmp_path / "killed"), "--resume"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    full = subprocess.run(args + ["--out", str(tmp_path / "full")], capture_output=True, text=True)
    assert full.returncode == 0, full.stderr
    assert pq.read_table(tmp_path / "killed" / "table.parquet").equals(pq.read_table(tmp_path / "full" / "table.parquet"))


def test_a_changed_value_leaves_the_parsed_file_as_read():
    """set_path copies only what lies along the path: the parsed file, and
    the scenario built from the copy, leave everything else as read."""
    data = scenario.read_dict("arm-rectangle")
    before = copy.deepcopy(data)
    for path, value in (("gains.alpha.theta1_dot", 40.0), ("avoid.W17.beta", 2e-6), ("avoid[3].beta", 0.02), ("initial.q.theta1", 1.0),
                        ("physics.drive", {"kind": "servo", "torque_limit": 100.0}), ("target.position[0]", 2.1)):
        out = scenario.set_path(data, path, value)
        built = copy.deepcopy(out)
        assert scenario.get_path(out, path) == value and scenario.get_path(data, path) != value
        scenario.from_dict(out)
        assert data == before and out == built                # nothing read was written to
        scenario.set_path(out, path, scenario.get_path(before, path))
        assert out == built


def test_a_scene_is_rebound_only_where_nothing_it_was_built_from_changed():
    from lyapmj import physics
    s = scenario.load("arm-wall")
    scene = physics.Scene(s)
    other = scenario.load("arm-wall", changes={"gains.alpha.theta1_dot": 40, "initial.q.theta1": 1.0})
    again = scene.rebound(other)
    assert again.scenario is other and again.model is scene.model
    np.testing.assert_array_equal(physics.simulate(other, 0.1, again).q, physics.simulate(other, 0.1).q)
    # a Scene maps names; a link's length is the scenario's, not the model's: the same Scene
    longer = scenario.load("arm-wall", changes={"robot[0].links[0]": 2.9})
    np.testing.assert_array_equal(physics.simulate(longer, 0.1, scene.rebound(longer)).q,
                                  physics.simulate(longer, 0.1).q)
    for other in (scenario.load("arm-wall", changes={"physics.drive.kind": "servo", "physics.drive.torque_limit": 10}), scenario.load("arm-rectangle")):
        with pytest.raises(ValueError, match="rebound"):
            scene.rebound(other)


def test_a_file_keeps_its_sweep_in_a_sweep_table(tmp_path):
    text = scenario.show("arm-wall") + """
[sweep]
vary = ["gains.alpha.theta1_dot=40:80:2"]
duration = 0.05
set = { "gains.alpha.theta2_dot" = 70 }
"""
    (tmp_path / "mine.toml").write_text(text)
    assert scenario.load(tmp_path / "mine.toml").name == "arm-wall"      # the scenario itself ignores it
    r = lyapmj("sweep", str(tmp_path / "mine.toml"), "--jobs", "1", "--no-figures", "--out", str(tmp_path / "out"))
    assert r.returncode == 0, r.stderr
    rows = pq.read_table(tmp_path / "out" / "table.parquet").to_pylist()
    assert [r["gains.alpha.theta1_dot"] for r in rows] == [40.0, 80.0]
    assert all(r["gains.alpha.theta2_dot"] == 70 and r["time_end"] == pytest.approx(0.05) for r in rows)
    (tmp_path / "bad.toml").write_text(text.replace("duration = 0.05", "colour = 1"))
    bad = lyapmj("sweep", str(tmp_path / "bad.toml"), "--out", str(tmp_path / "bad"))
    assert bad.returncode == 2 and "sweep.colour: unknown key" in bad.stderr and not (tmp_path / "bad").exists()


def test_the_failure_rate_of_each_claim_counts_the_runs_it_was_decided_in():
    """Ten runs: contact-free failed in 3 of them, with 20 % of their samples
    in violation each; stays upright decided in none (an arm)."""
    from lyapmj.output import sweep_report
    rows = [{k: None for k in claims.NAMES} | {"contact_free": i >= 3,
                                                   "contact_free_violation_fraction": 0.2 if i < 3 else 0.0,
                                                   "completed": True, "completed_violation_fraction": 0.0}
            for i in range(10)]
    got = {f["verdict"]: f for f in sweep_report.failure_rates(rows)}
    assert set(got) == {"completed", "contact_free"}
    cf = got["contact_free"]
    assert (cf["runs"], cf["failed"], cf["rate"]) == (10, 3, 0.3)
    assert (cf["low"], cf["high"]) == rates.wilson(3, 10)
    assert cf["violation_fraction_mean"] == pytest.approx(0.06)
    assert got["completed"]["failed"] == 0 and got["completed"]["low"] == 0.0


def test_a_worker_killed_mid_sweep_has_its_chunk_run_again_once(tmp_path):
    """A Dask worker dies while running chunk 1: the scheduler runs that chunk
    again elsewhere, the table equals the sweep run locally, and no run has a
    row twice."""
    import distributed
    from distributed.diagnostics.plugin import WorkerPlugin

    class KillOnce(WorkerPlugin):
        """Kills its worker's process (no clean-up, as SIGKILL or a lost
        machine would) when the task of chunk ``chunk`` starts executing
        there, once across the cluster (the marker file says it did)."""

        def __init__(self, chunk, marker):
            self.chunk, self.marker = chunk, str(marker)

        def transition(self, key, start, finish, **kw):
            if finish == "executing" and str(key).endswith(f"chunk-{self.chunk:05d}"):
                try:
                    os.close(os.open(self.marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
                except FileExistsError:
                    return
                os._exit(1)

    s = _spec()
    local = pq.read_table(sweep.run(s, tmp_path / "local", chunk_size=2))
    marker = tmp_path / "killed"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cl, distributed.Client(cl) as client:
        client.register_plugin(KillOnce(1, marker))
        remote = pq.read_table(sweep.run(s, tmp_path / "dask", chunk_size=2, dask=cl.scheduler_address))
    assert marker.exists()                              # a worker did die on chunk 1
    assert remote["run"].to_pylist() == local["run"].to_pylist() == sorted(local["run"].to_pylist())
    assert remote.num_rows == s.n_runs and remote.equals(local)
