"""One divergence test (issue 30, point 4): the compiled loops share :func:`cosim.loop.divergence.state_diverged`."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from cosim.loop.divergence import state_diverged

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("x,limit,expected", [
    ([1.0, -2.0, 3.0], 1e9, False),
    ([1.0, -1e9, 3.0], 1e9, False),                 # at the limit: still inside
    ([1.0, -1.0000001e9, 3.0], 1e9, True),
    ([1.0, np.nan, 3.0], 1e9, True),
    ([np.inf, 0.0, 0.0], np.inf, True),             # no limit: only non-finite values count
    ([-1e308, 0.0, 0.0], np.inf, False),
    ([0.0, 0.0, np.nan], np.inf, True),
])
def test_a_state_diverges_when_not_finite_or_beyond_the_limit(x, limit, expected):
    assert state_diverged(np.array(x), float(limit)) is expected


#: The test itself: NaN-safe comparison of |x_i| with the limit and with inf.
TEST = re.compile(r"<=\s*limit\s+and\s+\w+\s*<\s*np\.inf")


def test_the_test_is_written_once():
    found = sorted(p.relative_to(REPO).as_posix() for pkg in ("lbkan_fmu", "plants", "cosim")
                   for p in (REPO / pkg).rglob("*.py") if TEST.search(p.read_text()))
    assert found == ["cosim/loop/divergence.py"]
