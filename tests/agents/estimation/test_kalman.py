"""The generic Kalman filter and smoothers against independent references."""

import numpy as np
import pytest
from scipy.signal import savgol_filter
from scipy.stats import chi2

import honu_gym
from agents.estimation.kalman import (
    ExtendedKalmanFilter,
    kinematic_smoother,
    linear_pass,
    noise_floor,
    white_jerk,
)


def textbook_filter(z, F, Q, H, R, x0, P0):  # noqa: N803
    """A plain Kalman filter and RTS smoother, written out (the reference)."""
    xs, ps, xp, pp = [], [], [], []
    x, p = x0, P0
    for k in range(len(z)):
        if k:
            x, p = F @ xs[-1], F @ ps[-1] @ F.T + Q
        xp.append(x)
        pp.append(p)
        s = H @ p @ H.T + R
        gain = p @ H.T @ np.linalg.inv(s)
        x = x + gain @ (z[k] - H @ x)
        p = (np.eye(len(x)) - gain @ H) @ p
        xs.append(x)
        ps.append(p)
    out = [xs[-1]]
    for k in range(len(z) - 2, -1, -1):
        c = ps[k] @ F.T @ np.linalg.inv(pp[k + 1])
        out.insert(0, xs[k] + c @ (out[0] - xp[k + 1]))
    return np.array(xs), np.array(out)


def test_linear_pass_equals_the_textbook_filter_and_smoother():
    rng = np.random.default_rng(0)
    F, Q1 = white_jerk(0.05)  # noqa: N806
    H = np.array([[1.0, 0.0, 0.0]])  # noqa: N806
    z = np.cumsum(rng.normal(size=(300, 1)), axis=0) * 0.1
    R, Q = np.eye(1) * 0.01, Q1 * 3.0  # noqa: N806
    x0, p0 = np.zeros(3), np.eye(3)
    smoothed, _, _ = linear_pass(z, F, Q, H, R, x0, p0)
    _, reference = textbook_filter(z, F, Q, H, R, x0, p0)
    np.testing.assert_allclose(smoothed, reference, rtol=1e-8, atol=1e-10)


def test_filter_matches_filterpy():
    filterpy = pytest.importorskip("filterpy.kalman")
    rng = np.random.default_rng(1)
    F = np.array([[1.0, 0.1], [-0.2, 0.95]])  # noqa: N806
    H, Q, R = np.array([[1.0, 0.0]]), np.diag([1e-4, 1e-3]), np.eye(1) * 0.04  # noqa: N806
    z = rng.normal(size=(200, 1))
    ours = ExtendedKalmanFilter(np.zeros(2), np.eye(2), Q, R, H)
    ref = filterpy.KalmanFilter(dim_x=2, dim_z=1)
    ref.x, ref.P, ref.F, ref.H, ref.Q, ref.R = np.zeros((2, 1)), np.eye(2), F, H, Q, R
    xs, ps = [], []
    for k in range(200):
        ours.predict(F @ ours.x, F)
        ours.update(z[k])
        ref.predict()
        ref.update(z[k])
        np.testing.assert_allclose(ours.x, ref.x[:, 0], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(ours.P, ref.P, rtol=1e-9, atol=1e-12)
        xs.append(ref.x[:, 0].copy())
        ps.append(ref.P.copy())
    # the smoother against filterpy's rts_smoother (x0 is the first prediction's)
    smoothed_ref = ref.rts_smoother(np.array(xs)[:, :, None], np.array(ps))[0][:, :, 0]
    ours_smoothed, _, _ = linear_pass(z, F, Q, H, R, F @ np.zeros(2), F @ np.eye(2) @ F.T + Q)
    np.testing.assert_allclose(ours_smoothed, smoothed_ref, rtol=1e-8, atol=1e-10)


def test_normalized_innovations_lie_within_chi_square_bounds():
    rng = np.random.default_rng(2)
    F, Q1 = white_jerk(0.02)  # noqa: N806
    Q, R, H = Q1 * 50.0, np.eye(1) * 1e-4, np.array([[1.0, 0.0, 0.0]])  # noqa: N806
    n = 4000
    x, z = np.zeros(3), np.empty((n, 1))
    chol = np.linalg.cholesky(Q)
    for k in range(n):
        x = F @ x + chol @ rng.normal(size=3)
        z[k] = H @ x + 1e-2 * rng.normal()
    kf = ExtendedKalmanFilter(np.zeros(3), np.eye(3), Q, R, H)
    nis = []
    for k in range(n):
        kf.predict(F @ kf.x, F)
        kf.update(z[k])
        nis.append(kf.nis)
    total = float(np.sum(nis[100:]))
    dof = len(nis) - 100
    assert chi2.ppf(0.005, dof) < total < chi2.ppf(0.995, dof)


def test_a_nan_measurement_is_skipped():
    kf = ExtendedKalmanFilter(np.zeros(2), np.eye(2), np.eye(2) * 1e-3, np.eye(2) * 0.1, np.eye(2))
    kf.update(np.array([1.0, np.nan]))
    assert kf.x[0] > 0.5 and kf.x[1] == 0.0 and kf.P[1, 1] == 1.0


def test_filter_checks_its_matrices():
    with pytest.raises(ValueError, match="Q must be a finite"):
        ExtendedKalmanFilter(np.zeros(2), np.eye(2), np.eye(3), np.eye(1), np.ones((1, 2)))
    with pytest.raises(ValueError, match="H must be a finite matrix of 2 columns"):
        ExtendedKalmanFilter(np.zeros(2), np.eye(2), np.eye(2), np.eye(1), np.ones((1, 3)))
    # covariances: negative or non-symmetric ones went all-NaN in silence
    for name, args in {
        "R": (np.eye(2), np.eye(2), -np.eye(1)),
        "Q": (np.eye(2), -1e-3 * np.eye(2), np.eye(1)),
        "P": (np.array([[1.0, 2.0], [2.0, 1.0]]), np.eye(2), np.eye(1)),
    }.items():
        with pytest.raises(ValueError, match=f"{name} must be positive semi-definite"):
            ExtendedKalmanFilter(np.zeros(2), *args, np.ones((1, 2)))
    with pytest.raises(ValueError, match="P must be symmetric"):
        ExtendedKalmanFilter(
            np.zeros(2), np.array([[1.0, 0.5], [0.0, 1.0]]), np.eye(2), np.eye(1), np.ones((1, 2))
        )


def test_filter_checks_the_shapes_of_every_call():
    """Out-of-bounds reads (a state of 4.6e-310), ignored entries and numba errors before."""
    kf = ExtendedKalmanFilter(
        np.zeros(2), np.eye(2), 1e-4 * np.eye(2), 0.01 * np.eye(1), np.array([[1.0, 0.0]])
    )
    for z in ([], [1.0, 2.0]):
        with pytest.raises(ValueError, match="z must hold 1 measurements"):
            kf.update(np.array(z))
    with pytest.raises(ValueError, match="x_next must hold 2 finite entries"):
        kf.predict(np.zeros(3), np.eye(2))
    with pytest.raises(ValueError, match=r"F must be \(2, 2\)"):
        kf.predict(np.zeros(2), np.eye(3))
    np.testing.assert_array_equal(kf.x, [0.0, 0.0])  # a refused call changes nothing
    kf.predict(np.zeros(2), np.eye(2))
    assert np.isfinite(kf.update(np.array([0.3]))).all() and 0 < kf.x[0] < 0.3


def test_kinematic_smoother_predicts_over_a_lost_sample_and_refuses_nonsense():
    t = np.arange(200) * 0.01
    y = np.sin(t)[:, None] + 1e-3 * np.random.default_rng(0).normal(size=(200, 1))
    lost = y.copy()
    lost[50] = np.nan
    q, v, a = kinematic_smoother(lost, 0.01)
    assert np.isfinite(q).all() and np.isfinite(v).all() and np.isfinite(a).all()
    assert abs(q[50, 0] - np.sin(t[50])) < 0.005  # the filter's own value over the gap
    q0, _, _ = kinematic_smoother(y, 0.01, noise_std=0.0)  # exact measurements: followed
    assert np.isfinite(q0).all() and np.abs(q0 - y).max() < 1e-5
    with pytest.raises(ValueError, match="a column is all NaN"):
        kinematic_smoother(np.full((20, 1), np.nan), 0.01)
    with pytest.raises(ValueError, match="noise_std must be finite and >= 0"):
        kinematic_smoother(y, 0.01, noise_std=-1.0)


def test_noise_floor_recovers_white_noise_on_a_smooth_signal():
    t = np.arange(4000) * 0.01
    rng = np.random.default_rng(3)
    y = np.column_stack([np.sin(t), np.cos(0.5 * t)]) + rng.normal(size=(4000, 2)) * [0.01, 0.05]
    np.testing.assert_allclose(noise_floor(y), [0.01, 0.05], rtol=0.05)


@pytest.mark.parametrize("noise", [0.01, 0.05])
@pytest.mark.slow
def test_smoothed_velocities_beat_savitzky_golay(noise):
    """The white-jerk RTS smoother against the noise recipes' Savitzky-Golay (21, order 3)."""
    for seed in range(3):
        rec = honu_gym.record(
            "honu_gym/PlanarManipulator-v0", "steps", 3000, seed=seed, amplitude=0.3, drive="joint1"
        )
        rng = np.random.default_rng(seed)
        y = rec.y + noise * np.std(rec.y, axis=0) * rng.normal(size=rec.y.shape)
        _, v, _ = kinematic_smoother(y, 0.01)
        sg = savgol_filter(y, 21, 3, deriv=1, delta=0.01, axis=0)
        truth = rec.state[:, 2:]
        ours = np.sqrt(np.mean((v - truth)[50:-50] ** 2, axis=0))
        theirs = np.sqrt(np.mean((sg - truth)[50:-50] ** 2, axis=0))
        assert np.all(ours < theirs)
