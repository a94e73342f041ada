"""A HONU for cascades of draining tanks with overflow: hidden levels, output-error fit.

Levels ``x_1 .. x_n``; the inputs feed tank 1 and each tank drains into the next
(Torricelli: the outflow grows with the square root of the level). Every rate is a HONU
over the signals its tank sees,

- ``dx_1/dt = w_1 . col^r([1, u, sqrt x_1, x_1])``,
- ``dx_i/dt = w_i . col^r([1, sqrt x_(i-1), sqrt x_i, x_i])``,

so ``r = 1`` is Torricelli's law (a tank's inflow is the orifice flow of the one above)
with constant and linear corrections. A tank at its ``capacity`` keeps its level: what
would lift it higher overflows, a fraction ``s_i`` of it spilling into the next tank
(the last tank's overflow is lost, and its sensor saturates there). Only ``y = x_n`` is
measured. The hidden levels' scale is free (every monomial of ``sqrt x`` and ``x``
rescales into its weight), so the hidden tanks' capacity is fixed at the measured one's:
they are modelled as identical tanks.

The hidden levels make one-step regression impossible, so :meth:`TankCascadeHONU.fit`
minimizes the free-run (output) error: :class:`agents.learners.batch.LevenbergMarquardt` over the
weights, the spill fractions and each recording's initial levels, the Jacobian by
forward differences with every perturbed parameter set simulated in one batch. The
overflow makes the loss rugged, so the fit starts from several physically consistent
guesses (the hidden levels at fractions of the capacity, a steady state matching the
mean input and output) and keeps the best; from each it first fits Torricelli's law
alone (the corrections at zero), then every weight. Motivated by the Cascaded Tanks benchmark
(Schoukens, Mattsson, Wigren, Noel 2016).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

import agents.models.tanks.fit as tank_fit
import agents.models.tanks.run as tank_run
from agents.core.archive import load_saved, save_archive, saved_model
from agents.core.checks import check_array, check_choice, check_count, check_int, check_positive
from agents.core.protocol import check_channels
from agents.core.reprs import settings_repr
from agents.core.results import FitResult
from agents.learners.batch import LevenbergMarquardt
from agents.maths.polynomial import col, n_features, term_names
from agents.maths.regressors import as_2d, as_head, as_recordings, is_recording_list, step_sample


@saved_model
class TankCascadeHONU:
    """Cascade of ``n_tanks`` draining tanks with overflow, each rate a HONU of order r.

    Parameters
    ----------
    dt : float
        Sampling period (s); the input is held over each sample.
    n_tanks : int
        Tanks in the cascade (>= 1); the last one's level is the measured output.
    order : int
        Order r of every rate's HONU (1: Torricelli's law with linear corrections).
    capacity : float, optional
        Level at which the tanks overflow (and the output sensor saturates), in output
        units. None: no overflow.
    substeps : int
        RK4 steps per sample.
    n_init : int
        Leading measured samples :meth:`simulate` may use to fix the initial levels.
    starts : sequence of float
        Fractions of the capacity (of the largest output without one) at which the
        hidden levels start in the fit's guesses; one L-M run per fraction.
    max_epochs : int
        L-M epochs per start.

    Examples
    --------
    >>> import numpy as np
    >>> u = np.repeat(np.random.default_rng(0).uniform(0.5, 2.5, 20), 15)
    >>> truth = TankCascadeHONU(dt=2.0, n_tanks=2, capacity=8.0)
    >>> truth.set_weights([[0.0, 0.06, -0.05, 0.0], [0.0, 0.05, -0.04, 0.0]], [0.5])
    >>> y = truth.simulate(u, levels=[3.0, 2.0])
    >>> unit = TankCascadeHONU(dt=2.0, n_tanks=2, capacity=8.0, starts=(0.4,))
    >>> result = unit.fit(u, y)
    >>> bool(np.sqrt(np.mean((unit.simulate(u, y) - y) ** 2)) < 1e-3)
    True
    """

    def __init__(
        self,
        dt: float,
        n_tanks: int = 2,
        order: int = 1,
        capacity: float | None = None,
        substeps: int = 4,
        n_init: int = 5,
        starts: tuple[float, ...] = (0.4, 0.55, 0.7, 0.85, 1.0),
        max_epochs: int = 40,
    ) -> None:
        self.dt = check_positive("dt", dt)
        self.n_tanks = check_int("n_tanks", n_tanks, 1, 100)
        self.order = check_int("order", order, 1, 6)
        self.capacity = None if capacity is None else check_positive("capacity", capacity)
        self.substeps = check_int("substeps", substeps, 1, 10_000)
        self.n_init = check_int("n_init", n_init, 1, 10_000)
        self.starts = tuple(check_positive("starts", float(f)) for f in starts)
        if not self.starts:
            raise ValueError("starts must hold at least one fraction")
        self.max_epochs = check_int("max_epochs", max_epochs, 1, 1_000_000)
        self.n_inputs: int | None = None
        self.weights: np.ndarray | None = None  # (n_w,): the tanks' HONUs, tank by tank
        self.spill: np.ndarray | None = None  # (n_tanks - 1,)
        self.typical_levels: np.ndarray | None = None  # mean fitted levels: simulate's start
        self.result: FitResult | None = None
        self.learner: Any = None  # no online learner adapts it: not linear in its weights

    # -- structure ---------------------------------------------------------------------
    def _sizes(self, n_inputs: int) -> list[int]:
        """Weights of each tank's HONU."""
        lengths = [3 + n_inputs] + [4] * (self.n_tanks - 1)
        return [n_features(n, self.order) for n in lengths]

    @property
    def n_inputs(self) -> int | None:
        """Input channels (set by :meth:`fit`, :meth:`set_weights` or :meth:`load`)."""
        return self._n_inputs

    @n_inputs.setter
    def n_inputs(self, value: int | None) -> None:
        self._n_inputs = value
        # where each tank's weights start in a parameter row, and where the spill starts
        self.bounds: list[int] | None = (
            None if value is None else [int(b) for b in np.cumsum([0, *self._sizes(value)])]
        )

    def regressor_names(self, tank: int) -> list[str]:
        """Names of the entries of tank ``tank``'s (0-based) HONU input."""
        if tank == 0:
            inputs = ["u"] if self.n_inputs == 1 else [f"u{j + 1}" for j in range(self.n_inputs)]
            return ["1", *inputs, "sqrt(x1)", "x1"]
        return ["1", f"sqrt(x{tank})", f"sqrt(x{tank + 1})", f"x{tank + 1}"]

    def equation(self, precision: int = 4) -> str:
        """The fitted rates, one line per tank."""
        if self.weights is None:
            raise RuntimeError("the unit is not fitted yet")
        bounds, lines = self.bounds, []
        for i in range(self.n_tanks):
            names = term_names(self.order, self.regressor_names(i))
            w = self.weights[bounds[i] : bounds[i + 1]]
            terms = " ".join(f"{c:+.{precision}g}*{n}" for c, n in zip(w, names, strict=True))
            if i > 0:
                terms += f", plus {self.spill[i - 1]:.{precision}g} of tank {i}'s overflow"
            lines.append(f"dx{i + 1}/dt = {terms}")
        return "\n".join(lines)

    def set_weights(self, weights: Any, spill: Any = ()) -> None:
        """Set the rates' weights (one sequence per tank) and the spill fractions."""
        sizes = [len(np.ravel(w)) for w in weights]
        if len(sizes) != self.n_tanks:
            raise ValueError(f"need weights for {self.n_tanks} tanks, got {len(sizes)}")
        n_inputs = next((m for m in range(1, 20) if self._sizes(m) == sizes), None)
        if n_inputs is None:
            raise ValueError(f"weight counts {sizes} fit no input count at order {self.order}")
        spill = np.asarray(spill, dtype=float).ravel()
        if spill.size != self.n_tanks - 1:
            raise ValueError(f"need {self.n_tanks - 1} spill fractions, got {spill.size}")
        self.n_inputs = n_inputs
        self.weights = np.concatenate([np.ravel(w) for w in weights]).astype(float)
        self.spill = spill
        if self.typical_levels is None:
            self.typical_levels = np.full(self.n_tanks, 0.5 * (self.capacity or 1.0))

    @property
    def divergence_limit(self) -> float:
        """A level beyond which a run counts as diverged (NaN from there on)."""
        return 1e6 * (1.0 + (self.capacity or 1.0))

    @property
    def n_parameters(self) -> int:
        """Fitted weights and spill fractions (initial levels excluded)."""
        if self.weights is None:
            raise RuntimeError("the unit is not fitted yet")
        return self.weights.size + self.spill.size

    # -- dynamics ----------------------------------------------------------------------
    def rates(self, x: np.ndarray, u: np.ndarray, params: np.ndarray) -> np.ndarray:
        """``dx/dt`` (B, n) below capacity, levels (B, n), inputs (B, m), a parameter row each.

        ``params`` (B, n_w + n - 1): weights then spill fractions (used by the overflow,
        :meth:`_advance`).
        """
        bounds = self.bounds
        root = np.sqrt(np.maximum(x, 0.0))
        out = np.empty_like(x)
        for i in range(self.n_tanks):
            w = params[:, bounds[i] : bounds[i + 1]]
            if i == 0:
                signals = [*u.T, root[:, 0], x[:, 0]]
            else:
                signals = [root[:, i - 1], root[:, i], x[:, i]]
            if self.order == 1:  # the hot path of the fit: a weighted sum, no col^r array
                rate = w[:, 0].copy()
                for j, signal in enumerate(signals, start=1):
                    rate += w[:, j] * signal
            else:
                z = np.column_stack([np.ones(x.shape[0]), *signals])
                rate = np.einsum("bl,bl->b", col(z, self.order), w)
            out[:, i] = rate
        return out

    def _kernel_args(self) -> tuple:
        """The compiled run's constants: bounds, factor tables, capacity, substep, limit."""
        first, rest = tank_run.factor_tables(self.n_inputs, self.order)
        capacity = -1.0 if self.capacity is None else float(self.capacity)
        bounds = np.asarray(self.bounds, dtype=np.int64)
        h = self.dt / self.substeps
        return bounds, first, rest, capacity, h, self.substeps, self.divergence_limit

    def _advance(self, x: np.ndarray, u: np.ndarray, params: np.ndarray) -> np.ndarray:
        """One sample period: RK4 with the input held, then each substep's overflow.

        What a substep lifts a level above the capacity overflows: tank i keeps the
        capacity and a fraction ``s_i`` of the excess goes into tank i + 1 (tank by tank,
        so a spill may overflow the next one too). Removing the excess after the step,
        rather than switching the rate at the brim, keeps the run continuous in the
        parameters (a kink, not a jump, where a tank starts to overflow), which the
        finite-difference Jacobian of the fit needs. Levels (B, n), inputs (B, m),
        parameter rows (B, .); a level beyond :attr:`divergence_limit` makes the row NaN.
        Compiled (:mod:`agents.models.tanks.run`).
        """
        out = np.array(x, dtype=float, order="C")
        u = np.ascontiguousarray(np.broadcast_to(u, (out.shape[0], self.n_inputs)), dtype=float)
        params = np.ascontiguousarray(np.broadcast_to(params, (out.shape[0], params.shape[-1])))
        tank_run.advance(out, u, params, *self._kernel_args())
        return out

    def run(self, u: np.ndarray, levels: np.ndarray, params: np.ndarray, full=False):
        """Outputs (P, N) from initial levels (P, n) for parameter rows (P, ...).

        ``full``: also the levels (P, N, n) at every sample. Compiled
        (:mod:`agents.models.tanks.run`): a fit's loss runs take milliseconds.
        """
        levels = np.ascontiguousarray(levels, dtype=float)
        params = np.ascontiguousarray(np.broadcast_to(params, (levels.shape[0], params.shape[-1])))
        shape = (levels.shape[0], u.shape[0], self.n_tanks) if full else (0, 0, 0)
        states = np.empty(shape)
        u = np.ascontiguousarray(u, dtype=float)
        out = tank_run.run(u, levels, params, *self._kernel_args(), states)
        return (out, states) if full else out

    # -- fitting (agents.models.tanks.fit) -----------------------------------------------
    def fit(
        self,
        u: Any,
        y: Any,
        learner: Any = None,
        mode: str = "dynamic",
        init: str = "auto",
        progress: bool = False,
    ) -> FitResult:
        """Fit on the free-run error from every start; keep the lowest training loss.

        Parameters
        ----------
        u : array (N,) or (N, m), or a list of them
            Inputs (e.g. pump voltages), held over each sample.
        y : array (N,), or a list of them
            The last tank's level (``y[k]`` is the level when ``u[k]`` is applied).
        learner : LevenbergMarquardt, optional
            The learner of every stage (default ``LevenbergMarquardt(max_epochs)``).
        mode : {"dynamic"}
            The levels are hidden: only the free-run (output) error can be fitted.
        init : {"auto", "current"}
            ``"auto"``: every start of ``starts``; ``"current"``: one run of every weight
            from the current ones, the initial levels from each record's head.
        progress : bool
            Draw a progress bar over the starts on stderr.

        Returns
        -------
        FitResult
            The best start's history; ``message`` lists every start's final RMSE.
        """
        if mode != "dynamic":
            raise ValueError(
                f"the tank levels are hidden: only mode='dynamic' (the free-run error) can be "
                f"fitted, got mode={mode!r}"
            )
        check_choice("init", init, ("auto", "current"))
        if learner is not None and not isinstance(learner, LevenbergMarquardt):
            raise TypeError(f"learner must be a LevenbergMarquardt, got {type(learner).__name__}")
        if init == "current" and self.weights is not None:
            self.result = tank_fit.refit(self, as_recordings(u, y), learner)
            return self.result
        self.result = tank_fit.fit_starts(self, as_recordings(u, y), learner, progress)
        return self.result

    # -- the step API (agents.core.protocol) --------------------------------------------
    @property
    def max_lag(self) -> int:
        """Head samples that fix the hidden levels: ``n_init``."""
        return self.n_init

    def prepare_stream(self, n_inputs: int, n_outputs: int, source: str = "the stream") -> None:
        """Check that the unit is fitted for a stream of these channel counts."""
        self.params()
        check_channels(self.n_inputs, 1, n_inputs, n_outputs, source)

    def start(self, y_head: Any, u_head: Any = None) -> dict[str, Any]:
        """A state from measured levels ``y_head`` (h,) and inputs ``u_head`` (h - 1, m).

        The levels at the head's last sample come from the whole head
        (:meth:`initial_levels`, bounded least squares). A head shorter than ``n_init``
        gives a state whose :meth:`step` returns None until :meth:`observe` has
        completed it. ``u_head`` None: zero input.
        """
        self.params()
        y2, u2 = as_head(y_head, u_head, self.n_inputs, 1)
        state: dict[str, Any] = {"levels": None, "y": list(y2[:, 0]), "u": list(u2)}
        self._complete(state)
        return state

    def _complete(self, state: dict[str, Any]) -> None:
        """Fit the levels once the head holds ``n_init`` samples."""
        if state["levels"] is not None or len(state["y"]) < self.n_init:
            return
        y1, u_pad = np.array(state["y"]), np.vstack([*state["u"], np.zeros(self.n_inputs)])
        start = self.initial_levels(u_pad, y1)
        state["levels"] = self.run(u_pad, start[None], self.params(), full=True)[1][:, -1]

    def step(self, state: dict[str, Any], u: Any) -> np.ndarray | None:
        """Advance the levels one sample under ``u`` (held); return the measured level.

        An input that is not finite (or not real, or of another size) is refused with a
        ValueError and the state kept.
        """
        ua = step_sample("step: u", u, self.n_inputs, float).reshape(1, self.n_inputs)
        if not math.isfinite(ua.sum()):  # one NaN would stay in the levels for good
            raise ValueError(f"step: u must be finite, got {ua[0].tolist()}; the state is kept")
        if state["levels"] is None:
            state["u"].append(ua[0])
            return None
        with np.errstate(all="ignore"):
            x = self._advance(state["levels"], ua, self.params())
        state["levels"] = np.where(np.abs(x) < self.divergence_limit, x, np.nan)
        return state["levels"][0, -1:].copy()

    def observe(self, state: dict[str, Any], y: Any) -> None:
        """The measured level replaces the last tank's; the hidden levels stay the model's.

        A level that is not finite is skipped (a lost sample: the prediction stands).
        """
        level = float(step_sample("observe: y", y, 1, float)[0])
        if not math.isfinite(level):
            return
        if state["levels"] is None:
            state["y"].append(level)
            self._complete(state)
            return
        top = np.inf if self.capacity is None else self.capacity
        state["levels"][0, -1] = np.clip(level, 0.0, top)

    def predict(self, u: Any, y: Any, steps_ahead: int = 1) -> np.ndarray:
        """``out[t]``: the level predicted from the levels measured up to ``t - steps_ahead``.

        The hidden levels come from the first ``n_init`` samples (:meth:`start`), then from
        the model run with every measured level put in (:meth:`observe`); from each origin
        the model then runs ``steps_ahead`` samples. The head is copied, and the first
        trajectory's shorter runs fill in.
        """
        check_count("steps_ahead", steps_ahead)
        many = is_recording_list(u)
        us = list(u) if many else [u]
        ys = list(y) if many else [y]
        params, outs = self.params(), []
        for ui, yi in zip(us, ys, strict=True):
            ua, ya = as_2d("u", ui, float), as_2d("y", yi, float)
            n_samples, m = ua.shape[0], min(self.n_init, ua.shape[0])
            # the levels from the head, then every measured level put in (the observer)
            state = self.start(ya[:m], ua[: m - 1])
            filtered = [state["levels"][0].copy()]
            for k in range(m - 1, n_samples - 1):
                self.step(state, ua[k])
                self.observe(state, ya[k + 1])
                filtered.append(state["levels"][0].copy())
            x = np.array(filtered)  # levels after each measurement from m - 1 on
            out = np.full(n_samples, np.nan)
            out[:m] = ya[:m, 0]
            origins = np.arange(m - 1, n_samples - 1)
            batch = np.broadcast_to(params, (origins.size, params.shape[1]))
            with np.errstate(all="ignore"):
                for s in range(steps_ahead):
                    t = np.minimum(origins + s, n_samples - 1)
                    x = self._advance(x[: origins.size], ua[t], batch)
                    if s < steps_ahead - 1 and m + s < n_samples:
                        out[m + s] = x[0, -1]  # start-up: the first trajectory
            targets = origins + steps_ahead
            keep = targets < n_samples
            out[targets[keep]] = x[keep, -1]
            outs.append(out if np.ndim(yi) == 1 else out[:, None])
        return outs if many else outs[0]

    # -- prediction --------------------------------------------------------------------
    def params(self) -> np.ndarray:
        """The weights then the spill fractions as one parameter row (1, n_w + n - 1)."""
        if self.weights is None:
            raise RuntimeError("the unit is not fitted yet: call fit() or set_weights()")
        return np.concatenate([self.weights, self.spill])[None]

    def initial_levels(self, u: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Levels (n,) that best reproduce the measured ``y[:n_init]`` under ``u``.

        Bounded least squares from the fit's mean levels with the last one at ``y[0]``;
        with one sample the hidden levels stay at the mean.
        """
        from scipy.optimize import least_squares

        head = y[: min(self.n_init, y.shape[0])]
        start = self.typical_levels.copy()
        start[-1] = head[0]
        if head.shape[0] < 2:
            return start
        top = np.inf if self.capacity is None else self.capacity
        start = np.clip(start, 0.0, top)
        params = self.params()

        def residual(levels):
            return self.run(u[: head.shape[0]], levels[None], params)[0] - head

        fit = least_squares(residual, start, bounds=(0.0, top))
        return fit.x

    def simulate(self, u: Any, y_head: Any = None, levels: Any = None) -> np.ndarray:
        """Free run of the measured level over ``u`` (NaN after a divergence).

        The initial levels come from ``levels`` if given, else from the first ``n_init``
        samples of ``y_head`` (:meth:`initial_levels`). A list of recordings gives a list.
        """
        params = self.params()
        many = is_recording_list(u)
        us = list(u) if many else [u]
        ys = list(y_head) if many and y_head is not None else [y_head] * len(us)
        outs = []
        for ui, yi in zip(us, ys, strict=True):
            ua = as_2d("u", ui, float)
            if ua.shape[1] != self.n_inputs:
                raise ValueError(f"u has {ua.shape[1]} channels, the unit {self.n_inputs}")
            if ua.shape[0] == 0:
                raise ValueError("simulate: u is empty (no sample to run)")
            if levels is not None:
                start = np.asarray(levels, dtype=float).ravel()
                if start.size != self.n_tanks:
                    raise ValueError(f"levels must hold {self.n_tanks} values, got {start.size}")
            elif yi is None:
                raise ValueError("give the measured y_head (its first samples) or the levels")
            else:
                head = as_2d("y_head", yi, float)
                if head.shape[0] == 0:
                    raise ValueError("y_head is empty: give its first samples or the levels")
                start = self.initial_levels(ua, head[:, 0])
            outs.append(self.run(ua, start[None], params)[0])
        return outs if many else outs[0]

    # -- persistence -------------------------------------------------------------------
    _SETTINGS = ("dt", "n_tanks", "order", "capacity", "substeps", "n_init", "max_epochs")

    def __repr__(self) -> str:
        fitted = "" if self.weights is None else f"{np.size(self.weights)} weights"
        return settings_repr(self, self._SETTINGS, fitted)

    def save(self, path: Any):
        """Save to one file (JSON settings and npz weights, no pickle); return its Path."""
        if self.weights is None:
            raise RuntimeError("the unit is not fitted yet: nothing to save")
        meta = {
            "class": type(self).__name__,
            "starts": list(self.starts),
            "n_inputs": self.n_inputs,
            **{k: getattr(self, k) for k in self._SETTINGS},
        }
        arrays = {"weights": self.weights, "spill": self.spill, "levels": self.typical_levels}
        return save_archive(path, meta, arrays)

    @classmethod
    def load(cls, path: Any) -> TankCascadeHONU:
        """Load a unit saved by :meth:`save`; a corrupt or foreign file raises ``ValueError``."""
        return load_saved(path, cls)

    @classmethod
    def from_archive(cls, meta: dict, arrays: dict) -> TankCascadeHONU:
        """The unit a file's metadata and arrays describe, every array checked."""
        unit = cls(**{k: meta[k] for k in cls._SETTINGS}, starts=tuple(meta["starts"]))
        unit.n_inputs = check_int("n_inputs", meta["n_inputs"], 1, 1000)
        n_w = sum(unit._sizes(unit.n_inputs))
        unit.weights = check_array("weights", arrays["weights"], (n_w,))
        unit.spill = check_array("spill", arrays["spill"], (unit.n_tanks - 1,))
        unit.typical_levels = check_array("levels", arrays["levels"], (unit.n_tanks,))
        return unit
