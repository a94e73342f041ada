"""Each learner's rule is stated once, on a stack of streams; the single path agrees with it.

The single-stream ``update`` (compiled for GD, NGD and real RLS) must equal the stacked
numpy rule on one stream, and :class:`LearnerStack` must equal k independent learners,
guard and counters included.
"""

import copy

import numpy as np
import pytest

from agents import GD, NGD, RLS, Adam
from agents.learners.stacked import LearnerStack

LEARNERS = [GD(mu=0.05), NGD(mu=0.5), RLS(lam=1.0), RLS(lam=0.95), Adam(alpha=0.01)]


def _walk(learner, n_out, n_w, n_steps, rng):
    """Updates of one learner on random directions; the rule's stacked form beside it."""
    learner = copy.deepcopy(learner)
    learner.reset((n_out, n_w))
    stacked = learner.stack_state(1)
    w_single = np.zeros((n_out, n_w))
    w_stack = np.zeros((1, n_out, n_w))
    target = rng.normal(size=(n_out, n_w))
    for _ in range(n_steps):
        c = rng.normal(size=n_w) * rng.uniform(0.02, 0.3)
        C = np.repeat(c[None], n_out, axis=0)  # noqa: N806 - a HONU: one row per output
        e = target @ c - w_single @ c
        w_single, ok = learner.update(w_single, C, e)
        assert ok
        dw, change, stacked = learner.stack_increment(stacked, c[None, None, :], e[None])
        np.testing.assert_allclose(change[0], np.einsum("ol,ol->o", dw[0], C), rtol=1e-12)
        w_stack = w_stack + dw
        np.testing.assert_allclose(w_stack[0], w_single, rtol=1e-9, atol=1e-12)
    return learner, stacked


@pytest.mark.parametrize("learner", LEARNERS, ids=lambda x: f"{type(x).__name__}")
@pytest.mark.parametrize("n_out", [1, 2])
@pytest.mark.parametrize("n_w", [5, 40])
def test_the_single_update_is_the_stacked_rule_on_one_stream(learner, n_out, n_w):
    learner, stacked = _walk(learner, n_out, n_w, 30, np.random.default_rng(n_w + n_out))
    if isinstance(learner, RLS):
        np.testing.assert_allclose(
            learner.covariance(), stacked["covariance"][0], rtol=1e-8, atol=1e-10
        )


def test_the_compiled_rls_keeps_the_covariance_exactly_symmetric():
    rng = np.random.default_rng(0)
    learner = RLS(lam=0.98)
    learner.reset((1, 50))
    w = np.zeros((1, 50))
    for _ in range(200):
        c = rng.normal(size=(1, 50))
        w, _ = learner.update(w, c, np.array([rng.normal()]))
    s = learner.state["unscaled_covariance"][0]
    assert np.array_equal(s, s.T)


@pytest.mark.parametrize("learner", LEARNERS, ids=lambda x: f"{type(x).__name__}")
def test_a_stack_equals_independent_learners_with_the_guard_and_counters(learner):
    rng = np.random.default_rng(1)
    k, n_out, n_w = 4, 2, 6
    learner = copy.deepcopy(learner)
    learner.reset((n_out, n_w))
    singles = [copy.deepcopy(learner) for _ in range(k)]
    stack = LearnerStack(learner, k)
    w_stack = np.zeros((k, n_out, n_w))
    w_single = [np.zeros((n_out, n_w)) for _ in range(k)]
    for step in range(40):
        P = rng.normal(size=(k, n_w))  # noqa: N806
        E = rng.normal(size=(k, n_out))  # noqa: N806
        if step == 20:  # GD overshoots on a long direction: the guard refuses it
            P[1] *= 30
        rows = None if step % 3 else np.array([0, 2])
        sel = slice(None) if rows is None else rows
        ok = stack.update(w_stack, P[sel], E[sel], rows)
        for j, i in enumerate(range(k) if rows is None else rows):
            C = np.repeat(P[i][None], n_out, axis=0)  # noqa: N806
            w_single[i], accepted = singles[i].update(w_single[i], C, E[i])
            assert accepted == ok[j]
    for i in range(k):
        np.testing.assert_allclose(w_stack[i], w_single[i], rtol=1e-8, atol=1e-10)
        assert stack.n_updates[i] == singles[i].n_updates
        assert stack.n_refused[i] == singles[i].n_refused
        assert stack.err_scale[i] == pytest.approx(singles[i].err_scale)
    if isinstance(learner, GD) and not isinstance(learner, NGD):
        assert stack.n_refused.sum() > 0  # the guard was exercised
    targets = [copy.deepcopy(learner) for _ in range(k)]
    stack.write_back(targets)
    for got, want in zip(targets, singles, strict=True):
        for key in set(want.state) - {"scale"}:  # R = scale S: compared whole
            mine = got.covariance() if key == "unscaled_covariance" else got.state[key]
            theirs = want.covariance() if key == "unscaled_covariance" else want.state[key]
            np.testing.assert_allclose(mine, theirs, rtol=1e-8, atol=1e-10)


def test_a_shared_row_takes_the_mean_of_the_accepted_increments():
    rng = np.random.default_rng(2)
    learner = NGD(mu=0.5)
    learner.reset((1, 5))
    stack = LearnerStack(learner, 1)
    W = rng.normal(size=(1, 5))  # noqa: N806
    P = rng.normal(size=(6, 5))  # noqa: N806
    E = rng.normal(size=(6, 1))  # noqa: N806
    new, ok = stack.update_shared(W, P, E)
    assert ok.all()
    want = np.mean([0.5 * E[i, 0] / (1 + P[i] @ P[i]) * P[i] for i in range(6)], axis=0)
    np.testing.assert_allclose(new[0], W[0] + want, rtol=1e-12)
    assert stack.n_updates[0] == 6
