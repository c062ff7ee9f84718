"""lyapmj list | run SCENARIO | validate.

Exit status 0 when the runs completed, whatever the verdicts; otherwise one
line on stderr and status 2, with nothing half-written."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

from . import experiment, report
from .scenario import ScenarioError, builtin_names, load, variant_names


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise UsageError(message)


class UsageError(Exception):
    pass


def _duration(text):
    try:
        val = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--duration: expected a number, got {text!r}") from None
    if not (math.isfinite(val) and val > 0):
        raise argparse.ArgumentTypeError(f"--duration: must be finite and > 0, got {text!r}")
    return val


def _jobs(text):
    try:
        val = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--jobs: expected a whole number, got {text!r}") from None
    if val < 1:
        raise argparse.ArgumentTypeError(f"--jobs: must be >= 1, got {text!r}")
    return val


def _parser():
    p = _Parser(prog="lyapmj", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True, parser_class=_Parser)
    sub.add_parser("list", help="the built-in scenarios, one line each")
    r = sub.add_parser("run", help="run one scenario")
    r.add_argument("scenario", help="a built-in name or a .toml file")
    r.add_argument("--variant", default=None, help="one of the scenario's variants (default: its own, 'thesis')")
    r.add_argument("--engine", choices=["kinematic", "physics", "both"], default="both")
    r.add_argument("--duration", type=_duration, default=None, help="time units (default: the scenario's)")
    r.add_argument("--out", default=None, help="output folder (default: results/SCENARIO/VARIANT)")
    r.add_argument("--figures", action=argparse.BooleanOptionalAction, default=True,
                   help="write the figures (PNG and SVG) of the run (default: yes)")
    v = sub.add_parser("validate", help="every built-in scenario, every variant, both engines")
    v.add_argument("--out", default="results", help="output folder (default: results)")
    v.add_argument("--jobs", type=_jobs, default=os.cpu_count() or 1,
                   help="runs in parallel processes (default: one per core)")
    v.add_argument("--figures", action=argparse.BooleanOptionalAction, default=True,
                   help="write the figures of every run (default: yes)")
    v.add_argument("--duration", type=_duration, default=None,
                   help="override every scenario's duration (a quick check; verdicts then judge that span)")
    return p


def _check_writable(out: Path):
    """Refuse an output folder that could not be written, before any run and
    without creating anything: its nearest existing ancestor must be a
    writable folder."""
    p = out.absolute()
    while not p.exists():
        p = p.parent
    if not p.is_dir():
        raise UsageError(f"--out: cannot write to {str(out)!r}: {str(p)!r} is not a folder")
    if not os.access(p, os.W_OK | os.X_OK):
        raise UsageError(f"--out: cannot write to {str(out)!r}: {str(p)!r} is not writable")


def main(argv=None) -> int:
    try:
        args = _parser().parse_args(argv)
        if args.cmd == "list":
            for name in builtin_names():
                s = load(name)
                variants = ", ".join(variant_names(name))
                print(f"{name:22s} {s.title}  [{s.source}; variants: {variants}]")
            return 0
        if args.cmd == "run":
            s = load(args.scenario, args.variant)
            out = Path(args.out or Path("results") / s.name / s.variant)
            _check_writable(out)
            engines = experiment.ENGINES if args.engine == "both" else (args.engine,)
            res = experiment.run(s, engines, args.duration)
            experiment.write_result(res, out, figures=args.figures)
            for e, m in res.metrics.items():
                print(f"{s.name} ({s.variant}) [{e}] "
                      + "; ".join(f"{k}: {v}" for k, v in report.verdict_rows(m).items()))
            print(f"wrote {out}")
            return 0
        if args.cmd == "validate":
            out = Path(args.out)
            _check_writable(out)
            results = experiment.run_many(experiment.all_cases(), duration=args.duration, jobs=args.jobs)
            all_m, assets = [], {}
            for res in results:
                sub = out / res.scenario.name / res.scenario.variant
                files = experiment.write_result(res, sub, figures=args.figures)
                all_m += [res.metrics[e] for e in experiment.ENGINES]
                assets[(res.scenario.name, res.scenario.variant)] = {
                    "figures": [str(f.relative_to(out)) for f in files]}
            experiment.write_atomic(out / "report.json", json.dumps(experiment.jsonable(all_m), indent=2) + "\n")
            md = report.markdown(all_m, assets)
            experiment.write_atomic(out / "report.md", md)
            experiment.write_atomic(out / "report.html", report.html(all_m, assets, out))
            print(md.split("## Details")[0].rstrip())
            print(f"wrote {out / 'report.md'}")
            return 0
    except (UsageError, ScenarioError, ValueError, FileNotFoundError) as e:
        print(f"lyapmj: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("lyapmj: interrupted", file=sys.stderr)
        return 130
    return 2


if __name__ == "__main__":
    sys.exit(main())
