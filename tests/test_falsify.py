"""The falsifier (lyapmj falsify): it brackets the boundary of a claim along
an axis as bisection does, on several axes it finds the least failing change
of a known boundary, its counterexample replays to the same failure, and a
bad request is one line, status 2, nothing written."""

import json

import numpy as np
import pyarrow.parquet as pq
import pytest
from helpers import lyapmj

from lyapmj import falsify

KICK = 'disturbance=[{on = "action", shape = "impulse", coords = ["v"], amplitude = 0, start = 1.0, duration = 0.1}]'


def _search(threshold, lo=0.0, hi=1.0, budget=12, path="gains.alpha.theta1_dot"):
    """A search whose claim holds exactly below ``threshold`` (no run)."""
    s = falsify.Search("arm-wall", None, "contact_free", falsify.parse_axis(f"{path}={lo}:{hi}"), budget=budget)

    def judge(search, spec, x, history):
        holds = bool(x < threshold) if lo <= hi else bool(x > threshold)
        history.append({"run": len(history), "value": x, "holds": holds})
        return holds
    return s, judge


@pytest.mark.parametrize("threshold", [0.013, 0.37, 0.5, 0.9871])
def test_the_search_brackets_the_boundary_within_its_budget(monkeypatch, threshold):
    s, judge = _search(threshold)
    monkeypatch.setattr(falsify, "_judge", judge)
    res = falsify.run(s)
    assert res["found"] and res["runs"] <= s.budget
    assert res["holds_up_to"] < threshold <= res["fails_at"]
    # LO, HI, a scan of (budget - 2) // 3 points, then halving: the bracket shrinks as bisection does
    scan = (s.budget - 2) // 3
    assert res["fails_at"] - res["holds_up_to"] <= (1 / (scan + 1)) / 2 ** (s.budget - 2 - scan) * (1 + 1e-9)


def test_the_search_goes_towards_negative_values_and_says_where_none_is_found(monkeypatch):
    s, judge = _search(-0.6, lo=0.0, hi=-1.0)
    monkeypatch.setattr(falsify, "_judge", judge)
    res = falsify.run(s)
    assert res["fails_at"] <= -0.6 < res["holds_up_to"]
    s, judge = _search(2.0)
    monkeypatch.setattr(falsify, "_judge", judge)
    res = falsify.run(s)
    assert not res["found"] and res["runs"] == 2 and "up to 1, the largest value tried" in falsify.sentence(res)


def test_a_claim_that_fails_at_lo_is_its_own_counterexample(monkeypatch):
    s, judge = _search(-1.0)
    monkeypatch.setattr(falsify, "_judge", judge)
    res = falsify.run(s)
    assert res["found"] and res["holds_up_to"] is None and res["fails_at"] == 0.0 and res["runs"] == 1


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
        history.append({"run": len(history), "value": x, "holds": x < 13})
        return x < 13
    monkeypatch.setattr(falsify, "_judge", judge)
    res = falsify.run(s)
    assert (res["holds_up_to"], res["fails_at"]) == (12, 13)


@pytest.mark.parametrize("args, says", [
    (["--claim", "survives", "--vary", "gains.alpha.theta1_dot=1:100"], "--claim: 'survives' is not a verdict"),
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
])
def test_a_bad_falsification_is_one_line_and_writes_nothing(tmp_path, args, says):
    r = lyapmj("falsify", "arm-wall", *args, "--out", str(tmp_path / "f"))
    assert r.returncode == 2 and says in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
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
        return {"contact_free": bool(m >= 0), "contact_free_margin": float(m)}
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
    assert all((h["margin"] >= 0) == h["holds"] for h in hist)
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
