"""Controllers side by side: ``lyapmj compare`` and ``lyapmj validate
--controllers`` judge each controller as ``lyapmj run --controller`` judges
it, put them in the claims matrix as rows of each scenario (the thesis's
first), draw their paths and give each one's cost per control step."""

import json
import math
import re

import pytest
from helpers import lyapmj

from lyapmj.studies import compare
from lyapmj.studies import experiment
from lyapmj.errors import ArgumentError

EXAMPLE = "experiments.user_controller:Attraction"


def test_compare_judges_each_controller_as_run_does(tmp_path):
    out = tmp_path / "cmp"
    r = lyapmj("compare", "diffdrive-1", "--controllers", f"apf,lbcs,{EXAMPLE}", "--duration", "1",
               "--no-search", "--out", str(out))
    assert r.returncode == 0, r.stderr
    rows = json.loads((out / "compare.json").read_text())
    kinds = ["lbcs", "apf", EXAMPLE]                                  # the thesis's first
    assert [(x["controller"], x["engine"]) for x in rows] == [(k, e) for k in kinds for e in ("kinematic", "physics")]
    for x in rows:
        m = json.loads((out / experiment.controller_folder(x["controller"]) / x["engine"] / "metrics.json").read_text())
        assert m["controller"]["kind"] == x["controller"] and m["verdicts"] == x["verdicts"]
        c = x["cost"]
        assert (c is None) == (x["engine"] == "kinematic")
        assert c is None or (c["step_us"] > 0 and math.isfinite(c["ratio"]) and c["ratio"] > 0)
    # the same verdicts as a run of that controller alone
    alone = tmp_path / "alone"
    r2 = lyapmj("run", "diffdrive-1", "--controller", "apf", "--duration", "1", "--no-search", "--no-figures",
                "--out", str(alone))
    assert r2.returncode == 0, r2.stderr
    assert json.loads((alone / "physics" / "metrics.json").read_text())["verdicts"] == rows[3]["verdicts"]
    assert (out / "figures" / "controllers.png").stat().st_size > 0
    table = [ln for ln in r.stdout.splitlines() if ln.startswith("| ") and not ln.startswith("| controller")]
    assert [ln.split(" | ")[0][2:] for ln in table] == [k for k in kinds for _ in range(2)]


@pytest.mark.parametrize("text, says", [("lbcs,,apf", "an empty name"), ("lbcs,apf,lbcs", "'lbcs' is named twice"),
                                        ("lbcs,pid", "'pid' is not one of")])
def test_a_bad_list_of_controllers_is_refused_naming_the_option(text, says):
    with pytest.raises(ArgumentError, match="--controllers") as e:
        compare.parse(text)
    assert says in str(e.value)


def test_validate_puts_each_controller_in_the_claims_matrix_under_its_scenario(tmp_path):
    r = lyapmj("validate", "arm-wall", "diffdrive-1", "--controllers", "apf,lbcs", "--duration", "0.3",
               "--no-search", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    report = json.loads((tmp_path / "report.json").read_text())
    variants = [("arm-wall", "thesis"), ("arm-wall", "real-drives"),
                ("diffdrive-1", "thesis"), ("diffdrive-1", "wheeled"), ("diffdrive-1", "real-drives")]
    assert [(m["scenario"], m["variant"], m["controller"]["kind"], m["engine"]) for m in report] == [
        (n, v, k, e) for n, v in variants for k in ("lbcs", "apf") for e in ("kinematic", "physics")]
    for m in report:
        sub = m["variant"] + ("" if m["controller"]["kind"] == "lbcs" else "-apf")
        got = json.loads((tmp_path / m["scenario"] / sub / m["engine"] / "metrics.json").read_text())
        assert got["verdicts"] == m["verdicts"]
    md = (tmp_path / "report.md").read_text()
    matrix = [ln for ln in md.split("\n## ")[0].splitlines() if ln.startswith("| ") and "---" not in ln][1:]
    assert [ln.split(" | ")[1] for ln in matrix] == [
        f"{v}{'' if k == 'lbcs' else ' · apf'}{'' if (k, v) == ('lbcs', 'thesis') else ' *(beyond the thesis)*'}"
        for _, v in variants for k in ("lbcs", "apf")]
    cost = md.split("## Controllers side by side")[1].split("\n## ")[0]
    rows = [ln for ln in cost.splitlines() if ln.startswith("| ") and "scenario" not in ln]
    assert len(rows) == 2 * len(variants)
    for ln in rows:
        cells = ln.split(" | ")
        assert float(cells[2]) > 0 if cells[2] != "—" else cells[3].startswith("ends after")
    for n, v in variants:
        assert f"{n}/figures/controllers-{v}.png" in md and (tmp_path / n / "figures" / f"controllers-{v}.png").is_file()
    # every row of the matrix links to its section
    html = (tmp_path / "report.html").read_text()
    ids = set(re.findall(r"id='([^']+)'", html))
    assert all(a in ids for a in re.findall(r"href='#([^']+)'", html))
