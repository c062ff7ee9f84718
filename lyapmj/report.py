"""report.md and report.html: one row per scenario, variant and engine, every
verdict with its number, then the details, figures and videos of each run."""

from __future__ import annotations

import base64
import html as _html
import math
from pathlib import Path

# "Reaches the target in about N units of time" holds if it settles by 1.5 N.
ABOUT = 1.5
# An intended contact (the tip on the wall of Table 2.3) is kept if it touches
# for 99 % of the run.
KEPT = 0.99
# The no-side-slip constraint (5.1), (6.1) is kept if the platform's sideways
# velocity stays within 1 % of its peak speed.
SLIP = 0.01


def _f(x, nd=3):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    if isinstance(x, float):
        return f"{x:.{nd}g}"
    return str(x)


def _yes(b):
    return "yes" if b else "**no**"


def _intended(m):
    got = m.get("intended_contacts") or {}
    if not got:
        return "—"
    return "; ".join(f"{_yes(g['touching_fraction'] >= KEPT)} ({pair}: touching "
                     f"{100 * g['touching_fraction']:.3g} % of the run, gap up to {_f(g['max_gap'])})"
                     for pair, g in got.items())


def verdict_rows(m: dict) -> dict:
    """The published claims of a run, each as (verdict, number)."""
    reached = m["target_reached"]
    conv = m["convergence_time"]
    claimed = m.get("claimed_time")
    ld = m["left_domain"]
    dv = m["diverged"]
    # intended contacts (a tip holding the bar) are judged in their own column
    judged = {p: d for p, d in m["min_clearance"].items() if p not in (m.get("intended_contacts") or {})}
    worst = min(judged.items(), key=lambda kv: kv[1]) if judged else ("—", None)
    ended = ("completed" if m["completed"] else
             f"left D(V) at t = {_f(ld['time'])} ({ld['term']})" if ld else
             f"diverged at t = {_f(dv['time'])}")
    rows = {
        "run": ended,
        "reaches target": f"{_yes(reached)} (error {_f(m['final_error'])}, tol {_f(m['tolerance'])})",
        "time to target": (f"never (claimed ~{_f(claimed)})" if conv is None else
                           f"{_yes(claimed is None or conv <= ABOUT * claimed)} ({_f(conv)}, claimed ~{_f(claimed)})"),
        "V non-increasing": f"{_yes(m['V_monotone'])} (max rise {_f(m['V_max_increase'])})",
        "contact-free": f"{_yes(m['contact_free'])} (min clearance {_f(worst[1])} at {worst[0]})",
        "keeps intended contact": _intended(m),
        "u -> 0": f"{_yes(m['u_converged'])} (max |u| over the last 10 %: {_f(m['u_tail_max'])})",
        "drift from kinematic": (_f(m.get("max_deviation_from_kinematic"))
                                 if m["engine"] == "physics" else "—"),
        "accel tracking": (_f(m.get("accel_tracking_error")) if m["engine"] == "physics" else "—"),
        "no side slip": (f"{_yes(m['lateral_slip_max'] <= SLIP * max(m['platform_speed_max'], 1e-300))} "
                         f"(lateral {_f(m['lateral_slip_max'])} at peak speed {_f(m['platform_speed_max'])})"
                         if "lateral_slip_max" in m else "—"),
        "stays upright": ((f"{_yes(not m['platform_tipped'])} (tilt up to {_f(m['platform_tilt_max'])} rad"
                           + (f", over at t = {_f(m['platform_tipped_time'])})" if m["platform_tipped"] else ")"))
                          if m.get("platform_can_tilt") else "—"),
    }
    chk = m.get("reference_check")
    if chk and not chk["agree"]:
        # two integrators of one flow disagree: the numbers are the methods', not the scheme's
        other = (f"{chk['method']}: {chk['status']} at t = {_f(chk['end_time'])}, "
                 f"error {_f(chk['final_error'])}")
        for k in ("run", "reaches target", "time to target", "V non-increasing", "contact-free", "u -> 0"):
            rows[k] = f"undecided: the integrators disagree (reference: {rows[k]}; {other})"
    return rows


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
    for k in sorted(m):
        if k.endswith("_residual_max"):
            h = k[:-len("_residual_max")]
            lines.append(f"{h}: residual up to {_f(m[k])} (final {_f(m[h + '_residual_final'])}), "
                         f"length error up to {_f(m[h + '_length_error_max'])}, "
                         f"tilt up to {_f(m[h + '_tilt_max'])} rad")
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


def markdown(all_metrics: list[dict], assets: dict | None = None, compare: dict | None = None) -> str:
    """``assets``: (scenario, variant) -> {"figures": [...], "videos": [...]}, paths
    relative to the report; ``compare``: scenario -> figures of its variants side by side."""
    assets, compare = assets or {}, compare or {}
    lines = [f"# {TITLE}", "", INTRO, ""]
    cols = list(verdict_rows(all_metrics[0]).keys()) if all_metrics else []
    lines.append("| scenario | variant | engine | " + " | ".join(cols) + " |")
    lines.append("|" + "---|" * (3 + len(cols)))
    for m in all_metrics:
        row = verdict_rows(m)
        # a "|" inside a cell (geom pairs, |u|) must not split the Markdown table
        lines.append(f"| {m['scenario']} | {m['variant']} | {m['engine']} | "
                     + " | ".join(row[c].replace("|", "\\|") for c in cols) + " |")
    for name, header, rows in comparison(all_metrics):
        lines += ["", f"## {name}: the thesis and whole-body variants side by side", "",
                  "Minimum clearance (MuJoCo signed distance) of every judged pair over the run; "
                  "intended contacts (a tip holding the bar) are negative by design.", "",
                  "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        lines += ["| " + " | ".join(c.replace("|", "\\|") for c in r) + " |" for r in rows]
        lines += [""] + [f"![{Path(f).stem}]({f})" for f in compare.get(name, []) if f.endswith(".png")]
        for (n, v), got in assets.items():
            if n == name:
                lines += [f"- video, {v}: [{x}]({x})" for x in got.get("videos", [])]
    lines += ["", "## Details", ""]
    for (name, variant), ms in _groups(all_metrics).items():
        lines += [f"### {name} ({variant}): {ms[0].get('source', '')}", ""]
        if ms[0].get("notes"):
            lines += [ms[0]["notes"], ""]
        for m in ms:
            lines += [f"#### {m['engine']}", ""] + [f"- {ln}" for ln in detail_lines(m)] + [""]
        lines += [f"- {ln}" for ln in feasibility_lines(ms[0])] + [""]
        got = assets.get((name, variant), {})
        for v in got.get("videos", []):
            lines += [f"- video: [{v}]({v})"]
        for f in got.get("figures", []):
            if f.endswith(".png"):
                lines += [f"![{Path(f).stem}]({f})"]
        lines.append("")
    return "\n".join(lines) + "\n"


def html(all_metrics: list[dict], assets: dict | None = None, root: Path | None = None,
         compare: dict | None = None) -> str:
    """A standalone page: the same content, figures embedded (PNG as data URIs),
    videos linked relative to the page in ``root``."""
    assets, compare = assets or {}, compare or {}
    e = _html.escape
    cols = list(verdict_rows(all_metrics[0]).keys()) if all_metrics else []
    out = ["<!doctype html><html><head><meta charset='utf-8'>", f"<title>{e(TITLE)}</title>",
           "<style>body{font-family:sans-serif;max-width:1200px;margin:auto;padding:1em}"
           "table{border-collapse:collapse;font-size:12px}td,th{border:1px solid #ccc;padding:3px 5px;"
           "vertical-align:top}th{background:#eee}b{color:#b00}img{max-width:100%}"
           ".figs{display:flex;flex-wrap:wrap;gap:8px}.figs img{width:48%}</style></head><body>",
           f"<h1>{e(TITLE)}</h1><p>{e(INTRO)}</p><table><tr><th>scenario</th><th>variant</th><th>engine</th>"
           + "".join(f"<th>{e(c)}</th>" for c in cols) + "</tr>"]
    for m in all_metrics:
        row = verdict_rows(m)
        cells = [e(row[c]).replace("**no**", "<b>no</b>") for c in cols]
        out.append(f"<tr><td>{e(m['scenario'])}</td><td>{e(m['variant'])}</td><td>{e(m['engine'])}</td>"
                   + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
    out.append("</table>")
    for name, header, rows in comparison(all_metrics):
        out.append(f"<h2>{e(name)}: the thesis and whole-body variants side by side</h2><table><tr>"
                   + "".join(f"<th>{e(h)}</th>" for h in header) + "</tr>"
                   + "".join("<tr>" + "".join(f"<td>{e(c).replace('**no**', '<b>no</b>')}</td>" for c in r) + "</tr>"
                             for r in rows) + "</table>")
        for f in compare.get(name, []):
            if f.endswith(".png"):
                data = base64.b64encode((root / f).read_bytes()).decode() if root else ""
                out.append(f"<img alt='{e(Path(f).stem)}' title='{e(f)}' src='data:image/png;base64,{data}'>")
        for (n, v), got in assets.items():
            if n == name:
                out += [f"<p>video, {e(v)}: <a href='{e(x)}'>{e(x)}</a></p>" for x in got.get("videos", [])]
    for (name, variant), ms in _groups(all_metrics).items():
        out.append(f"<h2 id='{e(name)}-{e(variant)}'>{e(name)} ({e(variant)})</h2><p><i>{e(ms[0].get('source', ''))}</i></p>")
        if ms[0].get("notes"):
            out.append(f"<p>{e(ms[0]['notes'])}</p>")
        for m in ms:
            out.append(f"<h3>{e(m['engine'])}</h3><ul>" + "".join(f"<li>{e(ln)}</li>" for ln in detail_lines(m))
                       + "</ul>")
        out.append("<ul>" + "".join(f"<li>{e(ln)}</li>" for ln in feasibility_lines(ms[0])) + "</ul>")
        got = assets.get((name, variant), {})
        for v in got.get("videos", []):
            out.append(f"<p>video: <a href='{e(v)}'>{e(v)}</a></p><video controls width='640' src='{e(v)}'></video>")
        figs = [f for f in got.get("figures", []) if f.endswith(".png")]
        if figs:
            out.append("<div class='figs'>")
            for f in figs:
                data = base64.b64encode((root / f).read_bytes()).decode() if root else ""
                out.append(f"<img alt='{e(Path(f).stem)}' title='{e(f)}' src='data:image/png;base64,{data}'>")
            out.append("</div>")
    out.append("</body></html>")
    return "\n".join(out) + "\n"
