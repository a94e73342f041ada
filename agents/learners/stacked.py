"""An online learner's rule over a stack of streams: the vector identifier's learners.

:class:`LearnerStack` keeps, for ``k`` streams, what one :class:`OnlineLearner` keeps for
one: the state (stacked: :meth:`OnlineLearner.stack_state`), the guard's error scale and
the counters. Each :meth:`LearnerStack.update` runs the learner's own rule
(:meth:`OnlineLearner.stack_increment`) on the streams that have a sample and the one
guard (:func:`agents.learners.online.accepted`) on each, so it equals ``k`` single
learners (to rounding: the sums run in another order). :meth:`LearnerStack.update_shared`
is mini-batch adaptation of one weight row: the mean of the accepted streams' increments,
all computed from the same weights, ``dW = (1 / m_accepted) sum_i dW_i``.
"""

from __future__ import annotations

import numpy as np

from agents.learners.online import OnlineLearner, accepted, tracked


class LearnerStack:
    """``k`` copies of ``learner``'s state and counters, adapted together.

    Parameters
    ----------
    learner : OnlineLearner
        Reset for the weights' shape; its state and counters are the streams' start.
    k : int
        Streams (1 for a shared weight row).
    """

    def __init__(self, learner: OnlineLearner, k: int) -> None:
        self.learner = learner
        self.state = learner.stack_state(k)
        self.n_updates = np.full(k, learner.n_updates, dtype=np.int64)
        self.n_refused = np.full(k, learner.n_refused, dtype=np.int64)
        self.err_scale = np.full(k, float(learner.err_scale))

    def update(self, W: np.ndarray, P: np.ndarray, E: np.ndarray, rows: np.ndarray | None):  # noqa: N803
        """Adapt the weights ``W`` (k, n_out, l) of ``rows`` in place; return the accepted.

        ``P`` (m, l) is each stream's direction (one for all its outputs: a HONU's
        ``col^r(x)``), ``E`` (m, n_out) its errors; ``rows`` the streams (None: all ``k``).
        """
        sel = slice(None) if rows is None else rows
        state = {key: v[sel] for key, v in self.state.items()}
        dw, nxt, size, ok = self._guarded(state, W[sel].sum(axis=(1, 2)), P, E, self.err_scale[sel])
        self.err_scale[sel] = tracked(self.err_scale[sel], size)
        if ok.all():  # the common step: no gathered copies
            W[sel] += dw
            for key, v in nxt.items():
                self.state[key][sel] = v
            self.n_updates[sel] += 1
            return ok
        idx = np.arange(W.shape[0])[sel]
        good = idx[ok]
        W[good] += dw[ok]
        for key, v in nxt.items():
            self.state[key][good] = v[ok]
        self.n_updates[good] += 1
        self.n_refused[idx[~ok]] += 1
        return ok

    def update_shared(self, W: np.ndarray, P: np.ndarray, E: np.ndarray):  # noqa: N803
        """One weight row ``W`` (n_out, l), ``m`` samples: ``(W + mean accepted dW, accepted)``.

        Each sample is guarded against the same weights; the error scale moves as if the
        samples came one after the other, ``s_m = 0.99^m s_0 + sum_j 0.01 0.99^(m-1-j) |e_j|``.
        """
        m = P.shape[0]
        dw, _, size, ok = self._guarded(self.stack_rows(m), W.sum(), P, E, self.err_scale[0])
        sizes = size[size == size]
        decay = 0.99 ** np.arange(sizes.size - 1, -1, -1)
        self.err_scale[0] = 0.99**sizes.size * self.err_scale[0] + 0.01 * decay @ sizes
        n_ok = int(ok.sum())
        self.n_updates[0] += n_ok
        self.n_refused[0] += m - n_ok
        if n_ok:
            W = W + (dw if n_ok == m else dw[ok]).mean(axis=0)  # noqa: N806
        return W, ok

    def _guarded(self, state, weight_sums, P, E, err_scale):  # noqa: N803
        """The rule's increments on ``m`` samples and the guard's verdict on each.

        ``(dW, next_state, |e|, accepted)``; ``weight_sums`` the sums of the weights each
        increment is added to (the guard's finiteness test).
        """
        lrn = self.learner
        dw, change, nxt = lrn.stack_increment(state, P[:, None, :], E)
        size = np.max(np.abs(E), axis=1)
        e_post = np.max(np.abs(E - change), axis=1)
        total = weight_sums + dw.sum(axis=(1, 2))
        return dw, nxt, size, accepted(size, e_post, total, err_scale, lrn.descends, lrn.explode)

    def stack_rows(self, m: int) -> dict[str, np.ndarray]:
        """The shared row's state seen by ``m`` samples at once (stateless learners only)."""
        if self.state:
            raise TypeError(f"{type(self.learner).__name__} keeps a state: no shared batch")
        return {}

    def write_back(self, learners: list[OnlineLearner]) -> None:
        """Give each stream's counters and state to its own learner object (for saving)."""
        for i, lrn in enumerate(learners):
            lrn.n_updates, lrn.n_refused = int(self.n_updates[i]), int(self.n_refused[i])
            lrn.err_scale = float(self.err_scale[i])
            lrn.take_state(self.state, i)
