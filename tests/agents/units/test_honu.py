import numpy as np
import pytest

from agents import CNU, GD, HONU, LNU, NGD, QNU, RLS, Adam, ConjugateGradient, LevenbergMarquardt
from agents.maths.polynomial import col_one
from tests.agents.plants_for_tests import EQ49, simulate_eq49, steps


def nrmse(a, b):
    return float(np.sqrt(np.mean((a - b) ** 2)) / np.std(b))


def test_lnu_recovers_eq49_by_static_fit(eq49_data):
    u, y = eq49_data
    unit = LNU(ny=2, nu=2)
    result = unit.fit(u, y)
    np.testing.assert_allclose(unit.weights[0], EQ49, atol=1e-10)
    assert result.status == "converged" and result.mode == "static"


def test_lnu_recovers_eq49_by_online_rls(eq49_data):
    u, y = eq49_data
    unit = LNU(ny=2, nu=2)
    result = unit.fit(u, y, learner=RLS(lam=1.0, delta=1e-8))
    np.testing.assert_allclose(unit.weights[0], EQ49, atol=1e-6)
    assert result.n_refused == 0 and result.errors.shape == (len(u) - 2, 1)


def test_lnu_recovers_eq49_by_dynamic_lm_from_a_wrong_start(eq49_data):
    u, y = eq49_data
    unit = LNU(ny=2, nu=2, n_inputs=1, n_outputs=1)
    unit.weights = EQ49 + np.array([0.0, -0.05, 0.03, 0.02, -0.02])
    result = unit.fit(u, y, mode="dynamic", init="current")
    np.testing.assert_allclose(unit.weights[0], EQ49, atol=1e-8)
    assert np.all(np.diff(result.loss) < 0)


def known_cnu_data(rng, n=1500):
    """A stable NARX CNU.

    y_{k+1} = 0.6 y_k - 0.1 y_{k-1} + 0.3 u_k + 0.1 y_k u_k - 0.2 y_k^3 + 0.05 u_k^2 y_{k-1}
    """
    u = steps(rng, n)
    y = np.zeros(n)
    for k in range(1, n - 1):
        y[k + 1] = (
            0.6 * y[k]
            - 0.1 * y[k - 1]
            + 0.3 * u[k]
            + 0.1 * y[k] * u[k]
            - 0.2 * y[k] ** 3
            + 0.05 * u[k] ** 2 * y[k - 1]
        )
    return u, y


def known_cnu_weights(unit):
    names = unit.term_names()
    w = np.zeros(len(names))
    for term, value in {
        "y(k-1)": 0.6,
        "y(k-2)": -0.1,
        "u1(k-1)": 0.3,
        "y(k-1)u1(k-1)": 0.1,
        "y(k-1)^3": -0.2,
        "y(k-2)u1(k-1)^2": 0.05,
    }.items():
        w[names.index(term)] = value
    return w


def test_a_known_cnu_is_recovered_static_and_dynamic():
    u, y = known_cnu_data(np.random.default_rng(1))
    unit = CNU(ny=2, nu=1)
    unit.fit(u, y)
    truth = known_cnu_weights(unit)
    np.testing.assert_allclose(unit.weights[0], truth, atol=1e-8)
    dyn = CNU(ny=2, nu=1)
    dyn.fit(u, y, mode="dynamic")
    np.testing.assert_allclose(dyn.weights[0], truth, atol=1e-8)
    np.testing.assert_allclose(dyn.simulate(u, y[:2]), y, atol=1e-8)


def test_dynamic_fit_beats_static_fit_under_output_noise():
    rng = np.random.default_rng(2)
    u = steps(rng, 2000)
    y_true = simulate_eq49(u)
    y_noisy = y_true + 0.05 * np.std(y_true) * rng.normal(size=len(u))
    static, dynamic = LNU(ny=2, nu=2), LNU(ny=2, nu=2)
    static.fit(u, y_noisy)
    dynamic.fit(u, y_noisy, mode="dynamic")
    u_test = steps(np.random.default_rng(9), 800)
    y_test = simulate_eq49(u_test)
    e_static = nrmse(static.simulate(u_test, y_test[:2]), y_test)
    e_dynamic = nrmse(dynamic.simulate(u_test, y_test[:2]), y_test)
    assert e_dynamic < 0.5 * e_static  # one-step least squares is biased under output noise


@pytest.mark.parametrize("learner", [NGD(), Adam()], ids=["NGD", "Adam"])
def test_ngd_and_adam_converge_online_on_eq49(learner):
    # thesis fig 9-11: a dynamic LNU (ny = nu = 6) adapting online on eq 49
    rng = np.random.default_rng(0)
    u = steps(rng, 3000)
    y = simulate_eq49(u)
    unit = LNU(ny=6, nu=6)
    result = unit.fit(u, y, learner=learner, mode="dynamic")
    errors = np.abs(result.errors[:, 0])
    assert np.mean(errors[-500:]) < 0.1 * np.mean(errors[:200])
    u_test = steps(np.random.default_rng(7), 600)
    y_test = simulate_eq49(u_test)
    assert (
        nrmse(unit.simulate(u_test, y_test[:6]), y_test) < 0.05
    )  # a frozen unit follows new steps


def test_simulate_is_the_free_run_recursion():
    rng = np.random.default_rng(3)
    unit = QNU(ny=2, nu=2, n_inputs=1, n_outputs=1)
    unit.weights = (
        0.05 * rng.normal(size=unit.n_weights) + np.r_[0, 0.5, np.zeros(unit.n_weights - 2)]
    )
    u = rng.uniform(-1, 1, 80)
    y0 = np.array([0.1, -0.2])
    y = list(y0)
    for k in range(1, 79):
        y.append(unit.weights[0] @ col_one(np.array([1, y[k], y[k - 1], u[k], u[k - 1]]), 2))
    np.testing.assert_allclose(unit.simulate(u, y0), y, rtol=1e-12)


@pytest.mark.parametrize("h", [1, 3, 10])
def test_k_step_prediction_equals_free_runs_from_each_origin(h):
    rng = np.random.default_rng(4)
    u = steps(rng, 120)
    y = simulate_eq49(u) + 0.01 * rng.normal(size=120)
    unit = CNU(ny=2, nu=2)
    unit.fit(u, y)
    pred = unit.predict(u, y, steps_ahead=h)
    m = 2
    for t in range(m, 120):
        origin = max(t - h, m - 1)  # the regressor time the prediction starts from
        run = unit.simulate(u[origin - 1 :], y[origin - 1 : origin + 1])
        np.testing.assert_allclose(pred[t], run[t - origin + 1], rtol=1e-10, atol=1e-12)
    np.testing.assert_array_equal(pred[:m], y[:m])


def test_recordings_are_never_stitched():
    rng = np.random.default_rng(5)
    u1, u2 = steps(rng, 300), steps(rng, 300)
    y1, y2 = simulate_eq49(u1), simulate_eq49(u2) + 0.3  # an offset makes a stitch visible
    unit = LNU(ny=2, nu=2)
    unit.fit([u1, u2], [y1, y2])
    x1, t1 = unit.lags.matrix(u1[:, None], y1[:, None])
    x2, t2 = unit.lags.matrix(u2[:, None], y2[:, None])
    x, t = np.vstack([x1, x2]), np.vstack([t1, t2])
    expected = np.linalg.lstsq(x, t, rcond=None)[0][:, 0]
    np.testing.assert_allclose(unit.weights[0], expected, rtol=1e-9, atol=1e-11)
    assert x.shape[0] == 2 * (300 - 2)
    outs = unit.predict([u1, u2], [y1, y2])
    assert isinstance(outs, list) and outs[1].shape == y2.shape


def test_mimo_unit_recovers_a_coupled_two_output_system():
    rng = np.random.default_rng(6)
    u = np.column_stack([steps(rng, 800), steps(rng, 800)])
    y = np.zeros((800, 2))
    for k in range(799):
        y[k + 1, 0] = 0.7 * y[k, 0] + 0.1 * y[k, 1] + 0.3 * u[k, 0]
        y[k + 1, 1] = -0.2 * y[k, 0] + 0.5 * y[k, 1] + 0.4 * u[k, 1] + 0.1 * y[k, 0] * u[k, 0]
    unit = QNU(ny=1, nu=1)
    unit.fit(u, y)
    assert unit.weights.shape == (2, 15)
    names = unit.term_names()
    assert unit.weights[1, names.index("y1(k-1)u1(k-1)")] == pytest.approx(0.1, abs=1e-9)
    dyn = QNU(ny=1, nu=1)
    dyn.fit(u, y, mode="dynamic")
    np.testing.assert_allclose(dyn.simulate(u, y[:1]), y, atol=1e-8)


def test_normalized_unit_predicts_in_physical_units(eq49_data):
    u, y = eq49_data
    raw, scaled = LNU(ny=2, nu=2), LNU(ny=2, nu=2, normalize=True)
    raw.fit(100 * u, 1000 * y)
    scaled.fit(100 * u, 1000 * y)
    assert not np.allclose(raw.weights, scaled.weights)
    np.testing.assert_allclose(scaled.simulate(100 * u, 1000 * y[:2]), 1000 * y, atol=1e-6)
    assert scaled.scaling["y_std"][0] == pytest.approx(1000 * np.std(y))


def test_lm_then_cg_as_the_thesis(eq49_data):
    u, y = eq49_data
    unit = CNU(ny=2, nu=2)
    result = unit.fit(
        u, y, learner=[LevenbergMarquardt(max_epochs=2, mu=1e-2), ConjugateGradient(max_epochs=20)]
    )
    assert len(result.learners) == 2
    history = result.weights_history(1)
    assert history.shape == (result.n_epochs + 1, 1, unit.n_weights)
    assert result.loss[-1] < 1e-4 * result.loss[0]


def test_equation_prints_the_fitted_unit(eq49_data):
    u, y = eq49_data
    unit = LNU(ny=2, nu=2)
    unit.fit(u, y)
    assert (
        unit.equation(precision=4)
        == "y(k) = 1.3050 y(k-1) - 0.6049 y(k-2) + 0.1628 u1(k-1) + 0.1374 u1(k-2)"
    )
    assert repr(unit) == "LNU(order=1, ny=2, nu=2, n_inputs=1, n_outputs=1)"


def test_errors_are_named(eq49_data):
    u, y = eq49_data
    with pytest.raises(ValueError, match="mode must be one of"):
        LNU(ny=1, nu=1).fit(u, y, mode="parallel")
    with pytest.raises(TypeError, match="learner must be an online learner"):
        LNU(ny=1, nu=1).fit(u, y, learner="lm")
    with pytest.raises(
        ValueError,
        match="SequentialThreshold and ForwardSelection solve the static normal equations",
    ):
        LNU(ny=1, nu=1).fit(u, y, learner=ConjugateGradient(), mode="dynamic")
    with pytest.raises(ValueError, match="u has 1500 samples but y has 10"):
        LNU(ny=1, nu=1).fit(u, y[:10])
    with pytest.raises(ValueError, match="y must be finite"):
        LNU(ny=1, nu=1).fit(u, np.r_[y[:-1], np.nan])
    with pytest.raises(ValueError, match="recording 0 has 3 samples; the unit needs more than 6"):
        LNU(ny=6, nu=2).fit(u[:3], y[:3])
    unit = LNU(ny=1, nu=1)
    unit.fit(u, y)
    with pytest.raises(
        ValueError, match=r"the unit has 1 input\(s\) and 1 output\(s\); the data has 2 and 1"
    ):
        unit.predict(np.column_stack([u, u]), y)
    with pytest.raises(ValueError, match="y_head must hold at least max_lag=1"):
        unit.simulate(u, y[:0])
    with pytest.raises(ValueError, match="steps_ahead must be a positive integer"):
        unit.predict(u, y, steps_ahead=0)
    with pytest.raises(ValueError, match="ny must be an integer >= 0"):
        LNU(ny=-1, nu=1)
    with pytest.raises(ValueError, match="order must be an integer >= 1"):
        HONU(order=0, ny=1, nu=1)
    with pytest.raises(RuntimeError, match="the unit has no weights yet"):
        _ = LNU(ny=1, nu=1).weights


def test_online_learning_continues_with_the_same_learner(eq49_data):
    u, y = eq49_data
    unit = LNU(ny=2, nu=2)
    learner = GD(mu=0.05)
    unit.fit(u[:700], y[:700], learner=learner)
    n_first = learner.n_updates
    unit.fit(u[700:], y[700:], learner=learner)
    assert learner.n_updates == n_first + (800 - 2)


def test_online_dynamic_fit_reports_a_diverging_free_run(eq49_data):
    u, y = eq49_data
    unit = LNU(ny=2, nu=2, n_inputs=1, n_outputs=1)
    unit.weights = [0.0, 2.5, 0.0, 0.0, 0.0]  # y(k+1) = 2.5 y(k): the free run explodes
    with np.errstate(all="raise"):  # no overflow happens: divergence is caught first
        result = unit.fit(u, 10 * y + 1.0, learner=GD(mu=1e-9), mode="dynamic")
    assert result.status == "diverged" and "the free run diverged 1 time(s)" in result.message


def test_the_free_run_starts_from_every_head_sample():
    # eq 49 known exactly: from a noisy head of 12 samples the fitted start tracks the
    # clean response better than the first two noisy samples do, on most seeds
    unit = LNU(ny=2, nu=2, n_inputs=1, n_outputs=1)
    unit.weights = EQ49[None]
    wins, errors = 0, {2: [], 12: []}
    for seed in range(20):
        rng = np.random.default_rng(200 + seed)
        u = steps(rng, 80)
        clean = simulate_eq49(u)
        noisy = clean + 0.05 * rng.normal(size=80)
        for h in errors:
            run = unit.simulate(u, noisy[:h])
            errors[h].append(np.sqrt(np.mean((run[12:20] - clean[12:20]) ** 2)))
        wins += errors[12][-1] < errors[2][-1]
    assert wins >= 15 and np.mean(errors[12]) < 0.75 * np.mean(errors[2])  # measured 17, 0.6
    # with a clean head the fitted start is the measured one
    u = steps(np.random.default_rng(9), 60)
    clean = simulate_eq49(u)
    np.testing.assert_allclose(unit.simulate(u, clean[:12]), clean, atol=1e-9)


def test_data_too_large_for_the_terms_is_refused_with_the_way_out():
    u = np.random.default_rng(0).normal(size=300)
    y = np.cumsum(u) * 1e200
    with pytest.raises(ValueError, match="data's scale .* pass normalize=True"):
        CNU(2, 2).fit(u, y)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no overflow warning escapes either
        assert CNU(2, 2, normalize=True).fit(u, y).status == "converged"


def test_a_nested_list_is_one_recording_and_mixed_lists_are_refused():
    u = [[0.1 * i, 0.2] for i in range(60)]
    y = [[np.sin(0.1 * i), 0.3 * np.cos(0.2 * i)] for i in range(60)]
    unit = LNU(2, 2)
    unit.fit(u, y)
    assert (unit.lags.n_in, unit.lags.n_out) == (2, 2)  # one recording of 2 x 2 channels
    with pytest.raises(ValueError, match="u is a list of recordings .* y is one signal"):
        LNU(2, 2).fit([np.zeros(10), np.zeros(10)], np.zeros(500))


def test_complex_or_string_data_into_a_real_unit_is_refused():
    u = np.random.default_rng(0).normal(size=50)
    with pytest.raises(ValueError, match="complex data belongs to CVHONU"):
        LNU(2, 2).fit(u, u * (1 + 1j))
    with pytest.raises(ValueError, match="numeric array"):
        LNU(2, 2).fit(u, [str(v) for v in u])


def test_errors_that_teach_too_few_samples_and_use_before_fit():
    u = steps(np.random.default_rng(5), 200)
    y = simulate_eq49(u)
    with pytest.raises(
        ValueError,
        match=r"200 samples give 194 regressor rows for 286 weights per output: record at least "
        r"292 samples .*honu_gym.record lifts the limit",
    ):
        CNU(ny=6, nu=4).fit(u, y)
    with pytest.raises(ValueError, match="3 samples give 1 regressor rows for 5 weights"):
        LNU(2, 2).fit(u[:3], y[:3])
    fresh = CNU(ny=2, nu=2, n_inputs=1, n_outputs=1)
    for call in (lambda: fresh.predict(u, y), lambda: fresh.simulate(u, y[:2])):
        with pytest.raises(RuntimeError, match=r"before fit\(\): .* call fit\(u, y\)"):
            call()
    online = LNU(ny=2, nu=2).fit(u[:6], y[:6], learner=NGD())  # online: sample by sample
    assert online.status in ("completed", "stalled", "diverged")


def test_fit_seconds_is_the_wall_time_of_the_whole_call():
    import time

    rng = np.random.default_rng(0)
    u = rng.uniform(-1, 1, 3000)
    y = np.convolve(u, [0.0, 0.5, 0.2], mode="full")[:3000]
    unit = CNU(4, 4)
    start = time.perf_counter()
    result = unit.fit(u, y)
    wall = time.perf_counter() - start
    # the features and their factorization included (they were outside the clock)
    assert 0.9 * wall - 1e-3 <= result.seconds <= wall


def test_a_fit_result_prints_one_short_line():
    rng = np.random.default_rng(1)
    u = rng.uniform(-1, 1, 2000)
    y = np.convolve(u, [0.0, 0.5, 0.2], mode="full")[:2000]
    result = CNU(6, 4).fit(u, y)  # 286 weights, 11 weight snapshots
    text = repr(result)
    assert text.startswith("FitResult(status='converged', mode='static'") and len(text) < 150
    assert "n_weights=286" in text and result.thetas  # the arrays stay attributes
