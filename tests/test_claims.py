"""Claims as data: the registry, the run's named signals, a user's claims in
Signal Temporal Logic (their semantics decided by hand, and against rtamt's
own interpreter on random formulas), and their certification."""

import json
import math
import re

import numpy as np
import pytest

from helpers import lyapmj

from lyapmj.studies import certify, experiment
from lyapmj.claims import registry as claims, stl
from lyapmj import physics
from lyapmj.scenarios import scenario
from lyapmj.judge import signals
from lyapmj.errors import ScenarioError
from lyapmj.judge import rates
from lyapmj.output import files

# --------------------------------------------------------------- registry ----


def test_every_builtin_claim_is_one_complete_entry():
    """Each entry says all its readers need; the flags are the ones the
    verdicts' semantics fix (docs/metrics.md's table is checked against them
    in test_docs)."""
    assert len(set(claims.NAMES)) == len(claims.BUILTIN) == 12
    for c in claims.BUILTIN:
        assert re.fullmatch(r"[A-Za-z_]\w*", c.name) and callable(c.decide) and callable(c.margin)
        assert c.reads_cut in ("end", "scheme", "robot")
    one_state = {c.name for c in claims.BUILTIN if c.one_state}
    assert one_state == {"completed", "contact_free", "holds_object", "stays_upright"}
    # what the environment's per-step cost computes is exactly the claims one state can break
    from lyapmj.judge import metrics
    s = scenario.load("dual-arm-bar")
    sc = physics.Scene(s)
    qpos = sc.qpos_of(s.q0[None])
    got = metrics.state_violations(sc, s.q0[None], s.potential.margins(s.q0[None])[0],
                                   np.array([1.0]), qpos, physics.clearance(sc, qpos), physics.tilt_of(sc, qpos))
    assert set(got) == one_state


def test_a_user_claim_named_like_a_builtin_or_not_an_identifier_is_refused():
    base = scenario.read_dict("arm-wall")
    for name, why in (("contact_free", "a built-in claim"), ("clear", "a built-in claim's mark"),
                      ("my claim", "an identifier")):
        data = base | {"claim": [{"name": name, "stl": "always (clearance >= 0)"}]}
        with pytest.raises(ScenarioError, match=re.escape(why)) as e:
            scenario.from_dict(data, scenario.origin("arm-wall"))
        assert str(e.value).startswith("claim[0].name")


# ---------------------------------------------------------------- signals ----


@pytest.fixture(scope="module")
def wall_run():
    s = scenario.load("arm-wall")
    return experiment.run(s, duration=0.3, search=False)


def test_signals_are_named_identifiers_of_one_sample_each(wall_run):
    for engine, tr in wall_run.trajectories.items():
        sig = signals.of_run(wall_run.scene, tr)
        assert list(sig) == signals.names(wall_run.scene, physics=engine == "physics")
        for name in sig:
            assert re.fullmatch(r"[A-Za-z_]\w*", name), name
            assert sig[name].shape == tr.t.shape, name
        judged = ~wall_run.scene.intended
        np.testing.assert_array_equal(sig["clearance"], tr.clearance[:, judged].min(axis=1))
        np.testing.assert_array_equal(sig["least_margin"], tr.W.min(axis=1))
        s = wall_run.scenario
        tip = s.robot.point_path(tr.q, s.controlled_point)
        np.testing.assert_allclose(sig["error"], np.hypot(*(tip - s.target).T), rtol=1e-15)
        assert ("torque_theta1_dot" in sig) == (engine == "physics")


def test_trajectory_npz_holds_every_signal_by_name(wall_run, tmp_path):
    files.write_result(wall_run, tmp_path, figures=False)
    for engine, tr in wall_run.trajectories.items():
        z = np.load(tmp_path / engine / "trajectory.npz")
        sig = signals.of_run(wall_run.scene, tr)
        for name in sig:
            np.testing.assert_array_equal(z[name], sig[name])
        assert list(z["pairs"]) == wall_run.scene.pair_names and z["clearances"].shape == tr.clearance.shape
        m = json.loads((tmp_path / engine / "metrics.json").read_text())
        assert m["schema_version"] == 2


# ------------------------------------------------------- STL, decided by hand ----
T10 = np.arange(10.0)


def _ev(text, cut=False, t=T10, **sig):
    """``cut``: the run stopped at its last sample, its duration going on to t = 100."""
    return stl.evaluate(stl.compile(text), {"t": t, **sig}, until=100.0 if cut else None)


def test_always_and_eventually_over_bounded_windows_by_hand():
    x = np.array([3.0, 2, 5, 4, 6, -1, 7, 8, 9, 10])
    e = _ev("always[2:4] (x > 0)", x=x)
    assert e.rho[0] == 4.0 and e.truth[0] == 1          # x[2..4] = 5, 4, 6: both edges inside
    assert e.rho[1] == -1.0 and e.truth[1] == -1        # x[3..5] reaches the -1 at its far edge
    assert e.rho[5] == 8.0 and e.truth[5] == 1          # x[7..9]: the -1 is before the window
    e = _ev("eventually[3:3] (x > 4.5)", x=x)           # a point interval reads one sample
    assert e.rho[0] == pytest.approx(-0.5) and e.truth[0] == -1 and e.rho[1] == pytest.approx(1.5)
    e = _ev("eventually[1:2] (x < 0)", x=x)
    assert e.truth[3] == 1 and e.rho[3] == 1.0 and e.truth[2] == -1   # x[4..5] has the -1; x[3..4] has not


def test_the_end_of_a_complete_run_cuts_windows_and_a_cut_run_leaves_them_unknown():
    x = np.ones(10)
    e = _ev("always[0:20] (x > 0)", x=x)
    assert e.truth[0] == 1 and e.rho[0] == 1.0          # complete: the window is the samples it has
    assert e.truth[9] == 1 and e.rho[9] == 1.0
    e = _ev("always[0:20] (x > 0)", x=x, cut=True)
    assert e.truth[0] == 0 and e.rho[0] == 1.0          # cut short and unbroken: not shown
    e = _ev("always[0:20] (x > 0)", x=np.r_[1.0, -2.0, np.ones(8)], cut=True)
    assert e.truth[0] == -1 and e.rho[0] == -2.0        # broken inside the span: fails, cut or not
    e = _ev("eventually[0:20] (x > 5)", x=x)
    assert e.truth[0] == -1 and e.rho[0] == -4.0
    assert _ev("eventually[0:20] (x > 5)", x=x, cut=True).truth[0] == 0
    assert _ev("eventually[0:20] (x > 0.5)", x=x, cut=True).truth[0] == 1   # met inside the span
    assert _ev("always[12:15] (x > 0)", x=x).rho[0] == math.inf            # nothing left: vacuous
    assert _ev("eventually[12:15] (x > 0)", x=x).rho[0] == -math.inf
    assert _ev("always[0:5] (x > 0)", x=x, cut=True).truth[0] == 1         # within the span: decided
    # the unknown span ends with the duration: a window after it is empty, cut short or not
    e = stl.evaluate(stl.compile("always[12:15] (x > 0)"), {"t": T10, "x": x}, until=10.5)
    assert e.truth[0] == 1 and e.truth[0] == _ev("always[12:15] (x > 0)", x=x).truth[0]
    assert stl.evaluate(stl.compile("always[10:15] (x > 0)"), {"t": T10, "x": x}, until=10.5).truth[0] == 0


def test_until_by_hand():
    # phi until[1:3] psi at i: some j in i + [1, 3] with psi(j), phi over [i, j)
    phi = np.array([1.0, 1, 1, -1, 1, 1, 1, 1, 1, 1])
    psi = np.array([-5.0, -5, 2, -5, -5, -5, 3, -5, -5, -5])
    e = _ev("(a > 0) until[1:3] (b > 0)", a=phi, b=psi)
    assert e.truth[0] == 1 and e.rho[0] == 1.0          # j = 2: min(psi 2, phi over 0, 1 = 1)
    assert e.truth[1] == 1 and e.rho[1] == 1.0          # j = 2 (offset 1, the near edge)
    assert e.truth[3] == -1 and e.rho[3] == -1.0        # j = 6 is at offset 3 but phi(3) = -1 lies before it
    assert e.truth[4] == 1 and e.rho[4] == 1.0          # j = 6 at offset 2
    assert e.truth[5] == 1 and e.rho[5] == 1.0          # j = 6 at offset 1
    assert e.truth[6] == -1                             # psi only at offset 0, outside [1, 3]
    # unbounded: psi anywhere ahead, phi until then
    e = _ev("(a > 0) until (b > 0)", a=phi, b=psi)
    assert e.truth[0] == 1 and e.truth[3] == -1 and e.truth[4] == 1 and e.truth[7] == -1
    assert _ev("(a > 0) until (b > 0)", a=np.ones(10), b=-np.ones(10), cut=True).truth[0] == 0
    # a cut run: psi not met yet and phi unbroken is unknown; phi broken before any psi fails
    e = _ev("(a > 0) until[5:12] (b > 0)", a=np.ones(10), b=-np.ones(10), cut=True)
    assert e.truth[0] == 0 and e.rho[0] == -1.0
    e = _ev("(a > 0) until[5:12] (b > 0)", a=np.r_[np.ones(3), -np.ones(7)], b=-np.ones(10), cut=True)
    assert e.truth[0] == -1


def test_a_comparison_holds_as_written_at_equality_and_a_nan_is_unknown():
    x = np.zeros(10)
    ge, gt = _ev("always (x >= 0)", x=x), _ev("always (x > 0)", x=x)
    assert ge.truth[0] == 1 and gt.truth[0] == -1 and ge.rho[0] == gt.rho[0] == 0.0
    x = np.r_[np.ones(5), np.nan, np.ones(4)]
    for text in ("always (x >= 0)", "not (x < 0)", "always ((x > 0) or (x < -5))"):
        e = _ev(text, x=x)                        # neither holds nor fails at the NaN, negated or not
        assert e.truth.tolist()[:6] == ([0] * 6 if text.startswith("always") else [1] * 5 + [0]), text
    assert _ev("always (x >= 0)", x=x).rho[0] == 1.0          # the robustness of the samples known
    assert _ev("always (x >= 2)", x=x).truth[0] == -1         # broken elsewhere: fails all the same
    e = _ev("eventually[5:5] (x > 0)", x=x)                    # the NaN alone in the window: unknown
    assert e.truth[0] == 0 and math.isnan(e.rho[0]) and e.truth[1] == 1
    assert _ev("eventually (x > 0)", x=x).truth[0] == 1        # met elsewhere
    e = _ev("(x > 0) until (y > 0)", x=x, y=np.r_[-np.ones(7), np.ones(3)])
    assert e.truth[0] == 0 and e.truth[6] == 1                 # psi first at 7: phi unknown at 5 on the way


def test_windows_take_times_not_sample_counts():
    """At uneven times a window is the samples whose times lie in it, and
    the one before it, whose value holds at its start."""
    t = np.array([0.0, 0.1, 0.15, 2.0, 2.05, 5.0])
    x = np.array([1.0, 1, 1, -1, 1, 1])
    assert _ev("always[0:1] (x > 0)", t=t, x=x).truth[0] == 1
    assert _ev("always[0:2] (x > 0)", t=t, x=x).truth[0] == -1      # t = 2.0 is on the edge: inside
    assert _ev("always[0:1.99] (x > 0)", t=t, x=x).truth[0] == 1
    # [1:1.5] holds no sample: the value at 0.15 holds there (not an empty, vacuous window)
    e = _ev("eventually[1:1.5] (x > 0.5)", t=t, x=x)
    assert e.truth[0] == 1 and e.rho[0] == 0.5
    assert _ev("always[2.01:2.02] (x > 0)", t=t, x=x).truth[0] == -1   # x(2.0) = -1 holds until 2.05
    assert _ev("always[2.01:2.06] (x > 0)", t=t, x=x).truth[1] == 1    # from 0.1, [2.11, 2.16]: x(2.05) = 1 holds
    assert _ev("always[1.91:1.96] (x > 0)", t=t, x=x).truth[1] == -1   # from 0.1, [2.01, 2.06]: x(2.0) = -1 at its start


# ---------------------------------------------------- STL against rtamt itself ----
OPS = ("always", "eventually", "until", "and", "or", "not", "implies")


def _random_formula(rng, depth):
    if depth == 0 or rng.random() < 0.25:
        v = rng.choice(["x", "y", "abs(x) - y", "x + 2 * y"])
        return f"({v} {rng.choice(['<', '<=', '>', '>='])} {rng.uniform(-1, 1):.3f})"
    op = rng.choice(OPS)
    if op in ("always", "eventually"):
        a = int(rng.integers(0, 6))
        iv = "" if rng.random() < 0.3 else f"[{a}:{a + int(rng.integers(0, 8))}]"
        return f"{op}{iv} ({_random_formula(rng, depth - 1)})"
    if op == "not":
        return f"not ({_random_formula(rng, depth - 1)})"
    if op == "until":
        a = int(rng.integers(0, 4))
        iv = "" if rng.random() < 0.3 else f"[{a}:{a + int(rng.integers(0, 6))}]"
        return f"({_random_formula(rng, depth - 1)}) until{iv} ({_random_formula(rng, depth - 1)})"
    return f"({_random_formula(rng, depth - 1)}) {op} ({_random_formula(rng, depth - 1)})"


def _rtamt(text, x, y):
    import rtamt
    spec = rtamt.StlDiscreteTimeOfflineSpecification()
    spec.declare_var("x", "float")
    spec.declare_var("y", "float")
    spec.spec = text
    spec.parse()
    return np.array([r for _, r in spec.evaluate({"time": list(range(len(x))), "x": list(x), "y": list(y)})])


def _brute(node, sig, t, until):
    """The semantics of lyapmj.claims.stl's docstring, sample by sample in plain
    Python: (robustness, truth) lists, for the random tests below."""
    n, eps = len(t), 1e-9 * max(1.0, max(abs(x) for x in t))
    cut = until is not None and until > t[-1] + eps

    def window(i, lo, hi):
        if lo is None:
            return list(range(i, n)), cut
        a, b = t[i] + lo, t[i] + hi
        past = cut and b > t[-1] + eps and a <= until + eps
        if a > t[-1] + eps:
            return [], past
        first = max(i, max(j for j in range(n) if t[j] <= a + eps))
        return [j for j in range(first, n) if t[j] <= b + eps], past

    def ev(nd):
        if nd.op in ("<", "<=", ">", ">="):
            x, y = (val(a) for a in nd.args)
            r = [(yy - xx) if nd.op[0] == "<" else (xx - yy) for xx, yy in zip(x, y)]
            ok = [{"<": xx < yy, "<=": xx <= yy, ">": xx > yy, ">=": xx >= yy}[nd.op] for xx, yy in zip(x, y)]
            return r, [1 if o else -1 for o in ok]
        parts = [ev(a) for a in nd.args]
        if nd.op == "not":
            return [-r for r in parts[0][0]], [-v for v in parts[0][1]]
        if nd.op in ("and", "or", "implies"):
            (ra, ta), (rb, tb) = parts
            if nd.op == "implies":
                ra, ta = [-r for r in ra], [-v for v in ta]
            f = min if nd.op == "and" else max
            return [f(p, q) for p, q in zip(ra, rb)], [f(p, q) for p, q in zip(ta, tb)]
        rho, tru = [], []
        for i in range(n):
            js, past = window(i, nd.lo, nd.hi)
            if nd.op == "until":
                (rp, tp), (rq, tq) = parts
                r = max([min([rq[j]] + rp[i:j]) for j in js], default=-math.inf)
                v = max([min([tq[j]] + tp[i:j]) for j in js], default=-1)
                if past:
                    v = max(v, min([0] + tp[i:]))
            else:
                (rr, tt), = parts
                f, empty = (min, (math.inf, 1)) if nd.op == "always" else (max, (-math.inf, -1))
                r, v = f([rr[j] for j in js], default=empty[0]), f([tt[j] for j in js], default=empty[1])
                if past:
                    v = min(v, 0) if nd.op == "always" else max(v, 0)
            rho.append(r)
            tru.append(v)
        return rho, tru

    def val(nd):
        if nd.op == "signal":
            return list(sig[nd.name])
        if nd.op == "constant":
            return [nd.value] * n
        a = [val(x) for x in nd.args]
        return {"abs": lambda: [abs(p) for p in a[0]], "+": lambda: [p + q for p, q in zip(*a)],
                "-": lambda: [p - q for p, q in zip(*a)], "*": lambda: [p * q for p, q in zip(*a)]}[nd.op]()
    return ev(node)


def _random_timed(rng, depth):
    """A random formula whose intervals are in time (floats), for uneven samples."""
    text = _random_formula(rng, depth)
    return re.sub(r"\[(\d+):(\d+)\]", lambda m: f"[{int(m.group(1)) * 0.37:.3f}:{int(m.group(2)) * 0.41 + 0.05:.3f}]",
                  text)


def test_the_evaluator_gives_the_semantics_sample_by_sample_at_uneven_times_and_on_cut_runs():
    """The vectorised evaluator (sparse tables, the until loop) against the
    semantics written out sample by sample: robustness and three-valued
    truth, at uneven times, on complete and cut runs. On a complete run the
    truth is the robustness's sign (the signals have no ties)."""
    rng = np.random.default_rng(7)
    for k in range(120):
        n = int(rng.integers(2, 25))
        t = np.cumsum(rng.exponential(0.4, n)) - 0.1
        x, y = rng.normal(size=n), rng.normal(size=n)
        f = stl.compile(_random_timed(rng, 3))
        until = [None, float(t[-1]) + rng.uniform(0.01, 3.0)][k % 2]
        e = stl.evaluate(f, {"t": t, "x": x, "y": y}, until=until)
        rho, truth = _brute(f.root, {"x": x, "y": y}, list(t), until)
        np.testing.assert_allclose(e.rho, rho, rtol=1e-12, atol=1e-12, err_msg=f.text)
        assert e.truth.tolist() == truth, (f.text, until)
        if until is None:
            assert e.truth.tolist() == [1 if r > 0 else -1 for r in rho], f.text


def test_the_evaluator_gives_rtamts_robustness_on_random_formulas_and_signals():
    rng = np.random.default_rng(20261222)
    for k in range(150):
        n = int(rng.integers(2, 30))          # (rtamt cannot take one sample)
        x, y = rng.normal(size=n), rng.normal(size=n)
        text = _random_formula(rng, 3)
        ours = _ev(text, t=np.arange(float(n)), x=x, y=y).rho
        np.testing.assert_allclose(ours, _rtamt(text, x, y), rtol=1e-12, atol=1e-12, err_msg=text)


# ---------------------------------------------------------------- refusals ----


def test_a_formula_that_does_not_parse_is_refused_at_its_position():
    with pytest.raises(ScenarioError, match=r"^claim\[0\]\.stl: does not parse at position 13 of") as e:
        stl.compile("always (x > )", "claim[0].stl")
    assert "\n" not in str(e.value)
    with pytest.raises(ScenarioError, match=r"'once' at position 9 .* not supported"):
        stl.compile("always (once (x > 1))")
    with pytest.raises(ScenarioError, match=r"interval \[2:1\]"):
        stl.compile("always[2:1] (x > 1)")


def test_a_formula_naming_a_signal_the_scenario_lacks_is_refused_before_anything_runs(tmp_path):
    f = tmp_path / "claims.toml"
    f.write_text('[[claim]]\nname = "grip"\nstl = "always (grip_error < 0.01 and clearance >= 0)"\n')
    r = lyapmj("run", "arm-wall", "--claim-file", str(f), "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and not (tmp_path / "o").exists()
    assert r.stderr.strip().splitlines()[-1].startswith(
        "lyapmj: error: claim 'grip': 'grip_error' at position 9 of 'always (grip_error < 0.01 and clearance >= 0)' "
        "is not a signal of this scenario's runs")


# ----------------------------------------------- built-ins in their STL form ----


def _signals_of(run_dir):
    z = np.load(run_dir / "trajectory.npz")
    return {k: z[k] for k in z.files if z[k].ndim == 1 and z[k].dtype.kind == "f"}


def test_the_builtins_stl_forms_give_their_outcomes_on_every_builtin_run(validated):
    """contact_free is always (clearance >= 0), its margin the robustness to
    the bit; holds_object and stays_upright their threshold forms. Where the
    reference's integrators disagree, the built-in is undecided (it hangs on
    the reference, as a user's claim would): those runs are left out."""
    compared = 0
    for mfile in sorted(validated.rglob("metrics.json")):
        m = json.loads(mfile.read_text())
        sc = physics.Scene(scenario.load(m["scenario"], m["variant"]))
        sig = _signals_of(mfile.parent)
        for name in ("contact_free", "holds_object", "stays_upright"):
            text = claims.BY_NAME[name].stl(sc)
            v = m["verdicts"][name]
            if text is None or v["detail"].startswith("undecided"):
                continue
            if name == "stays_upright" and m["engine"] != "physics":
                continue                           # (the reference has no tilt: the claim does not apply)
            cut = claims.run_cut(m) is not None
            e = stl.evaluate(stl.compile(text), sig, until=float(sig["t"][0]) + m["duration"] if cut else None)
            want = {"holds": 1, "fails": -1, "not shown": 0}[v["outcome"]]
            assert e.truth[0] == want, (mfile, name)
            if name == "contact_free":
                assert e.rho[0] == v["margin"], mfile          # the robustness of the signals, to the bit
            compared += 1
    assert compared >= 60


# -------------------------------------------------- a user's claim, end to end ----
CLAIMS = """
[[claim]]
name = "settles"
stl = "eventually[0:0.2] (always (error < 1.13))"
words = "within 0.2 the tip is within 1.13 of its target and stays there"

[[claim]]
name = "settles_early"
stl = "eventually[0:0.1] (always (error < 1.13))"

[[claim]]
name = "clear_stl"
stl = "always (clearance >= 0)"
"""


def test_a_user_claim_is_a_verdict_in_run_and_the_report(tmp_path):
    f = tmp_path / "claims.toml"
    f.write_text(CLAIMS)
    r = lyapmj("run", "arm-wall", "--duration", "0.3", "--claim-file", str(f), "--no-search", "--out",
               str(tmp_path / "o"))
    assert r.returncode == 0, r.stderr
    for engine in ("kinematic", "physics"):
        m = json.loads((tmp_path / "o" / engine / "metrics.json").read_text())
        z = np.load(tmp_path / "o" / engine / "trajectory.npz")
        clear, builtin = m["verdicts"]["clear_stl"], m["verdicts"]["contact_free"]
        assert clear["outcome"] == builtin["outcome"] and clear["margin"] == builtin["margin"]
        assert clear["violation_fraction"] == 0.0 and "violation_clear_stl" in z.files
        # the tip's error falls through 1.13 near t = 0.18 and stays below (arm-wall's first 0.3 units)
        for name, by, ok in (("settles", 0.2, True), ("settles_early", 0.1, False)):
            start = np.flatnonzero(z["t"] <= by + 1e-9)
            assert bool(np.any([np.all(z["error"][k:] < 1.13) for k in start])) is ok     # (by hand: the data)
            assert m["verdicts"][name]["ok"] is ok and m["verdicts"][name]["outcome"] == ("holds" if ok else "fails")
        assert m["formulas"]["settles"]["words"].startswith("within 0.2")
    from lyapmj.output import report
    ms = [json.loads((tmp_path / "o" / e / "metrics.json").read_text()) for e in ("kinematic", "physics")]
    cols, rows = report.claims_matrix(ms)
    assert ("within 0.2 the tip is within 1.13 of its target and stays there", "robustness") in cols
    assert "settles" in report.summary_line(ms[0]) and "clear_stl" in report.labels(ms)


def test_a_user_claim_in_a_sweep_has_its_columns_and_failure_rate(tmp_path):
    import pyarrow.parquet as pq

    from lyapmj.studies import sweep
    from lyapmj.output import sweep_report
    f = tmp_path / "claims.toml"
    f.write_text('[[claim]]\nname = "start_high"\nstl = "q_theta1 > 1.06"\n')
    r = lyapmj("sweep", "arm-wall", "--vary", "initial.q.theta1=1.0:1.1:5", "--duration", "0.02", "--engine",
               "kinematic", "--claim-file", str(f), "--no-figures", "--out", str(tmp_path / "s"), "--jobs", "1")
    assert r.returncode == 0, r.stderr
    rows = pq.read_table(tmp_path / "s" / "table.parquet").to_pylist()
    got = {round(r["initial.q.theta1"], 3): r["start_high_outcome"] for r in rows}
    assert got == {1.0: "fails", 1.025: "fails", 1.05: "fails", 1.075: "holds", 1.1: "holds"}
    assert all(r["schema_version"] == sweep.SCHEMA_VERSION for r in rows)
    rate = {x["verdict"]: x for x in sweep_report.failure_rates(rows)}["start_high"]
    assert rate["failed"] == 3 and rate["runs"] == 5
    assert (rate["exact_low"], rate["exact_high"]) == pytest.approx((0.14663, 0.94726), abs=1e-5)   # CP(3, 5)


def test_clopper_pearson_by_hand():
    from lyapmj.output import sweep_report
    lo, hi = sweep_report.clopper_pearson(0, 10)
    assert lo == 0.0 and hi == pytest.approx(1 - 0.025 ** (1 / 10), rel=1e-9)
    lo, hi = sweep_report.clopper_pearson(10, 10)
    assert hi == 1.0 and lo == pytest.approx(0.025 ** (1 / 10), rel=1e-9)
    # inside: the beta quantiles B(0.025; k, n - k + 1) and B(0.975; k + 1, n - k), tabulated
    assert sweep_report.clopper_pearson(3, 10) == pytest.approx((0.066739, 0.652453), abs=1e-6)


# --------------------------------------------------------------- certify ----


def test_a_run_that_does_not_show_the_claim_holding_counts_as_a_failure():
    from lyapmj.studies import sweep
    plan = certify.Plan("arm-wall", None, "clear_stl", (sweep.Axis("initial.q.theta1", 1.0, 1.1),), 0.1, 0.9)
    outcomes = ["holds"] * 18 + ["fails", "not shown", "does not apply"]
    rows = [{"run": i, "initial.q.theta1": 1.0, "refused": None, "clear_stl_outcome": o}
            for i, o in enumerate(outcomes)] + [{"run": 21, "refused": "outside D(V)", "clear_stl_outcome": None}]
    res = certify.tally(plan, rows)
    assert res["runs"] == 22 and res["failures"] == 4 and not res["certified"]
    assert res["failures_by_outcome"] == {"fails": 1, "not shown": 1, "does not apply": 1, "refused": 1}
    assert res["statement"].startswith("clear_stl failed in 4 of 22 runs")
    rows = [{"run": i, "initial.q.theta1": 1.0, "refused": None, "clear_stl_outcome": "holds"} for i in range(22)]
    res = certify.tally(plan, rows)
    assert res["certified"] and res["statement"].startswith("P(clear_stl fails) <= 0.1 with confidence 0.9")
    with pytest.raises(Exception, match="does not apply to any run"):
        certify.tally(plan, [r | {"clear_stl_outcome": "does not apply"} for r in rows])


def test_several_claims_as_one_fail_where_any_fails_each_margin_over_its_scale():
    from lyapmj.studies import falsify, sweep
    s = falsify.Search("arm-wall", None, ("a", "b"), (sweep.Axis("x", 0.0, 1.0),), scale_of={"a": 1.0, "b": 0.01})
    row = {"a_outcome": "holds", "a_margin": 0.5, "b_outcome": "holds", "b_margin": 0.002}
    assert falsify._any_of(s, row) == ("holds", 0.2, [])                  # 0.002 / 0.01 is the least
    assert falsify._any_of(s, row | {"b_outcome": "fails", "b_margin": -0.001}) == ("fails", -0.1, ["b"])
    assert falsify._any_of(s, row | {"a_outcome": "not shown"})[0] == "not shown"
    assert falsify._any_of(s, row | {"b_outcome": "does not apply", "b_margin": None}) == ("holds", 0.5, [])
    both = {"a_outcome": "does not apply", "a_margin": None, "b_outcome": "does not apply", "b_margin": None}
    assert falsify._any_of(s, both) == ("does not apply", None, [])
    assert falsify._any_of(s, row | {"refused": "why"}) == ("refused", None, [])
    assert falsify.Search("arm-wall", None, ("a",), (sweep.Axis("x", 0.0, 1.0),)).claim == "a"


def test_the_planned_runs_are_the_zero_failure_formula():
    for eps, conf in ((0.05, 0.95), (0.1, 0.9), (0.01, 0.99), (0.2, 0.5)):
        n = certify.planned_runs(eps, conf)
        assert n == math.ceil(math.log(1 - conf) / math.log(1 - eps))
        assert (1 - eps) ** n <= 1 - conf < (1 - eps) ** (n - 1)        # the fewest that do
        assert n <= math.log(1 / (1 - conf)) / eps + 1                    # within its simple bound
        assert rates.upper_bound(0, n, conf) == pytest.approx(1 - (1 - conf) ** (1 / n), rel=1e-9)
        assert rates.upper_bound(0, n, conf) <= eps
    assert (certify.planned_runs(0.05, 0.95), certify.planned_runs(0.1, 0.9)) == (59, 22)


def test_certify_a_box_with_known_failures_gives_an_interval_holding_the_true_rate(tmp_path):
    """The claim reads the first sample only, q_theta1 > 1.07, over theta1
    uniform on [1.0, 1.1]: it fails with probability 0.7 exactly."""
    f = tmp_path / "claims.toml"
    f.write_text('[[claim]]\nname = "start_high"\nstl = "q_theta1 > 1.07"\n')
    out = tmp_path / "c"
    r = lyapmj("certify", "arm-wall", "--claim", "start_high", "--sample", "initial.q.theta1=1.0:1.1",
               "--epsilon", "0.1", "--confidence", "0.9", "--engine", "kinematic", "--duration", "0.01",
               "--claim-file", str(f), "--out", str(out), "--jobs", "1", "--seed", "3")
    assert r.returncode == 0, r.stderr
    res = json.loads((out / "certify.json").read_text())
    assert res["runs"] == res["planned_runs"] == 22 and not res["certified"]
    drawn = 1.0 + (1.1 - 1.0) * np.random.default_rng(3).random((22, 1))[:, 0]     # (the sweep's sample)
    assert res["failures"] == int(np.sum(drawn <= 1.07)) and res["failures"] == res["failures_by_outcome"]["fails"]
    lo, hi = res["interval"]
    assert lo <= 0.7 <= hi
    assert res["failures"] / 22 < res["bound"] < hi      # (one-sided at C: inside the two-sided interval at C)
    assert res["distribution"]["axes"] == [{"path": "initial.q.theta1", "lo": 1.0, "hi": 1.1}]
    # each failing sample replays as a scenario file whose claim fails
    first = res["failing"][0]
    assert first["values"]["initial.q.theta1"] <= 1.07
    rr = lyapmj("run", str(out / first["file"]), "--engine", "kinematic", "--no-search", "--no-figures",
                "--out", str(tmp_path / "replay"))
    assert rr.returncode == 0, rr.stderr
    m = json.loads((tmp_path / "replay" / "kinematic" / "metrics.json").read_text())
    assert m["verdicts"]["start_high"]["outcome"] == "fails"
    # the same plan again into its folder: its runs are kept, the certificate bit for bit the same
    again = lyapmj("certify", "arm-wall", "--claim", "start_high", "--sample", "initial.q.theta1=1.0:1.1",
                   "--epsilon", "0.1", "--confidence", "0.9", "--engine", "kinematic", "--duration", "0.01",
                   "--claim-file", str(f), "--out", str(out), "--jobs", "1", "--seed", "3")
    assert again.returncode == 0, again.stderr
    assert json.loads((out / "certify.json").read_text()) == res
    # another plan is refused there, in one line, before anything runs
    other = lyapmj("certify", "arm-wall", "--claim", "start_high", "--sample", "initial.q.theta1=1.0:1.1",
                   "--epsilon", "0.2", "--confidence", "0.9", "--engine", "kinematic", "--duration", "0.01",
                   "--claim-file", str(f), "--out", str(out), "--jobs", "1", "--seed", "3")
    assert other.returncode == 2 and other.stderr.strip().startswith("lyapmj: error: --out:") and \
        "another plan" in other.stderr


def test_certify_refuses_a_bad_plan_in_one_line(tmp_path):
    for args, field in ((["--epsilon", "1.5", "--confidence", "0.9"], "--epsilon"),
                        (["--epsilon", "0.1", "--confidence", "1"], "--confidence"),
                        (["--epsilon", "0.1", "--confidence", "0.9", "--claim", "nope"], "--claim")):
        claim = [] if "--claim" in args else ["--claim", "contact_free"]
        r = lyapmj("certify", "arm-wall", *claim, "--sample", "initial.q.theta1=1.0:1.1", *args,
                   "--out", str(tmp_path / "c"))
        assert r.returncode == 2 and r.stderr.strip().startswith(f"lyapmj: error: {field}"), r.stderr
        assert not (tmp_path / "c").exists()


def test_the_signals_table_of_the_docs_is_the_catalogue():
    from pathlib import Path
    text = (Path(__file__).resolve().parent.parent / "docs" / "metrics.md").read_text()
    table = text.split("## The signals of a run")[1].split("\n\n")[2]
    rows = [[c.strip() for c in ln.strip("|").split("|")] for ln in table.splitlines()[2:]]
    assert [(r[0].strip("`"), r[1], r[2], r[3]) for r in rows] == list(signals.CATALOGUE)


def test_a_claim_may_not_take_a_column_s_name(tmp_path):
    base = scenario.read_dict("arm-wall")
    for name in ("run", "time_end", "claim", "settles_outcome", "x_margin"):
        data = base | {"claim": [{"name": name, "stl": "always (clearance >= 0)"}]}
        with pytest.raises(ScenarioError, match="column of a sweep's table") as e:
            scenario.from_dict(data, scenario.origin("arm-wall"))
        assert str(e.value).startswith("claim[0].name")


def test_a_sweep_judges_a_users_claim_on_the_distances_a_run_measures(tmp_path):
    """A sweep bounds far pairs rather than measuring them (its verdicts read
    only the least clearance); a claim over a window of one pair's distance
    needs them measured: the sweep's margin is the run's, to the bit."""
    import pyarrow.parquet as pq
    f = tmp_path / "claims.toml"
    f.write_text('[[claim]]\nname = "far"\nstl = "always[0.1:0.3] (clearance_link1_link3 > 0.5)"\n')
    r = lyapmj("sweep", "arm-wall", "--vary", "initial.q.theta1=1.0:1.0:1", "--duration", "0.3", "--claim-file",
               str(f), "--no-figures", "--out", str(tmp_path / "s"), "--jobs", "1")
    assert r.returncode == 0, r.stderr
    row = pq.read_table(tmp_path / "s" / "table.parquet").to_pylist()[0]
    rr = lyapmj("run", "arm-wall", "--set", "initial.q.theta1=1.0", "--duration", "0.3", "--claim-file", str(f),
                "--engine", "physics", "--no-search", "--no-figures", "--out", str(tmp_path / "o"))
    assert rr.returncode == 0, rr.stderr
    m = json.loads((tmp_path / "o" / "physics" / "metrics.json").read_text())
    z = np.load(tmp_path / "o" / "physics" / "trajectory.npz")
    window = (z["t"] >= 0.1 - 1e-9) & (z["t"] <= 0.3 + 1e-9)
    assert m["verdicts"]["far"]["margin"] == pytest.approx(z["clearance_link1_link3"][window].min() - 0.5, abs=1e-12)
    assert row["far_margin"] == m["verdicts"]["far"]["margin"] and row["far_outcome"] == m["verdicts"]["far"]["outcome"]


def test_falsify_several_claims_says_which_broke_first(tmp_path):
    """Two claims at once: the search breaks either; the one of least change is named."""
    f = tmp_path / "claims.toml"
    f.write_text('[[claim]]\nname = "start_high"\nstl = "q_theta1 > 1.07"\n'
                 '[[claim]]\nname = "start_higher"\nstl = "q_theta1 > 1.09"\n')
    r = lyapmj("falsify", "arm-wall", "--claim", "start_higher", "--claim", "start_high", "--claim-file", str(f),
               "--vary", "initial.q.theta1=1.1:1.0", "--budget", "12", "--engine", "kinematic", "--duration", "0.01",
               "--out", str(tmp_path / "f"), "--jobs", "1")
    assert r.returncode == 0, r.stderr
    res = json.loads((tmp_path / "f" / "falsify.json").read_text())
    assert res["claims"] == ["start_higher", "start_high"] and res["broke_first"] == "start_higher"
    assert 1.09 - 0.01 < res["fails_at"] <= 1.09 and res["holds_up_to"] > 1.09          # (q_theta1 <= 1.09 breaks it)
    assert res["broken"]["start_high"]["at"] <= 1.07 < res["broken"]["start_higher"]["at"] <= 1.09
    assert "start_higher breaks at the least change" in r.stdout


def test_falsify_repeat_reports_the_rate_and_the_simulations_to_falsify(tmp_path):
    import csv
    f = tmp_path / "claims.toml"
    f.write_text('[[claim]]\nname = "start_high"\nstl = "q_theta1 > 1.02"\n')
    r = lyapmj("falsify", "arm-wall", "--claim", "start_high", "--claim-file", str(f), "--vary",
               "initial.q.theta1=1.1:1.0", "--budget", "8", "--engine", "kinematic", "--duration", "0.01",
               "--repeat", "3", "--seed", "4", "--out", str(tmp_path / "f"), "--jobs", "1")
    assert r.returncode == 0, r.stderr
    rows = list(csv.DictReader((tmp_path / "f" / "repeats.csv").open()))
    got = json.loads((tmp_path / "f" / "falsify.json").read_text())
    assert [int(x["seed"]) for x in rows] == got["seeds"] == [4, 5, 6]
    import pyarrow.parquet as pq
    scans = []
    for x in rows:                                      # each search's own scan, drawn from its seed
        where = tmp_path / "f" / "repeats" / f"seed-{x['seed']}"
        one = json.loads((where / "falsify.json").read_text())
        hist = pq.read_table(where / "history.parquet").to_pylist()
        first = next((e["run"] + 1 for e in hist if e["outcome"] == "fails"), None)
        assert x["falsified"] == str(one["found"]) == str(first is not None)
        assert int(x["simulations"]) == (first or len(hist))
        assert float(x["robustness"]) == min(e["margin"] for e in hist if e["margin"] is not None)
        scan = [e["value"] for e in hist[2:4]]          # LO, HI, then the scan: two strata of (1.1, 1.0)
        assert 1.05 < scan[0] < 1.1 and 1.0 < scan[1] < 1.05, scan
        scans.append(tuple(scan))
        # HI (1.0) breaks it at the second run; the least break found is at or below 1.02
        assert int(x["simulations"]) == 2 and one["fails_at"] <= 1.02 < one["holds_up_to"]
        assert int(x["simulations_to_least"]) == next(e["run"] + 1 for e in hist if e["value"] == one["fails_at"])
    assert len(set(scans)) == 3                         # three seeds, three scans
    assert got["falsification_rate"] == 1.0 and got["simulations_to_falsify"] == {"mean": 2.0, "median": 2.0,
                                                                                   "min": 2, "max": 2}
    assert got["fails_at"]["least"] <= got["fails_at"]["most"] <= 1.02
    # the same repeated search again starts afresh; another budget there is another search, refused
    r2 = lyapmj("falsify", "arm-wall", "--claim", "start_high", "--claim-file", str(f), "--vary",
                "initial.q.theta1=1.1:1.0", "--budget", "9", "--engine", "kinematic", "--duration", "0.01",
                "--repeat", "3", "--seed", "4", "--out", str(tmp_path / "f"), "--jobs", "1")
    assert r2.returncode == 2 and "repeated 3 times with a budget of 8" in r2.stderr


def test_a_claim_file_s_bad_formula_is_refused_by_the_file_s_name(tmp_path):
    f = tmp_path / "mine.toml"
    f.write_text('[[claim]]\nname = "x"\nstl = "always (q_theta1 > )"\n')
    r = lyapmj("run", "arm-wall", "--claim-file", str(f), "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and not (tmp_path / "o").exists()
    assert r.stderr.strip() == ("lyapmj: error: mine.toml: claim 'x': does not parse at position 20 of "
                                "'always (q_theta1 > )': Syntax ERROR, mismatched input ')'")
