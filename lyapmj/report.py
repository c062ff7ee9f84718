"""report.md: one row per scenario and engine, every verdict with its number."""

from __future__ import annotations

import math

# "Reaches the target in about N units of time" holds if it settles by 1.5 N.
ABOUT = 1.5
# An intended contact (the tip on the wall of Table 2.3) is kept if it touches
# for 99 % of the run.
KEPT = 0.99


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
                     f"{100 * g['touching_fraction']:.2g} % of the run, gap up to {_f(g['max_gap'])})"
                     for pair, g in got.items())


def verdict_rows(m: dict) -> dict:
    """The published claims of a run, each as (verdict, number)."""
    reached = m["target_reached"]
    conv = m["convergence_time"]
    claimed = m.get("claimed_time")
    ld = m["left_domain"]
    dv = m["diverged"]
    worst = min(m["min_clearance"].items(), key=lambda kv: kv[1]) if m["min_clearance"] else ("—", None)
    ended = ("completed" if m["completed"] else
             f"left D(V) at t = {_f(ld['time'])} ({ld['term']})" if ld else
             f"diverged at t = {_f(dv['time'])}")
    return {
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
    }


def markdown(all_metrics: list[dict]) -> str:
    lines = ["# lyapmj validation report", "",
             "Each thesis scenario run in the kinematic reference and in MuJoCo physics. "
             "A verdict is what the numbers say, whatever the thesis claims.", ""]
    cols = list(verdict_rows(all_metrics[0]).keys()) if all_metrics else []
    lines.append("| scenario | variant | engine | " + " | ".join(cols) + " |")
    lines.append("|" + "---|" * (3 + len(cols)))
    for m in all_metrics:
        row = verdict_rows(m)
        # a "|" inside a cell (geom pairs, |u|) must not split the Markdown table
        lines.append(f"| {m['scenario']} | {m['variant']} | {m['engine']} | "
                     + " | ".join(row[c].replace("|", "\\|") for c in cols) + " |")
    lines += ["", "## Details", ""]
    seen = set()
    for m in all_metrics:
        if (m["scenario"], m["variant"]) not in seen:
            seen.add((m["scenario"], m["variant"]))
            lines += [f"### {m['scenario']} ({m['variant']}): {m.get('source', '')}", ""]
            if m.get("notes"):
                lines += [m["notes"], ""]
        lines.append(f"#### {m['engine']}")
        lines.append("")
        if m["left_domain"]:
            lines.append(f"- left D(V): {m['left_domain']['reason']}")
        if m["diverged"]:
            lines.append(f"- diverged: {m['diverged']['reason']}")
        lines.append(f"- final error {_f(m['final_error'], 4)} at t = {_f(m['time_end'], 4)}; "
                     f"V {_f(m['V_initial'], 4)} -> {_f(m['V_final'], 4)}")
        tight = sorted(m["min_margin"].items(), key=lambda kv: kv[1])[:3]
        lines.append("- smallest margins: " + ", ".join(f"{k} = {_f(v)}" for k, v in tight))
        for c in m["contacts"]:
            kind = "intended" if c["intended"] else "COLLISION"
            lines.append(f"- {kind}: {c['geom1']} / {c['geom2']} from t = {_f(c['first_time'])}, "
                         f"depth {_f(c['max_penetration'])}")
        lines.append("- peak speed: " + ", ".join(f"{k} {_f(v)}" for k, v in m["peak_speed"].items()))
        lines.append("- peak acceleration: " + ", ".join(f"{k} {_f(v)}" for k, v in m["peak_accel"].items()))
        lines.append("")
    return "\n".join(lines) + "\n"
