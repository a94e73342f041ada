"""TankCascadeHONU: against an independent integrator, overflow bookkeeping, recovery."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from agents import MechanismHONU, TankCascadeHONU

# Torricelli cascade: dx1 = g u - k1 sqrt(x1), dx2 = k1' sqrt(x1) - k2 sqrt(x2)
G, K1, K1_IN, K2, SPILL = 0.06, 0.05, 0.045, 0.04, 0.6
WEIGHTS = [[0.0, G, -K1, 0.0], [0.0, K1_IN, -K2, 0.0]]


def truth(capacity=None, dt=2.0):
    unit = TankCascadeHONU(dt=dt, n_tanks=2, capacity=capacity)
    unit.set_weights(WEIGHTS, [SPILL])
    return unit


def steps(n_levels, hold, low, high, seed):
    return np.repeat(np.random.default_rng(seed).uniform(low, high, n_levels), hold)


def test_free_run_matches_an_independent_integrator():
    dt, u = 2.0, steps(12, 20, 0.5, 2.0, 0)
    x, levels = np.array([3.0, 2.0]), []
    for uk in u:  # the input held over each sample, as the unit assumes
        levels.append(x[1])
        sol = solve_ivp(
            lambda t, s, uk: [
                G * uk - K1 * np.sqrt(s[0]),
                K1_IN * np.sqrt(s[0]) - K2 * np.sqrt(s[1]),
            ],
            (0.0, dt),
            x,
            args=(uk,),
            rtol=1e-11,
            atol=1e-12,
        )
        x = sol.y[:, -1]
    sim = truth().simulate(u, levels=[3.0, 2.0])
    np.testing.assert_allclose(sim, levels, atol=1e-8)


def test_a_full_tank_keeps_its_level_and_spills_a_fraction_of_the_excess():
    # one RK4 step (substeps=1) from a full upper tank: the unclipped step's excess over
    # the capacity leaves tank 1, and SPILL of it lands in tank 2
    full = TankCascadeHONU(dt=2.0, n_tanks=2, capacity=5.0, substeps=1)
    free = TankCascadeHONU(dt=2.0, n_tanks=2, capacity=None, substeps=1)
    for unit in (full, free):
        unit.set_weights(WEIGHTS, [SPILL])
    x, u = np.array([[5.0, 2.0]]), np.array([[3.0]])
    unclipped = free._advance(x, u, free.params())[0]
    assert unclipped[0] > 5.0
    after = full._advance(x, u, full.params())[0]
    assert after[0] == 5.0
    assert after[1] == pytest.approx(unclipped[1] + SPILL * (unclipped[0] - 5.0), rel=1e-12)
    # the last tank overflows too: the sensor saturates at the capacity
    y = truth(capacity=5.0).simulate(np.full(400, 3.0), levels=[1.0, 1.0])
    assert y.max() == pytest.approx(5.0) and np.all(y <= 5.0)


def test_the_first_samples_fix_the_hidden_level():
    unit, u = truth(capacity=8.0), steps(6, 20, 0.5, 2.5, 1)
    y = unit.simulate(u, levels=[3.0, 2.0])
    np.testing.assert_allclose(unit.initial_levels(u[:, None], y), [3.0, 2.0], atol=1e-5)
    np.testing.assert_allclose(unit.simulate(u, y[:5]), y, atol=1e-5)


def test_fit_recovers_a_cascade_that_overflows():
    plant, u = truth(capacity=8.0), steps(14, 50, 1.0, 3.5, 2)
    y = plant.simulate(u, levels=[3.0, 2.0])
    states = plant.run(u[:, None], np.array([[3.0, 2.0]]), plant.params(), full=True)[1][0]
    assert np.mean(states[:, 0] >= 8.0) > 0.05  # the upper tank overflows in training
    unit = TankCascadeHONU(dt=2.0, n_tanks=2, capacity=8.0, starts=(0.5,))
    result = unit.fit(u, y)
    assert result.mode == "dynamic" and np.sqrt(result.loss[-1]) < 1e-6
    np.testing.assert_allclose(unit.weights, np.ravel(WEIGHTS), atol=1e-5)
    assert unit.spill[0] == pytest.approx(SPILL, abs=1e-4)
    u_test = steps(20, 15, 0.3, 3.5, 3)
    y_test = plant.simulate(u_test, levels=[6.0, 5.0])
    np.testing.assert_allclose(unit.simulate(u_test, y_test[:5]), y_test, atol=1e-4)


def test_save_load_round_trip_and_a_foreign_file(tmp_path):
    unit = truth(capacity=8.0)
    path = unit.save(tmp_path / "tanks")
    back = TankCascadeHONU.load(path)
    u = steps(5, 10, 0.5, 2.0, 4)
    np.testing.assert_array_equal(back.simulate(u, levels=[3, 2]), unit.simulate(u, levels=[3, 2]))
    assert back.equation() == unit.equation()
    with pytest.raises(ValueError, match="holds a 'TankCascadeHONU', not a MechanismHONU"):
        MechanismHONU.load(path)
    (tmp_path / "junk.npz").write_bytes(b"not a unit")
    with pytest.raises(ValueError):
        TankCascadeHONU.load(tmp_path / "junk.npz")


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="n_tanks"):
        TankCascadeHONU(dt=1.0, n_tanks=0)
    with pytest.raises(ValueError, match="capacity"):
        TankCascadeHONU(dt=1.0, capacity=-1.0)
    with pytest.raises(RuntimeError, match="not fitted"):
        TankCascadeHONU(dt=1.0).simulate(np.ones(5), np.ones(5))
    with pytest.raises(ValueError, match="one level"):
        TankCascadeHONU(dt=1.0).fit(np.ones(50), np.ones((50, 2)))
    with pytest.raises(ValueError, match="weight counts"):
        TankCascadeHONU(dt=1.0).set_weights([[1.0, 2.0], [1.0]], [0.5])
    with pytest.raises(ValueError, match="levels must hold 2"):
        truth().simulate(np.ones(5), levels=[1.0])


def test_an_order_2_rate_is_col2_of_the_tank_signals():
    unit = TankCascadeHONU(dt=1.0, n_tanks=2, order=2)
    sizes = unit._sizes(1)  # col^2 of [1, u, sqrt x1, x1] and of [1, sqrt x1, sqrt x2, x2]
    assert sizes == [10, 10]
    w1, w2 = np.zeros(10), np.zeros(10)
    w1[:4], w2[:4] = WEIGHTS[0], WEIGHTS[1]
    w2[9] = 0.01  # the last term of col^2: x2^2
    unit.set_weights([w1, w2], [SPILL])
    x, u = np.array([[4.0, 9.0]]), np.array([[2.0]])
    rates = unit.rates(x, u, unit.params())[0]
    assert rates[0] == pytest.approx(G * 2.0 - K1 * 2.0)
    assert rates[1] == pytest.approx(K1_IN * 2.0 - K2 * 3.0 + 0.01 * 81.0)


def _numpy_run(unit, u, levels, params):
    """The free run in numpy from the unit's ``rates`` (the reference for the compiled one)."""
    from agents.core.integrators import rk4_step

    h, top = unit.dt / unit.substeps, unit.capacity
    x = np.clip(levels, 0.0, np.inf if top is None else top)
    spill = params[:, unit.bounds[-1] :]
    out = np.empty((x.shape[0], u.shape[0]))
    for k in range(u.shape[0]):
        out[:, k] = x[:, -1]
        uk = np.broadcast_to(u[k], (x.shape[0], u.shape[1]))
        for _ in range(unit.substeps):
            x = np.maximum(rk4_step(lambda s, uk=uk: unit.rates(s, uk, params), x, h), 0.0)
            if top is not None:
                for i in range(unit.n_tanks):
                    excess = np.maximum(x[:, i] - top, 0.0)
                    x[:, i] -= excess
                    if i < unit.n_tanks - 1:
                        x[:, i + 1] += spill[:, i] * excess
    return out


@pytest.mark.parametrize("order, n_tanks, capacity", [(1, 2, 5.0), (2, 3, 6.0), (1, 3, None)])
def test_the_compiled_run_equals_the_numpy_equations(order, n_tanks, capacity):
    rng = np.random.default_rng(order + n_tanks)
    unit = TankCascadeHONU(dt=2.0, n_tanks=n_tanks, order=order, capacity=capacity)
    sizes = unit._sizes(2)
    weights = [rng.normal(0, 0.02, size) for size in sizes]
    # a draining cascade fed by two inputs, perturbed in every term (the first terms of
    # col^r are the linear ones: x_0 = 1)
    bases = [[0.0, G, G, -K1, 0.0]] + [WEIGHTS[1]] * (n_tanks - 1)
    for w, base in zip(weights, bases, strict=True):
        w[: len(base)] += base
    unit.set_weights(weights, rng.uniform(0.2, 0.8, n_tanks - 1))
    u = rng.uniform(0.5, 3.5, (120, 2))
    params = unit.params() * (1 + 0.01 * rng.normal(size=(4, unit.params().shape[1])))
    levels = rng.uniform(0.5, 5.0, (4, n_tanks))
    np.testing.assert_allclose(
        unit.run(u, levels, params), _numpy_run(unit, u, levels, params), rtol=1e-12, atol=1e-12
    )
    if capacity is not None:  # the runs reach the brim: the overflow is exercised
        full = unit.run(u, levels, params, full=True)[1]
        assert np.isclose(full, capacity).any()
