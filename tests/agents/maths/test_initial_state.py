"""The one initial-state fit: Gauss-Newton on a batch of heads finds each head's start."""

import numpy as np

from agents.maths.initial_state import fit_starts


def test_every_head_recovers_its_start_of_a_nonlinear_run():
    # x+ = 0.9 x + 0.2 sin(x) from start (a, b) -> y = [a x_k, b]: two parameters per head
    def run(theta):
        x, out = theta[:, 0].copy(), np.empty((theta.shape[0], 30, 1))
        for k in range(30):
            out[:, k, 0] = x + theta[:, 1] * k / 30
            x = 0.9 * x + 0.2 * np.sin(x)
        return out, None

    truth = np.array([[1.5, -0.3], [-0.7, 0.8], [0.2, 0.0]])
    y = run(truth)[0]
    start = truth + np.array([[0.3, 0.2], [-0.2, 0.1], [0.1, -0.3]])
    best, traj, extra = fit_starts(run, start, y, iterations=10)
    assert extra is None
    np.testing.assert_allclose(best, truth, atol=1e-7)
    np.testing.assert_allclose(traj, y, atol=1e-7)


def test_a_diverging_head_keeps_its_start_and_the_others_still_fit():
    def run(theta):
        k = np.arange(5)[None, :, None]
        return theta[:, None, :1] * np.exp(theta[:, None, 1:] * k), None

    truth = np.array([[1.0, 0.1], [2.0, -0.2]])
    y = run(truth)[0]
    y[1] = np.nan  # a head the fit cannot score: nothing is better than its start
    start = truth + 0.05
    best, _, _ = fit_starts(run, start, y)
    np.testing.assert_allclose(best[0], truth[0], atol=1e-8)
    np.testing.assert_array_equal(best[1], start[1])
