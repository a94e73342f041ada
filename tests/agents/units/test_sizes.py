"""Units too big for the machine are refused before anything is allocated."""

import time

import numpy as np
import pytest

from agents import CNU, HONU, NGD, RLS
from agents.units.sizes import fit_bytes


@pytest.mark.parametrize(
    "unit, weights",
    [(HONU(10, 15, 15), "847,660,528"), (HONU(10, 10, 10), "30,045,015"), (CNU(50, 50), "176,851")],
)
def test_a_huge_unit_is_refused_at_once_naming_its_size_and_the_ways_out(unit, weights):
    u = np.random.default_rng(0).normal(size=500)
    start = time.perf_counter()
    with pytest.raises(ValueError, match=f"{weights} weights per output") as info:
        unit.fit(u, np.cumsum(u))
    assert time.perf_counter() - start < 1.0  # nothing was allocated
    assert "GiB" in str(info.value) and "online learner" in str(info.value)


def test_the_memory_limit_is_a_keyword_and_online_fits_need_little():
    u = np.random.default_rng(1).normal(size=400)
    y = np.cumsum(u) * 0.01
    need = fit_bytes(286, 1, 400, "static", "batch", 8)
    assert need == (400 * 286 + 286**2) * 8
    with pytest.raises(ValueError, match="memory_limit"):
        CNU(6, 4).fit(u, y, memory_limit=need - 1)
    assert CNU(6, 4).fit(u, y, memory_limit=need).status != "failed"
    assert fit_bytes(286, 1, 10**9, "static", "NGD", 8) < fit_bytes(286, 1, 10, "static", "RLS", 8)
    CNU(6, 4).fit(u, y, learner=NGD(), memory_limit=10**5)  # online: no samples x weights
    with pytest.raises(ValueError, match="RLS fit"):
        CNU(6, 4).fit(u, y, learner=RLS(), memory_limit=10**5)
