"""The tables of the studies beside the claims matrix: the robustness study
(lyapmj.studies.robustness) and what each claim needs of its drives
(lyapmj.studies.drive_needs), from the records those studies wrote."""

from __future__ import annotations


ROBUSTNESS_INTRO = ("Per claim that holds in a scenario's undisturbed physics run, in each variant studied (its own; under "
         "lyapmj validate also its real-drives variant, where a push meets torque limits), the smallest change "
         "found on each axis "
         "that breaks it (lyapmj falsify: LO, HI, a scan, then bisection), linked to its counterexample; "
         "\"holds to HI\" where none was found.")


def robustness_cells(rows, prefix: str = "") -> tuple[list, list]:
    """(header, rows) of the robustness table: per scenario and claim, the
    smallest break found on each axis; a break is (text, its counterexample's
    path with ``prefix``)."""
    axes = list(dict.fromkeys(r["axis"] for r in rows))
    at = {(r["scenario"], r["variant"], r["claim"], r["axis"]): r for r in rows}
    keys = list(dict.fromkeys((r["scenario"], r["variant"], r["claim"]) for r in rows))
    return (["scenario", "variant", "claim", *axes],
            [[sc, v, claim, *("—" if (sc, v, claim, ax) not in at else _robustness_cell(at[sc, v, claim, ax], prefix)
                              for ax in axes)] for sc, v, claim in keys])


def robustness_table(rows) -> str:
    """The robustness table as Markdown."""
    header, body = robustness_cells(rows)
    lines = ["# Robustness of the thesis's claims in physics", "", ROBUSTNESS_INTRO, "",
             "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(c if isinstance(c, str) else f"[{c[0]}]({c[1]})" for c in r) + " |" for r in body]
    return "\n".join(lines) + "\n"


def _robustness_cell(r, prefix):
    if not r["found"]:
        return f"holds to {r['hi']:g} ({r['runs']} runs)"
    link = f"{prefix}{r['folder']}/counterexample.toml"
    if r["holds_up_to"] is None:
        return "fails at 0", link
    return f"holds to {r['holds_up_to']:g}, breaks at {r['fails_at']:g} ({r['runs']} runs)", link


DRIVES_HEADER = ["claim", "least torque factor holding", "fails at", "runs", "least bandwidth holding (Hz)", "fails at",
          "runs"]


def drives_cells(res: dict) -> list[list[str]]:
    """Per claim searched: the least torque factor (and bandwidth) found
    holding, the bracket, the runs."""
    rows = []
    for claim, e in res["claims"].items():
        cells = [claim]
        for k in ("torque", "bandwidth"):
            cell = _drives_cells(e.get(k))
            top = e.get("torque_at_top_bandwidth") if k == "torque" else None
            if top is not None:
                bw = top["fixed"]["physics.drive.bandwidth"]
                more = _drives_cells(top)
                cell = [f"{cell[0]}; at {bw:.3g} Hz: {more[0]}", more[1], f"{cell[2]} + {more[2]}"]
            cells += cell
        rows.append(cells)
    return rows


def drives_intro(res: dict) -> str:
    drive = res["drive"] + (f", the {res['drive_from']} variant's" if res["drive_from"] != res["variant"] else "")
    not_held = [c for c, o in res["ideal"].items() if o not in ("holds", "does not apply")]
    return (f"What each claim of {res['scenario']} ({res['variant']}, {drive} drive) needs: the torque factor "
            f"multiplies every torque limit of the drive (1: the catalogue's). Searched from "
            f"{res['covering_torque_scale']:.3g}, which covers twice the ideal drive's peak force."
            + (f" Not searched (they do not hold on the ideal drive): {', '.join(not_held)}." if not_held else ""))


def drives_table(res: dict) -> str:
    """The study as Markdown: its intro and ``cells``."""
    rows = ["| " + " | ".join(DRIVES_HEADER) + " |", "|" + "---|" * len(DRIVES_HEADER)]
    rows += ["| " + " | ".join(r) + " |" for r in drives_cells(res)]
    return "\n".join([drives_intro(res), "", *rows]) + "\n"


def _drives_cells(x) -> list[str]:
    """A search's (least holding, fails at, runs) cells."""
    if x is None:
        return ["—", "—", "—"]
    if x.get("refused"):
        why = x["refused"].split(": ", 1)[-1].split(": start from")[0]
        return [f"none shown: {why}", "—", "1"]
    if x["fails_at_start"]:
        return [f"none: fails at {x['fails_at']:.3g}, the start, already", "—", str(x["runs"])]
    ns = x.get("not_shown_from")
    held = f"{x['least_holding']:.3g}" + (f" (not shown from {ns['at']:.3g} on: {ns['why']})" if ns else "")
    return [held, "—" if x["fails_at"] is None else f"{x['fails_at']:.3g}", str(x["runs"])]
