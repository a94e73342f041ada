"""Online identification of N streams as one numpy computation per step.

The vector identifier's engine for a HONU (an output map linear in its parameters, real
weights) adapted by GD, NGD, RLS or Adam: the regressors of all sub-environments are one
array ``X`` (N, n), their features one ``Phi`` (N, l), and

- **per-environment units** (``shared=False``) are one stack of weights ``W`` (N, n_out, l)
  with the learners' rules batched: the prediction ``yhat_io = W_io . phi_i``; NGD
  ``dW_io = mu e_io phi_i / (1 + ||phi_i||^2)``; GD without the normalization; Adam
  with per-environment moments; RLS with one covariance per environment and output,
  ``R_io <- (R_io - R_io phi_i phi_i^T R_io / (lam + phi_i^T R_io phi_i)) / lam`` (the
  trace bound of :class:`agents.RLS` included). Each environment's update passes the
  guard of :meth:`agents.learners.online.OnlineLearner.update` on its own sample, so
  the result equals N single identifiers (to rounding: the sums run in another order).
- **a shared unit** (``shared=True``, GD and NGD) takes one update per step, the mean of
  the accepted environments' increments computed from the same weights:
  ``dW = (1 / N_accepted) sum_i dW_i`` (mini-batch NLMS). The loop engine updates
  one environment after the other instead; RLS and Adam on a shared unit keep that loop.

Autoresets are masks: an environment whose episode ended restarts its history (its
weights and learner state stay).
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np

from agents.learners.online import GD, NGD, RLS, Adam, OnlineLearner

_BATCHED = (GD, NGD, RLS, Adam)


def can_batch(model: Any, learner: OnlineLearner | None, shared: bool, novelty: Any) -> bool:
    """Whether :class:`BatchedIdentification` runs this configuration (else the loop)."""
    from agents.units.honu import HONU

    if not isinstance(model, HONU) or novelty is not None:
        return False
    if not model.basis.linear or np.dtype(model.dtype).kind != "f":
        return False
    if learner is None:
        return True
    if type(learner) not in _BATCHED:
        return False
    return not shared or type(learner) in (GD, NGD)


class BatchedIdentification:
    """Predict-then-adapt identification of ``n_streams`` streams in one array each.

    Parameters
    ----------
    model : HONU
        Its channel counts set; a shared unit adapts in place, per-stream units are
        copies whose weights are rows of :attr:`weights`.
    learner : GD, NGD, RLS, Adam or None
        See the module docstring.
    n_streams : int
        Sub-environments.
    shared : bool
        One unit for all streams.
    mode : {"static", "dynamic"}
        As :class:`agents.online.engine.OnlineIdentification`.
    """

    def __init__(self, model, learner, n_streams: int, shared: bool, mode: str) -> None:
        lags = model.lags
        self.model, self.learner, self.mode, self.shared = model, learner, mode, shared
        self.lags, self.n = lags, int(n_streams)
        if learner is not None:
            shape = model.parameters.shape
            if learner.shape != shape:
                learner.reset(shape, model.parameters.dtype)
            model.learner = learner
        n_out, n_w = model.parameters.shape
        if shared:
            self.units = [model]
            self.weights = model.parameters  # (n_out, l), replaced on each update
        else:
            self.weights = np.repeat(model.parameters[None], self.n, axis=0)  # (N, n_out, l)
            self.units = [copy.deepcopy(model) for _ in range(self.n)]
            for i, unit in enumerate(self.units):
                unit._weights = self.weights[i]  # a view: the unit reads the stack
        self._init_learner_state(n_out, n_w)
        self.x = np.zeros((self.n, lags.n))
        self.x[:, 0] = 1.0
        y_end = lags.y_slice.stop
        self.y_buf = self.x[:, 1:y_end].reshape(self.n, lags.ny, lags.n_out)
        self.u_buf = self.x[:, y_end:].reshape(self.n, lags.nu, lags.n_in)
        self.n_y = np.zeros(self.n, dtype=np.int64)
        self.n_u = np.zeros(self.n, dtype=np.int64)
        self.ready = np.zeros(self.n, dtype=bool)
        self.phi = self.yhat = None
        # the score: exponentially weighted NRMSE over about `window` samples, per stream
        self.window = 1000
        self.count = np.zeros(self.n)
        self.e2 = np.zeros((self.n, n_out))
        self.mean = np.zeros((self.n, n_out))
        self.var = np.zeros((self.n, n_out))
        self.learning = True

    # -- learner state -------------------------------------------------------------------
    def _init_learner_state(self, n_out: int, n_w: int) -> None:
        lrn, k = self.learner, 1 if self.shared else self.n
        self.n_updates = np.zeros(k, dtype=np.int64)
        self.n_refused = np.zeros(k, dtype=np.int64)
        self.err_scale = np.zeros(k)
        if lrn is None:
            return
        self.n_updates[:], self.n_refused[:] = lrn.n_updates, lrn.n_refused
        self.err_scale[:] = lrn.err_scale
        if isinstance(lrn, RLS):
            self.cov = np.repeat(lrn.covariance()[None], k, axis=0)  # (k, n_out, l, l)
        elif isinstance(lrn, Adam):
            st = lrn.state
            self.m = np.repeat(st["m"][None], k, axis=0)
            self.v = np.repeat(st["v"][None], k, axis=0)
            self.t = np.full(k, float(st["t"]))

    def sync_learners(self) -> None:
        """Write the batched counters and states back to the units' learner objects."""
        if self.learner is None:
            return
        for i, unit in enumerate(self.units):
            lrn = unit.learner
            lrn.n_updates, lrn.n_refused = int(self.n_updates[i]), int(self.n_refused[i])
            lrn.err_scale = float(self.err_scale[i])
            if isinstance(lrn, RLS):
                lrn.state = {
                    "unscaled_covariance": self.cov[i].copy(),
                    "scale": np.ones(self.cov.shape[1]),
                }
            elif isinstance(lrn, Adam):
                lrn.state = {"m": self.m[i].copy(), "v": self.v[i].copy(), "t": self.t[i]}

    # -- the stream ------------------------------------------------------------------------
    def restart(self, mask: np.ndarray, y0: np.ndarray) -> None:
        """Restart the histories of the streams ``mask`` from outputs ``y0`` (N, n_out)."""
        self.x[mask, 1:] = 0.0
        self.n_y[mask] = self.n_u[mask] = 0
        self._push_y(mask, self.model._scale_y(y0) if self.model.scaling else y0)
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
        model, lags = self.model, self.lags
        z = model._scale_u(u) if model.scaling else u
        if lags.nu:
            self.u_buf[:, 1:] = self.u_buf[:, :-1]
            self.u_buf[:, 0] = z
        self.n_u += 1
        self.ready = active & (self.n_y >= lags.ny) & (self.n_u >= lags.nu)
        with np.errstate(over="ignore", invalid="ignore"):  # diverged streams overflow
            self.phi = model.basis.features(self.x)  # (N, l); rows not ready are unused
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
        model, ready = self.model, self.ready
        z = model._scale_y(y) if model.scaling else y
        refused = np.zeros(self.n, dtype=bool)
        if self.learning and self.learner is not None and ready.any():
            refused = self._adapt(z - self.yhat, ready)
        prediction = model._outward(self.yhat) if model.scaling else self.yhat
        every = bool(ready.all())
        if not every:
            prediction = np.where(ready[:, None], prediction, np.nan)
        error = y - prediction
        nrmse = self._score(error, y, ready)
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

    def _score(self, e: np.ndarray, y: np.ndarray, ready: np.ndarray) -> np.ndarray:
        """:class:`agents.online.engine._Score` of every stream at once (NaN if not ready)."""
        self.count[ready] += 1
        a = np.maximum(1.0 / np.maximum(self.count, 1.0), 1.0 / self.window)[:, None]
        if ready.all() and self.count[0] > 1 and (self.count == self.count[0]).all():
            # the common step: every stream scored before, in step (no masks)
            m = np.abs(e)
            delta = y - self.mean
            self.e2 = (1 - a) * self.e2 + a * (m * m)
            self.mean = self.mean + a * delta
            self.var = (1 - a) * (self.var + a * (delta * delta))
            std = np.sqrt(self.var)
            return np.max(np.sqrt(self.e2) / np.where(std > 0, std, 1.0), axis=1)
        first = (self.count == 1)[:, None]
        m = np.abs(np.where(ready[:, None], e, 0.0))
        e2 = m * m
        delta = y - self.mean
        r = ready[:, None]
        self.e2 = np.where(r, np.where(first, e2, (1 - a) * self.e2 + a * e2), self.e2)
        d2 = delta * delta
        self.var = np.where(r, np.where(first, 0.0, (1 - a) * (self.var + a * d2)), self.var)
        self.mean = np.where(r, np.where(first, y, self.mean + a * delta), self.mean)
        std = np.sqrt(self.var)
        nrmse = np.max(np.sqrt(self.e2) / np.where(std > 0, std, 1.0), axis=1)
        return np.where(ready, nrmse, np.nan)

    # -- the learners, batched ---------------------------------------------------------------
    def _adapt(self, e: np.ndarray, ready: np.ndarray) -> np.ndarray:
        """One update per ready stream (or one shared); return the refused streams."""
        lrn, phi = self.learner, self.phi
        every = bool(ready.all())  # the common step: slices, no gathered copies
        idx = np.arange(self.n) if every else np.flatnonzero(ready)
        sel = slice(None) if every else idx
        p, e = phi[sel], e[sel]  # (m, l), (m, n_out)
        commit = None
        if isinstance(lrn, (GD, NGD)):
            norm2 = np.einsum("ml,ml->m", p, p)[:, None]
            # NGD: dw = mu e phi / (1 + ||phi||^2); GD: dw = mu e phi
            g = lrn.mu * e / (1.0 + norm2) if isinstance(lrn, NGD) else lrn.mu * e
            change = g * norm2  # dw . phi
            dw = g[:, :, None] * p[:, None, :]  # (m, n_out, l)
            # sum of the new weights: sum W + g sum(phi) (no (m, n_out, l) temporary)
            base_sum = self.weights.sum() if self.shared else self.weights[sel].sum(axis=(1, 2))
            total = base_sum + g.sum(axis=1) * p.sum(axis=1)
        else:
            dw, change, commit = (self._rls if isinstance(lrn, RLS) else self._adam)(idx, p, e)
            base = self.weights if self.shared else self.weights[sel]
            total = np.sum(base + dw, axis=(-2, -1))
        # the guard of OnlineLearner.update, per stream (descent learners: no overshoot)
        size = np.max(np.abs(e), axis=1)
        e_post = np.max(np.abs(e - change), axis=1)
        if lrn.descends:
            bound = size
        else:
            owner = np.zeros(idx.size, dtype=np.intp) if self.shared else idx
            bound = lrn.explode * (size + self.err_scale[owner])
        ok = (e_post <= bound * (1.0 + 1e-9) + 1e-12) & (np.abs(total) < 1e100)
        every_ok = bool(ok.all())
        if self.shared:
            # the running error scale as if the samples came one after the other:
            # s_m = 0.99^m s_0 + sum_j 0.01 0.99^(m-1-j) size_j
            sizes = size[size == size]
            decay = 0.99 ** np.arange(sizes.size - 1, -1, -1)
            self.err_scale[0] = 0.99**sizes.size * self.err_scale[0] + 0.01 * decay @ sizes
            if ok.any():
                self.weights = self.weights + (dw if every_ok else dw[ok]).mean(axis=0)
                self.model._weights = self.weights
            self.n_updates[0] += int(ok.sum())
            self.n_refused[0] += idx.size - int(ok.sum())
        else:
            sc = self.err_scale[sel]
            self.err_scale[sel] = np.where(size == size, sc + 0.01 * (size - sc), sc)
            if every_ok:
                self.weights[sel] += dw
                self.n_updates[sel] += 1
            else:
                good = idx[ok]
                self.weights[good] += dw[ok]
                self.n_updates[good] += 1
                self.n_refused[idx[~ok]] += 1
            if commit is not None:
                commit(ok)
        refused = np.zeros(self.n, dtype=bool)
        if not every_ok:
            refused[idx[~ok]] = True
        return refused

    def _rls(self, idx, p, e):
        lrn = self.learner
        R = self.cov[idx]  # noqa: N806 - (m, n_out, l, l)
        rc = np.einsum("mokl,ml->mok", R, p)  # R phi (R symmetric)
        denom = lrn.lam + np.einsum("mok,mk->mo", rc, p)
        dw = rc / denom[:, :, None] * e[:, :, None]
        change = np.einsum("mok,mk->mo", dw, p)

        def commit(ok: np.ndarray) -> None:
            rows = idx[ok]
            r, d = rc[ok], denom[ok]
            new = self.cov[rows] - np.einsum("mok,mol->mokl", r, r) / d[:, :, None, None]
            if lrn.lam < 1.0:  # forget, keeping trace(R) <= the bound (RLS's wind-up cap)
                n_w = new.shape[-1]
                bound = n_w / lrn.delta if lrn.max_trace is None else lrn.max_trace
                trace = np.einsum("mokk->mo", new)
                grow = np.minimum(1.0 / lrn.lam, bound / np.maximum(trace, 1e-300))
                new *= np.maximum(grow, 1.0)[:, :, None, None]
            self.cov[rows] = new

        return dw, change, commit

    def _adam(self, idx, p, e):
        lrn = self.learner
        g = -e[:, :, None] * p[:, None, :]
        t = self.t[idx] + 1
        m = lrn.beta1 * self.m[idx] + (1 - lrn.beta1) * g
        v = lrn.beta2 * self.v[idx] + (1 - lrn.beta2) * g**2
        m_hat = m / (1 - lrn.beta1**t)[:, None, None]
        v_hat = v / (1 - lrn.beta2**t)[:, None, None]
        dw = -lrn.alpha * m_hat / (np.sqrt(v_hat) + lrn.eps)
        change = np.einsum("mol,ml->mo", dw, p)

        def commit(ok: np.ndarray) -> None:
            rows = idx[ok]
            self.m[rows], self.v[rows], self.t[rows] = m[ok], v[ok], t[ok]

        return dw, change, commit
