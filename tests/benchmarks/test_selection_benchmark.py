"""benchmarks.selection: select against hindsight and the README's recipe, end to end."""

import numpy as np
import pytest

from benchmarks.selection import plant_case


@pytest.mark.slow
def test_a_reduced_pendulum_case_scores_select_hindsight_and_the_recipe():
    row = plant_case("pendulum", 0.01, n_train=1200, n_test=400)
    assert row["chosen"].split()[0] in ("CONS", "MECH")  # a mechanism for a pendulum
    assert row["test_nrmse"] < 0.005 and np.isfinite(row["hindsight_nrmse"])
    assert row["hindsight_nrmse"] <= row["test_nrmse"]  # hindsight includes select's choice
    assert 1.0 <= row["ratio"] <= 1.2 and row["over_floor_warned"]  # measured 1.00
    assert row["recipe_nrmse"] < 0.005 and row["seconds"] > 0
