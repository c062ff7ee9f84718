import os
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))      # tests/helpers.py
# as lyapmj.env does: with no display, dm_control's imports would otherwise
# probe GLFW and warn that there is none
if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"

from helpers import lyapmj  # noqa: E402

from lyapmj.scenarios import scenario  # noqa: E402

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


@pytest.fixture(scope="session")
def validated(tmp_path_factory):
    """``lyapmj validate`` of every built-in, briefly, with figures and videos:
    one output that the report's tests (files, Markdown, a real browser) share."""
    out = tmp_path_factory.mktemp("validated")
    r = lyapmj("validate", "--duration", "0.3", "--video", "--no-search", "--out", str(out))
    assert r.returncode == 0, r.stderr
    return out


def pytest_collection_modifyitems(items):
    """Under pytest-xdist, the tests that share an expensive fixture run on one
    worker, so that it is made once: the tests of the validation
    (``validated``) together, and a module's tests that share a module's
    fixture together."""
    for item in items:
        defs = getattr(item, "_fixtureinfo", None)
        defs = defs.name2fixturedefs if defs else {}
        if "validated" in defs:
            item.add_marker(pytest.mark.xdist_group("validated"))
        elif any(d.scope == "module" for ds in defs.values() for d in ds):
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))
