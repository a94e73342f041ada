"""The running score against its closed form, and the stacked score against single ones."""

import numpy as np

from agents.online.score import Score, StackScore


def test_within_the_window_the_score_is_the_plain_nrmse():
    # a = 1/k for k <= window: the running sums are the sample mean of e^2 and the
    # population variance of y, so the score is sqrt(mean e^2) / std(y) exactly
    rng = np.random.default_rng(0)
    y, e = rng.normal(2.0, 3.0, 500), rng.normal(0.0, 0.1, 500)
    for channels in (1, 3):
        score = Score(window=1000)
        for k in range(500):
            value = score.add(np.full(channels, e[k]), np.full(channels, y[k]))
        assert np.isclose(value, np.sqrt(np.mean(e**2)) / np.std(y), rtol=1e-10)


def test_a_stack_scores_each_stream_as_a_single_score_with_masks():
    rng = np.random.default_rng(1)
    n, n_out = 4, 2
    stack, singles = StackScore(n, n_out, window=50), [Score(window=50) for _ in range(n)]
    for _ in range(200):
        e, y = rng.normal(size=(n, n_out)), rng.normal(size=(n, n_out))
        ready = rng.uniform(size=n) < 0.7
        got = stack.add(np.where(ready[:, None], e, np.nan), y, ready)
        for i in range(n):
            if ready[i]:
                assert np.isclose(got[i], singles[i].add(e[i], y[i]), rtol=1e-12)
            else:
                assert np.isnan(got[i])
