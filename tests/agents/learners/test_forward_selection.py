"""ForwardSelection: the sparse support of a known HONU, weights equal to least squares on it."""

import numpy as np
import pytest

from agents import CNU, ForwardSelection, LevenbergMarquardt


def sparse_cnu_data(noise, seed=0, n=3000):
    """A CNU(2, 2) recording whose true weights have four nonzero terms."""
    rng = np.random.default_rng(seed)
    unit = CNU(ny=2, nu=2, n_inputs=1, n_outputs=1)
    names = unit.term_names()
    truth = {"y(k-1)": 1.2, "y(k-2)": -0.5, "u1(k-1)": 0.3, "y(k-1)^2u1(k-1)": -0.05}
    w = np.zeros(unit.n_weights)
    for term, value in truth.items():
        w[names.index(term)] = value
    unit.weights = w
    u = rng.uniform(-1, 1, n)  # white: held steps would make u(k-1) and u(k-2) near copies
    y = unit.simulate(u, np.zeros(2))
    return u, y + noise * np.std(y) * rng.normal(size=n), truth, names


def test_bic_selection_finds_the_true_terms_and_least_squares_weights():
    u, y, truth, names = sparse_cnu_data(noise=1e-3)
    unit = CNU(ny=2, nu=2, n_inputs=1, n_outputs=1)
    result = unit.fit(u, y, learner=ForwardSelection())
    chosen = {names[i] for i in np.flatnonzero(result.support)}
    assert chosen == set(truth)
    # the weights are the closed-form least squares on the chosen columns
    x, targets = unit.lags.stacked([(u[:, None], y[:, None])])
    phi = unit.features(x)
    cols = np.flatnonzero(result.support)
    expected = np.linalg.lstsq(phi[:, cols], targets[:, 0], rcond=None)[0]
    np.testing.assert_allclose(unit.weights[0, cols], expected, rtol=1e-10, atol=1e-12)
    for term, value in truth.items():
        assert unit.weights[0, names.index(term)] == pytest.approx(value, abs=5e-3)
    # a later dynamic fit trains the selected terms only
    unit.fit(u, y, mode="dynamic", init="current", learner=LevenbergMarquardt(max_epochs=5))
    assert set(np.flatnonzero(unit.weights[0])) <= set(cols)
    # Akaike's criterion keeps more (small) terms than Schwarz's on the same data
    aic = CNU(ny=2, nu=2, n_inputs=1, n_outputs=1).fit(
        u, y, learner=ForwardSelection(criterion="aic")
    )
    assert aic.support.sum() > result.support.sum()


def test_max_terms_caps_the_support_in_the_order_of_importance():
    u, y, truth, names = sparse_cnu_data(noise=0.0)
    unit = CNU(ny=2, nu=2, n_inputs=1, n_outputs=1)
    result = unit.fit(u, y, learner=ForwardSelection(max_terms=2, criterion=None))
    assert result.support.sum() == 2
    full = CNU(ny=2, nu=2, n_inputs=1, n_outputs=1)
    full.fit(u, y, learner=ForwardSelection(max_terms=4, criterion=None))
    np.testing.assert_allclose(full.predict(u, y), y, atol=1e-10)  # the 4 true terms, exact
    assert {names[i] for i in np.flatnonzero(full.weights[0])} == set(truth)


def test_bad_arguments_and_dynamic_mode_are_refused():
    with pytest.raises(ValueError, match="criterion"):
        ForwardSelection(criterion="mdl")
    with pytest.raises(ValueError, match="max_terms"):
        ForwardSelection(max_terms=0)
    u, y, *_ = sparse_cnu_data(noise=0.0, n=300)
    with pytest.raises(ValueError, match="ForwardSelection solve the static normal equations"):
        CNU(ny=2, nu=2, n_inputs=1, n_outputs=1).fit(
            u, y, learner=ForwardSelection(), mode="dynamic"
        )


def test_thresholded_least_squares_recovers_a_sparse_support_and_is_lstsq_at_zero():
    from agents.learners.sparse import thresholded_least_squares

    rng = np.random.default_rng(0)
    scales = rng.uniform(0.5, 5, 8)
    phi = rng.normal(size=(400, 8)) * scales
    truth = np.array([0.0, 2.0, 0.0, 0.0, -0.5, 0.0, 0.0, 0.0]) / scales
    y = phi @ truth + 1e-3 * rng.normal(size=400)
    w, support, _ = thresholded_least_squares(phi, y, 0.05 * np.sqrt(np.mean(y**2)))
    assert support.tolist() == (truth != 0).tolist()
    np.testing.assert_allclose(w, truth, atol=1e-3)
    w0, _, rounds = thresholded_least_squares(phi, y, 0.0)
    np.testing.assert_allclose(w0, np.linalg.lstsq(phi, y, rcond=None)[0], rtol=1e-9)
    assert rounds == 1
