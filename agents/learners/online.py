"""Online (sample-by-sample) learners: GD, NGD, RLS, Adam (SPEC section 2).

A learner is its increment: each class overrides :meth:`OnlineLearner._increment`, which
returns the weight increment and the learner's next state without changing anything.
:meth:`OnlineLearner.update` then applies the divergence guard and commits.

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

from agents.core.checks import check_positive
from agents.core.threads import one_blas_thread


def _conj(a: np.ndarray) -> np.ndarray:
    """Complex conjugate; a real array is returned as it is (no copy)."""
    return np.conj(a) if np.iscomplexobj(a) else a


class OnlineLearner:
    """Base of the online learners: state, divergence guard, bookkeeping.

    Subclasses override :meth:`_increment`, which returns the increment ``dw`` and the
    learner's next state, or a callable that commits it (so a refused update changes no
    state). ``state`` holds the learner's arrays (RLS covariance, Adam moments), created
    by :meth:`reset` and saved with the unit.

    Parameters
    ----------
    explode : float
        An update is refused when it makes a weight non-finite (or above 1e100) or when
        the a-posteriori error ``e - dw . c`` exceeds ``explode`` times the error's
        scale, ``|e|`` plus its running mean ``err_scale`` (so that small steps on an
        already small error pass); for the descent learners (GD, NGD, RLS) also when it
        exceeds ``|e|`` itself (an overshooting step: the step size is too large). The
        last good weights and state are kept and ``n_refused`` counts it.
    """

    descends = False  # whether each step must lower the sample's a-posteriori error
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

    def _initial_state(self, shape: tuple[int, int], dtype: np.dtype) -> dict[str, np.ndarray]:
        return {}

    def _increment(self, C: np.ndarray, e: np.ndarray):  # noqa: N803
        """Return ``(dw, next_state)``; ``next_state`` a dict or a zero-argument commit."""
        raise NotImplementedError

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
        # one; an overflow gives inf or NaN, which the checks below refuse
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
        # |e_post| <= explode (|e| + mean |e|); a descent step (GD, NGD, RLS) must not
        # overshoot either: |e_post| <= |e|; and the weights stay finite and below 1e100
        # (a sum below it means every weight is finite: NaN and inf fail the comparison)
        bound = size if self.descends else self.explode * (size + self.err_scale)
        ok = e_post <= bound * (1.0 + 1e-9) + 1e-12
        total = w_new.sum().item()
        if size == size:  # not NaN
            self.err_scale += 0.01 * (size - self.err_scale)
        if not (ok and abs(total) < 1e100):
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

    def __init__(self, mu: float = 0.01, explode: float = 10.0) -> None:
        super().__init__(explode)
        self.mu = check_positive("mu", mu)
        self.setting = f"mu (now {self.mu:g}): lower it"

    def hyperparameters(self) -> dict[str, Any]:
        """The constructor arguments, for saving."""
        return {"mu": self.mu, **super().hyperparameters()}

    def _increment(self, C, e):  # noqa: N803
        # dw = mu e conj(c)
        return (self.mu * e)[:, None] * _conj(C), self.state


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

    def __init__(self, mu: float = 0.5, explode: float = 10.0) -> None:
        super().__init__(mu, explode)

    def _shared_increment(self, C, e):  # noqa: N803
        # dw = mu / (1 + sum_i ||c_i||^2) sum_i e_i conj(c_i)
        g = (e[:, None] * _conj(C)).sum(axis=0)
        return (self.mu / (1.0 + float(np.sum(np.abs(C) ** 2))) * g)[None, :], self.state

    def _increment(self, C, e):  # noqa: N803
        # dw = mu / (1 + ||c||^2) e conj(c)
        if len(e) == 1 and C.dtype.kind == "f":  # one real output: floats (3x cheaper)
            return C * (self.mu * e.item() / (1.0 + np.vdot(C, C))), self.state
        cc = _conj(C)
        norm2 = np.einsum("ij,ij->i", C, cc).real
        return (self.mu / (1.0 + norm2) * e)[:, None] * cc, self.state


SMALL_RLS = 32  # RLS of at most this many weights (one real output) runs in plain numpy


class RLS(OnlineLearner):
    """Recursive least squares with forgetting, thesis eq 46-48 (``lam`` per the erratum).

    ``R_0 = I / delta``; with ``c = col^r(x_k)`` and ``R`` Hermitian:
    ``R_k = (R - R c* c^T R / (lam + c^T R c*)) / lam``, ``dw = R_k c* e``.

    Implementation: ``R = scale * S``. The rank-one update runs in BLAS (``syr``/``her``)
    on the upper triangle of S only, so R is symmetric by construction, and the division
    by lam only changes the scalar ``scale`` (a full pass over R would cost more than the
    update). ``state`` holds ``S`` as ``unscaled_covariance`` (its upper triangle is meaningful) and
    ``scale``; read
    R with :meth:`covariance`. One R per output.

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

    def update(self, W: np.ndarray, C: np.ndarray, e: np.ndarray) -> tuple[np.ndarray, bool]:  # noqa: N803
        """:meth:`OnlineLearner.update` with BLAS on one thread (a small problem).

        Two BLAS threads on a rank-one update of a few hundred weights wait on each other
        when the cores are shared (286 weights: 36 us idle, 75 us beside a busy core,
        42 us on one thread); above 1000 weights the threads stay.
        """
        if C.shape[-1] <= SMALL_RLS:  # a few numbers: no BLAS call, nothing to pin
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
        if C.shape[-1] <= SMALL_RLS and len(e) == 1 and not np.iscomplexobj(S):
            return self._small_increment(C[0], e.item(), S[0], scale)
        if np.iscomplexobj(S):
            hemv, her = scipy.linalg.blas.zhemv, scipy.linalg.blas.zher
        else:
            hemv, her = scipy.linalg.blas.dsymv, scipy.linalg.blas.dsyr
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
                bound = S.shape[1] / self.delta if self.max_trace is None else self.max_trace
                trace = scale * np.einsum("ijj->i", S).real
                grow = np.minimum(1.0 / self.lam, bound / np.maximum(trace, 1e-300))
                scale[:] *= np.maximum(grow, 1.0)
            for o in np.flatnonzero(scale > 1e100):  # fold the scale back before overflow
                S[o] *= scale[o]
                scale[o] = 1.0

        return dw, commit

    def _small_increment(self, c, e, s, scale):
        """One real output of a few weights: the same update on the whole of S, in numpy.

        Both triangles of S are kept (the upper one is what :meth:`covariance` reads), so
        no BLAS call is needed: 5 array operations against the BLAS path's pinned calls.
        """
        sc = s @ c  # S c (R = scale S)
        denom = self.lam + scale[0] * float(c @ sc)  # lam + c^T R c
        dw = (scale[0] * e / denom) * sc  # R c e / denom

        def commit() -> None:
            # R <- (R - (R c)(R c)^T / denom) / lam, as S -= scale (S c)(S c)^T / denom
            s[...] -= (scale[0] / denom) * np.outer(sc, sc)
            if self.lam < 1.0:  # forget, but keep trace(R) <= the bound (no wind-up)
                bound = s.shape[0] / self.delta if self.max_trace is None else self.max_trace
                trace = scale[0] * float(np.trace(s))
                scale[0] *= max(min(1.0 / self.lam, bound / max(trace, 1e-300)), 1.0)
            if scale[0] > 1e100:  # fold the scale back before overflow
                s[...] *= scale[0]
                scale[0] = 1.0

        return dw[None, :], commit

    def _shared_increment(self, C, e):  # noqa: N803
        """Several equations on one row: rank-one updates one after the other, lam once.

        Equation i sees the a-priori error left by the ones before it; the covariance is
        updated on a copy, which the commit puts in place.
        """
        S = self.state["unscaled_covariance"][0]  # noqa: N806
        r = (np.triu(S) + np.conj(np.triu(S, 1)).T) * float(self.state["scale"][0])
        if self.lam < 1.0:  # forget first: R / lam, its trace kept <= the bound (no wind-up)
            bound = r.shape[0] / self.delta if self.max_trace is None else self.max_trace
            r = r * max(1.0, min(1.0 / self.lam, bound / max(float(np.trace(r).real), 1e-300)))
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

    def _increment(self, C, e):  # noqa: N803
        g = -e[:, None] * _conj(C)
        t = self.state["t"] + 1
        m = self.beta1 * self.state["m"] + (1 - self.beta1) * g
        v = self.beta2 * self.state["v"] + (1 - self.beta2) * np.abs(g) ** 2
        m_hat = m / (1 - self.beta1**t)
        v_hat = v / (1 - self.beta2**t)
        # w <- w - alpha m_hat / (sqrt(v_hat) + eps)
        return -self.alpha * m_hat / (np.sqrt(v_hat) + self.eps), {"m": m, "v": v, "t": t}


ONLINE_LEARNERS = {cls.__name__: cls for cls in (GD, NGD, RLS, Adam)}
