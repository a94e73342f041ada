import numpy as np
import pytest

from agents import (
    CVHONU,
    ECVHONU,
    GD,
    HONU,
    NGD,
    RLS,
    Adam,
    ConjugateGradient,
    LevenbergMarquardt,
    VariableProjection,
    as_complex,
)
from agents.maths.output_maps import ExponentialBasis
from agents.maths.polynomial import col
from agents.maths.recurrent import free_run
from agents.maths.regressors import Lags


def complex_recursion(n=400, seed=0):
    rng = np.random.default_rng(seed)
    u = rng.normal(size=n) + 1j * rng.normal(size=n)
    y = np.zeros(n, complex)
    for k in range(1, n - 1):
        y[k + 1] = (0.5 + 0.3j) * y[k] - 0.2j * y[k - 1] + (1 - 2j) * u[k] + 0.3 * u[k - 1]
    return u, y


TRUTH = np.array([0, 0.5 + 0.3j, -0.2j, 1 - 2j, 0.3])


def test_cv_lnu_recovers_a_complex_recursion_by_batch_fit():
    u, y = complex_recursion()
    for mode in ("static", "dynamic"):
        unit = CVHONU(order=1, ny=2, nu=2)
        unit.fit(u, y, mode=mode)
        np.testing.assert_allclose(unit.weights[0], TRUTH, atol=1e-10)


@pytest.mark.parametrize(
    "learner", [NGD(mu=1.0), RLS(delta=1e-8), Adam(alpha=0.02)], ids=["NGD", "RLS", "Adam"]
)
def test_cv_lnu_recovers_a_complex_recursion_online(learner):
    u, y = complex_recursion(1500)
    unit = CVHONU(order=1, ny=2, nu=2)
    unit.fit(u, y, learner=learner, epochs=3)
    tol = 1e-2 if isinstance(learner, Adam) else 1e-6
    np.testing.assert_allclose(unit.weights[0], TRUTH, atol=tol)


def test_complex_rls_with_lam_one_equals_complex_lstsq():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(200, 4)) + 1j * rng.normal(size=(200, 4))
    x[:, 0] = 1
    phi = col(x, 2)
    y = phi @ (rng.normal(size=phi.shape[1]) + 1j * rng.normal(size=phi.shape[1]))
    y = y + 0.1 * (rng.normal(size=200) + 1j * rng.normal(size=200))
    rls = RLS(lam=1.0, delta=1e-10)
    rls.reset((1, phi.shape[1]), np.complex128)
    w = np.zeros((1, phi.shape[1]), complex)
    for c, t in zip(phi, y, strict=True):
        w, _ = rls.update(w, c[None], np.array([t - w[0] @ c]))
    np.testing.assert_allclose(w[0], np.linalg.lstsq(phi, y, rcond=None)[0], rtol=1e-6, atol=1e-7)
    r = rls.covariance()[0]
    np.testing.assert_allclose(r, r.conj().T, atol=0)


def cost(w, c, target):
    return 0.5 * abs(target - w @ c) ** 2


@pytest.mark.parametrize("learner", [GD(mu=0.01), NGD(mu=1.0)])
def test_wirtinger_descent_direction_matches_finite_differences(learner):
    # the steepest descent of a real cost J(w) over complex w is -dJ/dconj(w) =
    # -(dJ/da + i dJ/db) / 2; GD's increment mu e conj(c) must be 2 mu of that
    rng = np.random.default_rng(2)
    c = rng.normal(size=5) + 1j * rng.normal(size=5)
    w = rng.normal(size=5) + 1j * rng.normal(size=5)
    target = 0.7 - 0.4j
    h = 1e-7
    grad = np.zeros(5, complex)
    for i in range(5):
        step = np.zeros(5)
        step[i] = h
        d_re = (cost(w + step, c, target) - cost(w - step, c, target)) / (2 * h)
        d_im = (cost(w + 1j * step, c, target) - cost(w - 1j * step, c, target)) / (2 * h)
        grad[i] = 0.5 * (d_re + 1j * d_im)  # dJ/dconj(w)
    learner.reset((1, 5), np.complex128)
    e = np.array([target - w @ c])
    w_new, ok = learner.update(w[None], c[None], e)
    scale = learner.mu / (1 + np.sum(abs(c) ** 2)) if isinstance(learner, NGD) else learner.mu
    np.testing.assert_allclose(w_new[0] - w, -2 * scale * grad, rtol=1e-6)
    assert ok and cost(w_new[0], c, target) < cost(w, c, target)


def ecv_params(rng, basis, n_out=1, scale=0.1):
    return scale * (
        rng.normal(size=(n_out, basis.n_params)) + 1j * rng.normal(size=(n_out, basis.n_params))
    )


def test_ecv_jacobian_matches_finite_differences_on_real_and_imaginary_parts():
    rng = np.random.default_rng(3)
    basis = ExponentialBasis(2, 4)
    x = rng.normal(size=(6, 4)) + 1j * rng.normal(size=(6, 4))
    x[:, 0] = 1
    p = ecv_params(rng, basis, n_out=2)
    jac = basis.jacobian(x, p)  # (N, n_out, p): dy_o / dP_o, holomorphic
    h = 1e-6
    for o in range(2):
        for i in range(basis.n_params):
            for direction in (1.0, 1j):  # the real and the imaginary part of the weight
                dp = np.zeros_like(p)
                dp[o, i] = h * direction
                fd = (basis.outputs(x, p + dp) - basis.outputs(x, p - dp))[:, o] / (
                    2 * h * direction
                )
                np.testing.assert_allclose(jac[:, o, i], fd, rtol=1e-6, atol=1e-9)
    # one-regressor path agrees with the batch path
    y1, d1 = basis.step(x[2], p)
    np.testing.assert_allclose(y1, basis.outputs(x, p)[2])
    np.testing.assert_allclose(d1, jac[2])


def test_ecv_recurrent_jacobian_matches_finite_differences():
    rng = np.random.default_rng(4)
    lags = Lags(2, 1, 1, 1)
    basis = ExponentialBasis(2, lags.n)
    p = ecv_params(rng, basis, scale=0.05)
    p[0, 1] += 0.5  # a contracting y(k-1) term
    u = rng.normal(size=(30, 1)) * 0.5 + 0j
    y0 = np.array([[0.1 + 0.1j], [0.0 - 0.2j]])
    jac = free_run(basis, p, lags, u, y0, jacobian=True).jacobian
    h = 1e-6
    for i in range(basis.n_params):
        for direction in (1.0, 1j):
            dp = np.zeros_like(p)
            dp[0, i] = h * direction
            yp = free_run(basis, p + dp, lags, u, y0).y
            ym = free_run(basis, p - dp, lags, u, y0).y
            np.testing.assert_allclose(
                jac[:, 0, i], ((yp - ym) / (2 * h * direction))[:, 0], rtol=1e-5, atol=1e-9
            )


def test_ecv_trains_by_lm_and_refuses_cg():
    rng = np.random.default_rng(5)
    u = np.repeat(rng.uniform(-1, 1, 50), 10)
    y = np.zeros(500)
    for k in range(499):
        y[k + 1] = 0.8 * y[k] + 0.2 * u[k] + 0.05 * (np.exp(0.7 * y[k]) - 1)
    unit = ECVHONU(order=1, ny=1, nu=1)
    result = unit.fit(u, y)
    linear = CVHONU(order=1, ny=1, nu=1)
    linear.fit(u, y)
    # the exponential terms explain what the linear unit cannot
    assert result.loss[-1] < 0.1 * linear.result.loss[-1]
    assert np.all(np.diff(result.loss) < 0)
    with pytest.raises(
        ValueError, match="ConjugateGradient solves the normal equations of a unit linear"
    ):
        unit.fit(u, y, learner=ConjugateGradient())
    assert unit.term_names()[-2:] == ["exp(omega*y(k-1))", "exp(omega*u1(k-1))"]


@pytest.mark.parametrize("cls", [CVHONU, ECVHONU])
def test_complex_units_round_trip(tmp_path, cls):
    u, y = complex_recursion(300)
    unit = cls(order=2, ny=1, nu=1, normalize=True)
    unit.fit(u, y, learner=RLS(lam=0.99))
    loaded = HONU.load(unit.save(tmp_path / "unit.honu"))
    assert type(loaded) is cls and loaded.weights.dtype == np.complex128
    np.testing.assert_array_equal(loaded.weights, unit.weights)
    np.testing.assert_array_equal(
        loaded.learner.state["unscaled_covariance"], unit.learner.state["unscaled_covariance"]
    )
    np.testing.assert_array_equal(loaded.simulate(u, y), unit.simulate(u, y))


def test_as_complex_checks_its_input():
    np.testing.assert_array_equal(as_complex([[1.0, 2.0]]), [1 + 2j])
    with pytest.raises(ValueError, match="pairs must end in a \\(real, imaginary\\) axis of 2"):
        as_complex(np.zeros((3, 3)))


def test_ecv_adapts_online_with_wirtinger_ngd():
    rng = np.random.default_rng(6)
    u = np.repeat(rng.uniform(-1, 1, 100), 10)
    y = np.zeros(1000)
    for k in range(999):
        y[k + 1] = 0.8 * y[k] + 0.2 * u[k] + 0.05 * (np.exp(0.7 * y[k]) - 1)
    unit = ECVHONU(order=1, ny=1, nu=1)
    result = unit.fit(u, y, learner=NGD(mu=0.5), epochs=3)
    e = np.abs(result.errors[:, 0])
    assert np.mean(e[-200:]) < 0.2 * np.mean(np.abs(np.diff(y)))  # 5x better than "no change"
    assert result.n_refused == 0 and unit.weights.dtype == np.complex128


def test_variable_projection_recovers_an_ecv_unit_exactly():
    # data of a known ECV-HONU (complex W and omega): VarPro finds its parameters (omega
    # and -omega give the same quadratic term: the start lies on the side of the truth)
    rng = np.random.default_rng(8)
    n = 600
    u = 0.5 * (rng.normal(size=n) + 1j * rng.normal(size=n))
    truth = ECVHONU(order=1, ny=1, nu=1, n_inputs=1, n_outputs=1)
    truth.weights = np.array([[0.05, 0.4 + 0.2j, 0.3 - 0.1j, 0.3 + 0.2j, 0.25 + 0.3j]])
    y = np.zeros(n, complex)
    x = np.empty(3, complex)
    for k in range(n - 1):
        x[:] = 1.0, y[k], u[k]
        y[k + 1] = truth.basis.step(x, truth.weights)[0][0]
    assert np.all(np.abs(y) < 10)  # a stable recursion
    unit = ECVHONU(order=1, ny=1, nu=1, omega0=0.2 + 0.1j)
    result = unit.fit(u, y, learner=VariableProjection(max_epochs=60))
    np.testing.assert_allclose(unit.weights, truth.weights, atol=1e-8)
    assert result.loss[-1] < 1e-16 and result.learners[-1].startswith("VariableProjection")


def test_variable_projection_needs_a_separable_static_fit():
    u, y = complex_recursion(200)
    with pytest.raises(TypeError, match="VariableProjection needs a model linear in part"):
        CVHONU(order=1, ny=2, nu=2).fit(u, y, learner=VariableProjection())
    with pytest.raises(ValueError, match="VariableProjection fits the static"):
        ECVHONU(order=1, ny=2, nu=2).fit(u, y, learner=VariableProjection(), mode="dynamic")


def test_variable_projection_leaves_the_real_saddle_on_real_data():
    # the pendulum's one-step ECV problem on real data: real exponents stay real under
    # Gauss-Newton and stop at a saddle of the complex cost; the escape goes below it
    from tests.agents.plants_for_tests import plant_steps as steps
    from tests.agents.plants_for_tests import record

    u = steps(4, 2000, -2.0, 2.0, (20, 60))
    y = record("honu_gym/TorsionalPendulum-v0", u)
    losses = {}
    for escape in (False, True):
        unit = ECVHONU(1, 6, 4)
        result = unit.fit(u, y, learner=VariableProjection(max_epochs=300, escape_real=escape))
        losses[escape] = result.loss[-1]
        assert np.any(np.imag(unit.omega)) == escape
    assert losses[True] < 0.5 * losses[False]


def test_the_ecv_honu_s_default_static_fit_is_variable_projection():
    from tests.agents.plants_for_tests import plant_steps as steps
    from tests.agents.plants_for_tests import record

    u = steps(4, 2000, -2.0, 2.0, (20, 60))
    y = record("honu_gym/TorsionalPendulum-v0", u)
    default = ECVHONU(1, 6, 4).fit(u, y)
    by_lm = ECVHONU(1, 6, 4).fit(u, y, learner=LevenbergMarquardt())
    assert default.learners[0].startswith("VariableProjection")
    assert default.loss[-1] < 0.01 * by_lm.loss[-1]  # measured 7e-10 against 3.5e-6
