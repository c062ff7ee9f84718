"""Today's kernels give the bits the kernels gave before their rewrite into
one layout, read by name (tests/data/core_bits.npz, written by
tests/core_bits.py at the commit before it): every built-in in every variant,
the controller, the margins, P and its derivatives, the reference's
right-hand side and its Jacobian, and short runs in both engines."""

from pathlib import Path

import numpy as np
import pytest

from core_bits import outputs
from lyapmj import experiment, scenario

STORED = np.load(Path(__file__).parent / "data" / "core_bits.npz")


@pytest.mark.parametrize("case", experiment.all_cases(), ids="/".join)
def test_the_core_gives_the_stored_bits(case):
    now = outputs(scenario.load(*case))
    prefix = "/".join(case) + "/"
    stored = {k[len(prefix):]: STORED[k] for k in STORED.files if k.startswith(prefix)}
    assert sorted(now) == sorted(stored)
    for key, want in stored.items():
        np.testing.assert_array_equal(now[key], want, err_msg=f"{prefix}{key}")
