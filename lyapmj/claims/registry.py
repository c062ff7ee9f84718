"""The claims lyapmj judges, one record each (``Claim``), in one registry
(``BUILTIN``, and a scenario's own claims in temporal logic: ``of``).

A claim's record says everything every reader needs of it: its words in
each place that shows it (the details table, the terminal's mark, the
claims matrix), how it is decided from the numbers of a run (``Facts``),
its margin, whether it is judged sample by sample (its mask), whether a
disagreement of the reference's two integrators leaves it undecided,
whether one state can break it (the Gymnasium cost), how it reads a run
that ended early, and whether the robustness study and the drive study
search it. The metrics (lyapmj.judge.metrics), the report, the sweep's columns,
the Gymnasium cost, the falsifier and the studies read this registry and
nothing else: adding a claim is one entry here.

``verdicts`` decides every claim of a run, here and only here.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Callable

import numpy as np

__all__ = ["Claim", "Words", "Facts", "OUTCOMES", "BUILTIN", "BY_NAME", "NAMES", "user_claim", "of", "of_metrics",
           "verdicts"]

# ------------------------------------------------------------ thresholds ----
# Every threshold a verdict uses, in one place.
#
# V may rise by integration error alone: the reference runs at rtol 1e-8 per
# step, so a rise above the running minimum of more than 1e-6 of V(0) is an
# increase, not round-off.
V_RISE_TOL = 1e-6
# Convergence of the controllers u -> 0 is judged over the last tenth of a run:
# they have converged when |u| there stays under U_SETTLED of its peak.
TAIL = 0.1
U_SETTLED = 1e-3
# An intended contact counts as touching within this gap: MuJoCo's resting
# contacts sit within ~1e-4 of zero, and the wall of Table 2.3 is placed to the
# printed precision of x1 (5 decimals).
TOUCH = 1e-3
# An intended contact (the tip on the wall of Table 2.3) is kept if it touches
# for 99 % of the run.
KEPT = 0.99
# A rigid chassis on a flat floor tilts by its contacts' penetration over its
# track while its wheels are down (~1e-3 rad); past 0.5 rad (29 degrees) a
# wheel is far off the floor and the platform is going over.
TIPPED = 0.5
# "Reaches the target in about N units of time" holds if it settles by 1.5 N.
ABOUT = 1.5
# The no-side-slip constraint (5.1), (6.1) is kept if the platform's sideways
# velocity stays within 1 % of its peak speed.
SLIP = 0.01
AT_LIMIT = 1e-6       # a force or rate within this share of its limit is at it

# Every verdict's outcome: ``holds`` only where the run covered its whole
# duration (or one state could not have been enough: see Claim.reads_cut),
# ``fails`` where the claim broke, ``not shown`` (with ``why`` and
# ``shown_until``) where the run ended before the claim could be judged or the
# reference's integrators leave it undecided, ``does not apply``. ``ok`` is
# True, False or None beside it.
OUTCOMES = ("holds", "fails", "not shown", "does not apply")


# ----------------------------------------------------------------- facts ----
@dataclass(frozen=True)
class Facts:
    """The numbers of one run that the claims read, by name: the keys of
    its metrics (lyapmj.judge.metrics.evaluate, metrics.json) of the same names.
    None where a run has none (no platform, nothing held, kinematic)."""

    completed: bool
    time_end: float
    duration: float
    samples: int
    left_domain: dict | None          # {term, time, reason}
    diverged: dict | None             # {time, reason, undefined?, gave_up?}
    fallback: dict | None             # {kind, time, why, left}
    target_reached: bool
    final_error: float
    final_errors: dict                # point -> its final distance to its target
    other_targets: list               # points claimed, not attracted
    tolerance: float
    convergence_time: float | None
    claimed_time: float | None
    V_initial: float
    V_monotone: bool
    V_max_increase: float
    min_margin: dict                  # W_i -> its least value
    min_clearance: dict               # pair -> its least signed distance
    contact_free: bool
    intended_contacts: dict | None    # pair -> {max_gap, touching_fraction}
    holds: dict | None                # hold -> lyapmj.judge.metrics.hold_metrics
    u_converged: bool
    u_tail_max: float
    u_peak: float
    lateral_slip_max: float | None
    platform_speed_max: float | None
    platform_can_tilt: bool | None
    platform_tipped: bool | None
    platform_tilt_max: float | None
    platform_tipped_time: float | None
    disturbances: dict | None         # lyapmj.judge.metrics.disturbance_metrics
    drive: dict | None                # lyapmj.judge.metrics.drive_metrics
    violations: dict | None           # claim -> {first_time, fraction}
    reference_check: dict | None      # lyapmj.judge.metrics.reference_check
    formulas: dict | None             # a user's claim -> its evaluation (lyapmj.claims.stl.Evaluation.record)

    @classmethod
    def of(cls, m: dict) -> Facts:
        """The facts of a run's metrics; a KeyError where one every run has is missing (not a None)."""
        missing = [k for k in _EVERY_RUN if k not in m]
        if missing:
            raise KeyError(f"the metrics lack {', '.join(missing)}")
        return cls(**{f.name: m.get(f.name) for f in fields(cls)})


# the facts every run's metrics have (the rest: None where a run has none)
_EVERY_RUN = ("completed", "time_end", "duration", "samples", "left_domain", "diverged", "target_reached",
              "final_error", "final_errors", "other_targets", "tolerance", "convergence_time", "V_initial",
              "V_monotone", "V_max_increase", "min_margin", "min_clearance", "contact_free", "u_converged",
              "u_tail_max", "u_peak")


# ----------------------------------------------------------------- words ----
@dataclass(frozen=True)
class Words:
    """A claim in the words of each place that shows it."""

    column: str        # its column in the details table
    short: str         # its mark in the terminal's one line per run
    claim: str         # the claim it decides, in the claims matrix
    number: str        # what the number beneath its marks is
    cell: str = "mark"   # its cell in the details table: its mark and number, or ("detail") its words alone
    share: bool = False  # its number is a share of the run (shown as a percentage)
    none: str = "–"      # beneath its mark where it has no number


# ----------------------------------------------------------------- claim ----
@dataclass(frozen=True)
class Claim:
    """One claim.

    ``decide(facts) -> (ok, value, detail)``: ok True, False, or None where
    it does not apply; the number behind it; the words of the cell (None
    for a user's claim, which its formula decides: ``reads_cut`` "formula").
    ``margin(facts)``: positive where it holds, negative where it fails (0
    at the edge), scaled by its threshold where it has one; a search
    (lyapmj.studies.falsify) descends it, the verdict still decides.
    ``along``: judged at every sample (the run's mask named after it gives
    its first violation and share). ``on_reference``: a disagreement of the
    reference's integrators leaves it undecided. ``one_state``: one state
    can break it (the Gymnasium environment's per-step cost).
    ``reads_cut``: how it reads a run that ended early (it left D(V),
    diverged, or its controller gave no usable u; under
    physics.outside_domain = "brake" or "hold" the physics run goes on past
    the exit, and only the scheme's claims read the exit):

    * "end": the claim that the run covers its duration, decided as it is;
    * "scheme": a claim about the scheme's own run (V decreases, it reaches
      the target, u -> 0, it recovers): the scheme's run ended at the exit,
      so it fails there; with ``unshown_unless_left``, where only the law
      gave no usable u (V did not rise until then), it is not shown;
    * "robot": a claim about the robot over the run (contacts, grips, slip,
      tipping, drives): broken before the end, it fails (where
      ``broken_for_good`` says so of a claim on a share of the run); kept
      until the end of a run cut short, it is not shown;
    * "formula": a user's claim in temporal logic, read in three values
      (lyapmj.claims.stl): where its formula looks past the covered span and the
      span does not decide it, not shown.

    ``searched``: the robustness study falsifies it where it holds;
    ``of_drive``: it judges the drive itself, which the drive study varies.
    ``stl(scene)``: its exact form over the run's signals (lyapmj.judge.signals),
    where it has one; ``scale``: the unit of its margin, to compare it with
    others' (a search over several claims)."""

    name: str
    words: Words
    decide: Callable
    margin: Callable
    along: bool = False
    on_reference: bool = False
    one_state: bool = False
    reads_cut: str = "robot"
    unshown_unless_left: bool = False
    broken_for_good: Callable | None = None
    searched: bool = False
    of_drive: bool = False
    stl: Callable | None = None
    scale: float = 1.0
    formula: str | None = None        # a user's claim: its formula as written


def at_limit(x, rng):
    """Where x is at or beyond the range [lo, hi] (within AT_LIMIT of it)."""
    lo, hi = rng
    return (x <= lo + AT_LIMIT * abs(lo)) | (x >= hi - AT_LIMIT * abs(hi))


def _g(x):
    return "—" if x is None or (isinstance(x, float) and not np.isfinite(x)) else f"{x:.3g}" \
        if isinstance(x, float) else str(x)


def least_clearance(m):
    """(pair, distance) of the least clearance over the pairs that are not
    intended contacts (a tip holding the bar is judged apart); (None, None)
    where there are none. ``m``: a run's metrics, or its Facts."""
    f = m if isinstance(m, Facts) else Facts.of(m)
    intended = f.intended_contacts or {}
    judged = {p: d for p, d in f.min_clearance.items() if p not in intended}
    return min(judged.items(), key=lambda kv: kv[1]) if judged else (None, None)


# -------------------------------------------------- the built-in claims ----
# Each decided from a run's Facts by one function: (ok, value, detail), ok
# None where it does not apply; and its margin beside it.
def _completed(f):
    ld, dv, fb = f.left_domain, f.diverged, f.fallback
    if f.completed:
        detail = "completed"
    elif ld:
        detail = f"left D(V) at t = {_g(ld['time'])} ({ld['term']})"
    elif fb:
        detail = f"{fb['why']} at t = {_g(fb['time'])}"
    elif dv.get("undefined"):                 # the law gave no usable u: its reason is the verdict's
        detail = f"no usable u at t = {_g(dv['time'])}: {dv['reason']}"
    else:
        detail = f"diverged at t = {_g(dv['time'])}"
    if fb:
        detail += (f"; the {fb['kind']} fallback from then on, " +
                   (f"diverged at t = {_g(dv['time'])}" if dv else f"to the end of the run at t = {_g(f.time_end)}"))
    return f.completed, f.time_end, detail


def _m_completed(f):
    if f.completed:
        return min(f.min_margin.values(), default=1.0)            # the least W_i over the run
    # the share of the span not run, below the least W_i it reached
    return min(min(f.min_margin.values(), default=0.0), 0.0) - (1.0 - f.time_end / f.duration)


def _reaches_target(f):
    return f.target_reached, f.final_error, f"error {_g(f.final_error)}, tol {_g(f.tolerance)}"


def _m_reaches_target(f):
    if not f.completed:
        return min(_m_completed(f), 0.0)
    errs = [f.final_error] + [f.final_errors[n] for n in f.other_targets]
    return min((f.tolerance - e) / f.tolerance for e in errs)


def _time_to_target(f):
    conv, claimed = f.convergence_time, f.claimed_time
    return (conv is not None and (claimed is None or conv <= ABOUT * claimed), conv,
            f"never, claimed ~{_g(claimed)}" if conv is None else f"{_g(conv)}, claimed ~{_g(claimed)}")


def _m_time_to_target(f):
    conv, claimed = f.convergence_time, f.claimed_time
    if conv is None:
        return (f.tolerance - f.final_error) / f.tolerance
    by = ABOUT * claimed if claimed is not None else f.duration
    return (by - conv) / by


def _V_non_increasing(f):
    return f.V_monotone, f.V_max_increase, f"max rise {_g(f.V_max_increase)}"


def _m_V_non_increasing(f):
    tol = V_RISE_TOL * max(abs(f.V_initial), 1.0)
    return (tol - f.V_max_increase) / tol


def _contact_free(f):
    pair, worst = least_clearance(f)
    return f.contact_free, worst, f"min clearance {_g(worst)} at {pair or '—'}"


def _m_contact_free(f):
    return least_clearance(f)[1]


def _keeps_intended_contact(f):
    intended = f.intended_contacts or {}
    if not intended:
        return None, None, "no intended contact"
    return (all(g["touching_fraction"] >= KEPT for g in intended.values()),
            min(g["touching_fraction"] for g in intended.values()),
            "; ".join(f"{p}: touching {100 * g['touching_fraction']:.3g} % of the run, gap up to {_g(g['max_gap'])}"
                      for p, g in intended.items()))


def _m_keeps_intended_contact(f):
    intended = f.intended_contacts or {}
    return min(g["touching_fraction"] for g in intended.values()) - KEPT if intended else None


def _intended_open_too_long(f) -> bool:
    """keeps_intended_contact on a run cut short: the pair was already open
    for more than 1 - KEPT of the whole duration, whatever came after."""
    intended = f.intended_contacts or {}
    return any((1.0 - g["touching_fraction"]) * f.time_end > (1.0 - KEPT) * f.duration for g in intended.values())


def _holds_object(f):
    holds = f.holds or {}
    if not holds:
        return None, None, "nothing held"
    name, h = max(holds.items(), key=lambda kv: kv[1]["grip_error_max"] / kv[1]["tolerance"])
    beyond = (f", beyond from t = {_g(h['beyond_from'])} for {100 * h['beyond_fraction']:.3g} % of the run"
              if h["beyond_from"] is not None else "")
    mj = (f"; MuJoCo's equality violation up to {_g(h['equality_violation_max'])}"
          if "equality_violation_max" in h else "")
    return (all(g["grip_error_max"] <= g["tolerance"] for g in holds.values()), h["grip_error_max"],
            f"{name}: {h['worst_grip']} up to {_g(h['grip_error_max'])} from its grip, tol {_g(h['tolerance'])}"
            + beyond + mj)


def _m_holds_object(f):
    holds = (f.holds or {}).values()
    return min(1.0 - g["grip_error_max"] / g["tolerance"] for g in holds) if holds else None


def _u_converged(f):
    return f.u_converged, f.u_tail_max, f"max |u| over the last 10 %: {_g(f.u_tail_max)}"


def _m_u_converged(f):
    if not f.completed:
        return min(_m_completed(f), 0.0)
    settled = U_SETTLED * f.u_peak
    return (settled - f.u_tail_max) / settled if settled > 0 else 0.0


def _no_side_slip(f):
    if f.lateral_slip_max is None:
        return None, None, "no platform"
    return (f.lateral_slip_max <= SLIP * max(f.platform_speed_max, 1e-300), f.lateral_slip_max,
            f"lateral {_g(f.lateral_slip_max)} at peak speed {_g(f.platform_speed_max)}")


def _m_no_side_slip(f):
    if f.lateral_slip_max is None:
        return None
    allowed = SLIP * max(f.platform_speed_max, 1e-300)
    return (allowed - f.lateral_slip_max) / allowed


def _stays_upright(f):
    if not f.platform_can_tilt:
        return None, None, "no tilting joint"
    return (not f.platform_tipped, f.platform_tilt_max, f"tilt up to {_g(f.platform_tilt_max)} rad"
            + (f", over at t = {_g(f.platform_tipped_time)}" if f.platform_tipped else ""))


def _m_stays_upright(f):
    return (TIPPED - f.platform_tilt_max) / TIPPED if f.platform_can_tilt else None


def _recovers(f):
    d = f.disturbances
    if not d or not d["applied"] or d["last_end"] is None:
        return None, None, ("undisturbed" if not d else "not applied in this engine" if not d["applied"]
                            else "a disturbance lasts to the end")
    end = d["last_end"]
    if not f.completed:
        return False, None, f"the run ended at t = {_g(f.time_end)} (the last disturbance ends at {_g(end)})"
    if end >= f.time_end:
        return None, None, f"the last disturbance ends at t = {_g(end)}, after the run"
    conv = f.convergence_time
    if conv is None:
        return False, None, f"not back within the tolerance {_g(f.tolerance)} after t = {_g(end)}"
    took = max(conv - end, 0.0)
    return True, took, f"back within the tolerance after {_g(took)}, the last disturbance ending at t = {_g(end)}"


def _m_recovers(f):
    ok, took, _ = _recovers(f)
    if ok is None:
        return None
    if not f.completed:
        return min(_m_completed(f), 0.0)
    if not ok:
        return (f.tolerance - f.final_error) / f.tolerance
    after = f.time_end - f.disturbances["last_end"]     # the share of the time after it spent settled
    return (after - took) / after


def _drive_ratios(f):
    """Per actuator with a declared limit: (name, what it asked over what it
    gives, the words) for its peak force, its peak set point and its RMS
    force against the continuous rating."""
    out = []
    for name, e in ((f.drive or {}).get("actuators") or {}).items():
        d = e["demand"]
        if e["torque_limit"] is not None and d["torque_peak"] is not None:
            gives = max(abs(x) for x in e["torque_limit"])
            out.append((name, d["torque_ratio"], f"force {_g(d['torque_peak'])} where the drive gives {_g(gives)}"
                        + (f" (at speed, {_g(d['torque_ratio'])} times what it gives)"
                           if d["torque_ratio"] != d["torque_peak"] / gives else "")))
        if e["speed_limit"] is not None and d["speed_peak"] is not None:
            gives = max(abs(x) for x in e["speed_limit"])
            out.append((name, d["speed_peak"] / gives, f"speed {_g(d['speed_peak'])} where the drive gives {_g(gives)}"))
        if e["torque_continuous"] is not None and e["torque_rms"] is not None:
            out.append((name, e["torque_rms"] / e["torque_continuous"],
                        f"RMS force {_g(e['torque_rms'])} where its continuous rating is {_g(e['torque_continuous'])}"))
    return out


def _within_drive_limits(f):
    ratios = _drive_ratios(f)
    if not ratios:
        return None, None, "no drive limit declared" if f.drive else "no drive (kinematic)"
    name, worst, words = max(ratios, key=lambda r: r[1])
    beyond = ((f.violations or {}).get("within_drive_limits") or {}).get("fraction", 0.0)
    kind = f.drive["kind"]
    said = f"{name} needs {words}" + ("" if kind != "ideal" else " (an ideal drive, judged against its model)")
    sat = [f"{n} {100 * e['saturated_fraction']:.3g} %" for n, e in f.drive["actuators"].items()
           if e.get("saturated_fraction")]
    return (worst < 1.0 - AT_LIMIT and beyond == 0, worst,
            said + (f"; at its force limit: {', '.join(sat)} of the steps" if sat else ""))


def _m_within_drive_limits(f):
    ok, worst, _ = _within_drive_limits(f)
    if ok is None:
        return None
    return 1.0 - worst if ok else min(1.0 - worst, 0.0)


# the exact STL forms over the run's signals (lyapmj.judge.signals), where a claim has one
def _stl_contact_free(scene):
    return "always (clearance >= 0)" if (~scene.intended).any() else None


def _stl_stays_upright(scene):
    return f"always (tilt <= {TIPPED!r})" if scene.coords.is_free() else None


def _stl_holds_object(scene):
    from lyapmj.claims.stl import ident
    grips = [f"(grip_{ident(h.hold.name)}_{ident(p)} <= {h.hold.tolerance!r})"
             for h in scene.holds for p in h.hold.points]
    return f"always ({' and '.join(grips)})" if grips else None


BUILTIN = (
    Claim("completed", Words("run", "done", "stays in D(V)", "run ends at t", cell="detail"), _completed, _m_completed,
          along=True, on_reference=True, one_state=True, reads_cut="end", searched=True),
    Claim("reaches_target", Words("reaches target", "target", "reaches the target", "final error"),
          _reaches_target, _m_reaches_target, on_reference=True, reads_cut="scheme", searched=True),
    Claim("time_to_target", Words("time to target", "time", "in about the claimed time", "time to target",
                                          none="never"),
          _time_to_target, _m_time_to_target, on_reference=True, reads_cut="scheme"),
    Claim("V_non_increasing", Words("V non-increasing", "V", "V decreases", "largest rise of V"),
          _V_non_increasing, _m_V_non_increasing, along=True, on_reference=True, reads_cut="scheme",
          unshown_unless_left=True, searched=True),
    Claim("contact_free", Words("contact-free", "clear", "avoids every obstacle", "min clearance"),
          _contact_free, _m_contact_free, along=True, on_reference=True, one_state=True, searched=True,
          stl=_stl_contact_free),
    Claim("keeps_intended_contact", Words("keeps intended contact", "contact", "keeps its intended contact",
                                          "touching, % of run", share=True),
          _keeps_intended_contact, _m_keeps_intended_contact, along=True, searched=True,
          broken_for_good=_intended_open_too_long),
    Claim("holds_object", Words("holds object", "held", "holds the object (its grips)", "worst grip's error"),
          _holds_object, _m_holds_object, along=True, on_reference=True, one_state=True, searched=True,
          stl=_stl_holds_object),
    Claim("u_converged", Words("u -> 0", "u->0", "u -> 0", "max |u|, last 10 %"), _u_converged, _m_u_converged,
          on_reference=True, reads_cut="scheme"),
    Claim("no_side_slip", Words("no side slip", "no-slip", "no side slip", "lateral slip"),
          _no_side_slip, _m_no_side_slip, along=True, searched=True),
    Claim("stays_upright", Words("stays upright", "upright", "stays upright", "tilt, rad"),
          _stays_upright, _m_stays_upright, along=True, one_state=True, searched=True, stl=_stl_stays_upright),
    Claim("recovers", Words("recovers", "recovers", "recovers after the disturbances", "time to recover"),
          _recovers, _m_recovers, on_reference=True, reads_cut="scheme"),
    Claim("within_drive_limits", Words("within drive limits", "drives", "within its drives' limits",
                                       "demand over limit, worst"),
          _within_drive_limits, _m_within_drive_limits, along=True, searched=True, of_drive=True),
)
BY_NAME = {c.name: c for c in BUILTIN}
NAMES = tuple(BY_NAME)
# what a user's claim may not be named: a built-in's name or mark (the terminal shows a user's claim by its
# name), a column of a sweep's rows or of a search's history, or a name those columns make of a claim's
RESERVED = frozenset(NAMES) | {c.words.short for c in BUILTIN} | {
    "run", "engine", "refused", "schema_version", "final_error", "convergence_time", "min_clearance",
    "min_clearance_pair", "left_domain_term", "left_domain_time", "diverged", "diverged_time",
    "outside_domain_at_start", "time_end", "claim", "value", "change", "outcome", "holds", "margin", "broke"}
RESERVED_SUFFIXES = ("_outcome", "_margin", "_first_violation", "_violation_fraction")


# ------------------------------------------------- a user's claims in STL ----
def user_claim(name: str, stl: str, words: str | None = None, scale: float | None = None, check: bool = True,
               where: str = "claim", along: bool | None = None):
    """A user's claim in STL (lyapmj.claims.stl) as a registry entry. ``check``:
    compile the formula (refusing it in one line naming ``where``); else
    ``along`` says whether it is judged along the run (a record read back)."""
    from lyapmj.claims import stl as _stl
    if check:
        f = _stl.compile(stl, f"{where}.stl")
        along, scale = f.along, scale if scale is not None else (f.threshold or 1.0)
    words = words or name
    return Claim(name, Words(name, name, words, "robustness"), None, None, along=bool(along), on_reference=True,
                 reads_cut="formula", searched=True, scale=float(scale if scale is not None else 1.0), formula=stl)


def of(scenario=None) -> tuple:
    """Every claim judged of a scenario's runs: the built-ins, then the
    scenario's own (``[[claim]]``, ``run --claim-file``), in that order."""
    return BUILTIN + tuple(getattr(scenario, "claims", ()) or ())


def of_metrics(m: dict) -> tuple:
    """Every claim a run's metrics were judged by: the built-ins and the
    user's claims it names (``m["formulas"]``)."""
    return BUILTIN + tuple(user_claim(name, e["stl"], e.get("words"), e.get("scale"), check=False,
                                      along=e.get("along"))
                           for name, e in (m.get("formulas") or {}).items())


def get(name: str, scenario=None) -> Claim:
    """The claim of that name (a KeyError names the ones there are)."""
    for c in of(scenario):
        if c.name == name:
            return c
    raise KeyError(name)


# ------------------------------------------------------------ outcomes ----
def scheme_end(m) -> dict | None:
    """Where the scheme's own run ended early: {time, why, left} at the exit
    from D(V), the divergence, or the state where the law gave no usable u
    (``left``: V is not finite past it); None where it ran its whole
    duration. Where a fallback took over (``fallback``), its start.
    ``m``: a run's metrics, or its Facts."""
    f = m if isinstance(m, Facts) else Facts.of(m)
    fb, ld, dv = f.fallback, f.left_domain, f.diverged
    if fb is not None:
        return {"time": fb["time"], "why": fb["why"], "left": fb["left"]}
    if ld is not None:
        return {"time": ld["time"], "why": f"left D(V), {ld['term']}", "left": True}
    if dv is not None:
        why = (f"no usable u: {dv['reason']}" if dv.get("undefined") else
               "its integrator gave up" if dv.get("gave_up") else "diverged")
        return {"time": dv["time"], "why": why, "left": not dv.get("undefined")}
    return None


def run_cut(m) -> dict | None:
    """Where the run itself ended before its duration ({time, why}), None
    where it covered it: the scheme's end, unless a declared fallback
    (physics.outside_domain: brake, hold) carried the physics run on to its
    end; a run that diverged under the fallback ended there."""
    f = m if isinstance(m, Facts) else Facts.of(m)
    if f.fallback is None:
        return scheme_end(f)
    dv = f.diverged
    return None if dv is None else {"time": dv["time"], "why": f"diverged under the {f.fallback['kind']} "
                                                               "fallback", "left": True}


def _entry(ok, value, detail, along, margin=None, outcome=None, why=None, shown_until=None):
    """A verdict's record; ``along``: its first violation and share, for a
    verdict judged along the run that applies (else None). ``outcome``
    defaults to what ``ok`` says; ``why`` and ``shown_until`` go with
    ``not shown``."""
    if outcome is None:
        outcome = "does not apply" if ok is None else "holds" if ok else "fails"
    return {"ok": None if ok is None else bool(ok), "outcome": outcome, "value": value, "detail": detail,
            "why": why, "shown_until": shown_until,
            "margin": None if ok is None or margin is None else float(margin),
            "first_violation": None if along is None else along["first_time"],
            "violation_fraction": None if along is None else along["fraction"]}


def _not_shown(value, detail, why, until, margin=None, along=None):
    """A claim not shown: ``why``, and until when it held (``until``)."""
    return _entry(None, value, detail, along, outcome="not shown", why=why, shown_until=until) | {
        "margin": None if margin is None else float(margin)}


def _read_formula(c, f, along):
    """A user's claim in temporal logic: its three-valued truth over the
    run (lyapmj.claims.stl) is the outcome; a run that ended early leaves it not
    shown where the span covered does not decide it."""
    e = (f.formulas or {})[c.name]
    value, detail = e["robustness"], f"robustness {_g(e['robustness'])}: {c.formula}"
    if e["truth"] is None:
        return _entry(None, None, f"this run has no {', '.join(e['missing'])}", None)
    if e["truth"] > 0 and f.samples == 1 and c.along:      # one state can break it, never keep it
        return _not_shown(value, "not judged: the run has one sample", "the run has one sample", f.time_end,
                          value, along)
    if e["truth"] > 0:
        return _entry(True, value, detail, along, value)
    if e["truth"] < 0:
        return _entry(False, value, detail, along, value)
    cut = run_cut(f)
    if cut is None:                                      # (a complete run: a signal not a number decided it)
        why = "a signal it reads is not a number where its truth hangs on it"
        return _not_shown(value, f"not shown: {why}; {detail}", why, f.time_end, value, along)
    why = f"the run ended at t = {_g(cut['time'])} ({cut['why']})"
    return _not_shown(value, f"not shown: the formula looks past t = {_g(f.time_end)}, where {why[4:]}; "
                             f"{detail}", why, f.time_end, value, along)


def _read_cut(c, f, ok, value, detail, margin, along):
    """Claim c's verdict of a run that ended early (``scheme_end``,
    ``run_cut``), read as its ``reads_cut`` says."""
    end, cut = scheme_end(f), run_cut(f)
    first = f.samples == 1
    if ok and first and c.along and end is None:   # one state can break a claim along the run,
        return _not_shown(value, "not judged: the run has one sample", "the run has one sample",   # never keep it
                          f.time_end, margin, along)
    if ok is None or (end is None and cut is None):
        return _entry(ok, value, detail, along, margin)
    if c.reads_cut in ("end", "scheme") and end is not None:
        if c.reads_cut == "end":
            return _entry(ok, value, detail, along, margin)
        said = f"the controller's run ended at t = {_g(end['time'])} ({end['why']})"
        if ok is False:
            return _entry(ok, value, f"{said}; {detail}", along, margin)
        if c.unshown_unless_left and (first or not end["left"]):
            if first:
                return _not_shown(value, "not judged: the run ended at its first sample",
                                  "the run ended at its first sample", end["time"], margin, along)
            return _not_shown(value, f"not shown: V did not rise until t = {_g(end['time'])}, when {said[4:]}",
                              said, end["time"], margin, along)
        what = "V is not finite past it" if c.unshown_unless_left else "short of the claim"
        return _entry(False, value, f"{said}, {what}; {detail}", along, min(_m_completed(f), 0.0))
    if cut is None:
        return _entry(ok, value, detail, along, margin)
    # a share of the whole run: open so far for less than 1 - KEPT of the duration, it may yet be kept
    if ok is False and (c.broken_for_good is None or c.broken_for_good(f)):
        return _entry(False, value, detail, along, margin)
    why = "the run ended at its first sample" if first else f"the run ended at t = {_g(cut['time'])} ({cut['why']})"
    text = "not judged: the run ended at its first sample" if first else \
        f"not shown: held until t = {_g(cut['time'])}, when the run ended ({cut['why']}); {detail}"
    return _not_shown(value, text, why, cut["time"], margin, along)


def _undecided_by_reference(out, f, claims, along):
    """The claims that hang on the reference, left undecided where its
    integrator gave up, or where two integrators of one flow disagree: the
    numbers are the methods', not the scheme's."""
    hang = [c.name for c in claims if c.on_reference]
    dv = f.diverged or {}
    if dv.get("gave_up"):
        # a disturbed reference whose integrator gave up: no second opinion integrates that flow
        for k in hang:
            v = out[k]
            if v["outcome"] != "does not apply":
                why = f"the disturbed reference's integrator gave up at t = {_g(dv['time'])} ({dv['reason']})"
                out[k] = _not_shown(v["value"], f"undecided: {why}", why, dv["time"], along=along.get(k))
    chk = f.reference_check
    if not chk or chk["agree"]:
        return out
    other = f"{chk['method']}: {chk['status']} at t = {_g(chk['end_time'])}, error {_g(chk['final_error'])}"
    ap = chk.get("paths_apart")
    if ap:
        other += (f"; the two paths lie within {_g(ap['most'])} times the step's error tolerance of each other "
                  f"in q up to t = {_g(ap['until'])}, the last time both recorded")
    un = chk.get("margin_unresolved")
    if un:
        span = f"from t = {_g(un['time'])} to " + (f"{_g(un['ends'])}" if un.get("ends") is not None
                                                     else "the reference's end")
        other += (f"; {span} {un['term']} (from {_g(un['start'])}, "
                  f"down to {_g(un['least'])}) lies below the {_g(un['resolution'])} or so that the step's error "
                  "tolerance resolves: neither method decides where it reaches 0, nor whether")
    sw = chk.get("law_switches")
    if sw and sw["switches"]:
        other += (f"; the law switched {sw['switches']} times between {sw['pieces']} smooth pieces along the "
                  f"reference ({_g(sw['per_unit_time'])} per unit of time, the shortest piece "
                  f"{_g(sw['shortest_piece'])}): neither method keeps its order across a switch")
    for k in hang:
        v = out[k]
        if v["outcome"] == "does not apply":        # (nothing held: nothing to leave undecided)
            continue
        said = {"holds": "yes", "fails": "no"}.get(v["outcome"], v["outcome"])
        out[k] = _not_shown(v["value"], f"undecided: the integrators disagree (reference: {said}, "
                                        f"{v['detail']}; {other})", "the integrators disagree", None,
                            along=along.get(k))
    return out


def verdicts(m: dict, claims=None) -> dict:
    """Every verdict of a run, decided here and only here: name -> {ok,
    outcome, why, shown_until, value, detail, margin, first_violation,
    violation_fraction}, for every claim of ``claims`` (default: the
    built-ins and the user's claims the metrics name, ``of_metrics``).
    ``outcome`` is one of OUTCOMES (a run that ended early read as each
    claim's ``reads_cut`` says); ``ok`` True (holds), False (fails) or None
    (not shown, does not apply). For a claim judged along the run the first
    time a sample violated it and the share of samples that did (None for
    the others, and where it does not apply). The margin of a claim not
    shown is the covered span's."""
    f = Facts.of(m)
    claims = of_metrics(m) if claims is None else claims
    along = f.violations or {}
    out = {}
    for c in claims:
        if c.reads_cut == "formula":
            out[c.name] = _read_formula(c, f, along.get(c.name))
            continue
        ok, value, detail = c.decide(f)
        out[c.name] = _read_cut(c, f, ok, value, detail, c.margin(f) if ok is not None else None,
                                along.get(c.name) if ok is not None else None)
    return _undecided_by_reference(out, f, claims, along)
