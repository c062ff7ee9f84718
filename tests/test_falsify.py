"""The falsifier (lyapmj falsify): it brackets the boundary of a claim along
an axis as bisection does, on several axes it finds the least failing change
of a known boundary, its counterexample replays to the same failure, and a
bad request is one line, status 2, nothing written."""

import json

import numpy as np
import pyarrow.parquet as pq
import pytest
from helpers import lyapmj, lyapmj_here

from lyapmj.studies import falsify

KICK = 'disturbance=[{on = "action", shape = "impulse", coords = ["v"], amplitude = 0, start = 1.0, duration = 0.1}]'


def _search(threshold, lo=0.0, hi=1.0, budget=12, path="gains.alpha.theta1_dot", outcome=None):
    """A search whose claim holds exactly below ``threshold`` and fails from
    it (no run); ``outcome``, where given, decides instead (x -> outcome)."""
    s = falsify.Search("arm-wall", None, "contact_free", falsify.parse_axis(f"{path}={lo}:{hi}"), budget=budget)

    def judge(search, spec, x, history):
        below = bool(x < threshold) if lo <= hi else bool(x > threshold)
        o = outcome(x) if outcome else "holds" if below else "fails"
        history.append({"run": len(history), "value": x, "outcome": o, "holds": {"holds": True, "fails": False}.get(o),
                        "change": abs(x - lo), "left_domain_term": "W5" if o == "not shown" else None,
                        "left_domain_time": 0.5})
        return o
    return s, judge


@pytest.mark.parametrize("threshold", [0.013, 0.37, 0.5, 0.9871])
def test_the_search_brackets_the_boundary_within_its_budget(monkeypatch, threshold):
    s, judge = _search(threshold)
    monkeypatch.setattr(falsify, "_judge", judge)
    res = falsify.run(s)
    assert res["found"] and res["runs"] == s.budget
    assert res["holds_up_to"] < threshold <= res["fails_at"]
    # LO, HI, a scan of (budget - 2) // 3 points, then halving: the bracket shrinks as bisection does
    scan = (s.budget - 2) // 3
    assert res["fails_at"] - res["holds_up_to"] <= (1 / (scan + 1)) / 2 ** (s.budget - 2 - scan) * (1 + 1e-9)


def test_the_search_goes_towards_negative_values_and_spends_its_budget_where_none_is_found(monkeypatch):
    s, judge = _search(-0.6, lo=0.0, hi=-1.0)
    monkeypatch.setattr(falsify, "_judge", judge)
    res = falsify.run(s)
    assert res["fails_at"] <= -0.6 < res["holds_up_to"]
    s, judge = _search(2.0)
    monkeypatch.setattr(falsify, "_judge", judge)
    res = falsify.run(s)
    assert not res["found"] and res["runs"] == s.budget and res["holds_up_to"] == 1.0
    assert "up to 1, the largest value tried" in falsify.sentence(res)


def test_a_failure_narrower_than_the_scans_step_is_found_in_the_rest_of_the_budget(monkeypatch):
    """The claim fails only on [0.55, 0.6], between two of the scan's values
    (k / 13), and holds at HI: the budget goes on halving the gaps nearest LO
    first, and finds it."""
    s, judge = _search(0.0, budget=40, outcome=lambda x: "fails" if 0.55 <= x <= 0.6 else "holds")
    monkeypatch.setattr(falsify, "_judge", judge)
    res = falsify.run(s)
    assert res["found"] and 0.55 <= res["fails_at"] <= 0.6 and res["holds_up_to"] < 0.55


def test_runs_that_end_early_are_a_finding_of_their_own_never_a_pass(monkeypatch):
    """Not shown from 0.3 on (the run ends early), failing from 0.7: the
    counterexample is the real break; the runs not shown are reported from
    the least change tried at which they begin, and hold nothing up."""
    s, judge = _search(0.0, budget=30, outcome=lambda x: "holds" if x < 0.3 else "not shown" if x < 0.7 else "fails")
    monkeypatch.setattr(falsify, "_judge", judge)
    res = falsify.run(s)
    assert res["found"] and 0.7 <= res["fails_at"] < 0.71 and res["holds_up_to"] < 0.3
    ns = res["not_shown_from"]
    assert 0.3 <= ns["at"] < 0.31 and ns["runs"] == res["outcomes"]["not shown"] > 0
    assert "leaving D(V) (W5), before contact_free can be judged" in falsify.sentence(res)
    # never failing: no counterexample, and the finding says from where the runs end early
    s, judge = _search(0.0, budget=20, outcome=lambda x: "holds" if x < 0.25 else "not shown")
    monkeypatch.setattr(falsify, "_judge", judge)
    res = falsify.run(s)
    assert not res["found"] and res["runs"] == 20 and res["holds_up_to"] < 0.25 <= res["not_shown_from"]["at"]
    assert falsify.sentence(res).startswith("no failure of contact_free found in 20 runs; it holds up to")


def test_runs_refused_or_not_applying_hold_nothing_up(monkeypatch):
    """Refused past 0.5 and never failing: the claim held up to the last
    value before them, not up to HI, and the sentence counts them."""
    s, judge = _search(0.0, budget=12, outcome=lambda x: "holds" if x < 0.5 else "refused")
    monkeypatch.setattr(falsify, "_judge", judge)
    res = falsify.run(s)
    assert not res["found"] and res["holds_up_to"] < 0.5 and res["outcomes"]["refused"] > 0
    said = falsify.sentence(res)
    assert said.startswith(f"no failure of contact_free found in {res['runs']} runs; it holds up to") and \
        f"({res['outcomes']['refused']} refused)" in said and "survives" not in said


@pytest.mark.parametrize("at_lo, says", [("not shown", "before contact_free can be judged"),
                                         ("does not apply", "contact_free does not apply to arm-wall at LO")])
def test_a_lo_that_shows_nothing_is_refused(monkeypatch, at_lo, says):
    from lyapmj.errors import ArgumentError
    s, judge = _search(0.0, outcome=lambda x: at_lo)
    monkeypatch.setattr(falsify, "_judge", judge)
    with pytest.raises(ArgumentError, match=says):
        falsify.run(s)


def test_a_lo_whose_run_cannot_be_built_is_refused_with_its_reason(tmp_path):
    """A delay at LO longer than the run (1000 steps): the run is refused, its
    reason said, status 2, nothing written."""
    r = lyapmj("falsify", "arm-wall", "--claim", "contact_free", "--vary", "physics.obs_delay=2000:0",
               "--duration", "1", "--out", str(tmp_path / "f"))
    assert r.returncode == 2 and not (tmp_path / "f").exists(), r.stderr
    assert "at LO (physics.obs_delay = 2000) no run can be built: physics.obs_delay: 2000 steps is longer than " \
           "the run: 1000 steps" in r.stderr


def test_a_claim_that_fails_at_lo_is_its_own_counterexample(monkeypatch):
    s, judge = _search(-1.0)
    monkeypatch.setattr(falsify, "_judge", judge)
    res = falsify.run(s)
    assert res["found"] and res["holds_up_to"] is None and res["fails_at"] == 0.0 and res["runs"] == 1


def test_the_issues_delay_search_spends_its_budget_and_reports_the_runs_that_end_early(tmp_path):
    """From one step of observation delay on, arm-wall leaves D(V) at t = 0.57:
    contact_free is not shown there, so nothing survives and nothing is a
    counterexample; braking past the exit (physics.outside_domain), the arm
    is judged over the whole run and a delay breaks the claim."""
    args = ["falsify", "arm-wall", "--claim", "contact_free", "--vary", "physics.obs_delay=0:300", "--budget", "40",
            "--duration", "2"]
    r = lyapmj(*args, "--out", str(tmp_path / "stop"))
    assert r.returncode == 0, r.stderr
    res = json.loads((tmp_path / "stop" / "falsify.json").read_text())
    assert not res["found"] and res["runs"] == 40 and res["not_shown_from"]["at"] == 1.0
    assert "from physics.obs_delay = 1 the run ends at t = 0.572, leaving D(V) (W5)" in r.stdout
    assert not (tmp_path / "stop" / "counterexample.toml").exists()
    r = lyapmj(*args, "--set", "physics.outside_domain=brake", "--out", str(tmp_path / "brake"))
    assert r.returncode == 0, r.stderr
    res = json.loads((tmp_path / "brake" / "falsify.json").read_text())
    assert res["found"] and (res["holds_up_to"], res["fails_at"]) == (22, 23)      # as docs/commands.md says
    assert (tmp_path / "brake" / "counterexample.toml").exists()


def test_a_falsification_finds_a_kick_that_breaks_reaching_and_its_file_replays_it(tmp_path):
    out = tmp_path / "f"
    r = lyapmj("falsify", "carlike-1", "--claim", "reaches_target", "--set", KICK, "--vary",
               "disturbance[0].amplitude=0:100000", "--duration", "6", "--budget", "9", "--out", str(out))
    assert r.returncode == 0, r.stderr
    res = json.loads((out / "falsify.json").read_text())
    hist = pq.read_table(out / "history.parquet").to_pylist()
    assert res["found"] and len(hist) == res["runs"] <= 9
    assert {h["value"]: h["holds"] for h in hist}[res["holds_up_to"]] is True
    assert {h["value"]: h["holds"] for h in hist}[res["fails_at"]] is False
    assert "breaks it" in r.stdout and (out / "report.md").read_text().count("| ") >= len(hist)
    rerun = lyapmj("run", str(out / "counterexample.toml"), "--engine", "physics", "--no-figures", "--out",
                   str(tmp_path / "replay"))
    assert rerun.returncode == 0, rerun.stderr
    m = json.loads((tmp_path / "replay" / "physics" / "metrics.json").read_text())
    assert m["verdicts"]["reaches_target"]["ok"] is False
    assert m["final_error"] == [h for h in hist if h["value"] == res["fails_at"]][0]["final_error"]


def test_a_whole_axis_is_searched_in_whole_steps(monkeypatch):
    s = falsify.Search("arm-wall", None, "contact_free", falsify.parse_axis("physics.act_delay=0:40"), budget=20)

    def judge(search, spec, x, history):
        assert x == int(x)
        o = "holds" if x < 13 else "fails"
        history.append({"run": len(history), "value": x, "outcome": o, "holds": x < 13})
        return o
    monkeypatch.setattr(falsify, "_judge", judge)
    res = falsify.run(s)
    assert (res["holds_up_to"], res["fails_at"]) == (12, 13)


@pytest.mark.parametrize("args, says", [
    (["--claim", "survives", "--vary", "gains.alpha.theta1_dot=1:100"], "--claim: 'survives' is not a claim of this scenario"),
    (["--claim", "contact_free", "--vary", "gains.alpha.omega=1:100"], "gains.alpha.omega"),
    (["--claim", "contact_free", "--vary", "gains.alpha.theta1_dot=1:100", "--vary", "gains.alpha.theta1_dot=0:1"],
     "--vary: an axis is given twice"),
    (["--claim", "contact_free", "--vary", "gains.alpha.theta1_dot=1:1"], "--vary gains.alpha.theta1_dot: LO equals HI"),
    (["--claim", "contact_free", "--vary", "gains.alpha.theta1_dot=1:100", "--vary", "initial.q.theta1=0:1",
      "--budget", "7"], "--budget: at least 8 runs for 2 axes"),
    (["--claim", "contact_free", "--vary", "gains.alpha.theta1_dot=1:100", "--vary", "initial.q.theta1=0:1",
      "--norm", "3"], "--norm: one of 1, 2, inf, got '3'"),
    (["--claim", "contact_free", "--vary", "gains.alpha.theta1_dot=1:100", "--vary", "initial.q.theta9=0:1"],
     "initial.q.theta9"),
    (["--claim", "contact_free", "--vary", "gains.alpha.theta1_dot=1:100", "--budget", "2"], "--budget: at least 3"),
    (["--claim", "contact_free", "--vary", "gains.alpha.theta1_dot=1"], "expected PATH=LO:HI"),
    (["--claim", "contact_free", "--vary", "gains.alpha.theta1_dot=nan:1"], "--vary gains.alpha.theta1_dot LO: must be finite"),
    (["--claim", "contact_free", "--vary", "gains.alpha.theta1_dot=1:100", "--vary", "initial.q.theta1=0:1",
      "--seed", "-3"], "--seed: must be >= 0"),
])
def test_a_bad_falsification_is_one_line_and_writes_nothing(tmp_path, capsys, args, says):
    rc, _, stderr = lyapmj_here(capsys, "falsify", "arm-wall", *args, "--out", str(tmp_path / "f"))
    assert rc == 2 and says in stderr and len(stderr.strip().splitlines()) == 1, stderr
    assert not (tmp_path / "f").exists()



def test_the_scan_in_processes_gives_the_same_search(tmp_path):
    runs = {}
    for jobs in (1, 2):
        out = tmp_path / f"j{jobs}"
        r = lyapmj("falsify", "carlike-1", "--claim", "reaches_target", "--set", KICK, "--vary",
                   "disturbance[0].amplitude=0:100000", "--duration", "3", "--budget", "8", "--jobs", str(jobs),
                   "--out", str(out))
        assert r.returncode == 0, r.stderr
        runs[jobs] = (json.loads((out / "falsify.json").read_text()), pq.read_table(out / "history.parquet"))
    assert runs[1][0] == runs[2][0]
    assert runs[1][1].equals(runs[2][1])


# ----------------------------------------------------------- several axes ----
def _line(a, b, budget=40, seed=0, norm="2"):
    """A two-axis search whose claim fails exactly beyond the line z1 / a +
    z2 / b = 1 in the scaled box, its margin the scaled distance before it
    (no run): the least failing change is the line's distance from LO,
    a b / sqrt(a^2 + b^2)."""
    axes = (falsify.parse_axis("gains.alpha.theta1_dot=10:20"), falsify.parse_axis("initial.q.theta1=0:-1"))
    s = falsify.Search("arm-wall", None, "contact_free", axes, budget=budget, seed=seed, norm=norm)

    def row(search, spec, point):
        z = [(p - ax.lo) / (ax.hi - ax.lo) for ax, p in zip(search.axes, point)]
        m = 1 - z[0] / a - z[1] / b
        return {"contact_free": bool(m >= 0), "contact_free_margin": float(m),
                "contact_free_outcome": "holds" if m >= 0 else "fails"}
    return s, row


@pytest.mark.parametrize("a, b", [(0.3, 0.8), (0.6, 0.6), (0.9, 0.25)])
def test_on_several_axes_the_optimiser_brackets_the_least_change_that_fails(monkeypatch, a, b):
    s, row = _line(a, b)
    monkeypatch.setattr(falsify, "_row", row)
    res = falsify.run(s)
    assert res["found"] and res["runs"] == s.budget
    assert set(res["fails_at"]) == {"gains.alpha.theta1_dot", "initial.q.theta1"}
    # the bracket lies on one ray: the point that held holds, the one that failed fails
    assert row(s, None, tuple(res["holds_up_to"].values()))["contact_free"] is True
    assert row(s, None, tuple(res["fails_at"].values()))["contact_free"] is False
    least = a * b / np.hypot(a, b)
    assert least <= res["change_fails"] <= least + 0.1 and res["change_holds"] < res["change_fails"]
    again = falsify.run(falsify.Search(**{**s.__dict__, "rows": {}}))
    assert [h["change"] for h in again["history"]] == [h["change"] for h in res["history"]]   # seeded


def test_on_several_axes_no_failure_gives_the_largest_change_tried(monkeypatch):
    s, row = _line(3.0, 3.0, budget=16)
    monkeypatch.setattr(falsify, "_row", row)
    res = falsify.run(s)
    assert not res["found"] and res["runs"] == 16
    assert res["change_holds"] == max(h["change"] for h in res["history"])
    assert "no failure found in 16 runs" in falsify.sentence(res)


@pytest.mark.parametrize("norm, expect", [("1", 0.5 + 0.5), ("inf", 0.5)])
def test_the_change_is_the_stated_norm_of_the_scaled_values(norm, expect):
    s, _ = _line(0.5, 0.5, norm=norm)
    assert falsify.change(s, (15.0, -0.5)) == pytest.approx(expect)


def test_a_two_axis_falsification_replays_and_is_the_same_in_processes(tmp_path):
    noise = 'disturbance=[{on = "observation", shape = "white_noise", amplitude = 0}]'
    args = ["diffdrive-1", "--claim", "reaches_target", "--set", noise, "--vary", "disturbance[0].amplitude=0:0.1",
            "--vary", "physics.obs_delay=0:40", "--budget", "14"]
    got = {}
    for jobs in (1, 2):
        r = lyapmj("falsify", *args, "--jobs", str(jobs), "--out", str(tmp_path / f"j{jobs}"))
        assert r.returncode == 0, r.stderr
        got[jobs] = json.loads((tmp_path / f"j{jobs}" / "falsify.json").read_text())
    assert got[1] == got[2]
    res = got[2]
    hist = pq.read_table(tmp_path / "j2" / "history.parquet").to_pylist()
    assert res["found"] and len(hist) == 14
    assert {"disturbance[0].amplitude", "physics.obs_delay", "change", "margin"} <= set(hist[0])
    # every failing run's margin is negative, every holding one's positive
    assert all((h["margin"] >= 0) == h["holds"] for h in hist if h["outcome"] in ("holds", "fails"))
    rerun = lyapmj("run", str(tmp_path / "j2" / "counterexample.toml"), "--engine", "physics", "--no-figures",
                   "--out", str(tmp_path / "replay"))
    assert rerun.returncode == 0, rerun.stderr
    m = json.loads((tmp_path / "replay" / "physics" / "metrics.json").read_text())
    assert m["verdicts"]["reaches_target"]["ok"] is False
    failing = [h for h in hist if h["holds"] is False and h["change"] == res["change_fails"]][0]
    assert m["final_error"] == failing["final_error"]


def test_a_generation_on_a_dask_cluster_gives_the_local_search(tmp_path):
    import distributed                              # part of the test extra
    real = falsify.Search("carlike-1", None, "reaches_target", (falsify.parse_axis("physics.obs_delay=0:40"),
                                                                 falsify.parse_axis("physics.act_delay=0:40")),
                          duration=2.0, budget=8)
    local = falsify.run(real)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        remote = falsify.run(falsify.Search(**{**real.__dict__, "rows": {}, "dask": cl.scheduler_address}))
    assert [h["change"] for h in remote["history"]] == [h["change"] for h in local["history"]]
    assert remote["fails_at"] == local["fails_at"] and remote["holds_up_to"] == local["holds_up_to"]


BRAKED = ["arm-wall", "--claim", "contact_free", "--vary", "physics.obs_delay=0:300", "--budget", "30",
          "--duration", "2", "--set", "physics.outside_domain=brake"]


@pytest.fixture(scope="module")
def braked(tmp_path_factory):
    """The BRAKED search, run once whole: the folder its tests copy and compare with."""
    out = tmp_path_factory.mktemp("braked") / "f"
    r = lyapmj("falsify", *BRAKED, "--out", str(out))
    assert r.returncode == 0 and (out / "counterexample.toml").exists(), r.stderr
    return out


def test_a_folder_of_another_search_is_refused_and_a_rerun_leaves_nothing_of_the_last(tmp_path, braked):
    import shutil
    out = tmp_path / "f"
    shutil.copytree(braked, out)
    first = json.loads((out / "falsify.json").read_text())
    other = lyapmj("falsify", "arm-wall", "--claim", "reaches_target", "--vary", "physics.obs_delay=0:300",
                   "--duration", "2", "--out", str(out))
    assert other.returncode == 2 and "holds a falsification of contact_free on arm-wall" in other.stderr
    # a rerun of the same search with a smaller budget starts afresh: its parts are its own runs only
    r = lyapmj("falsify", *BRAKED[:-4], "--budget", "5", *BRAKED[-4:], "--out", str(out))
    assert r.returncode == 0, r.stderr
    res = json.loads((out / "falsify.json").read_text())
    assert res["runs"] == 5 < first["runs"] and len(list((out / "parts").glob("run-*.json"))) == 5


def test_a_search_that_finds_nothing_leaves_no_counterexample_of_an_earlier_one(tmp_path):
    s = falsify.Search("arm-wall", None, "contact_free", falsify.parse_axis("gains.alpha.theta1_dot=1:2"))
    (tmp_path / "counterexample.toml").write_text("stale")
    res = {"claim": "contact_free", "path": "gains.alpha.theta1_dot", "axes": [], "lo": 1.0, "hi": 2.0,
           "found": False, "holds_up_to": 2.0, "fails_at": None, "change_holds": 1.0, "change_fails": None,
           "runs": 1, "norm": "", "seed": None, "outcomes": {}, "not_shown_from": None,
           "history": [{"run": 0, "value": 1.0, "change": 0.0, "outcome": "holds", "holds": True, "margin": 1.0}]}
    files = falsify.write(s, res, tmp_path)
    assert not (tmp_path / "counterexample.toml").exists() and tmp_path / "counterexample.toml" not in files


def test_a_falsification_killed_mid_way_keeps_its_runs_and_resumes_to_the_same_search(tmp_path, braked):
    """SIGKILL once some runs are kept: each is whole on disk; --resume
    replays the search over them (none run again) to the search an
    uninterrupted run makes."""
    import signal
    import subprocess
    import sys
    import time

    full = braked
    cut = tmp_path / "cut"
    # (one process: a pool's workers, forked with the folder's lock, would hold it a moment past the kill)
    p = subprocess.Popen([sys.executable, "-P", "-m", "lyapmj.cli", "falsify", *BRAKED, "--jobs", "1", "--out", str(cut)],
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 300
    while time.time() < deadline and len(list((cut / "parts").glob("run-*.json"))) < 5 and p.poll() is None:
        time.sleep(0.002)
    p.send_signal(signal.SIGKILL)
    p.wait()
    kept = {f: (f.stat().st_ino, f.stat().st_mtime_ns) for f in (cut / "parts").glob("run-*.json")}
    assert len(kept) >= 5 and not (cut / "falsify.json").exists()
    for f in kept:
        json.loads(f.read_text())                       # whole
    r = lyapmj("falsify", *BRAKED, "--resume", "--out", str(cut))
    assert r.returncode == 0, r.stderr
    a, b = (json.loads((d / "falsify.json").read_text()) for d in (full, cut))
    assert a == b
    # none of the kept runs was made again: their files untouched, the rest added
    assert {f: (f.stat().st_ino, f.stat().st_mtime_ns) for f in kept} == kept
    assert len(list((cut / "parts").glob("run-*.json"))) == b["runs"]
    assert pq.read_table(full / "history.parquet").equals(pq.read_table(cut / "history.parquet"))
    # resuming another search in that folder is refused
    r = lyapmj("falsify", *BRAKED[:-2], "--resume", "--out", str(cut))
    assert r.returncode == 2 and "holds a falsification of contact_free" in r.stderr, r.stderr
