"""Online (sample-by-sample) learners: GD, NGD, RLS, Adam (docs/equations.md section 2).

Each learner states its rule once, on a *stack* of ``m`` streams:
:meth:`OnlineLearner.stack_increment` takes the directions ``C`` (m, n_out, l) and errors
``E`` (m, n_out) with each stream's state and returns the increments, the change
``dw . c`` each makes to its prediction, and the next states, changing nothing. The
vector identifier runs that rule on all its sub-environments at once
(:class:`agents.learners.stacked.LearnerStack`); :meth:`OnlineLearner.update`, the path
of one stream, is the same rule on ``m = 1`` or a specialization of it that the tests
hold against it. The divergence guard (:func:`accepted`) and the error scale it follows
(:func:`tracked`) are written once, for floats and for stacks.

Shapes: a unit has ``n_out`` outputs, each with ``l`` weights, ``W`` (n_out, l). Each
update takes ``C`` (n_out, l), the direction ``dy_o / dw_o`` of each output (``col^r(x_k)``
for a static unit, the same row for every output), and the errors ``e`` (n_out,),
``e = y_r - y``. A model with one shared parameter row (``W`` (1, l)) may give several
equations at once, ``C`` (n_eq, l) and ``e`` (n_eq,) (the joints of a mechanism share its
inertia): GD, NGD and Adam then take the summed gradient ``sum_i e_i c_i``, and RLS the
equations one after the other (the vector-measurement RLS, forgetting once a step).
Complex weights follow Wirtinger calculus: the descent direction of
``|e|^2`` along ``conj(w)`` is ``e conj(c)``; for real arrays ``conj`` changes nothing.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.linalg.blas

from agents.core.checks import check_array, check_positive
from agents.core.threads import one_blas_thread
from agents.learners import kernels


def accepted(size, e_post, total, err_scale, descends: bool, explode: float):
    """The divergence guard of one update, on floats or on arrays of streams.

    ``|e_post| <= explode (|e| + mean |e|)``; a descent step (GD, NGD, RLS) must not
    overshoot either, ``|e_post| <= |e|``; and the weights' sum ``total`` stays below
    1e100 (a sum below it means every weight is finite: NaN and inf fail the comparison).
    """
    bound = size if descends else explode * (size + err_scale)
    return (e_post <= bound * (1.0 + 1e-9) + 1e-12) & (abs(total) < 1e100)


def tracked(err_scale, size):
    """The guard's running error scale: ``s + 0.01 (|e| - s)``, a NaN ``|e|`` skipped."""
    if isinstance(size, np.ndarray):
        return np.where(size == size, err_scale + 0.01 * (size - err_scale), err_scale)
    return err_scale + 0.01 * (size - err_scale) if size == size else err_scale


def _conj(a: np.ndarray) -> np.ndarray:
    """Complex conjugate; a real array is returned as it is (no copy)."""
    return np.conj(a) if np.iscomplexobj(a) else a


class OnlineLearner:
    """Base of the online learners: state, divergence guard, bookkeeping.

    Subclasses override :meth:`stack_increment` (the rule, on a stack of streams) and
    :meth:`_increment` (the rule on one stream: :meth:`stack_increment` on ``m = 1`` or a
    specialization of it). ``_increment`` returns the increment ``dw`` and the learner's
    next state, or a callable that commits it (so a refused update changes no state).
    ``state`` holds the learner's arrays (RLS covariance, Adam moments), created by
    :meth:`reset` and saved with the unit.

    Parameters
    ----------
    explode : float
        An update is refused when it makes a weight non-finite (or above 1e100) or when
        the a-posteriori error ``e - dw . c`` exceeds ``explode`` times the error's
        scale, ``|e|`` plus its running mean ``err_scale`` (so that small steps on an
        already small error pass); for the descent learners (GD, NGD, RLS) also when it
        exceeds ``|e|`` itself (an overshooting step: the step size is too large). The
        last good weights and state are kept and ``n_refused`` counts it
        (:func:`accepted`).
    """

    descends = False  # whether each step must lower the sample's a-posteriori error
    stateful = True  # keeps a state per stream (RLS covariance, Adam moments)
    setting = "its step size"  # the hyperparameter to change when the fit fails

    def __init__(self, explode: float = 10.0) -> None:
        self.explode = check_positive("explode", explode)
        self.state: dict[str, np.ndarray] = {}
        self.shape: tuple[int, int] | None = None  # the weights' shape since reset
        self.err_scale = 0.0  # running mean of |e|, the guard's absolute floor
        self.n_updates = 0
        self.n_refused = 0

    def hyperparameters(self) -> dict[str, Any]:
        """The constructor arguments, for saving."""
        return {"explode": self.explode}

    def reset(self, shape: tuple[int, int], dtype: Any = np.float64) -> None:
        """Create the state for weights of ``shape`` (n_out, l) and zero the counters."""
        self.shape = (int(shape[0]), int(shape[1]))
        self.state = self._initial_state(self.shape, np.dtype(dtype))
        self.err_scale = 0.0
        self.n_updates = 0
        self.n_refused = 0

    def restore_state(self, state: dict[str, np.ndarray], shape: tuple[int, int], dtype) -> None:
        """Take a saved ``state`` for weights of ``shape``; a wrong or non-finite one raises.

        Raises ``ValueError`` naming the array (a damaged file must not become a learner
        that diverges at its first update).
        """
        expected = self._initial_state((int(shape[0]), int(shape[1])), np.dtype(dtype))
        restored = {}
        for key, like in expected.items():
            if key not in state:
                raise ValueError(f"learner state {key} is missing")
            name = f"learner state {key}"
            restored[key] = check_array(name, state[key], like.shape, like.dtype).copy()
        if "scale" in restored and np.any(restored["scale"] <= 0):
            raise ValueError("learner state scale must be positive")
        self.shape = (int(shape[0]), int(shape[1]))
        self.state = restored

    def _initial_state(self, shape: tuple[int, int], dtype: np.dtype) -> dict[str, np.ndarray]:
        return {}

    # -- the rule on a stack of streams ---------------------------------------------------
    def stack_state(self, k: int) -> dict[str, np.ndarray]:
        """The state repeated for ``k`` streams, as :meth:`stack_increment` takes it."""
        return {key: np.repeat(np.asarray(v)[None], k, axis=0) for key, v in self.state.items()}

    def take_state(self, stacked: dict[str, np.ndarray], i: int) -> None:
        """Set this learner's state to stream ``i`` of a stacked state."""
        self.state = {key: v[i].copy() for key, v in stacked.items()}

    def stack_increment(self, state: dict[str, np.ndarray], C: np.ndarray, E: np.ndarray):  # noqa: N803
        """The rule on ``m`` streams: ``(dW, change, next_state)``, nothing changed.

        ``C`` (m, n_out, l) directions (or (m, 1, l): one direction for every output, a
        HONU's ``col^r(x)``), ``E`` (m, n_out) errors, ``state`` the streams' stacked
        state (:meth:`stack_state` rows). ``dW`` (m, n_out, l), ``change`` (m, n_out) the
        prediction's change ``dw . c``, ``next_state`` the stacked next state.
        """
        raise NotImplementedError

    # -- one stream ------------------------------------------------------------------------
    def _increment(self, C: np.ndarray, e: np.ndarray):  # noqa: N803
        """Return ``(dw, next_state)``; ``next_state`` a dict or a zero-argument commit."""
        dw, _, nxt = self.stack_increment(self.stack_state(1), C[None], e[None])
        return dw[0], {key: v[0] for key, v in nxt.items()}

    def _shared_increment(self, C: np.ndarray, e: np.ndarray):  # noqa: N803
        """``_increment`` of several equations on one row: the summed gradient's direction.

        ``sum_i e_i conj(c_i)`` is the gradient of ``1/2 sum_i |e_i|^2``; a learner whose
        update is not a gradient step (RLS) overrides this.
        """
        g = (e[:, None] * _conj(C)).sum(axis=0)  # sum_i e_i conj(c_i)
        return self._increment(_conj(g)[None, :], np.ones(1))  # one equation, e c = g

    def update(self, W: np.ndarray, C: np.ndarray, e: np.ndarray) -> tuple[np.ndarray, bool]:  # noqa: N803
        """Return the adapted weights and whether the update was accepted.

        ``W`` is not modified; on refusal the same ``W`` is returned and the state kept.
        """
        # no np.errstate here (1 us of a 10 us update): the fits run their passes inside
        # one; an overflow gives inf or NaN, which the guard refuses
        shared = W.shape[0] == 1 and C.shape[0] > 1  # one row, several equations
        dw, next_state = self._shared_increment(C, e) if shared else self._increment(C, e)
        w_new = W + dw
        if shared:  # the equations' norm: RLS lowers it, not each equation's error
            size = float(np.linalg.norm(e))
            e_post = float(np.linalg.norm(e - C @ dw[0]))
        elif len(e) == 1:  # the common single-output unit: Python scalars are cheaper
            e0 = e.item()
            size = abs(e0)
            # vdot flattens (one row) and conjugates dw: dw . c for real, conj(dw) . c else
            e_post = abs(e0 - (np.vdot(dw, C) if dw.dtype.kind == "f" else dw[0] @ C[0]))
        else:
            size = float(np.max(np.abs(e)))
            e_post = float(np.max(np.abs(e - np.einsum("ij,ij->i", dw, C))))
        return self._commit(W, w_new, size, e_post, next_state)

    def _commit(self, W, w_new, size, e_post, next_state, total=None):  # noqa: N803
        """The guard on one stream's update; the new weights and state if it passes."""
        if total is None:
            total = w_new.sum().item()
        ok = accepted(size, e_post, total, self.err_scale, self.descends, self.explode)
        self.err_scale = tracked(self.err_scale, size)
        if not ok:
            self.n_refused += 1
            return W, False
        if callable(next_state):
            next_state()
        else:
            self.state = next_state
        self.n_updates += 1
        return w_new, True


class GD(OnlineLearner):
    """Gradient descent, thesis eq 43: ``dw = mu e conj(c)``.

    Each accepted step lowers the sample's a-posteriori error (else it is refused).

    Parameters
    ----------
    mu : float
        Step size (learning rate).
    explode : float
        The guard's factor (:class:`OnlineLearner`): a step whose a-posteriori error
        passes ``explode`` times the error's scale is refused.
    """

    descends = True
    stateful = False

    def __init__(self, mu: float = 0.01, explode: float = 10.0) -> None:
        super().__init__(explode)
        self.mu = check_positive("mu", mu)
        self.setting = f"mu (now {self.mu:g}): lower it"

    def hyperparameters(self) -> dict[str, Any]:
        """The constructor arguments, for saving."""
        return {"mu": self.mu, **super().hyperparameters()}

    def gain(self, e, norm2):
        """The step along ``conj(c)``: ``mu e`` (floats or arrays; ``norm2 = ||c||^2``)."""
        return self.mu * e

    def stack_increment(self, state, C, E):  # noqa: N803
        """``dw = gain(e, ||c||^2) conj(c)``; the prediction changes by ``gain ||c||^2``."""
        cc = _conj(C)
        norm2 = (C * cc).real.sum(axis=-1)  # (m, n_out) or (m, 1)
        g = self.gain(E, norm2)
        return g[:, :, None] * cc, g * norm2, state

    def _shared_increment(self, C, e):  # noqa: N803
        # dw = gain(1, sum_i ||c_i||^2) sum_i e_i conj(c_i)
        g = (e[:, None] * _conj(C)).sum(axis=0)
        return (self.gain(1.0, float(np.sum(np.abs(C) ** 2))) * g)[None, :], self.state

    normalized = False  # NGD: the step divided by 1 + ||c||^2

    def update(self, W, C, e):  # noqa: N803
        """:meth:`OnlineLearner.update`; one real output in one compiled call.

        ``dw = g c`` with ``g = gain(e, ||c||^2)``, so ``dw . c = g ||c||^2``
        (:func:`agents.learners.kernels.descent_step`: the NGD update on 286 weights
        10.3 -> 5.5 us, beside padasip's ``FilterNLMS`` at 4.7, measured side by side).
        """
        if len(e) != 1 or C.shape[0] != 1 or W.dtype.kind != "f" or C.dtype.kind != "f":
            return super().update(W, C, e)
        e0 = e.item()
        w_new, e_post, total = kernels.descent_step(W, C[0], e0, self.mu, self.normalized)
        return self._commit(W, w_new, abs(e0), abs(e_post), self.state, total)


class NGD(GD):
    """Normalized gradient descent, thesis eq 44: ``dw = mu / (1 + ||c||^2) e conj(c)``.

    The normalization makes the step independent of the regressor's magnitude; with
    ``0 < mu < 2`` the a-posteriori error of a static unit shrinks.

    Parameters
    ----------
    mu : float
        Step size in (0, 2).
    explode : float
        The guard's factor (:class:`OnlineLearner`): a step whose a-posteriori error
        passes ``explode`` times the error's scale is refused.
    """

    normalized = True

    def __init__(self, mu: float = 0.5, explode: float = 10.0) -> None:
        super().__init__(mu, explode)

    def gain(self, e, norm2):
        """The step along ``conj(c)``: ``mu e / (1 + ||c||^2)`` (floats or arrays)."""
        return self.mu * e / (1.0 + norm2)


class RLS(OnlineLearner):
    """Recursive least squares with forgetting, thesis eq 46-48 (``lam`` per the erratum).

    ``R_0 = I / delta``; with ``c = col^r(x_k)`` and ``R`` Hermitian:
    ``R_k = (R - R c* c^T R / (lam + c^T R c*)) / lam``, ``dw = R_k c* e``.

    Implementation: ``R = scale * S``; the division by lam only changes the scalar
    ``scale`` (a full pass over R would cost more than the update). Real weights: S is
    kept symmetric in both triangles and both passes over it are compiled loops
    (:mod:`agents.learners.kernels`, no BLAS threads to pin); complex weights: the
    rank-one update runs in BLAS (``her``) on the upper triangle of S, one thread. ``state``
    holds ``S`` as ``unscaled_covariance`` (its upper triangle is what is read) and
    ``scale``; read R with :meth:`covariance`. One R per output.

    Forgetting without excitation makes ``R`` grow as ``lam^-k`` (covariance wind-up):
    after a quiet stretch it overflows and learning never resumes. The trace of ``R`` is
    therefore bounded by ``max_trace`` (default ``trace(R_0) = l / delta``, the prior's
    uncertainty): the division by ``lam`` is cut to what keeps the trace at the bound.
    This is the trace-limited forgetting of Åström and Wittenmark (Adaptive Control,
    2nd ed., 1995, section 11.2: "keep the trace of P bounded"); with excitation the
    trace stays far below the bound and RLS is unchanged.

    Parameters
    ----------
    lam : float
        Forgetting factor in (0, 1]; 1 keeps all the past (the least-squares solution).
    delta : float
        Small positive number; ``R_0 = I / delta`` (a weak prior on zero weights).
    explode : float
        The guard's factor (:class:`OnlineLearner`): a step whose a-posteriori error
        passes ``explode`` times the error's scale is refused.
    max_trace : float, optional
        The bound on ``trace(R)`` of each output (None: ``l / delta``).
    """

    descends = True

    def __init__(
        self,
        lam: float = 1.0,
        delta: float = 1e-3,
        explode: float = 10.0,
        max_trace: float | None = None,
    ) -> None:
        super().__init__(explode)
        self.lam = check_positive("lam", lam, upper=1.0)
        self.delta = check_positive("delta", delta)
        self.max_trace = None if max_trace is None else check_positive("max_trace", max_trace)
        self.setting = f"lam (now {self.lam:g}): raise it toward 1, or delta (now {self.delta:g})"

    def hyperparameters(self) -> dict[str, Any]:
        """The constructor arguments, for saving."""
        return {
            "lam": self.lam,
            "delta": self.delta,
            "max_trace": self.max_trace,
            **super().hyperparameters(),
        }

    def _initial_state(self, shape, dtype):
        n_out, n_w = shape
        s = np.zeros((n_out, n_w, n_w), dtype=dtype)
        s[:, np.arange(n_w), np.arange(n_w)] = 1.0
        return {"unscaled_covariance": s, "scale": np.full(n_out, 1.0 / self.delta)}

    def restore_state(self, state, shape, dtype) -> None:
        """:meth:`OnlineLearner.restore_state`; a real S mirrored from its upper triangle.

        The compiled real update reads both triangles (a file may hold the upper only).
        """
        super().restore_state(state, shape, dtype)
        s = self.state["unscaled_covariance"]
        if np.iscomplexobj(s):
            return  # BLAS reads the upper triangle only
        upper = np.triu(s)
        s[...] = upper + np.conj(np.swapaxes(np.triu(upper, 1), 1, 2))

    def forgetting(self, trace, n_w: int):
        """The factor R of ``n_w`` weights grows by: ``1 / lam``, cut so trace(R) <= the bound."""
        bound = n_w / self.delta if self.max_trace is None else self.max_trace
        if isinstance(trace, float):  # one stream's update: builtins, not three ufunc calls
            return max(min(1.0 / self.lam, bound / max(trace, 1e-300)), 1.0)
        return np.maximum(np.minimum(1.0 / self.lam, bound / np.maximum(trace, 1e-300)), 1.0)

    def stack_state(self, k):
        """The full covariance R of every output, repeated: ``{"covariance": (k, n_out, l, l)}``."""
        return {"covariance": np.repeat(self.covariance()[None], k, axis=0)}

    def take_state(self, stacked, i):
        """Set the state to stream ``i``'s covariance (``scale`` 1)."""
        cov = stacked["covariance"][i]
        self.state = {"unscaled_covariance": cov.copy(), "scale": np.ones(cov.shape[0])}

    def stack_increment(self, state, C, E):  # noqa: N803
        """``dw = R c* e / (lam + c^T R c*)``, ``R <- (R - R c* c^T R / (lam + ...)) / lam``."""
        R = state["covariance"]  # noqa: N806 - (m, n_out, l, l)
        C = np.broadcast_to(C, R.shape[:-1])  # noqa: N806
        rc = np.einsum("mokl,mol->mok", R, _conj(C))
        denom = self.lam + np.einsum("mok,mok->mo", C, rc).real
        dw = rc / denom[:, :, None] * E[:, :, None]
        change = np.einsum("mok,mok->mo", dw, C)
        new = R - np.einsum("mok,mol->mokl", rc, _conj(rc)) / denom[:, :, None, None]
        if self.lam < 1.0:
            new *= self.forgetting(np.einsum("mokk->mo", new).real, C.shape[-1])[:, :, None, None]
        return dw, change, {"covariance": new}

    def update(self, W: np.ndarray, C: np.ndarray, e: np.ndarray) -> tuple[np.ndarray, bool]:  # noqa: N803
        """:meth:`OnlineLearner.update`; complex weights with BLAS on one thread.

        Two BLAS threads on a rank-one update of a few hundred weights wait on each other
        when the cores are shared (286 weights: 36 us idle, 75 us beside a busy core,
        42 us on one thread); above 1000 weights the threads stay. Real weights call no
        BLAS (:mod:`agents.learners.kernels`): nothing to pin.
        """
        if W.dtype.kind == "f":
            return super().update(W, C, e)
        with one_blas_thread(C.shape[-1] <= 1000, which="scipy"):
            return super().update(W, C, e)

    def covariance(self) -> np.ndarray:
        """The full Hermitian ``R`` of every output, shape (n_out, l, l)."""
        upper = np.triu(self.state["unscaled_covariance"])
        full = upper + np.conj(np.swapaxes(np.triu(upper, 1), 1, 2))
        return full * self.state["scale"][:, None, None]

    def _increment(self, C, e):  # noqa: N803
        S, scale = self.state["unscaled_covariance"], self.state["scale"]  # noqa: N806
        if np.iscomplexobj(S):
            return self._complex_increment(C, e, S, scale)
        C = np.ascontiguousarray(C, dtype=S.dtype)  # noqa: N806
        n_out = len(e)
        rc = np.empty_like(C)  # S c of each output
        quad = np.array([kernels.rls_gain(S[o], C[o], rc[o]) for o in range(n_out)])
        denom = self.lam + scale * quad  # lam + c^T R c
        dw = (scale * e / denom)[:, None] * rc  # dw = R c e / denom

        def commit() -> None:
            # R <- (R - (R c)(R c)^T / denom) / lam, as S -= scale (S c)(S c)^T / denom
            for o in range(n_out):
                trace = kernels.rls_downdate(S[o], rc[o], scale[o] / denom[o])
                if self.lam < 1.0:  # forget, but keep trace(R) <= the bound (no wind-up)
                    scale[o] *= self.forgetting(scale[o] * trace, S.shape[-1])
                if scale[o] > 1e100:  # fold the scale back before overflow
                    S[o] *= scale[o]
                    scale[o] = 1.0

        return dw, commit

    def _complex_increment(self, C, e, S, scale):  # noqa: N803
        """Complex weights: BLAS ``hemv``/``her`` on the upper triangle of each S."""
        hemv, her = scipy.linalg.blas.zhemv, scipy.linalg.blas.zher
        n_out = len(e)
        # S is C-ordered: S^T is the Fortran array BLAS works on, and the upper triangle of
        # S is the lower triangle of S^T. S^T = conj(S), so S c* = conj(S^T c).
        rc = np.empty_like(C, dtype=np.result_type(S, C))
        for o in range(n_out):
            rc[o] = scale[o] * _conj(hemv(1.0, S[o].T, C[o], lower=1))  # R c*
        denom = self.lam + np.einsum("ij,ij->i", C, rc).real  # lam + c^T R c*
        dw = (rc / denom[:, None]) * e[:, None]  # dw = R_k c* e = R c* e / denom

        def commit() -> None:
            for o in range(n_out):
                # R <- (R - (R c*)(R c*)^H / denom) / lam, as S -= ... / scale, scale /= lam
                her(-1.0 / (denom[o] * scale[o]), _conj(rc[o]), lower=1, a=S[o].T, overwrite_a=1)
            if self.lam < 1.0:  # forget, but keep trace(R) <= the bound (no wind-up)
                scale[:] *= self.forgetting(scale * np.einsum("ijj->i", S).real, S.shape[-1])
            for o in np.flatnonzero(scale > 1e100):  # fold the scale back before overflow
                S[o] *= scale[o]
                scale[o] = 1.0

        return dw, commit

    def _shared_increment(self, C, e):  # noqa: N803
        """Several equations on one row: rank-one updates one after the other, lam once.

        Equation i sees the a-priori error left by the ones before it; the covariance is
        updated on a copy, which the commit puts in place.
        """
        S = self.state["unscaled_covariance"][0]  # noqa: N806
        r = (np.triu(S) + np.conj(np.triu(S, 1)).T) * float(self.state["scale"][0])
        if self.lam < 1.0:  # forget first: R / lam, its trace kept <= the bound (no wind-up)
            r = r * float(self.forgetting(float(np.trace(r).real), r.shape[0]))
        dw = np.zeros(C.shape[1], dtype=np.result_type(r, C))
        for i in range(C.shape[0]):
            c = C[i]
            rc = r @ _conj(c)  # R c*
            denom = 1.0 + (c @ rc).real  # (R/lam) c* / (1 + c^T (R/lam) c*) = R c* / (lam + ...)
            dw = dw + rc * ((e[i] - c @ dw) / denom)
            r = r - np.outer(rc, _conj(rc)) / denom
        r = 0.5 * (r + np.conj(r).T)

        def commit() -> None:
            self.state["unscaled_covariance"][0] = r
            self.state["scale"][0] = 1.0

        return dw[None, :], commit


class Adam(OnlineLearner):
    """Adam (Kingma & Ba) on the instantaneous gradient ``g = -e conj(c)``.

    ``m = b1 m + (1 - b1) g``, ``v = b2 v + (1 - b2) |g|^2``,
    ``dw = -alpha m_hat / (sqrt(v_hat) + eps)`` with the bias-corrected moments.

    Parameters
    ----------
    alpha : float
        Step size.
    beta1, beta2 : float
        Decay rates of the first and second moments, in [0, 1).
    eps : float
        Keeps the division finite.
    explode : float
        The guard's factor (:class:`OnlineLearner`): a step whose a-posteriori error
        passes ``explode`` times the error's scale is refused.
    """

    def __init__(
        self,
        alpha: float = 0.01,
        beta1: float = 0.9,
        beta2: float = 0.999,
        eps: float = 1e-8,
        explode: float = 10.0,
    ) -> None:
        super().__init__(explode)
        self.alpha = check_positive("alpha", alpha)
        self.setting = f"alpha (now {self.alpha:g}): lower it"
        for name, value in (("beta1", beta1), ("beta2", beta2)):
            if not (isinstance(value, (int, float)) and 0.0 <= value < 1.0):
                raise ValueError(f"{name} must be in [0, 1), got {value!r}")
        self.beta1, self.beta2 = float(beta1), float(beta2)
        self.eps = check_positive("eps", eps)

    def hyperparameters(self) -> dict[str, Any]:
        """The constructor arguments, for saving."""
        return {
            "alpha": self.alpha,
            "beta1": self.beta1,
            "beta2": self.beta2,
            "eps": self.eps,
            **super().hyperparameters(),
        }

    def _initial_state(self, shape, dtype):
        return {"m": np.zeros(shape, dtype=dtype), "v": np.zeros(shape), "t": np.zeros(())}

    def stack_increment(self, state, C, E):  # noqa: N803
        """``g = -e conj(c)``, the moments, ``dw = -alpha m_hat / (sqrt(v_hat) + eps)``.

        ``m = b1 m + (1 - b1) g``, ``v = b2 v + (1 - b2) |g|^2``, bias-corrected by
        ``1 - b^t`` (``t`` counts each stream's steps).
        """
        C = np.broadcast_to(C, state["m"].shape)  # noqa: N806
        g = -E[:, :, None] * _conj(C)
        t = state["t"] + 1
        m = self.beta1 * state["m"] + (1 - self.beta1) * g
        v = self.beta2 * state["v"] + (1 - self.beta2) * np.abs(g) ** 2
        m_hat = m / (1 - self.beta1**t)[:, None, None]
        v_hat = v / (1 - self.beta2**t)[:, None, None]
        dw = -self.alpha * m_hat / (np.sqrt(v_hat) + self.eps)
        return dw, np.einsum("mol,mol->mo", dw, C), {"m": m, "v": v, "t": t}


ONLINE_LEARNERS = {cls.__name__: cls for cls in (GD, NGD, RLS, Adam)}
