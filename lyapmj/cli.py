"""lyapmj list | show SCENARIO | run SCENARIO | validate | sweep SCENARIO | view SCENARIO.

Exit status 0 when the runs completed, whatever the verdicts; otherwise one
line on stderr and status 2, with nothing half-written."""

from __future__ import annotations

import argparse
import errno
import json
import math
import os
import shutil
import sys
from pathlib import Path

from lyapmj import _kernels
from lyapmj.output import outdir
from lyapmj.errors import ArgumentError, LyapmjError
from lyapmj.scenarios.scenario import builtin_names, parse_assignment, show, variant_names


def load(path_or_name, variant=None, *, changes=None):
    """A scenario with its model's names checked (lyapmj.physics.load),
    MuJoCo imported only by a command that opens a model (not ``--help``)."""
    from lyapmj.physics import load as checked
    return checked(path_or_name, variant, changes=changes)


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        # "argument --duration: must be ..." as every other error reads: "--duration: must be ..."
        raise UsageError(message.removeprefix("argument "))


class UsageError(Exception):
    pass


def _positive(kind):
    """An argparse type: a finite number of ``kind`` > 0 (argparse names the
    option in its error)."""
    what = "a whole number" if kind is int else "a number"

    def parse(text):
        try:
            val = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if not (math.isfinite(val) and val > 0):
            raise argparse.ArgumentTypeError(f"must be {'>= 1' if kind is int else 'finite and > 0'}, got {text!r}")
        return val
    return parse


_duration = _positive(float)
_count = _positive(int)


def _seed(text):
    """An argparse type: a seed, a whole number >= 0 (numpy's generators take no other)."""
    try:
        val = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if val < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return val


def _size(text):
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT, got {text!r}") from None
    if not (16 <= w <= 4096 and 16 <= h <= 4096):
        raise argparse.ArgumentTypeError(f"each side from 16 to 4096, got {text!r}")
    return w, h


def _video_options(p):
    p.add_argument("--video", action="store_true", help="render DIR/physics/video.mp4 off-screen")
    p.add_argument("--video-size", type=_size, default=(640, 480), help="WIDTHxHEIGHT (default 640x480)")
    p.add_argument("--fps", type=_positive(int), default=None, help="frames per second (default 15)")
    p.add_argument("--speedup", type=_positive(float), default=1.0,
                   help="run time per video time (default 1: the run's own time scale)")


def _video(args):
    """The video options, after checking that a video can be made here at all
    (so that a missing OpenGL or ffmpeg stops the command before it writes)."""
    if not args.video:
        return None
    from lyapmj.output.render import FPS, check
    check()
    w, h = args.video_size
    return {"width": w, "height": h, "fps": args.fps or FPS, "speedup": args.speedup}


class _Steps:
    """A coarse progress bar over the phases of one run (tqdm, on stderr)."""

    def __init__(self, show, total):
        self.bar = None
        if show:
            from tqdm import tqdm
            self.bar = tqdm(total=total, desc="running", file=sys.stderr)

    def step(self, next_phase):
        if self.bar:
            self.bar.update()
            self.bar.set_description(next_phase)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self.bar:
            self.bar.close()


def _scenario_arg(p, variant_help="one of the scenario's variants (default: its own, 'thesis')"):
    p.add_argument("scenario", help="a built-in name or a .toml file")
    p.add_argument("--variant", default=None, help=variant_help)


def _svg_option(p):
    p.add_argument("--svg", action="store_true", help="write every figure as SVG too, beside its PNG")


def _figures(args):
    """What the figures are written as: False, True (PNG) or "svg" (PNG and SVG)."""
    return "svg" if args.figures and getattr(args, "svg", False) else args.figures


def _run_options(p, *, out_help, figures_help, duration_help="time units (default: the scenario's)"):
    """The options every command that runs has: duration, output, figures, progress."""
    p.add_argument("--duration", type=_duration, default=None, help=duration_help)
    p.add_argument("--out", default=None, help=out_help)
    p.add_argument("--figures", action=argparse.BooleanOptionalAction, default=True, help=figures_help)
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _controller_option(p):
    p.add_argument("--controller", default=None, metavar="NAME",
                   help="the controller judged: lbcs (the thesis's, the default), cbf-qp (a control-barrier-function "
                        "filter), apf (an artificial potential field), or a user's module:Class or file.py:Class; "
                        "as --set controller.kind=NAME")


def _changes(args) -> dict:
    """The values set over the scenario file: --set's, then --controller's,
    then the claims of --claim-file after the file's own."""
    changes = dict(parse_assignment(a) for a in args.set)
    if args.controller is not None:
        changes["controller.kind"] = args.controller
    if getattr(args, "claim_file", None):
        from lyapmj.scenarios.scenario import read_claims, read_dict
        own = read_dict(args.scenario, args.variant).get("claim", [])      # (a string: the thesis's words)
        changes["claim"] = [*(own if isinstance(own, list) else []),
                            *(e for f in args.claim_file for e in read_claims(f))]
    return changes


def _check_claims(s):
    """A claim of the scenario's that names a signal its runs lack: refused
    before anything runs or is written (one line naming the claim)."""
    if s.claims:
        from lyapmj.studies import experiment
        from lyapmj import physics
        experiment.check_claims(physics.Scene(s))


def _claim_file_option(p):
    p.add_argument("--claim-file", action="append", default=[], metavar="FILE",
                   help="claims in temporal logic ([[claim]] tables: name, stl, words, scale) judged beside the "
                        "scenario's, without editing it; repeatable (docs/metrics.md)")


def _search_option(p):
    p.add_argument("--search", action=argparse.BooleanOptionalAction, default=True,
                   help="where a target is not reached, search for a motion that reaches it (default: yes)")


def _jobs_option(p, what):
    p.add_argument("--jobs", type=_count, default=os.cpu_count() or 1, help=f"{what} (default: one per core)")


def _sweep_parser(sub):
    sw = sub.add_parser("sweep", help="one scenario over a grid or a random sample of changed values")
    _scenario_arg(sw, "one of the scenario's variants (default: its own)")
    _controller_option(sw)
    sw.add_argument("--vary", action="append", default=[], metavar="PATH=LO:HI:N",
                    help="a grid axis over a key path (initial.q.theta1=-1:1:21); the axes' product is run")
    sw.add_argument("--sample", action="append", default=[], metavar="PATH=LO:HI",
                    help="a sampled axis: --samples N uniform points (depending on --seed alone)")
    # (options left out take the file's [sweep] table, else lyapmj.studies.sweep.Spec's defaults)
    sw.add_argument("--samples", type=int, default=None, help="points of the sample (with --sample)")
    sw.add_argument("--seed", type=_seed, default=None, help="the sample's seed (default 0)")
    sw.add_argument("--set", action="append", default=[], metavar="PATH=VALUE", help="a value common to every run")
    sw.add_argument("--engine", choices=["kinematic", "physics", "both"], default=None,
                    help="(default physics; the file's [sweep] table may say otherwise)")
    _claim_file_option(sw)
    _run_options(sw, out_help="output folder (default: results/sweeps/SCENARIO-VARIANT)",
                 figures_help="write the maps, shares and report.md, report.html (default: yes)")
    _jobs_option(sw, "worker processes")
    sw.add_argument("--chunk-size", type=_count, default=None, help="runs per chunk file (default 16)")
    sw.add_argument("--resume", action="store_true", help="finish an interrupted sweep in the same --out")
    sw.add_argument("--batch", action="store_true",
                    help="step each chunk's physics runs together in mujoco.batch.Batch (the same table)")
    sw.add_argument("--dask", default=None, metavar="ADDRESS",
                    help="send the chunks to a dask.distributed scheduler (tcp://host:8786) instead of --jobs")


def _falsify_parser(sub):
    f = sub.add_parser("falsify", help="the smallest change of one or several values under which a claim fails")
    _scenario_arg(f, "one of the scenario's variants (default: its own)")
    _controller_option(f)
    f.add_argument("--claim", required=True, action="append", metavar="CLAIM",
                   help="the claim to break (contact_free, ..., or one's own); several: the change that breaks any "
                        "of them, each margin over its scale")
    f.add_argument("--vary", action="append", default=[], metavar="PATH=LO:HI",
                   help="an axis searched, from LO (where the claim holds) towards HI; several: Optuna's TPE")
    f.add_argument("--budget", type=_count, default=None, help="runs at most (default 12 on one axis, 40 on several)")
    f.add_argument("--norm", default="2", metavar="1|2|inf",
                   help="several axes: the norm of the change scaled to each axis's range (default 2)")
    f.add_argument("--resume", action="store_true",
                   help="finish an interrupted search in the same --out: its kept runs are not run again")
    f.add_argument("--seed", type=_seed, default=0,
                   help="several axes: the optimiser's seed; with --repeat, the first search's (default 0)")
    f.add_argument("--repeat", type=_count, default=1, metavar="R",
                   help="R >= 2 independent searches, seeds SEED to SEED + R - 1 (one axis: its scan drawn from the "
                        "seed): repeats.csv and the falsification rate")
    f.add_argument("--set", action="append", default=[], metavar="PATH=VALUE", help="a value common to every run")
    f.add_argument("--engine", choices=["kinematic", "physics"], default="physics")
    _claim_file_option(f)
    _jobs_option(f, "processes for a scan or a generation (the result is the same for any)")
    f.add_argument("--dask", default=None, metavar="ADDRESS",
                   help="make a scan's or a generation's runs on a dask.distributed scheduler instead of --jobs")
    _run_options(f, out_help="output folder (default: results/falsify/SCENARIO-VARIANT-CLAIM-KEY, KEY a digest of the search)",
                 figures_help="(no figures yet)")


def _drives_parser(sub):
    d = sub.add_parser("drives", help="what each claim that holds on the ideal drive needs of the real ones: the "
                                      "least torque limit, a servo's least bandwidth")
    _scenario_arg(d, "the variant whose drives are searched (default: real-drives)")
    d.add_argument("--budget", type=_count, default=None, help="runs a search (default 12)")
    d.add_argument("--duration", type=float, default=None, help="override the scenario's duration")
    _jobs_option(d, "processes for a search's scan (the result is the same for any)")
    d.add_argument("--dask", default=None, metavar="ADDRESS",
                   help="make a scan's runs on a dask.distributed scheduler instead of --jobs")
    d.add_argument("--out", default=None, help="output folder (default: results/drives/SCENARIO-VARIANT)")


def _certify_parser(sub):
    c = sub.add_parser("certify", help="bound a claim's failure probability over a box of values, from runs")
    _scenario_arg(c, "one of the scenario's variants (default: its own)")
    _controller_option(c)
    c.add_argument("--claim", required=True, metavar="CLAIM", help="the claim certified (contact_free, or one's own)")
    c.add_argument("--sample", action="append", default=[], metavar="PATH=LO:HI",
                   help="an axis of the box, sampled uniformly (each independent); repeatable")
    c.add_argument("--epsilon", type=float, required=True, help="the failure probability to bound, in (0, 1)")
    c.add_argument("--confidence", type=float, required=True, help="the confidence of the bound, in (0, 1)")
    c.add_argument("--seed", type=_seed, default=0, help="the sample's seed (default 0)")
    c.add_argument("--set", action="append", default=[], metavar="PATH=VALUE", help="a value common to every run")
    c.add_argument("--engine", choices=["kinematic", "physics"], default="physics")
    _claim_file_option(c)
    c.add_argument("--duration", type=_duration, default=None, help="time units (default: the scenario's)")
    c.add_argument("--out", default=None,
                   help="output folder (default: results/certify/SCENARIO-VARIANT-CLAIM-KEY, KEY a digest of the plan)")
    c.add_argument("--quiet", action="store_true", help="no progress bar")
    _jobs_option(c, "worker processes")
    c.add_argument("--dask", default=None, metavar="ADDRESS",
                   help="send the runs to a dask.distributed scheduler (tcp://host:8786) instead of --jobs")


def _validate_parser(sub):
    v = sub.add_parser("validate", help="every built-in scenario, every variant, both engines")
    v.add_argument("scenarios", nargs="*", metavar="SCENARIO", help="built-in names (default: all of them)")
    _claim_file_option(v)
    _run_options(v, out_help="output folder (default: results)", figures_help="write the figures of every run "
                 "(default: yes)", duration_help="override every scenario's duration (a quick check; verdicts "
                 "then judge that span)")
    _svg_option(v)
    _jobs_option(v, "runs in parallel processes")
    _video_options(v)
    _search_option(v)
    v.add_argument("--robustness", type=_count, nargs="?", const=8, default=None, metavar="BUDGET",
                   help="also falsify every claim that holds in physics on a push, an observation delay and "
                        "white observation noise, BUDGET runs a search (default 8); a table in the report")
    v.add_argument("--drives", type=_count, nargs="?", const=8, default=None, metavar="BUDGET",
                   help="also find what each claim that holds on the ideal drive needs of its real drives (lyapmj "
                        "drives on every real-drives variant), BUDGET runs a search (default 8); a table in the report")
    v.add_argument("--json", action="store_true", help="print report.json's rows (for scripts) instead of a line per run")
    v.add_argument("--standalone", action="store_true",
                   help="report.html as one file, figures and videos inside it (default: linked beside it)")
    v.add_argument("--controllers", default=None, metavar="LIST",
                   help="judge these controllers too, as rows of each scenario in the claims matrix "
                        "(lbcs,cbf-qp,apf or module:Class; the thesis's first), with a figure of their paths")


def _parser():
    p = _Parser(prog="lyapmj", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True, parser_class=_Parser)
    sub.add_parser("list", help="the built-in scenarios, one line each")
    sh = sub.add_parser("show", help="print a built-in scenario as a file to start from")
    sh.add_argument("scenario", help="a built-in name (see lyapmj list)")

    r = sub.add_parser("run", help="run one scenario")
    _scenario_arg(r)
    _controller_option(r)
    r.add_argument("--set", action="append", default=[], metavar="PATH=VALUE",
                   help="change one value of the scenario, by its key path as `lyapmj show` prints the file "
                        "(initial.q.theta1=pi/3, gains.alpha.theta1_dot=50, avoid[16].beta=1e-3); repeatable")
    r.add_argument("--engine", choices=["kinematic", "physics", "both"], default="both")
    _claim_file_option(r)
    _run_options(r, out_help="output folder (default: results/SCENARIO/VARIANT)",
                 figures_help="write the figures (PNG) of the run (default: yes)")
    _svg_option(r)
    _video_options(r)
    _search_option(r)

    _validate_parser(sub)

    c = sub.add_parser("compare", help="one scenario with several controllers side by side")
    _scenario_arg(c)
    c.add_argument("--controllers", default=",".join(("lbcs", "cbf-qp", "apf")), metavar="LIST",
                   help="comma-separated: lbcs, cbf-qp, apf, module:Class, file.py:Class (default: lbcs,cbf-qp,apf)")
    c.add_argument("--set", action="append", default=[], metavar="PATH=VALUE",
                   help="change one value of the scenario for every controller (as lyapmj run --set); repeatable")
    _run_options(c, out_help="output folder (default: results/compare/SCENARIO/VARIANT)",
                 figures_help="write every run's figures and the paths' figure (default: yes)")
    _svg_option(c)
    _search_option(c)

    _sweep_parser(sub)
    _falsify_parser(sub)
    _drives_parser(sub)
    _certify_parser(sub)

    w = sub.add_parser("view", help="dm_control's interactive viewer with the controller running (needs a display)")
    _scenario_arg(w, "one of the scenario's variants")
    return p


def _digest(changes: dict) -> str:
    import hashlib
    return hashlib.sha256(json.dumps(changes, sort_keys=True).encode()).hexdigest()[:8]


# the errors of a write that the machine, not lyapmj, made fail
WRITE_FAILURES = {errno.ENOSPC, errno.EFBIG, errno.EDQUOT, errno.EROFS, errno.EIO}


_COLD = [False]     # [0]: the kernels were not compiled when this command started (set by main)


def _say_if_compiling():
    """One line on stderr where the kernels were not compiled when the
    command started (a checkout after an edit, or an install meeting another
    numba or CPU than it was built on): it waits for the compiler, once.
    Said once its input is checked, so that a refusal stays one line."""
    if _COLD[0]:
        print("lyapmj: compiling the kernels, once (about 3 minutes on two cores; later commands load them)",
              file=sys.stderr)


def cmd_list(args) -> int:
    for name in builtin_names():
        s = load(name)
        print(f"{name:22s} {s.title}  [{s.source}; variants: {', '.join(variant_names(name))}]")
    return 0


def cmd_show(args) -> int:
    print(show(args.scenario), end="")
    return 0


def cmd_view(args) -> int:
    s = load(args.scenario, args.variant)      # a bad file is refused before any window
    try:
        from lyapmj import env
    except ImportError as e:
        raise UsageError(f"view: {str(e).splitlines()[0]}") from None
    env.view(s)
    return 0


def cmd_run(args) -> int:
    from lyapmj.studies import experiment
    from lyapmj.output import files
    from lyapmj.output import report
    changes = _changes(args)
    s = load(args.scenario, args.variant, changes=changes)
    # a changed scenario does not overwrite the published one's results
    sets = {k: v for k, v in changes.items() if k != "controller.kind"}
    out = Path(args.out or Path("results") / s.name / (s.variant + (f"-{experiment.controller_folder(args.controller)}" if args.controller else "")
                                                       + (f"-set-{_digest(sets)}" if sets else "")))
    outdir.check(out, "run", outdir.run_key(s))
    video = _video(args)
    engines = experiment.ENGINES if args.engine == "both" else (args.engine,)
    _say_if_compiling()
    with outdir.lock(out), _Steps(not args.quiet and sys.stderr.isatty(), 2) as bar:
        res = experiment.run(s, engines, args.duration, search=args.search)
        bar.step("writing" + (", figures" if args.figures else "") + (", video" if video else ""))
        files.write_result(res, out, figures=_figures(args), video=video)
        bar.step("done")
    for e, m in res.metrics.items():
        print(f"{s.name} ({s.variant}) [{report.engine_label(m)}] "
              + "; ".join(f"{k}: {v}" for k, v in report.verdict_rows(m).items()))
    print(f"wrote {out}")
    return 0


def _sweep_spec(args):
    """The sweep the command line asks for: its axes and values, over the
    file's own [sweep] table where the command line gives no axis."""
    from lyapmj.studies import sweep
    kw = sweep.from_file(args.scenario, args.variant) if not (args.vary or args.sample) else {}
    given = {"vary": tuple(sweep.parse_axis(a, "--vary") for a in args.vary),
             "sample": tuple(sweep.parse_axis(a, "--sample") for a in args.sample),
             "samples": args.samples, "seed": args.seed, "engine": args.engine, "duration": args.duration,
             "fixed": _changes(args)}
    kw.update({k: v for k, v in given.items() if v not in (None, (), {})})
    spec = sweep.Spec(args.scenario, args.variant, **kw)
    spec.check()
    return spec


def cmd_sweep(args) -> int:
    from lyapmj.studies import sweep
    if args.scenario.endswith(".toml"):
        # a file by its absolute path: workers (and a --resume from elsewhere) find it
        args.scenario = str(Path(args.scenario).resolve())
    spec = _sweep_spec(args)
    s = load(args.scenario, args.variant, changes=spec.fixed)
    _check_claims(s)
    out = Path(args.out or Path("results") / "sweeps" / f"{s.name}-{s.variant}")
    outdir.check(out, "sweep")
    _say_if_compiling()
    with outdir.lock(out):
        table = sweep.run(spec, out, jobs=args.jobs, chunk_size=args.chunk_size or sweep.CHUNK_SIZE,
                          resume=args.resume, progress=not args.quiet and sys.stderr.isatty(), dask=args.dask,
                          batch=args.batch)
        if args.figures:
            from lyapmj.output import sweep_report
            sweep_report.write(out, table)
    print(sweep.summary(table))
    print(f"wrote {table}" + (f" and {out / 'report.md'}" if args.figures else ""))
    refused = sweep.all_refused(table)
    if refused:
        print(f"lyapmj: error: sweep: no run could be built (every one refused: {refused})", file=sys.stderr)
        return 2
    return 0


def cmd_falsify(args) -> int:
    from lyapmj.studies import falsify
    if args.scenario.endswith(".toml"):
        args.scenario = str(Path(args.scenario).resolve())
    claim = args.claim[0] if len(args.claim) == 1 else tuple(args.claim)
    search = falsify.Search(args.scenario, args.variant, claim, tuple(map(falsify.parse_axis, args.vary)),
                            engine=args.engine, duration=args.duration, budget=args.budget, jobs=args.jobs,
                            dask=args.dask, seed=args.seed, norm=args.norm, fixed=_changes(args),
                            drawn=args.repeat > 1 and len(args.vary) == 1)
    search.check()
    if args.repeat > 1 and args.resume:
        raise ArgumentError("--resume", "not with --repeat: each repeated search starts afresh")
    s = load(args.scenario, args.variant, changes=search.fixed)
    _check_claims(s)
    key = falsify.falsify_key(search) if args.repeat == 1 else \
        json.dumps(json.loads(json.dumps(falsify.repeat_key(search, args.repeat))), sort_keys=True)
    # (keyed by the search, as a run's folder by its changes: two searches of one claim never share one)
    out = Path(args.out or Path("results") / "falsify" / f"{s.name}-{s.variant}-{'+'.join(args.claim)}-{_digest(key)}")
    outdir.check(out, "falsify", key)
    _say_if_compiling()
    if args.repeat > 1:
        with outdir.lock(out):
            got = falsify.repeat(search, args.repeat, out)
        print(falsify.repeat_sentence(got))
        print(f"wrote {out / 'repeats.csv'} and {out / 'falsify.json'}")
        return 0
    with outdir.lock(out):
        search = falsify.start_parts(search, out, args.resume)
        try:
            res = falsify.run(search)
        except LyapmjError:
            if not args.resume:                   # refused once LO was judged: nothing written
                shutil.rmtree(out / falsify.PARTS, ignore_errors=True)
            raise
        falsify.write(search, res, out)
    print(falsify.sentence(res))
    print(f"wrote {out}")
    return 0


def cmd_certify(args) -> int:
    from lyapmj.studies import certify, sweep
    if args.scenario.endswith(".toml"):
        args.scenario = str(Path(args.scenario).resolve())
    plan = certify.Plan(args.scenario, args.variant, args.claim,
                        tuple(sweep.parse_axis(a, "--sample") for a in args.sample), args.epsilon, args.confidence,
                        seed=args.seed, engine=args.engine, duration=args.duration, fixed=_changes(args))
    plan.check()
    s = load(args.scenario, args.variant, changes=plan.fixed)
    _check_claims(s)
    key = {"spec": plan.spec().to_json(), "claim": plan.claim}
    out = Path(args.out or Path("results") / "certify" / f"{s.name}-{s.variant}-{plan.claim}-{_digest(key)}")
    outdir.check(out, "certify")
    certify.check_folder(plan, out)
    print(f"{plan.runs} runs: N = ceil(ln(1 - {plan.confidence:g}) / ln(1 - {plan.epsilon:g}))", file=sys.stderr)
    _say_if_compiling()
    with outdir.lock(out):
        res = certify.run(plan, out, jobs=args.jobs, dask=args.dask, progress=not args.quiet and sys.stderr.isatty())
    print(res["statement"] + ".")
    print(f"wrote {out / 'certify.json'}" + (f" and {len(res['failing'])} counterexamples" if res["failing"] else ""))
    return 0


def cmd_drives(args) -> int:
    from lyapmj.studies import drive_needs
    from lyapmj.output import study_tables
    if args.scenario.endswith(".toml"):
        args.scenario = str(Path(args.scenario).resolve())
    variant = args.variant or "real-drives"
    s = load(args.scenario, variant)
    study = drive_needs.Study(args.scenario, variant, budget=args.budget or drive_needs.BUDGET,
                              duration=args.duration, jobs=args.jobs, dask=args.dask)
    out = Path(args.out or Path("results") / "drives" / f"{s.name}-{s.variant}")
    outdir.check(out, "drives")
    _say_if_compiling()
    with outdir.lock(out):
        res = drive_needs.run(study, out)
        drive_needs.write(res, out)
    print(study_tables.drives_table(res), end="")
    print(f"wrote {out / 'drives.json'} and {out / 'drives.md'}")
    return 0


def cmd_compare(args) -> int:
    from lyapmj.studies import compare
    controllers = compare.parse(args.controllers)
    changes = dict(parse_assignment(a) for a in args.set)
    built = compare.scenarios(args.scenario, controllers, args.variant, changes)   # each refused before anything runs
    s = built[0]
    out = Path(args.out or Path("results") / "compare" / s.name / s.variant)
    outdir.check(out, "compare")
    _say_if_compiling()
    with outdir.lock(out), _Steps(not args.quiet and sys.stderr.isatty(), len(built) + 1) as bar:
        results = compare.run_built(built, duration=args.duration, search=args.search,
                                    each=lambda kind: bar.step(f"{kind} done"))
        compare.write(results, out, figures=_figures(args))
        bar.step("done")
    print(compare.table(results), end="")
    print(f"wrote {out}")
    return 0


def cmd_validate(args) -> int:
    from lyapmj.scenarios.scenario import builtin_names, read_claims
    claims = [e for f in args.claim_file for e in read_claims(f)]
    if claims:                                  # (refused before anything runs: a formula, a name...
        from lyapmj import physics
        from lyapmj.judge import signals
        from lyapmj.claims import stl
        from lyapmj.scenarios.scenario import variant_names
        names = args.scenarios or builtin_names()
        load(names[0], changes={"claim": claims})
        known = set().union(*(signals.names(physics.Scene(load(n, v))) for n in names for v in variant_names(n)))
        for i, e in enumerate(claims):          # ...a signal no scenario validated has)
            stl.check_signals(stl.compile(e["stl"]), sorted(known), f"claim {e['name']!r}")
    from lyapmj.studies import compare
    from lyapmj.studies import validate as validate_study
    from lyapmj.output import files, report
    out = Path(args.out or "results")
    known = builtin_names()
    for n in args.scenarios:
        if n not in known:
            raise UsageError(f"validate: unknown scenario {n!r} (built-in: {', '.join(known)})")
    controllers = compare.parse(args.controllers) if args.controllers else None
    for n in (args.scenarios or known) if controllers else ():
        compare.scenarios(n, controllers)                   # a controller that does not build: refused here
    video = _video(args)
    outdir.check(out, "validate")
    _say_if_compiling()
    all_m = validate_study.validate(out, args.scenarios or None, duration=args.duration, jobs=args.jobs,
                                search=args.search, figures=_figures(args), video=video,
                                standalone=args.standalone, progress=not args.quiet and sys.stderr.isatty(),
                                studies=validate_study.Studies(args.robustness, controllers and tuple(controllers),
                                                           args.drives, tuple(claims)))
    if args.json:
        print(json.dumps(files.jsonable(all_m), indent=2))
    else:
        print(report.summary(all_m))
        print(f"wrote {out / 'report.md'} and {out / 'report.html'}")
    return 0


COMMANDS = {"list": cmd_list, "show": cmd_show, "view": cmd_view, "run": cmd_run, "sweep": cmd_sweep, "falsify": cmd_falsify, "drives": cmd_drives, "certify": cmd_certify,
            "validate": cmd_validate, "compare": cmd_compare}


def main(argv=None) -> int:
    try:
        # MuJoCo probes its OpenGL backend (MUJOCO_GL) when imported; a broken
        # one fails there, and deserves one line, not a traceback.
        from lyapmj.studies import experiment  # noqa: F401
    except Exception as e:  # noqa: BLE001
        print(f"lyapmj: error: cannot import MuJoCo (MUJOCO_GL={os.environ.get('MUJOCO_GL', '')!r}): "
              f"{type(e).__name__}: {e}", file=sys.stderr)
        return 2
    _COLD[0] = _kernels.cold()                # (loading a scenario compiles some of them)
    try:
        args = _parser().parse_args(argv)
        return COMMANDS[args.cmd](args)
    except (UsageError, LyapmjError) as e:      # bad input; anything else is a bug: its traceback
        print(f"lyapmj: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:
        if e.errno not in WRITE_FAILURES:
            raise
        # the disk filled, or the folder went away or read-only, while writing
        print(f"lyapmj: error: --out: cannot write {e.filename or 'the results'}: {e.strerror}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("lyapmj: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
