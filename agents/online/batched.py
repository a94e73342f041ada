"""Online identification of N streams as one numpy computation per step.

The vector identifier's engine for a HONU (an output map linear in its parameters, real
weights; read through its public :class:`agents.units.structure.HonuStructure`): the
regressors of all sub-environments are one array ``X`` (N, n), their features one
``Phi`` (N, l), the predictions ``yhat_io = W_io . phi_i``. It holds no learner
mathematics: the learners' own rule on a stack of streams adapts the weights
(:class:`agents.learners.stacked.LearnerStack`), and the score is the single stream's
(:class:`agents.online.score.StackScore`).

- **per-environment units** (``shared=False``) are one stack of weights ``W`` (N, n_out,
  l), each stream's learner state a row of the stack; the result equals N single
  identifiers (to rounding: the sums run in another order).
- **a shared unit** (``shared=True``, learners without state: GD and NGD) takes one update
  per step, the mean of the accepted environments' increments computed from the same
  weights (mini-batch NLMS). The loop engine updates one environment after the other
  instead; RLS and Adam on a shared unit keep that loop.

Autoresets are masks: an environment whose episode ended restarts its history (its
weights and learner state stay).
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np

from agents.learners.online import OnlineLearner
from agents.learners.stacked import LearnerStack
from agents.online.score import StackScore
from agents.units.structure import HonuStructure


def can_batch(model: Any, learner: OnlineLearner | None, shared: bool, novelty: Any) -> bool:
    """Whether :class:`BatchedIdentification` runs this configuration (else the loop).

    A model with a :class:`HonuStructure` whose map is linear in real weights, no novelty
    detector, and a learner with a stacked rule (state-free for a shared unit).
    """
    structure = getattr(model, "structure", None)
    if not isinstance(structure, HonuStructure) or novelty is not None:
        return False
    if not structure.basis.linear or np.dtype(structure.dtype).kind != "f":
        return False
    if learner is None:
        return True
    if type(learner).stack_increment is OnlineLearner.stack_increment:
        return False
    return not shared or not learner.stateful


class BatchedIdentification:
    """Predict-then-adapt identification of ``n_streams`` streams in one array each.

    Parameters
    ----------
    model : HONU
        Its channel counts set; a shared unit adapts in place, per-stream units are
        copies whose weights are rows of :attr:`weights`.
    learner : OnlineLearner or None
        See the module docstring.
    n_streams : int
        Sub-environments.
    shared : bool
        One unit for all streams.
    mode : {"static", "dynamic"}
        As :class:`agents.online.engine.OnlineIdentification`.
    """

    def __init__(self, model, learner, n_streams: int, shared: bool, mode: str) -> None:
        self.structure = structure = model.structure
        lags = structure.lags
        self.model, self.learner, self.mode, self.shared = model, learner, mode, shared
        self.lags, self.n = lags, int(n_streams)
        if learner is not None:
            shape = model.parameters.shape
            if learner.shape != shape:
                learner.reset(shape, model.parameters.dtype)
            model.learner = learner
        n_out = model.parameters.shape[0]
        if shared:
            self.units = [model]
            self.weights = model.parameters  # (n_out, l), replaced on each update
        else:
            self.weights = np.repeat(model.parameters[None], self.n, axis=0)  # (N, n_out, l)
            self.units = [copy.deepcopy(model) for _ in range(self.n)]
            for i, unit in enumerate(self.units):
                unit.parameters = self.weights[i]  # a view: the unit reads the stack
        self.stack = None if learner is None else LearnerStack(learner, 1 if shared else self.n)
        self.x = np.zeros((self.n, lags.n))
        self.x[:, 0] = 1.0
        y_end = lags.y_slice.stop
        self.y_buf = self.x[:, 1:y_end].reshape(self.n, lags.ny, lags.n_out)
        self.u_buf = self.x[:, y_end:].reshape(self.n, lags.nu, lags.n_in)
        self.n_y = np.zeros(self.n, dtype=np.int64)
        self.n_u = np.zeros(self.n, dtype=np.int64)
        self.ready = np.zeros(self.n, dtype=bool)
        self.phi = self.yhat = None
        self.score = StackScore(self.n, n_out)
        self.learning = True

    @property
    def n_updates(self) -> np.ndarray:
        """Accepted updates per stream (one count for a shared unit)."""
        return np.zeros(1, dtype=np.int64) if self.stack is None else self.stack.n_updates

    def sync_learners(self) -> None:
        """Write the batched counters and states back to the units' learner objects."""
        if self.stack is not None:
            self.stack.write_back([unit.learner for unit in self.units])

    # -- the stream ------------------------------------------------------------------------
    def restart(self, mask: np.ndarray, y0: np.ndarray) -> None:
        """Restart the histories of the streams ``mask`` from outputs ``y0`` (N, n_out)."""
        self.x[mask, 1:] = 0.0
        self.n_y[mask] = self.n_u[mask] = 0
        self._push_y(mask, self.structure.inward_y(y0))
        self.ready[mask] = False

    def _push_y(self, mask: np.ndarray, z: np.ndarray) -> None:
        if mask.all():  # the common step: shift in place, no gathered copy
            if self.lags.ny:
                self.y_buf[:, 1:] = self.y_buf[:, :-1]
                self.y_buf[:, 0] = z
            self.n_y += 1
            return
        if self.lags.ny:
            rows = self.y_buf[mask]
            rows[:, 1:] = rows[:, :-1]
            rows[:, 0] = z[mask]
            self.y_buf[mask] = rows
        self.n_y[mask] += 1

    def predict(self, u: np.ndarray, active: np.ndarray) -> None:
        """Take the inputs ``u`` (N, n_in) of the ``active`` streams; predict their outputs."""
        lags = self.lags
        z = self.structure.inward_u(u)
        if lags.nu:
            self.u_buf[:, 1:] = self.u_buf[:, :-1]
            self.u_buf[:, 0] = z
        self.n_u += 1
        self.ready = active & (self.n_y >= lags.ny) & (self.n_u >= lags.nu)
        with np.errstate(over="ignore", invalid="ignore"):  # diverged streams overflow
            self.phi = self.structure.basis.features(self.x)  # (N, l); unready rows unused
            if self.shared:
                self.yhat = self.phi @ self.weights.T
            else:
                self.yhat = np.einsum("nol,nl->no", self.weights, self.phi)

    def observe(self, y: np.ndarray, active: np.ndarray) -> dict[str, np.ndarray]:
        """Take the measured ``y`` (N, n_out): score, adapt, and move the histories on."""
        # a diverging stream overflows: reported in "diverged", not warned
        with np.errstate(over="ignore", invalid="ignore"):
            return self._observe(y, active)

    def _observe(self, y: np.ndarray, active: np.ndarray) -> dict[str, np.ndarray]:
        ready = self.ready
        z = self.structure.inward_y(y)
        refused = np.zeros(self.n, dtype=bool)
        if self.learning and self.stack is not None and ready.any():
            refused = self._adapt(z - self.yhat, ready)
        prediction = self.structure.outward(self.yhat)
        every = bool(ready.all())
        if not every:
            prediction = np.where(ready[:, None], prediction, np.nan)
        error = y - prediction
        nrmse = self.score.add(error, y, ready)
        # static: the measurement enters the history; dynamic: the prediction, once ready
        if self.mode == "static":
            self._push_y(active, z)
        else:
            self._push_y(active, self.yhat if every else np.where(ready[:, None], self.yhat, z))
        finite = np.isfinite(prediction).all(axis=1)
        counts = self.n_updates if not self.shared else np.repeat(self.n_updates, self.n)
        return {
            "ready": ready.copy(),
            "prediction": prediction,
            "error": error,
            "nrmse": nrmse,
            "n_updates": counts.copy(),
            "refused": refused,
            "diverged": ready & (refused | ~finite),
            "novelty": np.zeros(self.n),
            "novel": np.zeros(self.n, dtype=bool),
        }

    def _adapt(self, e: np.ndarray, ready: np.ndarray) -> np.ndarray:
        """One update per ready stream (or one shared); return the refused streams."""
        every = bool(ready.all())  # the common step: slices, no gathered copies
        idx = None if every else np.flatnonzero(ready)
        sel = slice(None) if every else idx
        p, e = self.phi[sel], e[sel]
        if self.shared:
            self.weights, ok = self.stack.update_shared(self.weights, p, e)
            self.model.parameters = self.weights
        else:
            ok = self.stack.update(self.weights, p, e, idx)
        refused = np.zeros(self.n, dtype=bool)
        if not ok.all():
            refused[np.arange(self.n)[sel][~ok]] = True
        return refused
