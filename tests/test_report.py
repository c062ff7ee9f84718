"""The report read in a minute: the claims matrix first, saying what each run's
verdicts say; then each scenario's claim in the thesis's words and its
verdict in one sentence; the long tables in the details."""

import json
import math
import re

from lyapmj.claims import registry as claims
from lyapmj.output import report
from lyapmj.scenarios import scenario


def _expected_mark(v):
    if v["outcome"] == "not shown":
        return "❔" if v["detail"].startswith("undecided") else "⏹️"
    return {"holds": "✅", "fails": "❌", "does not apply": "–"}[v["outcome"]]


def _cells(row):
    return [c.strip() for c in re.split(r"(?<!\\)\|", row.strip())[1:-1]]


def test_the_claims_matrix_comes_first_and_says_what_each_run_says(validated):
    runs = json.loads((validated / "report.json").read_text())
    md = (validated / "report.md").read_text()
    first = md.split("\n## ")[0]                       # before the first section: title, key, matrix
    rows = [_cells(ln) for ln in first.splitlines() if ln.startswith("|")]
    header, rows = rows[0], rows[2:]
    shown = [(c.name, c.words.claim, c.words.number) for c in claims.BUILTIN
             if any(report.state(m["verdicts"][c.name]) != "na" for m in runs)]
    assert header == ["scenario", "variant", *(f"{label}<br>*{what.replace('|', chr(92) + '|')}*"
                                               for _, label, what in shown)]
    pairs = [(n, v) for n in scenario.builtin_names() for v in scenario.variant_names(n)]
    assert [(r[0], r[1].split(" *(")[0]) for r in rows] == pairs
    for r, (n, v) in zip(rows, pairs):
        ms = [m for m in runs if (m["scenario"], m["variant"]) == (n, v)]
        # marked beyond the thesis exactly where its file says the variant is not a reading of the thesis
        assert r[1].endswith("*(beyond the thesis)*") == (ms[0]["reading"] == "beyond"), r[1]
        assert ms[0]["reading"] == ("thesis" if v in ("thesis", "thesis-x1x2") else "beyond"), (n, v)
        assert [m["engine"] for m in ms] == ["kinematic", "physics"]
        for (key, _, _), cell in zip(shown, r[2:], strict=True):
            marks, _, numbers = cell.partition("<br>")
            assert marks.split() == [_expected_mark(m["verdicts"][key]) for m in ms], (n, v, key, cell)
            if not numbers:                            # no number beneath: the claim applies to neither run
                assert all(m["verdicts"][key]["ok"] is None and m["verdicts"][key]["value"] is None for m in ms)
                continue
            for got, m in zip(numbers.split(" · "), ms, strict=True):
                want = m["verdicts"][key]["value"]
                if got in ("–", "never"):
                    assert want is None or m["verdicts"][key]["ok"] is None, (n, v, key, cell)
                else:
                    x = float(got.rstrip(" %")) / (100 if got.endswith("%") else 1)
                    assert math.isclose(x, want, rel_tol=0.06, abs_tol=1e-300), (n, v, key, got, want)


def test_each_scenario_gives_the_thesis_claim_and_each_variant_in_a_sentence(validated):
    runs = json.loads((validated / "report.json").read_text())
    md = (validated / "report.md").read_text()
    scenarios = md.split("\n## The scenarios\n")[1].split("\n## Details")[0]
    for n in scenario.builtin_names():
        s = scenario.load(n)
        part = scenarios.split(f"\n### {n}: {s.title}\n")[1].split("\n### ")[0]
        assert f"*{' '.join(s.claim.split())}*" in part and "units of time" in s.claim
        items = [ln for ln in part.splitlines() if ln.startswith("- **")]
        assert [ln[4:].split("**")[0] for ln in items] == scenario.variant_names(n)
        for ln, v in zip(items, scenario.variant_names(n)):
            ms = [m for m in runs if (m["scenario"], m["variant"]) == (n, v)]
            assert ln.endswith(": " + report.verdict_sentence(ms))
            # the key figure and the video's poster, the poster linked to its video
            assert f"]({n}/{v}/figures/{report.KEY_FIGURE}.png)" in part
            assert f"[![{v}: the video's last frame (click to play)]({n}/{v}/physics/video-poster.png)]" \
                   f"({n}/{v}/physics/video.mp4)" in part


def _run(engine, **oks):
    """A run's verdicts as metrics.verdicts gives them: every claim not named
    does not apply; a name given None is undecided."""
    verdicts = {k: {"ok": None, "outcome": "does not apply", "value": None, "detail": "does not apply"}
                for k, _, _ in [(c.name, c.words.claim, c.words.number) for c in claims.BUILTIN]}
    for k, ok in oks.items():
        verdicts[k] = ({"ok": None, "outcome": "not shown", "value": 1.0, "why": "the integrators disagree",
                        "detail": "undecided: the integrators disagree"} if ok is None else
                       {"ok": None, "outcome": "not shown", "value": 1.0, "why": f"the run ended at t = 0.5 in {engine}",
                        "detail": "not shown: held until t = 0.5"} if ok == "not shown" else
                       {"ok": ok, "outcome": "holds" if ok else "fails", "value": 1.0,
                        "detail": f"{k} {'held' if ok else 'broke'} in {engine}"})
    return {"engine": engine, "verdicts": verdicts}


def test_the_verdict_sentence_sorts_each_claim_by_the_engines_it_holds_in():
    ms = [_run("kinematic", completed=True, reaches_target=True, contact_free=False, V_non_increasing=True,
               u_converged=None, holds_object="not shown", no_side_slip=False),
          _run("physics", completed=True, reaches_target=False, contact_free=False, V_non_increasing=True,
               stays_upright=True, holds_object="not shown", no_side_slip="not shown")]
    assert report.verdict_sentence(ms) == (
        "Holds: stays in D(V), V decreases, stays upright; "
        "fails: avoids every obstacle (kinematic: contact_free broke in kinematic; "
        "physics: contact_free broke in physics), no side slip (kinematic: no_side_slip broke in kinematic); "
        "holds only in the kinematic reference: reaches the target (physics: reaches_target broke in physics); "
        "not shown: holds the object (its grips) (kinematic: the run ended at t = 0.5 in kinematic; "
        "physics: the run ended at t = 0.5 in physics); "
        "undecided (the reference's integrators disagree): u -> 0.")
    assert report.verdict_sentence([_run("kinematic")]) == "No claim applies."


def test_the_report_shows_every_claim_of_the_registry():
    """The report's columns, marks and claims are the registry's: every
    claim has its words in each, and no two share a mark."""
    cols = report.labels([])
    assert list(cols)[:len(claims.NAMES)] == list(claims.NAMES) and list(cols)[len(claims.NAMES):] == ["drift", "accel"]
    words = [c.words for c in claims.BUILTIN]
    assert all(w.column and w.short and w.claim and w.number for w in words)
    assert len({w.short for w in words}) == len(words)


def _drive_of(m):
    """The drive each run's scenario file declares (the real-drives variants'
    servos; every other built-in's the ideal one)."""
    from lyapmj.scenarios import scenario
    return scenario.load(m["scenario"], m["variant"]).physics.drive.kind


def test_the_details_keep_every_verdict_of_every_run(validated):
    """Each cell: the run's mark (yes, **no**, or a dash where the verdict
    does not apply), then the verdict's own detail; the detail alone where it
    is undecided or not judged (the x1x2 runs end at their first sample)."""
    runs = json.loads((validated / "report.json").read_text())
    details = (validated / "report.md").read_text().split("\n## Details\n")[1]
    table = [_cells(ln) for ln in details.split("\n### ")[0].splitlines() if ln.startswith("|")]
    header, table = table[0], table[2:]
    assert header == ["scenario", "variant", "engine", *(c.words.column for c in claims.BUILTIN),
                      "drift from kinematic", "accel tracking"]
    assert [r[:3] for r in table] == [[m["scenario"], m["variant"], f"physics, {_drive_of(m)} drive"
                                       if m["engine"] == "physics" else m["engine"]] for m in runs]  # (physics names its drive)
    for r, m in zip(table, runs, strict=True):
        cells = dict(zip(claims.NAMES, r[3:3 + len(claims.NAMES)], strict=True))
        for k, cell in cells.items():
            v = m["verdicts"][k]
            detail = v["detail"].replace("|", "\\|")
            if k == "completed":
                assert cell == detail
            elif v["ok"] is None:
                assert cell == (detail if v["detail"].startswith(("undecided", "not judged")) else "—"), (k, cell)
            else:
                assert cell == f"{'yes' if v['ok'] else '**no**'} ({detail})", (k, cell)
        drift = m.get("max_deviation_from_kinematic")
        assert r[-2] == ("—" if drift is None else f"{drift:.3g}")
