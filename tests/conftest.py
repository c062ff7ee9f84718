import numpy as np
import pytest

from lyapmj import scenario

BUILTIN = scenario.builtin_names()
# every built-in scenario in every variant it defines
CASES = [(n, v) for n in BUILTIN for v in scenario.variant_names(n)]


def _starts_in_domain(case):
    s = scenario.load(*case)
    return bool(np.all(s.potential.margins(s.q0[None])[0] > 0))


# The theory tests (gradients, dV/dt, V along the reference) need a state in
# D(V); a case that starts outside it (Table 2.2's literal x1, x2) is a verdict,
# tested in test_physics.py.
IN_DOMAIN = [c for c in CASES if _starts_in_domain(c)]


@pytest.fixture(params=IN_DOMAIN, ids=lambda c: f"{c[0]}/{c[1]}")
def scen(request):
    return scenario.load(*request.param)


def random_states_in_domain(s, n, rng, spread=0.3):
    """Configurations near the initial one, kept where every W_i > 0 and away from
    the kinks of |.| (where a derivative is one-sided). Where the domain is thin
    (a margin that holds a tip within 0.05 of the bar) the spread shrinks until
    states are found."""
    out, tries = [], 0
    W0 = s.potential.margins(s.q0[None])[0][0]
    pot = s.potential
    # the features inside an |.| (abs margins, abs attraction): their kinks are avoided
    kinks = pot.kink_features
    floor = np.minimum(1e-2, 0.5 * W0)
    while len(out) < n:
        q = s.q0 + spread * rng.standard_normal(len(s.q0))
        W = s.potential.margins(q[None])[0][0]
        X, _ = s.potential.features(q[None])
        if np.all(W > floor) and np.all(np.abs(X[0, kinks]) > 1e-3):
            out.append(q)
        tries += 1
        if tries % 200 == 0:
            spread /= 2
    return np.array(out)
