"""Higher-order neural units (HONU) of any order, static and dynamic (docs/equations.md section 1).

``y_{k+1} = W col^r(x_k)``, ``x_k = [1, y_k, ..., y_{k-ny+1}, u_k, ..., u_{k-nu+1}]``:
one weight row per output over a shared regressor (MIMO as one unit per output in one
object; each output sees every output's lags). A *static* unit (series-parallel, NARX)
is fed measured outputs; a *dynamic* one (parallel, NOE) its own.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from agents.core.archive import load_saved, save_archive, saved_model
from agents.core.checks import check_array, check_count
from agents.core.protocol import check_channels
from agents.core.results import FitResult
from agents.learners.batch import LevenbergMarquardt
from agents.learners.online import OnlineLearner
from agents.maths.output_maps import PolynomialBasis
from agents.maths.polynomial import format_equation, n_features, term_names
from agents.maths.recurrent import fit_initial, free_run, k_step
from agents.maths.regressors import (
    Lags,
    StepState,
    as_2d,
    as_head,
    as_recordings,
    is_recording_list,
    step_sample,
)
from agents.units.honu_archive import check_counts, restore_arrays, unit_arrays, unit_meta
from agents.units.honu_fit import fit_unit, static_least_squares
from agents.units.structure import (
    HonuStructure,
    fit_scaling,
    physical_outputs,
    scaled_inputs,
    scaled_outputs,
)


@saved_model
class HONU:
    """A higher-order neural unit of order r.

    Parameters
    ----------
    order : int
        r >= 1 (1 LNU, 2 QNU, 3 CNU, ...).
    ny, nu : int
        Output and input lags.
    n_outputs, n_inputs : int, optional
        Channel counts; None takes them from the first data given to :meth:`fit`.
    normalize : bool
        Fit on standardized signals ``(s - mean) / std`` (statistics of the training
        data, saved with the unit); predictions are returned in physical units. Raw
        magnitudes make learning rates hard to set.

    Attributes
    ----------
    weights : ndarray, shape (n_outputs, l)
        ``l = C(n + r - 1, r)``, ``n = 1 + ny n_outputs + nu n_inputs``.
    result : FitResult or None
        The last fit's result.
    learner : OnlineLearner or None
        The last online learner, whose state is saved with the unit.

    Examples
    --------
    >>> import numpy as np
    >>> from agents import LNU
    >>> rng = np.random.default_rng(0)
    >>> u = rng.uniform(-1, 1, 300)
    >>> y = np.zeros(300)
    >>> for k in range(1, 299):
    ...     y[k + 1] = 1.305 * y[k] - 0.6049 * y[k - 1] + 0.1628 * u[k] + 0.1374 * u[k - 1]
    >>> unit = LNU(ny=2, nu=2)
    >>> result = unit.fit(u, y)
    >>> print(unit.equation(precision=4))
    y(k) = 1.3050 y(k-1) - 0.6049 y(k-2) + 0.1628 u1(k-1) + 0.1374 u1(k-2)
    """

    dtype: ClassVar[type] = np.float64
    itemsize: ClassVar[int] = 8  # bytes per weight

    def __init__(
        self,
        order: int,
        ny: int,
        nu: int,
        n_outputs: int | None = None,
        n_inputs: int | None = None,
        normalize: bool = False,
    ) -> None:
        n_features(1, order)  # validates order
        Lags(ny, nu, n_outputs or 1, n_inputs or 1)  # validates the lags
        self.order = int(order)
        self.ny, self.nu = int(ny), int(nu)
        self.normalize = bool(normalize)
        self._lags: Lags | None = None
        self.basis: PolynomialBasis | None = None
        self._weights: np.ndarray | None = None
        self._trained = False  # fitted, or weights set: predict and simulate may run
        self.scaling: dict[str, np.ndarray] | None = None
        self.result: FitResult | None = None
        self.learner: OnlineLearner | None = None
        # dynamic L-M fits only these weights when set (a sparse structure), (n_out, l) bool
        self.trainable: np.ndarray | None = None
        if n_outputs is not None or n_inputs is not None:
            self._configure(n_inputs or 1, n_outputs or 1)

    # -- structure ---------------------------------------------------------------------
    def _configure(self, n_in: int, n_out: int) -> None:
        self._lags = Lags(self.ny, self.nu, n_out, n_in)
        self.basis = self._make_basis(self._lags.n)
        self._weights = np.zeros((n_out, self.basis.n_params), dtype=self.dtype)

    def _make_basis(self, n: int) -> PolynomialBasis:
        """The output map: ``W col^r(x)`` for a HONU."""
        return PolynomialBasis(self.order, n)

    @property
    def lags(self) -> Lags:
        """The regressor layout (raises before the channel counts are known)."""
        if self._lags is None:
            raise RuntimeError("the unit has no channel counts yet: fit it or pass n_inputs")
        return self._lags

    @property
    def max_lag(self) -> int:
        """Initial samples a prediction needs: ``max(ny, nu, 1)``."""
        return max(self.ny, self.nu, 1)

    @property
    def n_weights(self) -> int:
        """Weights per output, ``l``."""
        return self.weights.shape[1]

    @property
    def weights(self) -> np.ndarray:
        """Weights (n_outputs, l), in the internal (normalized if enabled) coordinates."""
        if self._weights is None:
            raise RuntimeError("the unit has no weights yet: fit it or pass n_inputs")
        return self._weights

    @weights.setter
    def weights(self, value: Any) -> None:
        arr = np.asarray(value, dtype=self.dtype)
        if arr.ndim == 1:
            arr = arr[None, :]
        arr = check_array("weights", arr, self.weights.shape, self.dtype)
        self._weights = arr.copy()
        self._trained = True

    def _check_trained(self, what: str) -> None:
        if not self._trained:
            raise RuntimeError(
                f"{what}() before fit(): the unit's weights are still the zeros it was made "
                "with; call fit(u, y) (or set unit.weights) first"
            )

    def term_names(self) -> list[str]:
        """Names of the ``l`` terms, SysIdentPy style (``y(k-1)u1(k-1)``)."""
        return term_names(self.order, self.lags.names())

    def equation(self, precision: int = 6, threshold: float = 0.0) -> str:
        """The fitted unit as an equation, one line per output.

        Terms with ``|w| <= threshold`` or below the printed precision are left out.
        """
        outs = ["y"] if self.lags.n_out == 1 else [f"y{o + 1}" for o in range(self.lags.n_out)]
        return format_equation(outs, self.term_names(), self.weights, precision, threshold)

    def __repr__(self) -> str:
        shape = ""
        if self._lags is not None:
            shape = f", n_inputs={self._lags.n_in}, n_outputs={self._lags.n_out}"
        return f"{type(self).__name__}(order={self.order}, ny={self.ny}, nu={self.nu}{shape})"

    # -- signals -----------------------------------------------------------------------
    def prepare_stream(self, n_inputs: int, n_outputs: int, source: str = "the stream") -> None:
        """Take a stream's channel counts (a unit that has them insists on them)."""
        if self.normalize and self.scaling is None:
            raise ValueError("a normalize=True unit needs its scaling: fit it offline first")
        if self._lags is None:
            self._configure(n_inputs, n_outputs)
        check_channels(self._lags.n_in, self._lags.n_out, n_inputs, n_outputs, source)

    def _check_channels(self, n_in: int, n_out: int) -> None:
        """Take the channel counts from the first data; afterwards insist on them."""
        if self._lags is None:
            self._configure(n_in, n_out)
        elif (n_in, n_out) != (self._lags.n_in, self._lags.n_out):
            raise ValueError(
                f"the unit has {self._lags.n_in} input(s) and {self._lags.n_out} output(s); "
                f"the data has {n_in} and {n_out}"
            )

    def recordings(self, u: Any, y: Any) -> tuple[list, bool]:
        """Validated recordings, and whether y was given 1-D (outputs are shaped alike)."""
        recs = as_recordings(u, y, dtype=self.dtype)
        self._check_channels(recs[0][0].shape[1], recs[0][1].shape[1])
        first_y = y[0] if is_recording_list(u) else y
        return recs, np.ndim(first_y) == 1

    def fit_scaling(self, recs: list) -> None:
        """Set :attr:`scaling` from recordings (:func:`agents.units.structure.fit_scaling`)."""
        self.scaling = fit_scaling(recs)

    @property
    def structure(self) -> HonuStructure:
        """The unit without its weights (lags, output map, scaling), for its engines."""
        return HonuStructure(self.lags, self.basis, self.scaling, self.dtype)

    def inward(self, u: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Inputs and outputs in the unit's (normalized) coordinates."""
        return self.inward_u(u), self.inward_y(y)

    def inward_u(self, u: np.ndarray) -> np.ndarray:
        """Inputs in the unit's coordinates: ``(u - u_mean) / u_std`` when normalized."""
        return scaled_inputs(self.scaling, u)

    def inward_y(self, y: np.ndarray) -> np.ndarray:
        """Outputs in the unit's coordinates: ``(y - y_mean) / y_std`` when normalized."""
        return scaled_outputs(self.scaling, y)

    def outward(self, y: np.ndarray) -> np.ndarray:
        """Outputs in physical units: ``z y_std + y_mean`` when normalized."""
        return physical_outputs(self.scaling, y)

    # -- fitting -----------------------------------------------------------------------
    def fit(
        self,
        u: Any,
        y: Any,
        learner: Any = None,
        mode: str = "static",
        epochs: int = 1,
        jacobian: str = "exact",
        init: str = "auto",
        horizon: int | None = None,
        memory_limit: int | None = None,
    ) -> FitResult:
        """Fit the weights on one recording or a list of recordings.

        Parameters
        ----------
        u : array (N,) or (N, n_inputs), or a list of them
            Inputs.
        y : array (N,) or (N, n_outputs), or a list of them
            Measured outputs, aligned with u (``y[k+1]`` follows ``u[k]``).
        learner : optional
            A batch learner (:class:`LevenbergMarquardt`, :class:`ConjugateGradient`,
            :class:`SequentialThreshold` or :class:`ForwardSelection` for a sparse static
            fit), a list of them run in order (L-M then CG, as the thesis), or an online
            learner (:class:`GD`, :class:`NGD`, :class:`RLS`, :class:`Adam`). Default: L-M.
        mode : {"static", "dynamic"}
            Static: minimize the one-step error (measured output lags). Dynamic:
            minimize the free-run error (the unit's own outputs fed back), by the
            exact recurrent Jacobian (batch) or real-time recurrent learning (online).
        epochs : int
            Online passes through the data (batch learners have ``max_epochs``).
        jacobian : {"exact", "static"}
            Online dynamic mode only: the recurrent sensitivity or the thesis's
            ``col^r(xhat_k)``.
        horizon : int, optional
            Dynamic batch fits only: minimize the free-run error over windows of
            ``horizon`` samples, each started from its measured values (multiple
            shooting), run as one batch (much faster than one long free run, and robust
            to slowly drifting models); None: the whole records.
        init : {"auto", "static", "current"}
            Starting weights. ``"auto"``: a dynamic batch fit starts from the static
            least-squares solution (an ECV-HONU: every batch fit from scratch starts from
            its polynomial part's), everything else from the current weights.
        memory_limit : int, optional
            Bytes the fit may need at most (None: half the machine's memory); a unit
            too big for it is refused before anything is allocated, with the weight
            count, the bytes and the ways out (:mod:`agents.units.sizes`).

        Returns
        -------
        FitResult
        """
        return fit_unit(self, u, y, learner, mode, epochs, jacobian, init, horizon, memory_limit)

    # hooks of the fit (agents.units.honu_fit) that a subclass may change
    def default_learners(self, mode: str) -> list:
        """The learners ``fit`` runs when none is given: its best measured (L-M here)."""
        return [LevenbergMarquardt()]

    def starts_from_static(self, mode: str, online: bool) -> bool:
        """Whether ``init="auto"`` starts from the static solution: dynamic batch fits."""
        return mode == "dynamic" and not online

    def static_solution(self, recs: list) -> np.ndarray:
        """The static least-squares weights (n_out, l) of normalized recordings."""
        return static_least_squares(self, recs)

    # -- prediction --------------------------------------------------------------------
    def features(self, x: np.ndarray) -> np.ndarray:
        """``col^r`` of regressors ``x`` (N, n): the unit's basis (the static Jacobian)."""
        return self.basis.features(np.asarray(x, dtype=self.dtype))

    def predict(self, u: Any, y: Any, steps_ahead: int = 1) -> np.ndarray:
        """Predict ``steps_ahead`` samples ahead from measured outputs.

        ``out[t]`` is the prediction of ``y[t]`` from the outputs measured up to
        ``t - steps_ahead`` and the inputs up to ``t - 1``; the first ``max_lag`` samples
        are copied from ``y``, and up to ``max_lag + steps_ahead - 1`` the predictions run
        from the first window (fewer steps). ``steps_ahead=1`` is the one-step (static)
        prediction; a large ``steps_ahead`` tends to :meth:`simulate`.

        Returns an array shaped like ``y`` (a list of arrays for a list of recordings).
        """
        check_count("steps_ahead", steps_ahead)
        self._check_trained("predict")
        recs, one_d = self.recordings(u, y)
        outs = []
        for ui, yi in recs:
            zu, zy = self.inward(ui, yi)
            out = self.outward(
                k_step(self.basis, self.weights, self.lags, zu, zy, int(steps_ahead))
            )
            outs.append(out[:, 0] if one_d else out)
        return outs if is_recording_list(u) else outs[0]

    def simulate(self, u: Any, y_head: Any) -> np.ndarray:
        """Free run: feed the unit's own outputs back from ``max_lag`` initial values.

        Parameters
        ----------
        u : array (N,) or (N, n_inputs)
            Inputs over the whole horizon.
        y_head : array (>= max_lag,) or (>= max_lag, n_outputs)
            The measured head. With ``max_lag`` samples they start the run; with more,
            the ``max_lag`` initial values are fitted so that the free run best fits
            every head sample (least squares, :func:`agents.maths.recurrent.fit_initial`):
            noise on the head averages out. Pass only the head (not the record to come).

        Returns
        -------
        ndarray, shaped (N,) or (N, n_outputs) like ``y_head``; the first ``max_lag``
        rows are the initial values used. After a divergence (non-finite output) the
        rest is NaN.
        """
        self._check_trained("simulate")
        u2, y02 = as_2d("u", u, self.dtype), as_2d("y_head", y_head, self.dtype)
        self._check_channels(u2.shape[1], y02.shape[1])
        if y02.shape[0] < self.max_lag:
            raise ValueError(
                f"y_head must hold at least max_lag={self.max_lag} samples, got {y02.shape[0]}"
            )
        zu, zy = self.inward(u2, y02[: u2.shape[0]])
        start = fit_initial(self.basis, self.weights, self.lags, zu, zy)
        out = self.outward(free_run(self.basis, self.weights, self.lags, zu, start).y)
        return out[:, 0] if np.ndim(y_head) == 1 else out

    # -- the step API (agents.core.protocol) --------------------------------------------
    @property
    def n_parameters(self) -> int:
        """Every weight of every output, ``n_outputs * l``."""
        return int(self.weights.size)

    @property
    def parameters(self) -> np.ndarray:
        """The weights ``W`` (n_outputs, l) for online learners (the protocol's name)."""
        if self._weights is None:
            return self.weights  # raises, saying why
        return self._weights

    @parameters.setter
    def parameters(self, value: np.ndarray) -> None:
        # the per-step path of the online engine: the array is taken, not copied, and only
        # its shape is checked (an online learner refuses non-finite updates itself; the
        # finiteness sum again cost 6 % of a 3-output CNU step). Users set ``weights``.
        arr = np.asarray(value, dtype=self.dtype)
        if self._weights is None or arr.shape != self._weights.shape:
            raise ValueError(f"parameters must have shape {self.weights.shape}, got {arr.shape}")
        self._weights = arr
        self._trained = True

    def start(self, y_head: Any, u_head: Any = None) -> StepState:
        """A free-run state from a head: ``y_head`` (h, n_out), ``u_head`` (h - 1, n_in).

        ``u_head`` None: the head was at rest (zero input). A head shorter than
        :attr:`max_lag` gives a state whose :meth:`step` returns None until
        :meth:`observe` has filled the history.
        """
        if self.normalize and self.scaling is None:
            raise ValueError("a normalize=True unit needs its scaling: fit it offline first")
        y2, u2 = as_head(y_head, u_head, self.lags.n_in, self.lags.n_out, self.dtype)
        state = StepState(self.lags, self.dtype)
        for k in range(y2.shape[0]):
            if k:
                state.push_u(self.inward_u(u2[k - 1]))
            self.observe(state, y2[k])
        return state

    def step(self, state: StepState, u: Any) -> np.ndarray | None:
        """Predict ``y_{k+1}`` under ``u_k`` (physical units); the prediction enters the history.

        None while the history is shorter than the lags (the state is then only fed).
        """
        lags = self._lags  # the per-step path: no property calls
        u = step_sample("step: u", u, lags.n_in, self.dtype)
        if not np.isfinite(u).all():  # one NaN would stay in the history for good
            raise ValueError(f"step: u must be finite, got {u.tolist()}; the state is kept")
        state.push_u(u if self.scaling is None else self.inward_u(u))
        if state.n_y < lags.ny or state.n_u < lags.nu:
            state.pending = None
            return None
        x = state.x.copy()  # the state's x moves on with the prediction; adaptation needs it
        weights = self._weights
        yhat, direct = self.basis.step(x, weights)
        state.pending = (x, weights, yhat, direct)
        state.push_y(yhat)
        state.provisional = True
        return self.outward(yhat)  # a new array: the buffer holds a copy of yhat

    def observe(self, state: StepState, y: Any) -> None:
        """The measured ``y`` replaces the last prediction in the history (or extends it).

        A measurement that is not finite is skipped (a lost sample: the prediction stands).
        """
        z = step_sample("observe: y", y, self._lags.n_out, self.dtype)
        if not np.isfinite(z).all():
            state.provisional = False
            return
        if self.scaling is not None:
            z = self.inward_y(z)
        if state.provisional:
            state.y_buf[0] = z
            state.provisional = False
        else:
            state.push_y(z)

    def adaptation(self, state: StepState, y: Any) -> tuple[np.ndarray, np.ndarray] | None:
        """``(C, e)`` of the last step: ``C = dy/dW`` (``col^r(x_k)``) and ``e = y - W C``.

        The error is that of the current weights (a shared unit may have adapted on another
        stream since the prediction), in the internal (normalized) coordinates.
        """
        if state.pending is None:
            return None
        x, weights_then, yhat, direct = state.pending
        if self._weights is not weights_then:
            yhat, direct = self.basis.step(x, self._weights)
        z = np.asarray(y, dtype=self.dtype)
        if self.scaling is not None:
            z = self.inward_y(z.reshape(self._lags.n_out))
        return direct, z - yhat

    # -- persistence -------------------------------------------------------------------
    def restore_settings(self, meta: dict[str, Any]) -> None:
        """Set a subclass's own constructor settings from saved metadata (none here)."""

    def _meta(self) -> dict[str, Any]:
        """The unit's settings for its file (a subclass adds its own)."""
        return unit_meta(self)

    def save(self, path: Any):
        """Save to one file (JSON metadata and npz arrays, no pickle); return its Path."""
        return save_archive(path, self._meta(), unit_arrays(self))

    @classmethod
    def load(cls, path: Any) -> HONU:
        """Load a unit saved by :meth:`save`; a corrupt or foreign file raises ``ValueError``."""
        return load_saved(path, cls)

    @classmethod
    def from_archive(cls, meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> HONU:
        """The unit a file's metadata and arrays describe, every array checked."""
        check_counts(meta, arrays)  # before the unit allocates anything
        unit = cls.from_meta(meta)
        restore_arrays(unit, meta, arrays)
        return unit

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        saved_model(cls)  # every unit class loads from its files

    @classmethod
    def from_meta(cls, meta: dict[str, Any]) -> HONU:
        """An untrained unit with the settings of a file's metadata (:meth:`load`)."""
        unit = cls.__new__(cls)
        unit.restore_settings(meta)
        HONU.__init__(
            unit,
            order=meta["order"],
            ny=meta["ny"],
            nu=meta["nu"],
            n_outputs=meta["n_outputs"],
            n_inputs=meta["n_inputs"],
            normalize=meta["normalize"],
        )
        return unit


class LNU(HONU):
    """Linear neural unit: a :class:`HONU` of order 1.

    ``y(k+1) = w . col^1(x_k)``, ``x_k = [1, y(k), ..., y(k-ny+1), u(k), ..., u(k-nu+1)]``.

    Parameters
    ----------
    ny, nu : int
        Output and input lags.
    n_outputs, n_inputs : int, optional
        Channel counts; None takes them from the first data given to :meth:`fit`.
    normalize : bool
        Fit on standardized signals (saved with the unit); predictions come back in
        physical units.
    """

    def __init__(self, ny: int, nu: int, n_outputs=None, n_inputs=None, normalize=False):
        super().__init__(1, ny, nu, n_outputs, n_inputs, normalize)


class QNU(HONU):
    """Quadratic neural unit: a :class:`HONU` of order 2.

    ``y(k+1) = w . col^2(x_k)``, ``x_k = [1, y(k), ..., y(k-ny+1), u(k), ..., u(k-nu+1)]``.

    Parameters
    ----------
    ny, nu : int
        Output and input lags.
    n_outputs, n_inputs : int, optional
        Channel counts; None takes them from the first data given to :meth:`fit`.
    normalize : bool
        Fit on standardized signals (saved with the unit); predictions come back in
        physical units.
    """

    def __init__(self, ny: int, nu: int, n_outputs=None, n_inputs=None, normalize=False):
        super().__init__(2, ny, nu, n_outputs, n_inputs, normalize)


class CNU(HONU):
    """Cubic neural unit: a :class:`HONU` of order 3.

    ``y(k+1) = w . col^3(x_k)``, ``x_k = [1, y(k), ..., y(k-ny+1), u(k), ..., u(k-nu+1)]``.

    Parameters
    ----------
    ny, nu : int
        Output and input lags.
    n_outputs, n_inputs : int, optional
        Channel counts; None takes them from the first data given to :meth:`fit`.
    normalize : bool
        Fit on standardized signals (saved with the unit); predictions come back in
        physical units.
    """

    def __init__(self, ny: int, nu: int, n_outputs=None, n_inputs=None, normalize=False):
        super().__init__(3, ny, nu, n_outputs, n_inputs, normalize)


def unit_classes() -> list[type]:
    """HONU and every subclass of it (the classes a unit file may name)."""
    out, stack = [], [HONU]
    while stack:
        c = stack.pop()
        out.append(c)
        stack.extend(c.__subclasses__())
    return out
