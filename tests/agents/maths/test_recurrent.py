import numpy as np
import pytest

from agents import HONU
from agents.maths.output_maps import PolynomialBasis
from agents.maths.polynomial import col_one, n_features
from agents.maths.recurrent import free_run
from agents.maths.regressors import Lags


def manual_free_run(w, order, ny, nu, u, y0):
    """An independent loop: y_{k+1} = w . col(x_k) with x_k from the unit's own outputs."""
    n_out = w.shape[0]
    m = max(ny, nu, 1)
    y = list(y0[:m])
    for k in range(m - 1, len(u) - 1):
        x = [1.0]
        for j in range(ny):
            x.extend(y[k - j])
        for j in range(nu):
            x.extend(u[k - j])
        y.append(w @ col_one(np.array(x), order))
    return np.array(y).reshape(-1, n_out)


def stable_weights(rng, order, lags, scale=0.05):
    w = scale * rng.normal(size=(lags.n_out, n_features(lags.n, order)))
    w[:, 1 : 1 + lags.n_out] += 0.6 * np.eye(lags.n_out)  # a contracting linear part
    return w


@pytest.mark.parametrize(
    "order, ny, nu, n_out, n_in",
    [(1, 2, 2, 1, 1), (3, 3, 2, 1, 1), (2, 2, 1, 2, 2), (3, 1, 3, 2, 1), (2, 0, 3, 1, 2)],
)
def test_free_run_equals_an_independent_loop(order, ny, nu, n_out, n_in):
    rng = np.random.default_rng(0)
    lags = Lags(ny, nu, n_out, n_in)
    w = stable_weights(rng, order, lags)
    u = rng.uniform(-1, 1, (60, n_in))
    y0 = rng.uniform(-0.5, 0.5, (lags.max_lag, n_out))
    run = free_run(PolynomialBasis(order, lags.n), w, lags, u, y0)
    np.testing.assert_allclose(run.y, manual_free_run(w, order, ny, nu, u, y0), rtol=1e-12)
    assert run.diverged_at is None


@pytest.mark.parametrize(
    "order, ny, nu, n_out, n_in",
    [(1, 3, 2, 1, 1), (3, 2, 2, 1, 1), (2, 2, 1, 2, 1), (3, 2, 2, 2, 2)],
)
def test_recurrent_jacobian_matches_finite_differences(order, ny, nu, n_out, n_in):
    rng = np.random.default_rng(1)
    lags = Lags(ny, nu, n_out, n_in)
    w = stable_weights(rng, order, lags)
    u = rng.uniform(-1, 1, (40, n_in))
    y0 = rng.uniform(-0.5, 0.5, (lags.max_lag, n_out))
    basis = PolynomialBasis(order, lags.n)
    jac = free_run(basis, w, lags, u, y0, jacobian=True).jacobian
    h = 1e-6
    theta = w.ravel()
    for p in range(theta.size):
        tp, tm = theta.copy(), theta.copy()
        tp[p] += h
        tm[p] -= h
        yp = free_run(basis, tp.reshape(w.shape), lags, u, y0).y
        ym = free_run(basis, tm.reshape(w.shape), lags, u, y0).y
        np.testing.assert_allclose(jac[:, :, p], (yp - ym) / (2 * h), rtol=1e-5, atol=1e-8)


def test_divergence_is_reported_at_the_sample():
    lags = Lags(1, 1)
    w = np.zeros((1, n_features(lags.n, 1)))
    w[0, 1] = 2.0  # y_{k+1} = 2 y_k: grows without bound
    run = free_run(
        PolynomialBasis(1, lags.n), w, lags, np.zeros((100, 1)), np.ones((1, 1)), limit=1e3
    )
    assert run.diverged_at == 10  # 2^10 = 1024 > 1e3
    assert np.all(np.isnan(run.y[10:])) and run.y[9, 0] == 512


def test_static_jacobian_is_col_of_the_measured_regressors():
    from tests.agents.maths.test_polynomial import brute_force_col

    rng = np.random.default_rng(2)
    unit = HONU(order=3, ny=2, nu=2, n_inputs=1, n_outputs=1)
    u, y = rng.uniform(-1, 1, 50), rng.uniform(-1, 1, 50)
    # independent truth: the regressors written out by hand, their products by brute force
    x = np.array([[1.0, y[k], y[k - 1], u[k], u[k - 1]] for k in range(1, 49)])
    phi = brute_force_col(x, 3)
    w0 = rng.normal(size=unit.weights.shape)
    # the one-step prediction is linear in w: its derivative is phi whatever w is
    for w in (w0, 2 * w0 + 1):
        unit.weights = w
        pred = unit.predict(u, y)[2:]
        np.testing.assert_allclose(pred, phi @ w[0], rtol=1e-12)
        bumped = w.copy()
        bumped[0, 7] += 1e-3
        unit.weights = bumped
        np.testing.assert_allclose((unit.predict(u, y)[2:] - pred) / 1e-3, phi[:, 7], rtol=1e-8)


@pytest.mark.parametrize(
    "order, ny, nu, n_out, n_in, sinusoids",
    [(3, 2, 2, 1, 1, False), (2, 2, 1, 2, 2, False), (2, 2, 1, 1, 1, True)],
)
def test_batched_free_run_equals_one_run_per_recording(order, ny, nu, n_out, n_in, sinusoids):
    from agents.maths.output_maps import SinusoidalBasis
    from agents.maths.recurrent import free_run_batch

    rng = np.random.default_rng(5)
    lags = Lags(ny, nu, n_out, n_in)
    basis = SinusoidalBasis(order, lags.n, [1, 2]) if sinusoids else PolynomialBasis(order, lags.n)
    w = 0.05 * rng.normal(size=(n_out, basis.n_params))
    w[:, 1 : 1 + n_out] += 0.5 * np.eye(n_out)
    u = rng.uniform(-1, 1, (3, 40, n_in))
    y0 = rng.uniform(-0.3, 0.3, (3, lags.max_lag, n_out))
    batch = free_run_batch(basis, w, lags, u, y0, jacobian=True)
    for i in range(3):
        one = free_run(basis, w, lags, u[i], y0[i], jacobian=True)
        np.testing.assert_allclose(batch.y[i], one.y, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(batch.jacobian[i], one.jacobian, rtol=1e-10, atol=1e-12)


def test_multiple_shooting_fit_recovers_a_known_unit_and_checks_its_horizon():
    from agents import CNU
    from tests.agents.units.test_honu import known_cnu_data, known_cnu_weights

    u, y = known_cnu_data(np.random.default_rng(1))
    unit = CNU(ny=2, nu=1)
    unit.fit(u, y, mode="dynamic", horizon=50)
    np.testing.assert_allclose(unit.weights[0], known_cnu_weights(unit), atol=1e-8)
    with pytest.raises(ValueError, match="horizon applies to dynamic batch fits"):
        unit.fit(u, y, horizon=50)
    with pytest.raises(ValueError, match="horizon must be a positive integer"):
        unit.fit(u, y, mode="dynamic", horizon=0)


class _NumpyPolynomial(PolynomialBasis):
    """The same map; not the class itself, so free_run takes its numpy loop (the reference)."""


@pytest.mark.parametrize("dtype", [float, complex])
@pytest.mark.parametrize("order, ny, nu, n_out", [(3, 2, 2, 1), (2, 3, 1, 2), (2, 0, 3, 1)])
def test_the_compiled_free_run_equals_the_numpy_loop(dtype, order, ny, nu, n_out):
    rng = np.random.default_rng(order + ny)
    lags = Lags(ny, nu, n_out, 1)
    w = stable_weights(rng, order, lags).astype(dtype)
    if dtype is complex:
        w = w + 0.01j * rng.normal(size=w.shape)
    u = rng.uniform(-1, 1, (150, 1)).astype(dtype)
    y0 = rng.uniform(-0.2, 0.2, (lags.max_lag, n_out)).astype(dtype)
    fast = free_run(PolynomialBasis(order, lags.n), w, lags, u, y0, jacobian=True)
    slow = free_run(_NumpyPolynomial(order, lags.n), w, lags, u, y0, jacobian=True)
    np.testing.assert_allclose(fast.y, slow.y, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(fast.jacobian, slow.jacobian, rtol=1e-10, atol=1e-13)
    assert fast.diverged_at == slow.diverged_at is None
    big = free_run(PolynomialBasis(order, lags.n), w * 40, lags, u, y0, limit=1e6)
    ref = free_run(_NumpyPolynomial(order, lags.n), w * 40, lags, u, y0, limit=1e6)
    assert big.diverged_at == ref.diverged_at
    assert (big.diverged_at is not None) == (ny > 0)  # only a fed-back output diverges
    np.testing.assert_array_equal(np.isnan(big.y), np.isnan(ref.y))
