"""report.md and report.html: one row per scenario, variant and engine, every
verdict with its number, then the details, figures and videos of each run."""

from __future__ import annotations

import base64
import html as _html
import math
import re
from dataclasses import dataclass
from pathlib import Path

from lyapmj.claims import registry as claims
from lyapmj.output import study_tables

__all__ = ["document", "markdown", "html", "render_markdown", "render_html", "claims_matrix", "verdict_rows",
           "summary_line"]


def _f(x, nd=3):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    if isinstance(x, float):
        return f"{x:.{nd}g}"
    return str(x)


def _yes(b):
    return "yes" if b else "**no**"


# The claims' words, as their registry (lyapmj.claims) gives them: a run's
# own claims (a user's, in temporal logic) come with its metrics.
def claims_of(all_metrics) -> list:
    """Every claim the runs were judged by, each once: the built-ins, then
    the runs' own claims in the order met."""
    seen = {}
    for m in all_metrics:
        for c in claims.of_metrics(m):
            seen.setdefault(c.name, c)
    return list(seen.values()) or list(claims.BUILTIN)


def labels(all_metrics=()) -> dict:
    """The details table's columns: every claim, and physics against the model."""
    return {**{c.name: c.words.column for c in claims_of(all_metrics)},
            "drift": "drift from kinematic", "accel": "accel tracking"}


def _cell(v):
    """A verdict as a cell: its mark and the number behind it; the detail
    alone where the verdict is undecided or not shown, a dash where it does
    not apply."""
    st = state(v)
    if st in ("undecided", "unshown", "na"):
        return v["detail"] if st != "na" else "—"
    return f"{_yes(v['ok'])} ({v['detail']})"


def engine_label(m: dict, short: bool = False) -> str:
    """The engine as a result shows it: physics names its drive ("physics,
    ideal drive": the ideal drive is a reference, not a robot); ``short``,
    in one word, for a terminal's columns ("physics(ideal)")."""
    d = m.get("drive")
    if not d:
        return m["engine"]
    return f"{m['engine']}({d['kind']})" if short else f"{m['engine']}, {d['kind']} drive"


def verdict_rows(m: dict, columns=None) -> dict:
    """The claims of a run, each as its cell (verdict and number), as
    metrics decided them; and the two numbers of physics against the model.
    ``columns``: ``labels`` of several runs, to set this one's beside them
    (a claim it was not judged by: a dash)."""
    V = m["verdicts"]
    words = {c.name: c.words for c in claims_of([m])}
    rows = {}
    for key, label in (columns or labels([m])).items():
        if key == "drift":
            rows[label] = _f(m.get("max_deviation_from_kinematic"))       # physics against its reference
        elif key == "accel":
            rows[label] = _f(m.get("accel_tracking_error"))               # where accelerations are realised
        elif key not in V:
            rows[label] = "—"
        elif words[key].cell == "detail":
            rows[label] = V[key]["detail"]
        else:
            rows[label] = _cell(V[key])
    return rows


def summary_line(m: dict) -> str:
    """One run as one line: scenario, variant, engine and each verdict that
    applies as NAME+ (holds), NAME- (fails), NAME~ (not shown: the run
    ended before it could be judged) or NAME? (undecided: the integrators
    disagree)."""
    sign = {"ok": "+", "no": "-", "unshown": "~", "undecided": "?"}
    marks = [c.words.short + sign[state(m["verdicts"][c.name])] for c in claims_of([m])
             if state(m["verdicts"][c.name]) != "na"]
    return f"{m['scenario']:20s} {row_of(m).replace(' · ', '·'):12s} {engine_label(m, short=True):14s} " + " ".join(marks)


def summary(all_metrics: list[dict]) -> str:
    """What ``lyapmj validate`` prints: a line per run and the key to its marks."""
    lines = [summary_line(m) for m in all_metrics]
    key = ", ".join(f"{c.words.short}: {c.words.claim}" for c in claims_of(all_metrics))
    return "\n".join(lines + [f"(+ holds, - fails, ~ not shown (the run ended before it could be judged), "
                              f"? undecided. {key})"])


TITLE = "lyapmj validation report"
INTRO = ("Each thesis scenario run in the kinematic reference and in MuJoCo physics. "
         "A verdict is what the numbers say, whatever the thesis claims.")


# ------------------------------------------------------ the claims matrix ----
MARKS = {"ok": "✅", "no": "❌", "unshown": "⏹️", "undecided": "❔", "na": "–"}
ENGINE_NAMES = {"kinematic": "the kinematic reference", "physics": "MuJoCo physics"}


def beyond_thesis(m: dict) -> bool:
    """A run goes beyond the thesis where its scenario file says its variant
    does (``reading``: whole-body, wheeled, cooperative, a user's file) or
    another controller than the thesis's runs it."""
    return m.get("reading", "beyond") != "thesis" or m.get("controller", {}).get("kind", "lbcs") != "lbcs"


def state(v: dict) -> str:
    """A verdict's outcome as a mark's name: ok (holds), no (fails), unshown
    (not shown: the run ended before it could be judged), undecided (not
    shown: the reference's integrators disagree or gave up) or na (does not
    apply)."""
    o = v["outcome"]
    if o == "not shown":
        return "undecided" if v["detail"].startswith("undecided") else "unshown"
    return {"holds": "ok", "fails": "no", "does not apply": "na"}[o]


def _number(words, v: dict) -> str:
    """The number beneath a verdict's mark: none where it does not apply,
    the claim's word for no number ("never" for a target never settled at),
    a share as a percentage."""
    x = v["value"]
    if state(v) == "na":
        return ""
    if x is None:
        return words.none
    return f"{100 * x:.3g} %" if words.share else _f(float(x), 2)


def claims_matrix(all_metrics: list[dict]):
    """(columns, rows) of the claims matrix. columns: (label, what the number
    is) of every claim that applies to some run; rows: (scenario, variant,
    beyond the thesis, cells), a cell one (state, number, detail) per engine
    (a run not judged by that claim: does not apply)."""
    groups = _groups(all_metrics)
    na = {"outcome": "does not apply", "value": None, "detail": "not judged by this claim"}
    keys = [c for c in claims_of(all_metrics)
            if any(state(m["verdicts"].get(c.name, na)) != "na" for m in all_metrics)]
    rows = [(n, v, beyond_thesis(ms[0]), [[(state(m["verdicts"].get(c.name, na)),
                                            _number(c.words, m["verdicts"].get(c.name, na)),
                                            f"{m['engine']}: {m['verdicts'].get(c.name, na)['detail']}") for m in ms]
                                          for c in keys])
            for (n, v), ms in groups.items()]
    return [(c.words.claim, c.words.number) for c in keys], rows


def verdict_sentence(ms: list[dict]) -> str:
    """One variant's verdicts, every engine, in one sentence: the claims that
    hold wherever they apply, those that fail (with the numbers), those that
    hold in one engine only (with the other's number), those not shown (the
    run ended before they could be judged), those left undecided."""
    holds, fails, only, undecided, unshown = [], [], {}, [], []
    for c in claims_of(ms):
        label = c.words.claim
        got = [(m["engine"], m["verdicts"][c.name]) for m in ms
               if c.name in m["verdicts"] and state(m["verdicts"][c.name]) != "na"]
        st = {state(v) for _, v in got}
        if not got:
            continue
        if st == {"ok"}:
            holds.append(label)
        elif "undecided" in st:
            undecided.append(label)
        elif "no" in st and "ok" not in st:
            why = [v["detail"] if len(got) == 1 else f"{e}: {v['detail']}" for e, v in got if state(v) == "no"]
            fails.append(f"{label} ({'; '.join(why)})")
        elif "no" not in st:
            why = [v["why"] if len(got) == 1 else f"{e}: {v['why']}" for e, v in got if state(v) == "unshown"]
            unshown.append(f"{label} ({'; '.join(why)})")
        else:
            ok = " and ".join(ENGINE_NAMES.get(e, e) for e, v in got if state(v) == "ok")
            bad = "; ".join(f"{e}: {v['detail']}" for e, v in got if state(v) == "no")
            only.setdefault(ok, []).append(f"{label} ({bad})")
    parts = ([f"holds: {', '.join(holds)}"] if holds else []) + ([f"fails: {', '.join(fails)}"] if fails else []) \
        + [f"holds only in {e}: {', '.join(x)}" for e, x in only.items()] \
        + ([f"not shown: {', '.join(unshown)}"] if unshown else []) \
        + ([f"undecided (the reference's integrators disagree): {', '.join(undecided)}"] if undecided else [])
    text = "; ".join(parts) or "no claim applies"
    return text[0].upper() + text[1:] + "."


def detail_lines(m: dict) -> list[str]:
    """The numbers behind one run's verdicts, one line each."""
    lines = []
    if m["left_domain"]:
        lines.append(f"left D(V): {m['left_domain']['reason']}")
    if m["diverged"]:
        lines.append(f"diverged: {m['diverged']['reason']}")
    lines.append(f"final error {_f(m['final_error'], 4)} at t = {_f(m['time_end'], 4)}; "
                 f"V {_f(m['V_initial'], 4)} -> {_f(m['V_final'], 4)}")
    chk = m.get("reference_check")
    if chk:
        lines.append(f"second opinion ({'; '.join(chk['why'])}): {chk['method']} "
                     f"{'agrees' if chk['agree'] else 'DISAGREES'}: {chk['status']} at t = {_f(chk['end_time'])}, "
                     f"final error {_f(chk['final_error'], 4)}, end points {_f(chk['final_point_gap'])} apart, "
                     f"smallest margin {_f(min(chk['min_margin'].values(), default=None))}")
    integ = m.get("integrator")
    if isinstance(integ, dict) and "methods" in integ:
        lines.append("reference: " + ", ".join(f"{k} {v['accepted']} steps ({v['rejected']} rejected)"
                                               for k, v in integ["methods"].items() if v["accepted"] + v["rejected"])
                     + f", {integ['switches']} switches; coordinates {integ['coordinates']}")
    tight = sorted(m["min_margin"].items(), key=lambda kv: kv[1])[:3]
    lines.append("smallest margins: " + ", ".join(f"{k} = {_f(v)}" for k, v in tight))
    h = m.get("margin_headroom")
    if h:
        lines.append(f"fixed-step headroom: {_f(h['steps'])} steps ({h['term']} fell by {_f(h['step_decrease'])} "
                     f"in one step at t = {_f(h['time'])}; below 1 a step can jump a barrier)")
    for c in m["contacts"]:
        kind = "intended" if c["intended"] else "COLLISION"
        lines.append(f"{kind}: {c['geom1']} / {c['geom2']} from t = {_f(c['first_time'])}, "
                     f"depth {_f(c['max_penetration'])}")
    for name, h in (m.get("holds") or {}).items():
        lines.append(f"{name}: grips " + ", ".join(f"{p} up to {_f(e)}" for p, e in h["grip_errors_max"].items())
                     + f" from where they hold it (tol {_f(h['tolerance'])}"
                     + (f", beyond from t = {_f(h['beyond_from'])}, {100 * h['beyond_fraction']:.3g} % of the run)"
                        if h["beyond_from"] is not None else ")"))
        lines.append(f"{name}: the points' residual up to {_f(h['residual_max'])} (final {_f(h['residual_final'])}), "
                     f"length error up to {_f(h['length_error_max'])}, tilt up to {_f(h['tilt_max'])} rad"
                     + (f"; the body itself tilts up to {_f(h['body_tilt_max'])} rad" if "body_tilt_max" in h else ""))
    if m.get("equality_violation_max"):
        lines.append(f"closed chain in MuJoCo: equality violation up to {_f(m['equality_violation_max'])}, "
                     f"constraint force up to {_f(m['constraint_force_max'])}")
    if "actuators_opposed_fraction" in m:
        work = ", ".join(f"{k} {_f(v)}" for k, v in m["actuator_work"].items())
        lines.append(f"actuator work: {work}; opposed power {100 * m['actuators_opposed_fraction']:.2g} % of the run")
    if "lateral_slip_max" in m:
        tilt = (f"tilt up to {_f(m['platform_tilt_max'])} rad"
                + (f", over ({_f(m['platform_tipped_time'])})" if m["platform_tipped"] else "")
                if m["platform_can_tilt"] else "no tilting joint")
        lines.append(f"platform: slip up to {_f(m['lateral_slip_max'])} sideways, "
                     f"{_f(m['longitudinal_slip_max'])} along the heading, {_f(m['turning_slip_max'])} in "
                     f"heading rate; {tilt}; travelled {_f(m['platform_travel'])} at up to "
                     f"{_f(m['platform_speed_max'])}")
    lines.append("peak speed: " + ", ".join(f"{k} {_f(v)}" for k, v in m["peak_speed"].items()))
    lines.append("peak acceleration: " + ", ".join(f"{k} {_f(v)}" for k, v in m["peak_accel"].items()))
    return lines


def feasibility_lines(m: dict) -> list[str]:
    """Whether anything could reach the target (lyapmj.studies.feasibility)."""
    f = m.get("feasibility")
    if not f:
        return []
    out = []
    eq = f["equilibrium"]
    if eq is not None:
        out.append(f"equilibrium (every attracted point on its target) {'inside' if eq['bound'] > 0 else 'OUTSIDE'} "
                   f"D(V): {eq['term']} <= {_f(eq['bound'])} there")
    p = f["path"]
    if not p["searched"]:
        out.append(f"path search: not run ({p['why']})")
    elif p["found"]:
        out.append(f"a motion to the target inside D(V) exists: {len(p['waypoints'])} waypoints, length "
                   f"{_f(p['length'])}; along it min margin {_f(p['min_margin'])}, MuJoCo min clearance "
                   f"{_f(p['min_clearance'])} ({p['min_clearance_pair']}): "
                   + ("contact-free" if p["contact_free"] else "NOT contact-free"))
    else:
        out.append(f"no motion to the target inside D(V) found ({p['valid_nodes']} roadmap nodes in D(V), "
                   f"{p['box']}): {p['why']}")
    return out


def comparison(all_metrics: list[dict]) -> list[tuple[str, list[str], list[list[str]]]]:
    """Per scenario with a variant its file sets side by side (``side_by_side``:
    the whole-body variants): (title, header, rows), every variant and engine
    side by side, one row per verdict and per judged pair."""
    by = {}
    for m in all_metrics:
        if row_of(m) == m["variant"]:           # the thesis's controller: its variants side by side
            by.setdefault(m["scenario"], []).append(m)
    out = []
    for name, ms in by.items():
        if not any(m.get("side_by_side") for m in ms):
            continue
        header = ["", *(f"{m['variant']} {m['engine']}" for m in ms)]
        rows = []
        for key in ("reaches target", "contact-free", "run"):
            rows.append([key, *(verdict_rows(m)[key] for m in ms)])
        rows.append(["equilibrium in D(V)", *(_equilibrium_cell(m["feasibility"]["equilibrium"]) for m in ms)])
        rows.append(["fixed-step headroom (min W / its decrease in one step)",
                     *("—" if not m.get("margin_headroom") else
                       f"{_f(m['margin_headroom']['steps'])} steps ({m['margin_headroom']['term']}, "
                       f"t = {_f(m['margin_headroom']['time'])})" for m in ms)])
        rows.append(["motion to target in D(V)", *(_path_cell(m["feasibility"]["path"]) for m in ms)])
        pairs = sorted({p for m in ms for p in m["min_clearance"]},
                       key=lambda p: min(m["min_clearance"].get(p, math.inf) for m in ms))
        for p in pairs:
            rows.append([f"min clearance {p}", *(_f(m["min_clearance"].get(p)) for m in ms)])
        out.append((name, header, rows))
    return out


def _equilibrium_cell(eq):
    return "—" if eq is None else f"{_yes(eq['bound'] > 0)} ({eq['term']} <= {_f(eq['bound'])})"


def _path_cell(p):
    if not p["searched"]:
        return f"not searched ({p['why']})"
    if p["found"]:
        return (f"{'yes, contact-free' if p['contact_free'] else 'in D(V), but **not** contact-free'} "
                f"(witness, clearance {_f(p['min_clearance'])})")
    if p.get("goal_nodes_start_signs") == 0:
        return "none: no configuration on the target in the start's part of D(V)"
    return "none found (the start and the target's configurations not connected)"


def _groups(all_metrics):
    """(scenario, row) -> its metrics, in report order (``row_of``)."""
    out = {}
    for m in all_metrics:
        out.setdefault((m["scenario"], row_of(m)), []).append(m)
    return out


def row_of(m: dict) -> str:
    """A run's row of its scenario: its variant, and its controller where that
    is not the thesis's (``thesis · cbf-qp``): beyond the thesis."""
    kind = m.get("controller", {}).get("kind", "lbcs")
    return m["variant"] if kind == "lbcs" else f"{m['variant']} · {kind}"


def anchor(name: str, row: str) -> str:
    """The report's anchor of a scenario's row."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", f"{name}-{row}").strip("-")


# ------------------------------------------------------------ the document ----
# The report is built once as a list of blocks, then rendered to Markdown and
# to HTML: ("h", level, text, anchor), ("p", text), ("i", text) (a quote),
# ("table", header, rows), ("matrix", columns, rows) (claims_matrix), ("key",
# metrics) (how to read the matrix),
# ("list", items), ("figures", paths), ("gallery", [(image, caption, link)]),
# ("video", path, caption). Cell text may mark a failed verdict as **no**.

CONTROLLERS_INTRO = (
    "Every controller is judged by the same verdicts, in the claims matrix above: a row per variant and "
    "controller, the thesis's (lbcs) first; a row with another controller is beyond the thesis. Each is judged "
    "on its own Lyapunov function (docs/controllers.md). The cost of each control step in physics, timed on a "
    "second run of the same motion, is set against a bare mj_step along that controller's own motion "
    "(this machine, this run: the numbers vary with the load).")

# The figure that stands for a run beside the claims: the thesis's own kind of
# figure (the robot drawn along its motion), as physics moved it.
KEY_FIGURE = "snapshots_physics"


def key(all_metrics: list[dict], marks: dict = MARKS) -> str:
    """How to read the claims matrix, its marks drawn as ``marks`` draws them."""
    engines = [m["engine"] for m in next(iter(_groups(all_metrics).values()), [])]
    order = ", then ".join(ENGINE_NAMES.get(e, e) for e in engines)
    return (f"Each cell: a mark per engine ({order}): {marks['ok']} holds, {marks['no']} fails, "
            f"{marks['unshown']} not shown (the run ended before the claim could be judged: it held until "
            f"then), {marks['undecided']} undecided (the reference's integrators disagree), {marks['na']} does "
            "not apply; beneath, the "
            "number behind each mark in the same order (hover over a mark for its verdict). "
            "Rows marked beyond the thesis are corrections or extensions, not the published scheme.")


def document(all_metrics: list[dict], assets: dict | None = None, compare: dict | None = None,
             robustness: list[dict] | None = None, controllers: dict | None = None,
             drives: list[dict] | None = None) -> list[tuple]:
    """``assets``: (scenario, variant) -> {"figures": [...], "videos": [...]}, paths
    relative to the report; ``compare``: scenario -> figures of its variants side by side;
    ``robustness``: the rows of a robustness study in the folder ``robustness``;
    ``drives``: each scenario's lyapmj.studies.drive_needs study (in ``drives/``);
    ``controllers``: where several controllers ran, {"figures": scenario ->
    their paths' figures, "cost": [(scenario, row, µs per control step, ×
    bare mj_step)]}, a run too short to time with None and its steps.
    First the claims matrix (and the robustness table); then, per scenario, the thesis's claim, each
    variant's verdict in a sentence, its key figure and its video's poster;
    then the details: every verdict's number, every run's numbers and figures."""
    assets, compare = assets or {}, compare or {}
    groups = _groups(all_metrics)
    doc = [("h", 1, TITLE, None), ("p", INTRO), ("key", all_metrics),
           ("matrix", *claims_matrix(all_metrics))]
    doc += _studies(robustness, controllers, drives)
    doc += _scenario_sections(groups, assets, controllers)
    doc += [("h", 2, "Details", "details"),
            ("p", "Every verdict with the number behind it, one row per run."),
            ("table", ["scenario", "variant", "engine", *labels(all_metrics).values()],
             [[m["scenario"], row_of(m), engine_label(m), *verdict_rows(m, labels(all_metrics)).values()]
              for m in all_metrics])]
    for name, header, rows in comparison(all_metrics):
        doc += [("h", 3, f"{name}: the thesis and whole-body variants side by side", None),
                ("p", "Minimum clearance (MuJoCo signed distance) of every judged pair over the run; "
                      "intended contacts (a tip holding the bar) are negative by design."),
                ("table", header, rows),
                ("figures", [f for f in compare.get(name, []) if f.endswith(".png")])]
    for (name, variant), ms in groups.items():
        doc += [("h", 3, f"{name} ({variant})", anchor(name, variant)), ("i", ms[0].get("source", ""))]
        if ms[0].get("notes"):
            doc.append(("p", ms[0]["notes"]))
        for m in ms:
            doc += [("h", 4, engine_label(m), None), ("list", detail_lines(m))]
        doc.append(("list", feasibility_lines(ms[0])))
        got = assets.get((name, variant), {})
        doc += [("video", v, "video") for v in got.get("videos", [])]
        doc.append(("figures", [f for f in got.get("figures", []) if f.endswith(".png")]))
    return doc


DRIVES_INTRO = ("Per scenario, on its real-drives variant: every claim that holds on the ideal drive, and the "
                "least torque limit (one factor on every limit of its drive) and servo bandwidth at which it "
                "still held, with the value below it that broke it (lyapmj drives; each search's runs and "
                "counterexample in drives/SCENARIO/).")


def _studies(robustness, controllers, drives=None) -> list[tuple]:
    """The robustness table, what the claims need of their drives and the
    controllers' costs, where they were studied."""
    doc = []
    if drives is not None:
        doc += [("h", 2, "What each claim needs of its drives", "drives"), ("p", DRIVES_INTRO)]
        for res in drives:
            doc += [("p", study_tables.drives_intro(res)), ("table", study_tables.DRIVES_HEADER, study_tables.drives_cells(res))]
    if robustness is not None:
        doc += [("h", 2, "Robustness in physics", "robustness"), ("p", study_tables.ROBUSTNESS_INTRO),
                ("table", *study_tables.robustness_cells(robustness, "robustness/"))]
    if controllers:
        doc += [("h", 2, "Controllers side by side", "controllers"), ("p", CONTROLLERS_INTRO),
                ("table", ["scenario", "row", "µs per control step", "× bare mj_step"],
                 [[n, r, f"{us:.3g}", f"{x:.2f}"] if us is not None else [n, r, "—", f"ends after {x} steps"]
                  for n, r, us, x in controllers["cost"]])]
    return doc


def _scenario_sections(groups, assets, controllers) -> list[tuple]:
    """Per scenario: the thesis's claim, each row's verdict in a sentence, the
    key figures and the videos' posters (and the controllers' paths)."""
    doc = [("h", 2, "The scenarios", None)]
    by_name = {}
    for (name, variant), ms in groups.items():
        by_name.setdefault(name, []).append((variant, ms))
    for name, variants in by_name.items():
        first = variants[0][1][0]
        doc += [("h", 3, f"{name}: {first.get('title', '')}", name),
                ("i", first.get("claim") or "The thesis states no claim for it."),
                ("list", [f"**{v}**{' (beyond the thesis)' if beyond_thesis(ms[0]) else ''}: {verdict_sentence(ms)}"
                          for v, ms in variants])]
        shown = []
        for v, _ in variants:
            got = assets.get((name, v), {})
            shown += [(f, f"{v}: the robot along its motion (physics)", None)
                      for f in got.get("figures", []) if Path(f).stem == KEY_FIGURE and f.endswith(".png")]
            shown += [(poster_of(x), f"{v}: the video's last frame (click to play)", x) for x in got.get("videos", [])]
        doc.append(("gallery", shown))
        if controllers:
            doc.append(("figures", [f for f in controllers["figures"].get(name, []) if f.endswith(".png")]))
    return doc


def markdown(all_metrics: list[dict], assets: dict | None = None, compare: dict | None = None,
             robustness: list[dict] | None = None, controllers: dict | None = None,
             drives: list[dict] | None = None) -> str:
    """The report as Markdown (figures linked)."""
    return render_markdown(document(all_metrics, assets, compare, robustness, controllers, drives))


def render_markdown(doc: list[tuple]) -> str:
    """A document (see ``document``) as Markdown, figures linked."""
    def cell(c):
        if isinstance(c, tuple):                 # (text, link)
            return f"[{cell(c[0])}]({c[1]})"
        return str(c).replace("|", "\\|")      # a "|" in a cell (geom pairs, |u|) must not split the table

    lines = []
    for b in doc:
        kind = b[0]
        if kind == "h":
            lines += [f"{'#' * b[1]} {b[2]}", ""]
        elif kind in ("p", "i"):
            lines += [f"*{b[1]}*" if kind == "i" else b[1], ""]
        elif kind == "key":
            lines += [key(b[1]), ""]
        elif kind == "table" and b[1]:
            lines += ["| " + " | ".join(cell(h) for h in b[1]) + " |", "|" + "---|" * len(b[1])]
            lines += ["| " + " | ".join(cell(c) for c in r) + " |" for r in b[2]] + [""]
        elif kind == "matrix":
            columns, rows = b[1], b[2]
            lines += ["| scenario | variant | " + " | ".join(f"{cell(c)}<br>*{cell(w)}*" for c, w in columns) + " |",
                      "|" + "---|" * (2 + len(columns))]
            for name, variant, beyond, cells in rows:
                marks = [" ".join(MARKS[st] for st, _, _ in c)
                         + ("<br>" + " · ".join(n or "–" for _, n, _ in c) if any(n for _, n, _ in c) else "")
                         for c in cells]
                lines.append(f"| {name} | {variant}{' *(beyond the thesis)*' if beyond else ''} | "
                             + " | ".join(cell(x) for x in marks) + " |")
            lines.append("")
        elif kind == "list" and b[1]:
            lines += [f"- {ln}" for ln in b[1]] + [""]
        elif kind == "figures" and b[1]:
            lines += [f"![{Path(f).stem}]({f})" for f in b[1]] + [""]
        elif kind == "gallery" and b[1]:
            lines += [f"[![{c}]({f})]({link})" if link else f"![{c}]({f})" for f, c, link in b[1]] + [""]
        elif kind == "video":
            lines += [f"- {b[2]}: [{b[1]}]({b[1]})", "", f"  [![{b[2]}]({poster_of(b[1])})]({b[1]})", ""]
    return "\n".join(lines).rstrip() + "\n"


def poster_of(video: str) -> str:
    """The poster image render.video writes beside a video (its last frame)."""
    v = Path(video)
    return str(v.with_name(v.stem + "-poster.png"))


_STYLE = ("body{font-family:sans-serif;max-width:1240px;margin:auto;padding:0 1em}"
          "h1{font-size:20px;margin:6px 0 2px}p{margin:2px 0 6px}body>p:first-of-type{font-size:14px}.key{font-size:12px;color:#444}"
          "table{border-collapse:collapse;font-size:12px}td,th{border:1px solid #ccc;padding:3px 5px;"
          "vertical-align:top}th{background:#eee}b{color:#b00}img{max-width:100%}"
          "table.claims{font-size:12px}table.claims th{font-weight:600;padding:1px 3px;line-height:1.1}"
          "table.claims th small{font-weight:400;font-size:10px;color:#555}table.claims td{text-align:center;padding:0 3px;line-height:1.05}"
          "table.claims td.name{text-align:left;white-space:nowrap}.num{font-size:10px;color:#333;white-space:nowrap}"
          ".mark{font-weight:700;font-size:13px;padding:0 2px}.ok{color:#1a7f37}.no{color:#c62828}"
          ".undecided{color:#b26a00}.unshown{color:#5b6b8c}.na{color:#999}.beyond{font-size:10px;color:#6a3d9a;font-style:italic}"
          ".figs{display:flex;flex-wrap:wrap;gap:8px}.figs img{width:48%}"
          ".gallery{display:flex;flex-wrap:wrap;gap:8px}.gallery figure{margin:0;width:24%}"
          "figcaption{font-size:12px;color:#444}")
GLYPHS = {"ok": "✓", "no": "✗", "unshown": "…", "undecided": "?", "na": "–"}


def html(all_metrics: list[dict], assets: dict | None = None, root: Path | None = None,
         compare: dict | None = None, standalone: bool = False, robustness: list[dict] | None = None,
         controllers: dict | None = None, drives: list[dict] | None = None) -> str:
    """The same document as a page, figures and videos linked relative to it
    (in ``root``), or with ``standalone`` all of them inside it."""
    return render_html(document(all_metrics, assets, compare, robustness, controllers, drives), root, TITLE,
                       standalone)


@dataclass(frozen=True)
class _Page:
    """Where a page's figures and videos come from: linked relative to ``root``,
    or (``standalone``) inside the page as data URIs."""
    root: Path | None
    standalone: bool

    def src(self, f, mime):
        if not self.standalone:
            return _html.escape(f)
        return f"data:{mime};base64,{base64.b64encode((self.root / f).read_bytes()).decode()}"

    def img(self, f, alt):
        e = _html.escape
        return f"<img alt='{e(alt)}' title='{e(f)}' src='{self.src(f, 'image/png')}'>"


def _text(t):
    return _html.escape(str(t)).replace("**no**", "<b>no</b>").replace("*(beyond the thesis)*", "(beyond the thesis)")


def _mark(st, detail):
    return f"<span class='mark {st}' title='{_html.escape(detail)}'>{GLYPHS[st]}</span>"


def _heading_html(b, page):
    anchor = f" id='{_html.escape(b[3])}'" if b[3] else ""
    return f"<h{b[1]}{anchor}>{_text(b[2])}</h{b[1]}>"


def _key_html(b, page):
    glyphs = {st: f"<span class='mark {st}'>{g}</span>" for st, g in GLYPHS.items()}
    return f"<p class='key'>{key(b[1], glyphs)}</p>"


def _table_html(b, page):
    return ("<table><tr>" + "".join(f"<th>{_text(h)}</th>" for h in b[1]) + "</tr>"
            + "".join("<tr>" + "".join(f"<td>{_td(c)}</td>" for c in r) + "</tr>" for r in b[2]) + "</table>")


def _td(c):
    """A cell's text, or (text, link) as a link."""
    return f"<a href='{_html.escape(c[1])}'>{_text(c[0])}</a>" if isinstance(c, tuple) else _text(c)


def _matrix_html(b, page):
    e = _html.escape
    columns, rows = b[1], b[2]
    head = "".join(f"<th>{e(c)}<br><small>{e(w)}</small></th>" for c, w in columns)
    body = []
    for i, (name, variant, beyond, cells) in enumerate(rows):
        tds = "".join("<td>" + "".join(_mark(st, d) for st, _, d in c)
                      + (f"<div class='num'>{' · '.join(e(n or '–') for _, n, _ in c)}</div>"
                         if any(n for _, n, _ in c) else "") + "</td>" for c in cells)
        span = sum(1 for r in rows if r[0] == name)
        first = i == 0 or rows[i - 1][0] != name      # rows come grouped by scenario
        body.append("<tr>" + (f"<td class='name' rowspan={span}><a href='#{e(name)}'>{e(name)}</a></td>"
                              if first else "")
                    + f"<td class='name'><a href='#{e(anchor(name, variant))}'>{e(variant)}</a>"
                    + (" <span class='beyond'>beyond the thesis</span>" if beyond else "") + f"</td>{tds}</tr>")
    return (f"<table class='claims' id='claims'><tr><th>scenario</th><th>variant</th>{head}</tr>"
            + "".join(body) + "</table>")


def _list_html(b, page):
    items = (re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", _text(ln)) for ln in b[1])
    return "<ul>" + "".join(f"<li>{ln}</li>" for ln in items) + "</ul>"


def _gallery_html(b, page):
    figs = []
    for f, caption, link in b[1]:
        pic = page.img(f, caption)
        if link and not page.standalone:           # standalone, the video plays in the details
            pic = f"<a href='{_html.escape(link)}'>{pic}</a>"
        figs.append(f"<figure>{pic}<figcaption>{_html.escape(caption)}</figcaption></figure>")
    return "<div class='gallery'>" + "".join(figs) + "</div>"


def _video_html(b, page):
    e = _html.escape
    link = "" if page.standalone else f": <a href='{e(b[1])}'>{e(b[1])}</a>"
    return (f"<p>{_text(b[2])}{link}</p><video controls preload='metadata' width='640' "
            f"poster='{page.src(poster_of(b[1]), 'image/png')}' src='{page.src(b[1], 'video/mp4')}'></video>")


# block kind -> its HTML; a table, list, figures or gallery block with no entries draws nothing
_HTML = {
    "h": _heading_html,
    "p": lambda b, page: f"<p>{_text(b[1])}</p>",
    "key": _key_html,
    "i": lambda b, page: f"<p><i>{_text(b[1])}</i></p>",
    "table": _table_html,
    "matrix": _matrix_html,
    "list": _list_html,
    "figures": lambda b, page: "<div class='figs'>" + "".join(page.img(f, Path(f).stem) for f in b[1]) + "</div>",
    "gallery": _gallery_html,
    "video": _video_html,
}
_EMPTY_DRAWS_NOTHING = ("table", "list", "figures", "gallery")


def render_html(doc: list[tuple], root: Path | None, title: str, standalone: bool = False) -> str:
    """A document as one page. Figures and videos are linked relative to the
    page, which lies in ``root``; ``standalone`` puts them inside the page as
    data URIs (one file to send, megabytes larger)."""
    e, page = _html.escape, _Page(root, standalone)
    out = ["<!doctype html><html lang='en'><head><meta charset='utf-8'>", f"<title>{e(title)}</title>",
           f"<style>{_STYLE}</style></head><body>"]
    out += [_HTML[b[0]](b, page) for b in doc
            if b[0] in _HTML and not (b[0] in _EMPTY_DRAWS_NOTHING and not b[1])]
    out.append("</body></html>")
    return "\n".join(out) + "\n"
