"""The consistent mechanism's benchmark: its ARX reference and a reduced run of the suite."""

import numpy as np
import pytest

from benchmarks import consistent, suites
from benchmarks.runner import run_tasks


def test_arx_reference_recovers_a_linear_plant():
    rng = np.random.default_rng(0)
    u = rng.normal(size=600)
    y = np.zeros(600)
    for k in range(1, 599):
        y[k + 1] = 1.2 * y[k] - 0.5 * y[k - 1] + 0.3 * u[k] + 0.1
    pred = consistent.arx_one_step(u, y, u, y, na=2, nb=1)
    np.testing.assert_allclose(pred[2:, 0], y[2:], atol=1e-9)
    assert np.all(np.isnan(pred[:2]))


@pytest.mark.slow
def test_reduced_suite_scores_the_recipes_the_rig_and_the_costs(tmp_path):
    pytest.importorskip("matplotlib")
    tasks = suites.build("consistent", "reduced", str(tmp_path))
    records = run_tasks(tasks, progress=False)
    assert [r["status"] for r in records] == ["ok"] * len(tasks), [r["error"] for r in records]
    recipe, rig, closed, cost = (r["metrics"] for r in records)
    assert closed["diverged"] == 0 and closed["worst_ratio_to_subspace"] < 0.8
    assert recipe["diverged"] == 0 and recipe["worst_one_step_over_arx"] < 1.0
    assert rig["worst_one_step_rad"] < rig["worst_arx_one_step_rad"]
    assert cost["pendulum_simulate_over_plant"] > 0
    assert (tmp_path / "consistent_motor_rig.png").stat().st_size > 1000
    assert (tmp_path / "consistent_pendulum_noise0.01_seed0_0.png").stat().st_size > 1000


def test_subspace_identification_recovers_a_linear_system():
    from benchmarks import subspace

    rng = np.random.default_rng(1)
    a = np.array([[0.9, 0.2, 0.0], [-0.2, 0.9, 0.1], [0.0, 0.0, 0.7]])
    b = rng.normal(size=(3, 2))
    c = rng.normal(size=(2, 3))
    u = rng.normal(size=(2000, 2))
    x, y = np.zeros(3), np.empty((2000, 2))
    for k in range(2000):
        y[k] = c @ x
        x = a @ x + b @ u[k]
    model = subspace.n4sid(u, y, 3)
    np.testing.assert_allclose(
        np.sort(np.abs(np.linalg.eigvals(model[0]))),
        np.sort(np.abs(np.linalg.eigvals(a))),
        atol=1e-6,
    )
    u_test = rng.normal(size=(300, 2))
    x, y_test = np.zeros(3), np.empty((300, 2))
    for k in range(300):
        y_test[k] = c @ x
        x = a @ x + b @ u_test[k]
    np.testing.assert_allclose(subspace.simulate(model, u_test, y_test[:10]), y_test, atol=1e-6)
    assert subspace.best_order(u, y, orders=(1, 3)) == 3
