"""A study's runs as outcome classes, and the rates of what they show with
their intervals: the exact (Clopper-Pearson) interval and its one-sided
bound, and Wilson's score interval (scipy's binomtest, each)."""

from __future__ import annotations

__all__ = ["OUTCOMES", "outcome", "clopper_pearson", "upper_bound", "wilson"]


def clopper_pearson(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """The exact (Clopper-Pearson) interval of k successes in n at
    ``confidence`` (scipy's binomtest): it never covers less than asked."""
    from scipy.stats import binomtest
    ci = binomtest(k, n).proportion_ci(confidence_level=confidence, method="exact")
    return float(ci.low), float(ci.high)


def upper_bound(failures: int, runs: int, confidence: float) -> float:
    """The one-sided Clopper-Pearson upper bound on the failure probability
    at ``confidence`` (1 - (1 - C)^(1/N) where none failed)."""
    from scipy.stats import beta
    return 1.0 if failures >= runs else float(beta.ppf(confidence, failures + 1, runs - failures))


def wilson(k: int, n: int) -> tuple[float, float]:
    """The 95 % Wilson score interval of k successes in n (scipy's binomtest)."""
    from scipy.stats import binomtest
    ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    return float(ci.low), float(ci.high)


# Each run as one outcome class, in this order: started outside D(V), refused
# (its scenario could not be built), diverged, left D(V), reached and
# contact-free, reached with contact, not reached.
OUTCOMES = ("started outside D(V)", "refused", "diverged", "left D(V)", "reached, contact-free",
            "reached with contact", "not reached")


def outcome(row: dict) -> str:
    if row.get("refused"):
        return "refused"
    if row["outside_domain_at_start"]:
        return "started outside D(V)"
    if row["diverged"]:
        return "diverged"
    if row["left_domain_term"] is not None:
        return "left D(V)"
    if row["reaches_target"]:
        return "reached, contact-free" if row["contact_free"] else "reached with contact"
    return "not reached"
