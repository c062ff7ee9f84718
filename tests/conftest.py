import numpy as np
import pytest

from lyapmj import scenario

BUILTIN = scenario.builtin_names()


@pytest.fixture(params=BUILTIN)
def scen(request):
    return scenario.load(request.param)


def random_states_in_domain(s, n, rng, spread=0.3):
    """Configurations near the initial one, kept where every W_i > 0 and away from
    the kinks of |.| (where a derivative is one-sided)."""
    out = []
    while len(out) < n:
        q = s.q0 + spread * rng.standard_normal(len(s.q0))
        W = s.potential.margins(q[None])[0][0]
        X, _ = s.potential.features(q[None])
        if np.all(W > 1e-2) and np.all(np.abs(X) > 1e-3):
            out.append(q)
    return np.array(out)
