import numpy as np
import pytest

from agents import HONU, LevenbergMarquardt, SequentialThreshold, SinusoidalHONU
from agents.maths.output_maps import SinusoidalBasis
from agents.maths.recurrent import free_run
from agents.maths.regressors import Lags


def sin_plant(n=2000, seed=0, noise=0.0):
    """y_{k+1} = 0.9 y_k - 0.3 sin(y_k) + 0.2 u_k + 0.05 cos(y_{k-1}) u_k (linear in its terms)."""
    rng = np.random.default_rng(seed)
    u = np.repeat(rng.uniform(-2, 2, n // 20 + 1), 20)[:n]
    y = np.zeros(n)
    for k in range(1, n - 1):
        y[k + 1] = 0.9 * y[k] - 0.3 * np.sin(y[k]) + 0.2 * u[k] + 0.05 * np.cos(y[k - 1]) * u[k]
    return u, y + noise * rng.normal(size=n)


TRUE_TERMS = {"y(k-1)": 0.9, "sin(y(k-1))": -0.3, "u1(k-1)": 0.2, "u1(k-1)cos(y(k-2))": 0.05}


def test_input_gradient_matches_finite_differences():
    basis = SinusoidalBasis(2, 5, [1, 3], [1.0, 0.5])
    rng = np.random.default_rng(1)
    x = rng.normal(size=5)
    x[0] = 1.0
    p = rng.normal(size=(2, basis.n_params))
    grad = basis.input_gradient(x, p, slice(None))
    h = 1e-6
    for j in range(5):
        xp, xm = x.copy(), x.copy()
        xp[j] += h
        xm[j] -= h
        fd = (basis.step(xp, p)[0] - basis.step(xm, p)[0]) / (2 * h)
        np.testing.assert_allclose(grad[:, j], fd, rtol=1e-6, atol=1e-8)


def test_recurrent_jacobian_through_the_sinusoids():
    lags = Lags(2, 1)
    basis = SinusoidalBasis(2, lags.n, [1, 2])
    rng = np.random.default_rng(2)
    p = 0.05 * rng.normal(size=(1, basis.n_params))
    p[0, 1] = 0.6
    u = rng.uniform(-1, 1, (40, 1))
    y0 = np.array([[0.1], [0.2]])
    jac = free_run(basis, p, lags, u, y0, jacobian=True).jacobian
    h = 1e-6
    for i in range(basis.n_params):
        dp = np.zeros_like(p)
        dp[0, i] = h
        fd = (free_run(basis, p + dp, lags, u, y0).y - free_run(basis, p - dp, lags, u, y0).y) / (
            2 * h
        )
        np.testing.assert_allclose(jac[:, 0, i], fd[:, 0], rtol=1e-5, atol=1e-9)


def test_a_sinusoidal_system_is_recovered_exactly():
    u, y = sin_plant()
    unit = SinusoidalHONU(2, 2, 1)
    unit.fit(u, y)
    names = unit.term_names()
    # sin^2 + cos^2 = 1 makes the constant and the squares collinear (a null space of
    # the least squares); every other coefficient is determined
    for term, value in TRUE_TERMS.items():
        assert unit.weights[0, names.index(term)] == pytest.approx(value, abs=1e-6)
    np.testing.assert_allclose(unit.predict(u, y), y, atol=1e-9)
    np.testing.assert_allclose(unit.simulate(u, y), y, atol=1e-7)


def test_stlsq_finds_the_sparse_support_and_dynamic_lm_keeps_it():
    rng = np.random.default_rng(3)
    n = 3000
    u = np.repeat(rng.uniform(-2, 2, n // 20 + 1), 20)[:n]
    y = np.zeros(n)
    for k in range(n - 1):
        y[k + 1] = 0.9 * y[k] - 0.3 * np.sin(y[k]) + 0.2 * u[k]
    y_noisy = y + 1e-3 * rng.normal(size=n)
    truth = {"y(k-1)": 0.9, "sin(y(k-1))": -0.3, "u1(k-1)": 0.2}
    unit = SinusoidalHONU(1, 2, 1)
    result = unit.fit(u, y_noisy, learner=SequentialThreshold(threshold=0.02))
    names = unit.term_names()
    assert {names[i] for i in np.flatnonzero(unit.weights[0])} == set(truth)
    assert result.support.sum() == 3 and unit.trainable.sum() == 3
    unit.fit(u, y_noisy, mode="dynamic", init="current", learner=LevenbergMarquardt(max_epochs=10))
    assert {names[i] for i in np.flatnonzero(unit.weights[0])} == set(truth)
    for term, value in truth.items():
        assert unit.weights[0, names.index(term)] == pytest.approx(value, abs=2e-3)


def test_dynamic_fit_from_an_unstable_start_uses_growing_horizons():
    u, y = sin_plant(seed=4)
    unit = SinusoidalHONU(1, 2, 1, n_inputs=1, n_outputs=1)
    w = np.zeros(unit.n_weights)
    w[1], w[3] = 1.5, 0.2  # y(k+1) = 1.5 y(k) + 0.2 u(k): diverges in free run
    unit.weights = w
    result = unit.fit(
        u, y, mode="dynamic", init="current", learner=LevenbergMarquardt(max_epochs=30)
    )
    assert result.learners[0].startswith("H=2:")
    assert np.all(np.isfinite(unit.simulate(u, y)))


def test_round_trip_and_arguments(tmp_path):
    u, y = sin_plant(500)
    unit = SinusoidalHONU(1, 2, 1, sin_entries=[1], frequencies=[1.0, 2.0])
    unit.fit(u, y)
    loaded = HONU.load(unit.save(tmp_path / "s.honu"))
    assert type(loaded) is SinusoidalHONU and loaded.frequencies == [1.0, 2.0]
    np.testing.assert_array_equal(loaded.simulate(u, y), unit.simulate(u, y))
    assert "sin(2*y(k-1))" in loaded.term_names()
    with pytest.raises(ValueError, match="entries must be regressor entries in 1..3"):
        SinusoidalHONU(1, 2, 1, sin_entries=[5]).fit(u, y)
    with pytest.raises(ValueError, match="frequencies must be finite and non-zero"):
        SinusoidalHONU(1, 2, 1, frequencies=[0.0]).fit(u, y)


def angle_plant(n=3000, seed=5):
    """A damped discrete pendulum that can turn over: periodic in y, linear in its terms.

    ``y_{k+1} = y_k + 0.8 d_k - 0.05 sin(y_k) + 0.04 u_k + 0.1 d_k cos(y_k)``,
    ``d_k = y_k - y_{k-1}``.
    """
    rng = np.random.default_rng(seed)
    u = np.repeat(rng.uniform(-2, 2, n // 40 + 1), 40)[:n]
    y = np.zeros(n)
    for k in range(1, n - 1):
        d = y[k] - y[k - 1]
        y[k + 1] = y[k] + 0.8 * d - 0.05 * np.sin(y[k]) + 0.04 * u[k] + 0.1 * d * np.cos(y[k])
    return u, y


ANGLE_TERMS = {
    "y(k-1)": 1.0,
    "(y(k-1)-y(k-2))": 0.8,
    "sin(y(k-1))": -0.05,
    "u1(k-1)": 0.04,
    "(y(k-1)-y(k-2))cos(y(k-1))": 0.1,
}


def test_angle_basis_gradients_match_finite_differences():
    lags = Lags(3, 2, n_out=2, n_in=1)
    unit = SinusoidalHONU(3, 3, 2, n_outputs=2, n_inputs=1, angle_outputs=True, input_degree=1)
    basis = unit.basis
    assert basis.passthrough.tolist() == [1, 2] and basis.keep is not None
    rng = np.random.default_rng(6)
    x = rng.normal(size=lags.n)
    x[0] = 1.0
    p = rng.normal(size=(2, basis.n_params))
    grad = basis.input_gradient(x, p, slice(None))
    from agents.maths.output_maps import input_gradient_batch

    batch = input_gradient_batch(basis, np.stack([x, x]), p, slice(None))
    np.testing.assert_allclose(batch[1], grad, rtol=1e-12)
    h = 1e-6
    for j in range(lags.n):
        xp, xm = x.copy(), x.copy()
        xp[j] += h
        xm[j] -= h
        fd = (basis.step(xp, p)[0] - basis.step(xm, p)[0]) / (2 * h)
        np.testing.assert_allclose(grad[:, j], fd, rtol=1e-6, atol=1e-7)
    # the recurrent Jacobian of a free run through increments, sinusoids and pass-through
    q = 0.02 * rng.normal(size=(2, basis.n_params))
    q[:, -2:] = np.eye(2)
    uu = rng.uniform(-1, 1, (30, 1))
    y0 = 0.1 * rng.normal(size=(3, 2))
    jac = free_run(basis, q, lags, uu, y0, jacobian=True).jacobian
    for i in rng.choice(q.size, 6, replace=False):
        dq = np.zeros(q.size)
        dq[i] = h
        dq = dq.reshape(q.shape)
        fd = (free_run(basis, q + dq, lags, uu, y0).y - free_run(basis, q - dq, lags, uu, y0).y) / (
            2 * h
        )
        np.testing.assert_allclose(jac[3:, :, i], fd[3:], rtol=1e-5, atol=1e-9)


def test_angle_outputs_recover_a_turning_plant_and_are_periodic_in_it():
    u, y = angle_plant()
    assert np.ptp(y) > 2 * np.pi  # the plant turns over
    unit = SinusoidalHONU(2, 2, 1, angle_outputs=True, input_degree=1, sinusoid_degree=1)
    unit.fit(u, y)
    names = unit.term_names()
    assert "u1(k-1)^2" not in names and "sin(y(k-1))^2" not in names
    assert "(y(k-1)-y(k-2))^2" in names and "u1(k-1)sin(y(k-1))" in names
    for term, value in ANGLE_TERMS.items():
        assert unit.weights[0, names.index(term)] == pytest.approx(value, abs=1e-7)
    np.testing.assert_allclose(unit.simulate(u, y), y, atol=1e-6)
    # a full turn of every output shifts the free run by the same turn, nothing else
    shifted = unit.simulate(u, y + 2 * np.pi)
    np.testing.assert_allclose(shifted - 2 * np.pi, unit.simulate(u, y), atol=1e-9)


def test_angle_outputs_round_trip_and_arguments(tmp_path):
    u, y = angle_plant(600)
    unit = SinusoidalHONU(2, 2, 2, angle_outputs=True, input_degree=1)
    unit.fit(u, y)
    loaded = HONU.load(unit.save(tmp_path / "a.honu"))
    assert loaded.angle_outputs and loaded.input_degree == 1 and loaded.increment_degree is None
    assert loaded.term_names() == unit.term_names()
    np.testing.assert_array_equal(loaded.simulate(u, y), unit.simulate(u, y))
    with pytest.raises(ValueError, match="apply with angle_outputs=True"):
        SinusoidalHONU(2, 2, 2, sinusoid_degree=1)
    with pytest.raises(ValueError, match="input_degree must be an integer >= 0"):
        SinusoidalHONU(2, 2, 2, angle_outputs=True, input_degree=-1)
    with pytest.raises(ValueError, match="at least one output lag"):
        SinusoidalHONU(2, 0, 2, angle_outputs=True)
