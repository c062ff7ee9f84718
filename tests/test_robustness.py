"""The robustness study: one falsification per claim that holds and per axis,
its table linked to counterexamples that exist, its numbers those of the searches."""

import json

from helpers import lyapmj

from lyapmj.studies import robustness


def test_the_study_falsifies_every_claim_that_holds_on_every_axis(tmp_path):
    out = tmp_path / "rob"
    res = robustness.study(out, names=["carlike-1"], axes=("obs_delay", "push"), budget=4, duration=3.0)
    held = robustness.claims_that_hold("carlike-1", None, 3.0)
    assert held and [(r["claim"], r["axis"]) for r in res["rows"]] == [(c, a) for c in held for a in ("obs_delay", "push")]
    md = (out / "robustness.md").read_text()
    for r in res["rows"]:
        f = json.loads((out / r["folder"] / "falsify.json").read_text())
        assert (f["found"], f["holds_up_to"], f["fails_at"], f["runs"]) == (r["found"], r["holds_up_to"],
                                                                            r["fails_at"], r["runs"])
        assert r["runs"] <= 4
        if r["found"]:
            assert (out / r["folder"] / "counterexample.toml").is_file()
            assert f"{r['folder']}/counterexample.toml" in md
    assert md.count("\n| carlike-1 |") == len(held)
    assert json.loads((out / "robustness.json").read_text()) == res["rows"]


def test_validate_robustness_puts_the_table_in_the_report_linked_to_counterexamples_that_exist(tmp_path):
    out = tmp_path / "v"
    r = lyapmj("validate", "carlike-1", "--duration", "3", "--no-figures", "--no-search", "--robustness", "4",
               "--out", str(out))
    assert r.returncode == 0, r.stderr
    rows = json.loads((out / "robustness" / "robustness.json").read_text())
    for variant in ("thesis", "real-drives"):             # (its own variant, and on its real drives)
        m = [m for m in json.loads((out / "report.json").read_text())
             if (m["variant"], m["engine"]) == (variant, "physics")][0]
        mine = [r for r in rows if r["variant"] == variant]
        assert {r["claim"] for r in mine} == set(robustness.holding(m))      # the validation's own runs' claims
        assert all(r["own"] == (variant == "thesis") for r in mine)
        if mine:
            assert {r["axis"] for r in mine} == set(robustness.AXES)
    assert any(r["variant"] == "thesis" for r in rows)
    md, page = (out / "report.md").read_text(), (out / "report.html").read_text()
    assert "## Robustness in physics" in md and "Robustness in physics" in page
    for r in rows:
        if r["found"]:
            link = f"robustness/{r['folder']}/counterexample.toml"
            assert (out / link).is_file() and f"]({link})" in md and f"href='{link}'" in page
    assert md.count("\n| carlike-1 |") >= len({r["claim"] for r in rows})


def test_validate_refuses_a_robustness_budget_too_small_before_running(tmp_path):
    r = lyapmj("validate", "carlike-1", "--robustness", "2", "--out", str(tmp_path / "v"))
    assert r.returncode == 2 and "--robustness: a search needs at least 3 runs" in r.stderr
    assert not (tmp_path / "v").exists()
