import numpy as np
import pytest

from tests.agents.plants_for_tests import simulate_eq49, steps


@pytest.fixture
def eq49_data():
    rng = np.random.default_rng(0)
    u = steps(rng, 1500)
    return u, simulate_eq49(u)
