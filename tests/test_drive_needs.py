"""``lyapmj drives``: what each claim that holds on the ideal drive needs of
the real ones. Its brackets replay: the claim holds at the least factor
found and fails at the one below it, as ``lyapmj run --set`` judges them."""

import json

import pytest
from helpers import lyapmj

from lyapmj.studies import drive_needs, experiment
from lyapmj.output import study_tables
from lyapmj.scenarios import scenario

DURATION = 0.5


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("drives") / "arm-wall"
    r = lyapmj("drives", "arm-wall", "--duration", str(DURATION), "--budget", "6", "--out", str(out))
    assert r.returncode == 0, r.stderr
    return out, json.loads((out / "drives.json").read_text()), r.stdout


def _outcome(changes, claim):
    s = scenario.load("arm-wall", "real-drives", changes=changes)
    return experiment.run(s, ("physics",), DURATION, search=False).metrics["physics"]["verdicts"][claim]["outcome"]


def test_the_claims_searched_are_those_that_hold_on_the_ideal_drive(study):
    _, res, out = study
    ideal = {"physics.drive": {"kind": "ideal"}}
    assert res["holds_on_ideal"] == [c for c in drive_needs.CLAIMS if _outcome(ideal, c) == "holds"]
    assert res["holds_on_ideal"] and set(res["claims"]) == set(res["holds_on_ideal"])
    assert "least torque factor holding" in out and "wrote " in out.splitlines()[-1]


def test_each_bracket_replays_and_its_counterexample_is_written(study):
    path, res, _ = study
    found = 0
    for claim, e in res["claims"].items():
        for k, key in (("torque", "physics.drive.torque_scale"), ("bandwidth", "physics.drive.bandwidth"),
                       ("torque_at_top_bandwidth", "physics.drive.torque_scale")):
            x = e.get(k)
            if x is None:
                assert k == "torque_at_top_bandwidth" and not (e["torque"]["fails_at_start"] or e["torque"].get("refused"))
                continue
            assert x["runs"] <= 6 and x["path"] == key
            fixed = x["fixed"]
            if x["least_holding"] is not None:
                assert _outcome({**fixed, key: x["least_holding"]}, claim) == "holds", (claim, k)
            if x["found"]:
                found += 1
                assert _outcome({**fixed, key: x["fails_at"]}, claim) == "fails", (claim, k)
                assert x["fails_at_start"] or x["least_holding"] > x["fails_at"]
                folder = "torque_scale-top_bandwidth" if k == "torque_at_top_bandwidth" else key.rsplit(".", 1)[-1]
                assert (path / f"{claim}-{folder}" / "counterexample.toml").is_file()
    assert found                                     # (the drive breaks something in the span searched)


def test_a_drive_study_of_an_unknown_scenario_is_one_line(tmp_path):
    r = lyapmj("drives", "nowhere", "--out", str(tmp_path / "x"))
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "x").exists()


def test_validate_drives_puts_each_scenarios_table_in_the_report(tmp_path):
    out = tmp_path / "v"
    r = lyapmj("validate", "arm-wall", "--duration", "0.3", "--no-figures", "--no-search", "--drives", "3",
               "--out", str(out))
    assert r.returncode == 0, r.stderr
    res = json.loads((out / "drives" / "arm-wall" / "drives.json").read_text())
    md, page = (out / "report.md").read_text(), (out / "report.html").read_text()
    assert "## What each claim needs of its drives" in md and "What each claim needs of its drives" in page
    assert study_tables.drives_intro(res) in md
    for claim in res["claims"]:
        assert f"\n| {claim} |" in md
