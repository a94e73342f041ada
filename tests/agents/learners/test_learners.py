import numpy as np
import pytest

from agents import GD, NGD, RLS, Adam, ConjugateGradient, LevenbergMarquardt, col, fit_batch
from agents.learners.batch import StaticProblem


def random_problem(seed=0, n_samples=300, n=5, r=2, n_out=1, noise=0.1):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1, 1, size=(n_samples, n))
    x[:, 0] = 1
    phi = col(x, r)
    w = rng.normal(size=(n_out, phi.shape[1]))
    y = phi @ w.T + noise * rng.normal(size=(n_samples, n_out))
    return phi, y


def lstsq(phi, y):
    return np.linalg.lstsq(phi, y, rcond=None)[0].T.ravel()


def run_online(learner, phi, y):
    n_out = y.shape[1]
    learner.reset((n_out, phi.shape[1]))
    w = np.zeros((n_out, phi.shape[1]))
    for c, target in zip(phi, y, strict=True):
        w, _ = learner.update(w, np.broadcast_to(c, w.shape), target - w @ c)
    return w


@pytest.mark.parametrize("n_out", [1, 2])
def test_rls_with_lam_one_equals_lstsq(n_out):
    phi, y = random_problem(n_out=n_out)
    w = run_online(RLS(lam=1.0, delta=1e-10), phi, y)
    np.testing.assert_allclose(w.ravel(), lstsq(phi, y), rtol=1e-6, atol=1e-7)


def test_rls_covariance_is_inverse_gram_and_symmetric():
    phi, y = random_problem()
    rls = RLS(lam=1.0, delta=1e-6)
    run_online(rls, phi, y)
    r = rls.covariance()[0]
    np.testing.assert_allclose(r, r.T, rtol=0, atol=0)
    np.testing.assert_allclose(
        r @ (phi.T @ phi + 1e-6 * np.eye(phi.shape[1])), np.eye(phi.shape[1]), atol=1e-8
    )


def test_rls_forgetting_tracks_a_changed_system():
    phi, _ = random_problem(n_samples=600, noise=0.0)
    rng = np.random.default_rng(3)
    w1, w2 = rng.normal(size=phi.shape[1]), rng.normal(size=phi.shape[1])
    y = np.r_[phi[:300] @ w1, phi[300:] @ w2][:, None]
    w = run_online(RLS(lam=0.95), phi, y)
    np.testing.assert_allclose(w[0], w2, atol=1e-4)  # old data weighs 0.95^300 ~ 2e-7


def test_rls_stays_finite_on_all_zero_inputs():
    rls = RLS(lam=0.9)
    rls.reset((1, 10))
    w = np.zeros((1, 10))
    for _ in range(5000):
        w, ok = rls.update(w, np.zeros((1, 10)), np.array([0.3]))
        assert ok
    assert np.all(np.isfinite(rls.covariance())) and np.all(np.isfinite(w))


def test_gd_and_ngd_increments_are_eq_43_and_44():
    c = np.array([[1.0, 2.0, -1.0]])
    e = np.array([0.5])
    w0 = np.zeros((1, 3))
    gd, ngd = GD(mu=0.1), NGD(mu=0.5)
    gd.reset(w0.shape)
    ngd.reset(w0.shape)
    np.testing.assert_allclose(gd.update(w0, c, e)[0], 0.1 * 0.5 * c)
    np.testing.assert_allclose(ngd.update(w0, c, e)[0], 0.5 / (1 + 6.0) * 0.5 * c)


def test_adam_first_step_is_alpha_times_sign():
    adam = Adam(alpha=0.01)
    adam.reset((1, 3))
    c = np.array([[1.0, -2.0, 0.5]])
    w, _ = adam.update(np.zeros((1, 3)), c, np.array([2.0]))
    # bias-corrected first step: m_hat = g, v_hat = g^2 -> dw = -alpha g / |g|
    np.testing.assert_allclose(w, 0.01 * np.sign(c), rtol=1e-6)


def test_divergence_guard_refuses_and_keeps_weights_and_state():
    adam_like = GD(mu=100.0)
    adam_like.reset((1, 2))
    w = np.array([[0.1, 0.2]])
    w_new, ok = adam_like.update(w, np.array([[1.0, 1.0]]), np.array([1.0]))
    assert not ok and w_new is w and adam_like.n_refused == 1
    rls = RLS()
    rls.reset((1, 2))
    before = rls.state["unscaled_covariance"].copy()
    w_new, ok = rls.update(w, np.array([[np.inf, 1.0]]), np.array([1.0]))
    assert not ok
    np.testing.assert_array_equal(rls.state["unscaled_covariance"], before)


@pytest.mark.parametrize("learner", [GD(), NGD(), RLS(lam=0.99), Adam()])
def test_online_learners_are_deterministic(learner):
    phi, y = random_problem(seed=4)
    a = run_online(learner, phi, y)
    b = run_online(learner, phi, y)
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("n_out", [1, 2])
def test_one_lm_step_with_large_mu_is_least_squares(n_out):
    phi, y = random_problem(n_out=n_out)
    result = fit_batch(
        StaticProblem(phi, y),
        np.zeros(n_out * phi.shape[1]),
        [LevenbergMarquardt(max_epochs=1, mu=1e12)],
    )
    np.testing.assert_allclose(result.theta, lstsq(phi, y), rtol=1e-8, atol=1e-10)
    assert result.n_epochs == 1 and len(result.loss) == 2 and result.loss[1] < result.loss[0]


def test_cg_equals_lstsq():
    phi, y = random_problem(n=4, r=2)
    result = fit_batch(
        StaticProblem(phi, y),
        np.zeros(phi.shape[1]),
        [ConjugateGradient(max_epochs=200, tol=1e-13)],
    )
    np.testing.assert_allclose(result.theta, lstsq(phi, y), rtol=1e-8, atol=1e-10)
    assert result.status == "converged"


def test_lm_then_cg_records_every_epoch():
    phi, y = random_problem()
    result = fit_batch(
        StaticProblem(phi, y),
        np.zeros(phi.shape[1]),
        [LevenbergMarquardt(max_epochs=2, mu=1e-3), ConjugateGradient(max_epochs=5)],
    )
    assert len(result.loss) == len(result.thetas) == result.n_epochs + 1
    assert result.learners[0].startswith("LevenbergMarquardt") and result.learners[1].startswith(
        "ConjugateGradient"
    )
    assert np.all(np.diff(result.loss) <= 1e-12)


def test_lm_never_accepts_a_loss_increase_and_shrinks_mu():
    phi, y = random_problem(noise=0.5)
    result = fit_batch(
        StaticProblem(phi, y), np.zeros(phi.shape[1]), [LevenbergMarquardt(max_epochs=30, mu=1e-4)]
    )
    assert np.all(np.diff(result.loss) < 0)
    np.testing.assert_allclose(result.theta, lstsq(phi, y), rtol=1e-5, atol=1e-6)


def test_bad_hyperparameters_are_named():
    with pytest.raises(ValueError, match="mu must be a finite number > 0"):
        GD(mu=-1)
    with pytest.raises(ValueError, match=r"lam must be a finite number in \(0, 1.0\]"):
        RLS(lam=1.5)
    with pytest.raises(ValueError, match=r"beta1 must be in \[0, 1\)"):
        Adam(beta1=1.0)
    with pytest.raises(ValueError, match="max_epochs must be an integer >= 1"):
        LevenbergMarquardt(max_epochs=0)
    with pytest.raises(ValueError, match="need mu_grow >= 1 and mu_shrink < 1"):
        LevenbergMarquardt(mu_grow=0.5)
    with pytest.raises(TypeError, match="batch learners must be"):
        fit_batch(StaticProblem(*random_problem()), np.zeros(15), [GD()])
    with pytest.raises(ValueError, match="theta0 must be a finite vector"):
        fit_batch(StaticProblem(*random_problem()), np.full(15, np.nan), [LevenbergMarquardt()])


def test_several_equations_on_one_row_rls_equals_least_squares_and_descent_lowers_them():
    """RLS (lam 1) of equations taken two at a time equals lstsq of all of them."""
    from agents import GD, NGD, RLS, Adam

    rng = np.random.default_rng(5)
    w_true = rng.normal(size=4)
    rows = rng.normal(size=(300, 2, 4))  # 300 steps of two equations each
    targets = rows @ w_true + 0.01 * rng.normal(size=(300, 2))
    rls = RLS(lam=1.0, delta=1e-8, explode=1e9)
    rls.reset((1, 4))
    w = np.zeros((1, 4))
    for c, y in zip(rows, targets, strict=True):
        w, ok = rls.update(w, c, y - c @ w[0])
        assert ok
    ref = np.linalg.lstsq(rows.reshape(-1, 4), targets.ravel(), rcond=None)[0]
    np.testing.assert_allclose(w[0], ref, rtol=1e-6, atol=1e-8)
    for learner in (GD(mu=0.01), NGD(mu=0.5), Adam(alpha=0.01)):
        learner.reset((1, 4))
        w = np.zeros((1, 4))
        for c, y in zip(rows, targets, strict=True):
            w, _ = learner.update(w, c, y - c @ w[0])
        assert np.linalg.norm(w[0] - w_true) < 0.3 * np.linalg.norm(w_true), type(learner)
