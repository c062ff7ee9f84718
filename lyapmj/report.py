"""report.md and report.html: one row per scenario, variant and engine, every
verdict with its number, then the details, figures and videos of each run."""

from __future__ import annotations

import base64
import html as _html
import math
from pathlib import Path


def _f(x, nd=3):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    if isinstance(x, float):
        return f"{x:.{nd}g}"
    return str(x)


def _yes(b):
    return "yes" if b else "**no**"


# the report's column for each verdict that lyapmj.metrics.verdicts decides
LABELS = {"completed": "run", "reaches_target": "reaches target", "time_to_target": "time to target",
          "V_non_increasing": "V non-increasing", "contact_free": "contact-free",
          "keeps_intended_contact": "keeps intended contact", "u_converged": "u -> 0",
          "drift": "drift from kinematic", "accel": "accel tracking",
          "no_side_slip": "no side slip", "stays_upright": "stays upright"}


def _cell(v):
    """A verdict as a cell: its mark and the number behind it; the detail
    alone where the verdict does not apply or is undecided."""
    if v["ok"] is None:
        return v["detail"] if v["detail"].startswith("undecided") else "—"
    return f"{_yes(v['ok'])} ({v['detail']})"


def verdict_rows(m: dict) -> dict:
    """The published claims of a run, each as its cell (verdict and number),
    as metrics decided them; and the two numbers of physics against the model."""
    V = m["verdicts"]
    rows = {}
    for key, label in LABELS.items():
        if key == "completed":
            rows[label] = V[key]["detail"]
        elif key == "drift":
            rows[label] = _f(m.get("max_deviation_from_kinematic"))       # physics against its reference
        elif key == "accel":
            rows[label] = _f(m.get("accel_tracking_error"))               # where accelerations are realised
        else:
            rows[label] = _cell(V[key])
    return rows


# a verdict's short name in the terminal's one line per run
SHORT = {"completed": "done", "reaches_target": "target", "time_to_target": "time", "V_non_increasing": "V",
         "contact_free": "clear", "keeps_intended_contact": "contact", "u_converged": "u->0",
         "no_side_slip": "no-slip", "stays_upright": "upright"}


def summary_line(m: dict) -> str:
    """One run as one line: scenario, variant, engine and each verdict that
    applies as NAME+ (holds), NAME- (fails) or NAME? (undecided: the
    integrators disagree)."""
    marks = []
    for key, short in SHORT.items():
        v = m["verdicts"][key]
        if v["ok"] is not None:
            marks.append(short + ("+" if v["ok"] else "-"))
        elif v["detail"].startswith("undecided"):
            marks.append(short + "?")
    return f"{m['scenario']:20s} {m['variant']:12s} {m['engine']:9s} " + " ".join(marks)


def summary(all_metrics: list[dict]) -> str:
    """What ``lyapmj validate`` prints: a line per run and the key to its marks."""
    lines = [summary_line(m) for m in all_metrics]
    key = ", ".join(f"{s}: {'completed' if k == 'completed' else LABELS[k]}" for k, s in SHORT.items())
    return "\n".join(lines + [f"(+ holds, - fails, ? undecided. {key})"])


TITLE = "lyapmj validation report"
INTRO = ("Each thesis scenario run in the kinematic reference and in MuJoCo physics. "
         "A verdict is what the numbers say, whatever the thesis claims.")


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
        lines.append(f"{name}: residual up to {_f(h['residual_max'])} (final {_f(h['residual_final'])}), "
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
    """Whether anything could reach the target (lyapmj.feasibility)."""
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
    """Per scenario with a whole-body variant: (title, header, rows), every
    variant and engine side by side, one row per verdict and per judged pair."""
    by = {}
    for m in all_metrics:
        by.setdefault(m["scenario"], []).append(m)
    out = []
    for name, ms in by.items():
        if not any(m["variant"] == "whole-body" for m in ms):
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
    """(scenario, variant) -> its metrics, in report order."""
    out = {}
    for m in all_metrics:
        out.setdefault((m["scenario"], m["variant"]), []).append(m)
    return out


# ------------------------------------------------------------ the document ----
# The report is built once as a list of blocks, then rendered to Markdown and
# to HTML: ("h", level, text, anchor), ("p", text), ("i", text) (a quote: the
# source), ("table", header, rows), ("list", items), ("figures", paths),
# ("video", path, inline). Cell text may mark a failed verdict as **no**.

def document(all_metrics: list[dict], assets: dict | None = None, compare: dict | None = None) -> list[tuple]:
    """``assets``: (scenario, variant) -> {"figures": [...], "videos": [...]}, paths
    relative to the report; ``compare``: scenario -> figures of its variants side by side."""
    assets, compare = assets or {}, compare or {}
    doc = [("h", 1, TITLE, None), ("p", INTRO)]
    cols = list(verdict_rows(all_metrics[0]).keys()) if all_metrics else []
    doc.append(("table", ["scenario", "variant", "engine", *cols],
                [[m["scenario"], m["variant"], m["engine"], *verdict_rows(m).values()] for m in all_metrics]))
    for name, header, rows in comparison(all_metrics):
        doc += [("h", 2, f"{name}: the thesis and whole-body variants side by side", None),
                ("p", "Minimum clearance (MuJoCo signed distance) of every judged pair over the run; "
                      "intended contacts (a tip holding the bar) are negative by design."),
                ("table", header, rows),
                ("figures", [f for f in compare.get(name, []) if f.endswith(".png")])]
        doc += [("video", x, f"video, {v}", False) for (n, v), got in assets.items() if n == name
                for x in got.get("videos", [])]
    doc.append(("h", 2, "Details", None))
    for (name, variant), ms in _groups(all_metrics).items():
        doc += [("h", 3, f"{name} ({variant})", f"{name}-{variant}"), ("i", ms[0].get("source", ""))]
        if ms[0].get("notes"):
            doc.append(("p", ms[0]["notes"]))
        for m in ms:
            doc += [("h", 4, m["engine"], None), ("list", detail_lines(m))]
        doc.append(("list", feasibility_lines(ms[0])))
        got = assets.get((name, variant), {})
        doc += [("video", v, "video", True) for v in got.get("videos", [])]
        doc.append(("figures", [f for f in got.get("figures", []) if f.endswith(".png")]))
    return doc


def markdown(all_metrics: list[dict], assets: dict | None = None, compare: dict | None = None) -> str:
    """The report as Markdown (figures linked)."""
    return render_markdown(document(all_metrics, assets, compare))


def render_markdown(doc: list[tuple]) -> str:
    """A document (see ``document``) as Markdown, figures linked."""
    def cell(c):
        return str(c).replace("|", "\\|")      # a "|" in a cell (geom pairs, |u|) must not split the table

    lines = []
    for b in doc:
        kind = b[0]
        if kind == "h":
            lines += [f"{'#' * b[1]} {b[2]}", ""]
        elif kind in ("p", "i"):
            lines += [b[1] if kind == "p" else f"*{b[1]}*", ""]
        elif kind == "table":
            lines += ["| " + " | ".join(cell(h) for h in b[1]) + " |", "|" + "---|" * len(b[1])]
            lines += ["| " + " | ".join(cell(c) for c in r) + " |" for r in b[2]] + [""]
        elif kind == "list" and b[1]:
            lines += [f"- {ln}" for ln in b[1]] + [""]
        elif kind == "figures" and b[1]:
            lines += [f"![{Path(f).stem}]({f})" for f in b[1]] + [""]
        elif kind == "video":
            lines += [f"- {b[2]}: [{b[1]}]({b[1]})", "", f"  [![{b[2]}]({poster_of(b[1])})]({b[1]})", ""]
    return "\n".join(lines).rstrip() + "\n"


def poster_of(video: str) -> str:
    """The poster image render.video writes beside a video (its last frame)."""
    v = Path(video)
    return str(v.with_name(v.stem + "-poster.png"))


_STYLE = ("body{font-family:sans-serif;max-width:1200px;margin:auto;padding:1em}"
          "table{border-collapse:collapse;font-size:12px}td,th{border:1px solid #ccc;padding:3px 5px;"
          "vertical-align:top}th{background:#eee}b{color:#b00}img{max-width:100%}"
          ".figs{display:flex;flex-wrap:wrap;gap:8px}.figs img{width:48%}")


def html(all_metrics: list[dict], assets: dict | None = None, root: Path | None = None,
         compare: dict | None = None) -> str:
    """A standalone page of the same document: figures embedded (PNG as data
    URIs, read from ``root``), videos linked relative to the page."""
    return render_html(document(all_metrics, assets, compare), root, TITLE)


def render_html(doc: list[tuple], root: Path | None, title: str) -> str:
    """A document as one standalone page: PNG figures embedded from ``root``."""
    e = _html.escape

    def text(t):
        return e(str(t)).replace("**no**", "<b>no</b>")

    def img(f):
        data = base64.b64encode((root / f).read_bytes()).decode() if root else ""
        return f"<img alt='{e(Path(f).stem)}' title='{e(f)}' src='data:image/png;base64,{data}'>"

    out = ["<!doctype html><html><head><meta charset='utf-8'>", f"<title>{e(title)}</title>",
           f"<style>{_STYLE}</style></head><body>"]
    for b in doc:
        kind = b[0]
        if kind == "h":
            anchor = f" id='{e(b[3])}'" if b[3] else ""
            out.append(f"<h{b[1]}{anchor}>{text(b[2])}</h{b[1]}>")
        elif kind == "p":
            out.append(f"<p>{text(b[1])}</p>")
        elif kind == "i":
            out.append(f"<p><i>{text(b[1])}</i></p>")
        elif kind == "table":
            out.append("<table><tr>" + "".join(f"<th>{text(h)}</th>" for h in b[1]) + "</tr>"
                       + "".join("<tr>" + "".join(f"<td>{text(c)}</td>" for c in r) + "</tr>" for r in b[2])
                       + "</table>")
        elif kind == "list" and b[1]:
            out.append("<ul>" + "".join(f"<li>{text(ln)}</li>" for ln in b[1]) + "</ul>")
        elif kind == "figures" and b[1]:
            out.append("<div class='figs'>" + "".join(img(f) for f in b[1]) + "</div>")
        elif kind == "video":
            still = e(poster_of(b[1]))
            out.append(f"<p>{text(b[2])}: <a href='{e(b[1])}'>{e(b[1])}</a></p>"
                       + (f"<video controls width='640' poster='{still}' src='{e(b[1])}'></video>" if b[3] else
                          f"<br><img alt='{text(b[2])}' width='320' src='{still}'>"))
    out.append("</body></html>")
    return "\n".join(out) + "\n"
