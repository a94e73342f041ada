"""Properties of the estimation wing's public functions over drawn shapes, signs and NaN.

Hypothesis draws the arguments of :class:`ExtendedKalmanFilter`, :func:`noise_floor` and
:func:`kinematic_smoother`. Each call returns what its docstring promises (shapes,
finite values, a symmetric positive semi-definite covariance) or raises ``ValueError``;
the values are checked against independent truth where one exists (fourth differences
annihilate a cubic; the noise floor scales with the signal; an update never increases
the covariance).
"""

import numpy as np
import pytest

from agents.estimation.kalman import ExtendedKalmanFilter, kinematic_smoother, noise_floor

hypothesis = pytest.importorskip("hypothesis")
from tests.agents.fuzz import fuzz_settings  # noqa: E402

st = hypothesis.strategies
hnp = pytest.importorskip("hypothesis.extra.numpy")

SETTINGS = fuzz_settings(60)
ANY = st.sampled_from([0.0, 0.5, -1.0, 1e-300, 1e300, np.nan, np.inf, -np.inf])


def matrices(n_rows, n_cols):
    """Any (n_rows, n_cols) float matrix, the awkward values included."""
    return hnp.arrays(float, (n_rows, n_cols), elements=ANY | st.floats(-5, 5))


@st.composite
def covariances(draw, n):
    """A random symmetric positive semi-definite (n, n) matrix: A A^T (rank may be short)."""
    a = draw(hnp.arrays(float, (n, draw(st.integers(1, n))), elements=st.floats(-2, 2)))
    return a @ a.T


@SETTINGS
@hypothesis.given(
    st.integers(1, 4),
    st.integers(1, 3),
    st.data(),
)
def test_the_filter_takes_sound_matrices_and_refuses_the_rest(n, m, data):
    x = data.draw(hnp.arrays(float, data.draw(st.integers(0, 5)), elements=ANY | st.floats(-5, 5)))
    p = data.draw(matrices(n, n) | covariances(n))
    q = data.draw(matrices(n, n) | covariances(n))
    r = data.draw(matrices(m, m) | covariances(m))
    h = data.draw(matrices(m, n))
    try:
        kf = ExtendedKalmanFilter(x, p, q, r, h)
    except ValueError:
        return
    # what it took: finite, of matching shapes, symmetric PSD covariances
    assert kf.x.shape == (n,) and np.isfinite(kf.x).all()
    for name, c, k in (("P", kf.P, n), ("Q", kf.Q, n), ("R", kf.R, m)):
        assert c.shape == (k, k), name
        assert np.allclose(c, c.T), name
        assert np.linalg.eigvalsh(c).min() >= -1e-9 * max(1.0, np.abs(c).max()), name


@SETTINGS
@hypothesis.given(st.integers(1, 4), st.integers(1, 3), st.data())
def test_an_update_never_grows_the_covariance_and_keeps_it_a_covariance(n, m, data):
    p = data.draw(covariances(n)) + 1e-3 * np.eye(n)
    q = data.draw(covariances(n))
    r = data.draw(covariances(m)) + 1e-2 * np.eye(m)
    h = data.draw(hnp.arrays(float, (m, n), elements=st.floats(-3, 3)))
    f = data.draw(hnp.arrays(float, (n, n), elements=st.floats(-1.5, 1.5)))
    z = data.draw(hnp.arrays(float, m, elements=st.floats(-10, 10) | st.just(np.nan)))
    kf = ExtendedKalmanFilter(np.zeros(n), p, q, r, h)
    kf.predict(f @ kf.x, f)
    prior = kf.P.copy()
    innovation = kf.update(z)
    assert innovation.shape == (m,)
    assert np.isfinite(kf.x).all() and np.isfinite(kf.P).all()
    # an update subtracts K S K^T: P_prior - P_post is positive semi-definite
    scale = max(1.0, np.abs(prior).max())
    assert np.linalg.eigvalsh(prior - kf.P).min() >= -1e-8 * scale
    assert np.allclose(kf.P, kf.P.T, atol=1e-9 * scale)
    assert np.linalg.eigvalsh(kf.P).min() >= -1e-8 * scale
    if np.isnan(z).all():  # nothing measured: the prior stands
        np.testing.assert_allclose(kf.P, prior, atol=1e-12 * scale)


@SETTINGS
@hypothesis.given(st.integers(1, 3), st.data())
def test_filter_calls_of_the_wrong_shape_or_values_are_refused(n, data):
    kf = ExtendedKalmanFilter(np.zeros(n), np.eye(n), 1e-3 * np.eye(n), np.eye(1), np.eye(1, n))
    shape = data.draw(st.lists(st.integers(0, 4), max_size=2))
    bad = data.draw(hnp.arrays(float, shape, elements=ANY))
    call = data.draw(st.sampled_from(["x_next", "F", "z"]))
    try:
        if call == "x_next":
            kf.predict(bad, np.eye(n))
        elif call == "F":
            kf.predict(np.zeros(n), bad)
        else:
            kf.update(bad)
    except ValueError:
        return
    # taken: then it was well formed, and the estimate stays finite
    assert np.isfinite(kf.x).all() and np.isfinite(kf.P).all()


@SETTINGS
@hypothesis.given(
    st.integers(6, 60),
    st.integers(1, 3),
    hnp.arrays(float, 4, elements=st.floats(-10, 10)),
    st.floats(-1e3, 1e3).filter(lambda a: abs(a) > 1e-3),
    st.integers(0, 2**32 - 1),
)
def test_the_noise_floor_ignores_a_cubic_and_scales_with_the_signal(n, c, cubic, a, seed):
    rng = np.random.default_rng(seed)
    noise = rng.normal(size=(n, c))
    t = np.linspace(-1, 1, n)[:, None]
    trend = cubic[0] + cubic[1] * t + cubic[2] * t**2 + cubic[3] * t**3
    floor = noise_floor(noise)
    assert floor.shape == (c,) and np.all(floor >= 0) and np.isfinite(floor).all()
    # fourth differences annihilate any cubic: the same floor with the trend added
    np.testing.assert_allclose(noise_floor(noise + trend), floor, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(noise_floor(a * noise), abs(a) * floor, rtol=1e-9, atol=1e-300)


@SETTINGS
@hypothesis.given(
    st.integers(1, 80),
    st.integers(1, 3),
    st.floats(0.0, 0.2),
    st.sampled_from([None, 0.0, 1e-3, -1.0, np.nan]),
    st.sampled_from([1e-3, 0.01, 0.1]),
    st.integers(0, 2**32 - 1),
)
def test_the_smoother_gives_finite_kinematics_or_refuses(n, c, lost, noise_std, dt, seed):
    rng = np.random.default_rng(seed)
    t = dt * np.arange(n)[:, None]
    y = np.sin(3 * t + np.arange(c)) + 0.01 * rng.normal(size=(n, c))
    y[rng.random(size=(n, c)) < lost] = np.nan
    try:
        q, qd, qdd = kinematic_smoother(y, dt, noise_std=noise_std)
    except ValueError as exc:
        # refused: a column with fewer than 5 finite samples, or a bad noise level, by name
        assert "finite sample" in str(exc) or "noise_std" in str(exc)
        few = np.isfinite(y).sum(axis=0).min() < 5
        assert few or not (noise_std is None or noise_std >= 0)
        return
    for a in (q, qd, qdd):
        assert a.shape == (n, c) and np.isfinite(a).all()
    # the smoothed positions stay near the measured ones (noise 0.01 on a unit sine)
    seen = np.isfinite(y)
    if n >= 10:
        assert np.max(np.abs(q[seen] - y[seen])) < 0.5
