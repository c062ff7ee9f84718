"""What a sweep found, for people: every run as one outcome class, maps over
two axes, shares over one axis with their 95 % Wilson intervals, written to
DIR/figures/ and DIR/report.md, DIR/report.html (the validation report's
renderers).

The outcome classes are lyapmj.studies.sweep's (``outcome``).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from lyapmj.judge.rates import clopper_pearson, wilson
from lyapmj.claims.registry import BUILTIN
from lyapmj.output.files import write_atomic
from lyapmj.output.report import render_html, render_markdown
from lyapmj.scenarios.scenario import get_path, read_dict
from lyapmj.scenarios.schema import number
from lyapmj.judge.rates import OUTCOMES, outcome

COLORS = ("#7f7f7f", "#bcbd22", "#9467bd", "#d62728", "#2ca02c", "#ff7f0e", "#1f77b4")
BINS = 10            # a sampled axis is cut into this many bins for its shares


def claims_in(rows) -> list[str]:
    """The claims a table's rows were judged by, in their columns' order."""
    return list(dict.fromkeys(k[:-len("_outcome")] for r in rows[:1] for k in r if k.endswith("_outcome")))


def shares(rows, path, values=None):
    """Over one axis: per value (a grid's) or bin (a sample's), the runs, how
    many reached the target contact-free, and the Wilson interval."""
    x = np.array([r[path] for r in rows], float)
    if values is not None:
        groups = [(v, x == v) for v in values]
    else:
        edges = np.linspace(x.min(), x.max(), BINS + 1)
        idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, BINS - 1)
        groups = [(0.5 * (edges[b] + edges[b + 1]), idx == b) for b in range(BINS)]
    out = []
    for v, sel in groups:
        n = int(sel.sum())
        if not n:
            continue
        k = sum(outcome(r) == "reached, contact-free" for r, s in zip(rows, sel) if s)
        lo, hi = wilson(k, n)
        out.append({"value": float(v), "runs": n, "reached_contact_free": k, "share": k / n, "low": lo, "high": hi})
    return out


def failure_rates(rows) -> list[dict]:
    """Per verdict that applies to some run: of the runs it was decided in
    (held or failed), how many failed it, the rate with its 95 % Wilson
    interval and its 95 % Clopper-Pearson interval (exact: never narrower
    than the coverage asked), and (for a verdict judged along the run) the mean share of
    samples in violation; beside them, in a column of their own, the runs
    where it was not shown (the run ended before it could be judged, or the
    reference left it undecided): never counted as a pass, nor in the rate."""
    out = []
    for k in claims_in(rows) or [c.name for c in BUILTIN]:
        got = [_outcome_of(r, k) for r in rows]
        decided = [r for r, o in zip(rows, got) if o in ("holds", "fails")]
        unshown = sum(o == "not shown" for o in got)
        if not decided and not unshown:
            continue
        failed = sum(o == "fails" for o in got)
        lo, hi = wilson(failed, len(decided)) if decided else (None, None)
        cp = clopper_pearson(failed, len(decided)) if decided else (None, None)
        frac = [r[f"{k}_violation_fraction"] for r in decided if r.get(f"{k}_violation_fraction") is not None]
        out.append({"verdict": k, "runs": len(decided), "failed": failed,
                    "rate": failed / len(decided) if decided else None, "low": lo, "high": hi,
                    "exact_low": cp[0], "exact_high": cp[1],
                    "not_shown": unshown, "violation_fraction_mean": float(np.mean(frac)) if frac else None})
    return out


def _outcome_of(row, k) -> str | None:
    """A row's outcome of verdict k; a table written before outcomes had
    only ``ok`` (True, False, None: a None there is not a pass either)."""
    if f"{k}_outcome" in row:
        return row[f"{k}_outcome"]
    return None if row.get(k) is None else "holds" if row[k] else "fails"


def _published(manifest):
    spec = manifest["spec"]
    data = read_dict(spec["scenario"], spec["variant"])
    out = {}
    for a in spec["vary"] + spec["sample"]:
        value = get_path(data, a["path"])
        if value is not None:                  # (no force limit: nothing to mark)
            out[a["path"]] = number(value, a["path"])
    return out


def _map(ax, rows, px, py, what, published):
    import matplotlib.colors as mcolors
    x = np.array([r[px] for r in rows], float)
    y = np.array([r[py] for r in rows], float)
    if what == "outcome":
        c = [OUTCOMES.index(outcome(r)) for r in rows]
        sc = ax.scatter(x, y, c=c, cmap=mcolors.ListedColormap(COLORS), vmin=-0.5, vmax=len(OUTCOMES) - 0.5,
                        s=_size(len(rows)), marker="s", linewidths=0)
        for i, name in enumerate(OUTCOMES):
            if i in c:
                ax.scatter([], [], color=COLORS[i], marker="s", label=name)
        ax.legend(fontsize=7, loc="best", framealpha=0.8)
    else:
        key = "convergence_time" if what == "convergence time" else "min_clearance"
        v = np.array([np.nan if r.get(key) is None else r[key] for r in rows], float)
        sc = ax.scatter(x, y, c=v, cmap="viridis", s=_size(len(rows)), marker="s", linewidths=0)
        ax.figure.colorbar(sc, ax=ax, label=what)
    if px in published and py in published:
        ax.plot(published[px], published[py], "k*", ms=14, mfc="none", label="published")
    ax.set_xlabel(px)
    ax.set_ylabel(py)


def _size(n):
    return max(4.0, min(120.0, 6000.0 / max(n, 1)))


def write(out: Path, table_path: Path) -> list[Path]:
    """Figures and report.md, report.html of the sweep in ``out``; returns the files."""
    import matplotlib
    matplotlib.use("Agg")
    import pyarrow.parquet as pq
    out = Path(out)
    man = json.loads((out / "sweep.json").read_text())
    spec = man["spec"]
    rows = pq.read_table(table_path).to_pylist()
    engines = list(dict.fromkeys(r["engine"] for r in rows))
    (out / "figures").mkdir(parents=True, exist_ok=True)
    name = f"{spec['scenario']} ({spec['variant'] or 'its own variant'})"
    doc = [("h", 1, f"Sweep of {name}", None), ("p", _what_ran(man))]
    doc += _outcomes(rows, engines) + _failures(rows, engines)
    files = []
    for path in [a["path"] for a in spec["vary"] + spec["sample"]]:
        doc += _over_one_axis(out, man, rows, engines, path, files)
    doc += _maps(out, man, rows, engines, files)
    doc.append(("p", "The table: table.parquet (one row per run and engine); the spec, versions and machine: "
                     "sweep.json."))
    write_atomic(out / "report.md", render_markdown(doc))
    # one file: a sweep's few maps are small, and the page is what gets passed on
    write_atomic(out / "report.html", render_html(doc, out, f"Sweep of {name}", standalone=True))
    return files + [out / "report.md", out / "report.html"]


def _what_ran(man) -> str:
    spec = man["spec"]
    return (f"{man['runs']} runs, each `lyapmj run --set` with the values of its row, over "
            + ", ".join(f"{a['path']} from {a['lo']:g} to {a['hi']:g}"
                        + (f" ({a['n']} values)" if a.get("n") else f" ({spec['samples']} samples, seed "
                                                                      f"{spec['seed']})")
                        for a in spec["vary"] + spec["sample"])
            + (f"; duration {spec['duration']:g}" if spec["duration"] else "") + ".")


def _saved(fig, out, name, files) -> str:
    import matplotlib.pyplot as plt
    f = out / "figures" / name
    fig.savefig(f, dpi=110, bbox_inches="tight")
    plt.close(fig)
    files.append(f)
    return str(f.relative_to(out))


def _over_one_axis(out, man, rows, engines, path, files) -> list:
    """The share reached and contact-free over one axis, per engine: a table each and one figure."""
    import matplotlib.pyplot as plt
    spec, published = man["spec"], _published(man)
    grid = {a["path"]: np.linspace(a["lo"], a["hi"], a["n"]).tolist() for a in spec["vary"]}
    doc = [("h", 2, f"Over {path}", None)]
    fig, ax = plt.subplots(figsize=(6.5, 3.6))
    for e in engines:
        sh = shares([r for r in rows if r["engine"] == e], path, grid.get(path))
        x = [s["value"] for s in sh]
        ax.plot(x, [s["share"] for s in sh], "o-", label=e)
        ax.fill_between(x, [s["low"] for s in sh], [s["high"] for s in sh], alpha=0.2)
        doc.append(("table", [f"{path} ({e})", "runs", "reached, contact-free", "share", "95 % interval"],
                    [[f"{s['value']:.4g}", str(s["runs"]), str(s["reached_contact_free"]), f"{s['share']:.3g}",
                      f"{s['low']:.3g} to {s['high']:.3g}"] for s in sh]))
    if path in published:
        ax.axvline(published[path], color="k", ls="--", lw=1, label="published")
    ax.set_xlabel(path)
    ax.set_ylabel("reached, contact-free (share)")
    ax.set_ylim(-0.05, 1.05)
    ax.legend(fontsize=8)
    return doc + [("figures", [_saved(fig, out, f"share_{_slug(path)}.png", files)])]


def _maps(out, man, rows, engines, files) -> list:
    """Maps over the first two axes, per engine: outcome, convergence time, least clearance."""
    import matplotlib.pyplot as plt
    spec = man["spec"]
    axes = [a["path"] for a in spec["vary"] + spec["sample"]]
    if len(axes) < 2:
        return []
    px, py = axes[0], axes[1]
    maps = []
    for e in engines:
        er = [r for r in rows if r["engine"] == e]
        for what in ("outcome", "convergence time", "least clearance"):
            fig, ax = plt.subplots(figsize=(6.0, 4.8))
            _map(ax, er, px, py, what, _published(man))
            ax.set_title(f"{what}, {e}", fontsize=10)
            maps.append(_saved(fig, out, f"map_{_slug(what)}_{e}.png", files))
    return [("h", 2, f"Maps over {px} and {py}", None), ("figures", maps)]


def _outcomes(rows, engines) -> list:
    """The report's counts: every run as one outcome class, per engine."""
    header = ["engine", *OUTCOMES, "all"]
    table = []
    for e in engines:
        er = [r for r in rows if r["engine"] == e]
        k = [sum(outcome(r) == o for r in er) for o in OUTCOMES]
        lo, hi = wilson(k[OUTCOMES.index("reached, contact-free")], len(er))
        table.append([e, *map(str, k), f"{len(er)} (reached contact-free: {lo:.3g} to {hi:.3g}, 95 %)"])
    return [("h", 2, "Outcomes", None), ("table", header, table)]


def _failures(rows, engines) -> list:
    """The report's failure rate of every claim, per engine."""
    doc = [("h", 2, "Failure rate per claim", None),
           ("p", "Of the runs in which a verdict was decided (held or failed), those that failed it, with the "
                 "95 % Wilson interval and, beside it, the exact 95 % Clopper-Pearson interval (never narrower than its "
                 "coverage: the one to quote for few runs or none failed); for a claim judged along the run, the mean share of samples in violation. "
                 "Not shown: the runs that ended before the claim could be judged (or whose reference left it "
                 "undecided), counted apart, neither passes nor failures.")]
    for e in engines:
        doc.append(("table", [f"verdict ({e})", "decided", "failed", "rate", "95 % Wilson", "95 % Clopper-Pearson", "not shown",
                              "samples in violation"],
                    [[f["verdict"], str(f["runs"]), str(f["failed"]), "—" if f["rate"] is None else f"{f['rate']:.3g}",
                      "—" if f["low"] is None else f"{f['low']:.3g} to {f['high']:.3g}",
                      "—" if f["exact_low"] is None else f"{f['exact_low']:.3g} to {f['exact_high']:.3g}",
                      str(f["not_shown"]),
                      "—" if f["violation_fraction_mean"] is None else f"{100 * f['violation_fraction_mean']:.3g} %"]
                     for f in failure_rates([r for r in rows if r["engine"] == e])]))
    return doc


def _slug(text):
    return "".join(c if c.isalnum() else "_" for c in text).strip("_")
