"""The robustness study: one falsification per claim that holds and per axis,
its table linked to counterexamples that exist, its numbers those of the searches."""

import json

from lyapmj import robustness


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
