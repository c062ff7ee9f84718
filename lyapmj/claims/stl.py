"""A user's claims in Signal Temporal Logic over a run's signals
(lyapmj.judge.signals), judged like the built-in claims.

rtamt parses a formula (its discrete-time STL: ``always``, ``eventually``
and ``until`` with optional intervals ``[a:b]`` in the scenario's time
unit, ``and``, ``or``, ``not``, ``implies``, comparisons, arithmetic);
``compile`` turns its syntax tree into a small one of our own, and
``evaluate`` computes it with numpy. rtamt's own interpreter is a Python
loop over the samples and costs more than a run (docs/metrics.md,
benchmarks/bench.py --claims); the tests hold ours to rtamt's numbers on
random signals and formulas.

The semantics are rtamt's discrete-time ones, at the run's samples (times
need not be uniform):

* windows: a window at sample i takes the samples whose times lie in
  t_i + [a, b], and the last one at or before t_i + a, whose value holds there
  (at even samples and bounds in whole steps: rtamt's window);
* robustness: ``x > c`` is x - c, ``x < c`` is c - x, ``not`` its
  negative, ``and`` the min, ``or`` the max, ``always`` the min over its
  window, ``eventually`` the max, ``phi until[a:b] psi`` the max over j in
  the window of min(psi(j), min of phi over [i, j)); a window past the
  last sample is cut there (``always`` over nothing: +inf; ``eventually``,
  ``until``: -inf);
* truth, in three values (holds 1, fails -1, not shown 0): the
  comparisons as written (``>=`` holds at equality, ``>`` does not), the
  operators as Kleene's logic. A run that ended before its duration leaves
  every window that reaches past its last sample unknown from there to
  the duration's end, so a formula whose truth hangs on what came after is
  not shown; one decided by the span covered (an ``always`` already
  broken, an ``eventually`` already met) is decided. A sample where a
  signal is not a number is unknown too: a comparison there neither holds
  nor fails, and the robustness is that of the samples known.

The claim's outcome is its truth at the first sample, its margin the
robustness there. A formula ``always ...`` is judged along the run: its
violations are the samples of its window where its body fails.
"""

from __future__ import annotations

import functools
import logging
import math
import re
from dataclasses import dataclass

import numpy as np

from lyapmj.errors import ScenarioError

__all__ = ["Formula", "Node", "Evaluation", "compile", "check_signals", "evaluate"]

# rtamt's words that are not signals: operators, functions, units, its own constants
KEYWORDS = frozenset(
    "always eventually until and or not implies iff xor abs sqrt exp pow rise fall once historically since prev "
    "next precedes true false G F U H O S X s ms us ns unless".split())
_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_NOT_IDENT = re.compile(r"\W")


def ident(name: str) -> str:
    """A name as an identifier (a signal's): every character not a letter, digit or _ as _."""
    out = _NOT_IDENT.sub("_", str(name))
    return out if out and not out[0].isdigit() else f"_{out}"
_AT = re.compile(r"(\d+):(\d+):?\s*(.*)")


@dataclass(frozen=True)
class Node:
    """One node of a compiled formula: ``op`` and its arguments; ``lo`` and
    ``hi`` a temporal operator's interval (None: unbounded), ``name`` a
    signal's, ``value`` a constant's."""

    op: str
    args: tuple = ()
    lo: float | None = None
    hi: float | None = None
    name: str | None = None
    value: float | None = None


@dataclass(frozen=True)
class Formula:
    """A formula as written, compiled, and the signals it reads."""

    text: str
    root: Node
    signals: tuple
    threshold: float | None          # its first comparison's constant, the default unit of its margin

    @property
    def along(self) -> bool:
        """Whether it is ``always ...``, judged sample by sample."""
        return self.root.op == "always"


_ARITH = {"Abs": "abs", "Sqrt": "sqrt", "Exp": "exp", "Pow": "pow", "Addition": "+", "Subtraction": "-",
          "Multiplication": "*", "Division": "/"}
_LOGIC = {"Neg": "not", "Conjunction": "and", "Disjunction": "or", "Implies": "implies"}
_TEMPORAL = {"Always": "always", "TimedAlways": "always", "Eventually": "eventually",
             "TimedEventually": "eventually", "Until": "until", "TimedUntil": "until"}
_ARITY = {"abs": 1, "sqrt": 1, "exp": 1, "pow": 2, "+": 2, "-": 2, "*": 2, "/": 2, "not": 1, "and": 2, "or": 2,
          "implies": 2, "always": 1, "eventually": 1, "until": 2}
_COMPARE = {"LESS": "<", "LEQ": "<=", "GREATER": ">", "GEQ": ">=", "EQ": "==", "NEQ": "!="}
_WORD = {"Once": "once", "Historically": "historically", "Since": "since", "TimedOnce": "once",
         "TimedHistorically": "historically", "TimedSince": "since", "Previous": "prev", "Next": "next",
         "StrongPrevious": "prev", "StrongNext": "next", "Rise": "rise", "Fall": "fall", "Xor": "xor",
         "Iff": "iff", "TimedPrecedes": "precedes"}


def _where(text: str, word: str) -> int:
    """The 1-based position of ``word``'s first occurrence as a word in text (1 where absent)."""
    m = re.search(rf"(?<![A-Za-z0-9_]){re.escape(word)}(?![A-Za-z0-9_])", text)
    return m.start() + 1 if m else 1


def identifiers(text: str) -> list[tuple[str, int]]:
    """(name, 1-based position) of every signal a formula's text names."""
    return [(m.group(), m.start() + 1) for m in _IDENT.finditer(text)
            if m.group() not in KEYWORDS and not _number_part(text, m.start())]


def _number_part(text, i) -> bool:
    """Whether the identifier at i is the exponent of a number (1e-3)."""
    return i > 0 and (text[i - 1].isdigit() or text[i - 1] == ".")


def _parse(text: str, field: str):
    """rtamt's syntax tree of a formula, every name in it declared a float signal."""
    import rtamt
    spec = rtamt.StlDiscreteTimeOfflineSpecification()
    for name in dict.fromkeys(n for n, _ in identifiers(text)):
        spec.declare_var(name, "float")
    spec.spec = text
    logging.getLogger().disabled, was = True, logging.getLogger().disabled   # (rtamt warns through root)
    try:
        spec.parse()
    except Exception as e:              # rtamt raises its own exception, or ANTLR's, for a formula it refuses
        msg = " ".join(str(e).replace("RTAMT Exception:", "").split()).split(" expecting")[0]
        at = _AT.match(msg)
        if at:
            pos, msg = int(at.group(2)) + 1, at.group(3)
        else:
            bad = re.search(r"Bound (\S+) not declared", msg)
            pos = _where(text, bad.group(1)) if bad else 1
        raise ScenarioError(field, f"does not parse at position {pos} of {text!r}: {msg[:160]}") from None
    finally:
        logging.getLogger().disabled = was
    return spec.ast.specs[0]


def _compile(n, text: str, field: str, found: list) -> Node:
    kind = type(n).__name__
    kids = list(n.children)
    if kind == "Variable":
        found.append(n.var)
        return Node("signal", name=n.var)
    if kind == "Constant":
        return Node("constant", value=float(n.val))
    if kind == "Predicate":
        return Node(_COMPARE[n.operator.name], tuple(_compile(c, text, field, found) for c in kids[:2]))
    op = _ARITH.get(kind) or _LOGIC.get(kind) or _TEMPORAL.get(kind)
    if op is None:
        word = _WORD.get(kind, kind)
        raise ScenarioError(field, f"{word!r} at position {_where(text, word)} of {text!r} is not supported "
                                   "(future-time STL: always, eventually, until, and, or, not, implies)")
    args = tuple(_compile(c, text, field, found) for c in kids[:_ARITY[op]])
    if not kind.startswith("Timed"):
        return Node(op, args)
    if n.begin_unit or n.end_unit:
        raise ScenarioError(field, f"the interval of {op!r} at position {_where(text, op)} of {text!r} gives a "
                                   "unit: give its bounds in the scenario's time unit, without one")
    lo, hi = float(n.begin), float(n.end)
    if not 0 <= lo <= hi:
        raise ScenarioError(field, f"the interval [{lo:g}:{hi:g}] of {op!r} at position {_where(text, op)} of "
                                   f"{text!r} is empty or starts before 0")
    return Node(op, args, lo, hi)


def _threshold(node: Node):
    if node.op in _COMPARE.values():
        for a in node.args:
            if a.op == "constant" and a.value:
                return abs(a.value)
        return None
    for a in node.args:
        got = _threshold(a)
        if got is not None:
            return got
    return None


@functools.lru_cache(maxsize=256)
def _compiled(text: str, field: str) -> Formula:
    if not isinstance(text, str) or not text.strip():
        raise ScenarioError(field, "a claim needs a formula, e.g. \"always (clearance >= 0)\"")
    found = []
    root = _compile(_parse(text, field), text, field, found)
    return Formula(text, root, tuple(dict.fromkeys(found)), _threshold(root))


def compile(text: str, field: str = "claim.stl") -> Formula:
    """The formula compiled; refused (``ScenarioError`` naming ``field`` and
    the position in the formula) where it does not parse or uses what the
    evaluator does not do."""
    return _compiled(text, field)


def check_signals(formula: Formula, known, field: str):
    """Refuse a formula that names a signal the scenario's runs lack, in one
    line naming the claim, the position and the signals there are."""
    known = list(known)
    for name, pos in identifiers(formula.text):
        if name not in known:
            near = [k for k in known if k.split("_")[0] == name.split("_")[0]] or known
            raise ScenarioError(field, f"{name!r} at position {pos} of {formula.text!r} is not a signal of this "
                                       f"scenario's runs (there are: {', '.join(near[:12])}"
                                       f"{', ...' if len(near) > 12 else ''}; docs/metrics.md)")


# ------------------------------------------------------------ evaluation ----
@dataclass
class Evaluation:
    """A formula over a run: its robustness and three-valued truth at every sample."""

    rho: np.ndarray              # (N,)
    truth: np.ndarray            # (N,) int8: 1 holds, -1 fails, 0 not shown
    mask: np.ndarray | None      # (N,) bool: the samples where an ``always``'s body fails, within its window

    def record(self) -> dict:
        """What metrics.json keeps of it: the truth and robustness at the
        first sample (None where it is no finite number: nothing known
        decides it, or a window holds no sample)."""
        r = float(self.rho[0])
        return {"truth": int(self.truth[0]), "robustness": r if math.isfinite(r) else None}


class _Run:
    """The samples a formula is evaluated at: their times, and where a run
    cut short would have gone on (``until``: the time its duration ends;
    None where it was not cut): its windows past the last sample and before
    that time are unknown, not empty."""

    def __init__(self, t, until: float | None):
        self.t = np.asarray(t, float)
        self.n = len(self.t)
        self.eps = 1e-9 * max(1.0, float(np.max(np.abs(self.t)))) if self.n else 0.0
        self.cut = until is not None and self.n and until > self.t[-1] + self.eps
        self.until = until
        self.idx = np.arange(self.n)

    def window(self, lo, hi):
        """([start, stop) sample indices of each sample's window, and whether
        it reaches into the unknown span of a cut run). A window's first
        sample is the last one at or before t_i + lo, whose value holds
        there: at uneven times no window that starts within the run is
        empty, and at even ones whose bounds are whole steps this is the
        sample at t_i + lo itself."""
        if lo is None:
            return self.idx, np.full(self.n, self.n), np.full(self.n, bool(self.cut))
        a, b = self.t + lo, self.t + hi
        start = np.maximum(np.searchsorted(self.t, a + self.eps, side="right") - 1, self.idx)
        stop = np.searchsorted(self.t, b + self.eps, side="right")
        after = a > self.t[-1] + self.eps                 # it starts after the last sample: nothing in it
        start, stop = np.where(after, self.n, start), np.where(after, self.n, stop)
        past = (b > self.t[-1] + self.eps) & (a <= self.until + self.eps) if self.cut else np.zeros(self.n, bool)
        return start, stop, past


def _sparse(x, fn):
    """The sparse table of x under fn (np.minimum or np.maximum): level k holds fn over [i, i + 2^k)."""
    levels = [x]
    k = 1
    while 2 * k <= len(x):
        prev = levels[-1]
        levels.append(fn(prev[:len(prev) - k], prev[k:]))
        k *= 2
    return levels


def _range(x, start, stop, fn, empty):
    """fn of x over [start_i, stop_i) for every i (``empty`` where it is empty), in O(N log N)."""
    out = np.full(len(start), empty, dtype=x.dtype)
    ok = stop > start
    if not ok.any():
        return out
    levels = _sparse(x, fn)
    size = stop[ok] - start[ok]
    k = np.floor(np.log2(size)).astype(int)
    a, b = start[ok], stop[ok] - (1 << k)
    got = np.empty(len(a), dtype=x.dtype)
    for lev in np.unique(k):
        sel = k == lev
        got[sel] = fn(levels[lev][a[sel]], levels[lev][b[sel]])
    out[ok] = got
    return out


def _value(node: Node, sig, run) -> np.ndarray:
    """An arithmetic node's value at every sample."""
    if node.op == "signal":
        return np.asarray(sig[node.name], float)
    if node.op == "constant":
        return np.full(run.n, node.value)
    a = [_value(x, sig, run) for x in node.args]
    with np.errstate(all="ignore"):
        return {"abs": lambda: np.abs(a[0]), "sqrt": lambda: np.sqrt(a[0]), "exp": lambda: np.exp(a[0]),
                "pow": lambda: np.power(a[0], a[1]), "+": lambda: a[0] + a[1], "-": lambda: a[0] - a[1],
                "*": lambda: a[0] * a[1], "/": lambda: a[0] / a[1]}[node.op]()


def _compare(node: Node, sig, run):
    x, y = (_value(a, sig, run) for a in node.args)
    with np.errstate(invalid="ignore"):
        rho = {"<": y - x, "<=": y - x, ">": x - y, ">=": x - y, "==": -np.abs(x - y), "!=": np.abs(x - y)}[node.op]
        holds = {"<": x < y, "<=": x <= y, ">": x > y, ">=": x >= y, "==": x == y, "!=": x != y}[node.op]
    unknown = np.isnan(rho)                         # (not a number: neither holds nor fails there)
    truth = np.where(unknown, 0, np.where(holds, 1, -1)).astype(np.int8)
    return rho, truth


def _until(a, b, run, lo, hi):
    """phi until[lo:hi] psi: robustness and truth (rtamt's discrete semantics)."""
    (rp, tp), (rq, tq) = a, b
    if lo is None:                                  # unbounded: U(i) = max(psi(i), min(phi(i), U(i+1)))
        rho, truth = np.empty(run.n), np.empty(run.n, np.int8)
        r, t = -np.inf, (0 if run.cut else -1)           # (past the last sample: unknown, or nothing)
        for i in range(run.n - 1, -1, -1):
            r = np.fmax(rq[i], np.fmin(rp[i], r))
            t = max(tq[i], min(tp[i], t))
            rho[i], truth[i] = r, t
        return rho, truth
    start, stop, past = run.window(lo, hi)
    rho = np.full(run.n, -np.inf)
    truth = np.full(run.n, -1, np.int8)
    run_r, run_t = np.full(run.n, np.inf), np.ones(run.n, np.int8)     # phi's min over [i, i + d)
    for d in range(int(np.max(stop - run.idx, initial=0))):
        j = run.idx + d
        inside = (j >= start) & (j < stop)
        jj = np.minimum(j, run.n - 1)
        rho = np.where(inside, np.fmax(rho, np.fmin(rq[jj], run_r)), rho)
        truth = np.where(inside, np.maximum(truth, np.minimum(tq[jj], run_t)), truth)
        live = j < run.n
        run_r = np.where(live, np.fmin(run_r, rp[jj]), run_r)
        run_t = np.where(live, np.minimum(run_t, tp[jj]), run_t)
    # past the last sample of a cut run: psi unknown there, phi known up to the end
    truth = np.where(past, np.maximum(truth, np.minimum(0, run_t)), truth).astype(np.int8)
    return rho, truth


def _eval(node: Node, sig, run):
    op = node.op
    if op in _COMPARE.values():
        return _compare(node, sig, run)
    parts = [_eval(a, sig, run) for a in node.args]
    if op == "not":
        return -parts[0][0], (-parts[0][1]).astype(np.int8)
    if op in ("and", "or", "implies"):
        (ra, ta), (rb, tb) = parts
        if op == "implies":
            ra, ta = -ra, -ta
        rfn, tfn = (np.fmin, np.minimum) if op == "and" else (np.fmax, np.maximum)
        return rfn(ra, rb), tfn(ta, tb).astype(np.int8)
    if op == "until":
        return _until(parts[0], parts[1], run, node.lo, node.hi)
    return _over_window(op, parts[0], run, node.lo, node.hi)


def _over_window(op, part, run, lo, hi):
    """always or eventually over each sample's window of a part's (robustness, truth)."""
    r, t = part
    start, stop, past = run.window(lo, hi)
    if op == "always":
        rho = _range(r, start, stop, np.fmin, np.inf)
        truth = _range(t, start, stop, np.minimum, np.int8(1))
        return rho, np.where(past, np.minimum(truth, 0), truth).astype(np.int8)
    rho = _range(r, start, stop, np.fmax, -np.inf)
    truth = _range(t, start, stop, np.maximum, np.int8(-1))
    return rho, np.where(past, np.maximum(truth, 0), truth).astype(np.int8)


def evaluate(formula: Formula, signals, t=None, until: float | None = None) -> Evaluation:
    """The formula over a run's signals.

    Args:
        formula: a compiled Formula (``compile``).
        signals: name -> (N,) array (lyapmj.judge.signals), ``t`` among them.
        t: (N,) the sample times (default: ``signals["t"]``).
        until: where the run ended before its duration, the time the
            duration ends: windows past the last sample and before it are
            unknown; None: the run covered its duration.

    Returns:
        Evaluation: ``rho`` (N,) the robustness at each sample, ``truth``
        (N,) int8 (1 holds, -1 fails, 0 unknown), and for a formula judged
        along the run (``always ...``) ``mask`` (N,) bool, the samples that
        break it.
    """
    run, root = _Run(signals["t"] if t is None else t, until), formula.root
    if not formula.along:
        rho, truth = _eval(root, signals, run)
        return Evaluation(np.asarray(rho, float), truth, None)
    body = _eval(root.args[0], signals, run)
    rho, truth = _over_window("always", body, run, root.lo, root.hi)
    start, stop, _ = run.window(root.lo, root.hi)
    mask = (body[1] < 0) & (run.idx >= start[0]) & (run.idx < stop[0])
    return Evaluation(np.asarray(rho, float), truth, mask)
