"""The one protocol every identification model speaks, and what the online engine needs.

Every model (:class:`agents.HONU` and its kin, :class:`agents.MechanismHONU`,
:class:`agents.TankCascadeHONU`) implements :class:`Model`; the identifier wrappers, the
model environment, the offline trainer and the harness are written against it only.

Signals follow one alignment: ``u[k]`` is applied while ``y[k]`` is measured and leads to
``y[k+1]``. A *head* is the first samples of a record: ``y_head`` (h, n_out) and the
inputs applied during it, ``u_head`` (h - 1, n_in) (the input that leads out of the
head is the first one given to :meth:`Model.step`).

The stateful free run, for the wrappers and the model environment::

    state = model.start(y_head, u_head)   # the model's (hidden) state from a head
    y_next = model.step(state, u_k)       # predict y[k+1]; the state advances on it
    model.observe(state, y_measured)      # optional: the measurement replaces it

``step`` alone is the free run (equal to :meth:`Model.simulate`); ``step`` then
``observe`` is the one-step-ahead predictor. ``step`` returns None while the state has
too short a history (a head shorter than the model needs): the engine then calls
``observe`` with each measurement until it is ready.

Files: ``save(path)`` writes one archive; a model class registers itself with
:func:`agents.core.archive.saved_model`, and ``from_archive(meta, arrays)`` builds it from
the file read once, so ``agents.load_model`` needs no table of classes.

A model linear in its parameters (:class:`LinearInParameters`) also gives the regressor
row of its last step, ``adaptation(state, y) -> (C, e)``: ``C`` (n_out, p) is
``d(model equation)_o / d(parameters)_o`` and ``e`` (n_out,) the error of that equation
for the measured ``y``, so that an online learner's ``update(parameters, C, e)`` adapts it.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from agents.core.results import FitResult


class Model(Protocol):
    """An identification model: fit, predict, simulate, step, count, print, save.

    Attributes
    ----------
    max_lag : int
        The head length :meth:`simulate` and :meth:`start` need at least.
    n_parameters : int
        The fitted parameters (initial states excluded).
    """

    max_lag: int

    @property
    def n_parameters(self) -> int:
        """The fitted parameters."""
        ...

    def prepare_stream(self, n_inputs: int, n_outputs: int, source: str = "the stream") -> None:
        """Get ready to step on a stream of these channel counts, or say why it cannot.

        A HONU takes the counts if it has none; every model checks them against its own
        and that it can step (fitted, scaled).
        """
        ...

    def fit(self, u: Any, y: Any, learner: Any = None, **options: Any) -> FitResult:
        """Fit on one record or a list of records; return (never patch) the result."""
        ...

    def predict(self, u: Any, y: Any, steps_ahead: int = 1) -> Any:
        """``out[t]``: ``y[t]`` predicted from outputs up to ``t - steps_ahead``."""
        ...

    def simulate(self, u: Any, y_head: Any) -> Any:
        """The free run over ``u`` from the head of ``y`` (a whole record may be given)."""
        ...

    def start(self, y_head: Any, u_head: Any = None) -> Any:
        """A step state from a head (``u_head`` None: the head was at rest, zero input)."""
        ...

    def step(self, state: Any, u: Any) -> np.ndarray | None:
        """Predict the next output under input ``u``; the state advances on it."""
        ...

    def observe(self, state: Any, y: Any) -> None:
        """The measured output replaces the state's newest one (or fills its history)."""
        ...

    def equation(self) -> str:
        """The fitted model as readable equations."""
        ...

    def save(self, path: Any) -> Any:
        """Write the model to one archive file (no pickle); return its path."""
        ...

    @classmethod
    def load(cls, path: Any) -> Any:
        """The model a :meth:`save` wrote (``agents.load_model`` reads any model's file)."""
        ...

    @classmethod
    def from_archive(cls, meta: dict, arrays: dict) -> Any:
        """The model from a file's metadata and arrays, read once (:func:`load_saved`)."""
        ...


class LinearInParameters(Model, Protocol):
    """A model whose equation is linear in its parameters: online learners adapt it.

    ``parameters`` (n_out, p) is read and set as a whole (the setter takes the array, it
    does not copy it). ``learner`` is the online learner the engine adapts it with (set
    by the engine; a HONU saves its state with the unit).
    """

    parameters: np.ndarray
    learner: Any

    def adaptation(self, state: Any, y: Any) -> tuple[np.ndarray, np.ndarray] | None:
        """``(C, e)`` of the last step for measured ``y``, or None (no equation yet)."""
        ...


class RowStepping(Model, Protocol):
    """A model that steps a stack of free runs in one call (the batched model environment).

    ``state_row(state)`` is a :meth:`Model.start` state as one flat row, ``start_row(y_head,
    u_head)`` the row of ``start(y_head, u_head)`` (without the state object); ``step_rows(
    rows, u)`` advances a stack of rows (B, d) under inputs (B, n_in) and returns the next
    rows and the outputs (B, n_out), row for row what :meth:`Model.step` gives.
    """

    def state_row(self, state: Any) -> np.ndarray:
        """The state as one row."""
        ...

    def start_row(self, y_head: Any, u_head: Any = None) -> np.ndarray:
        """``state_row(start(y_head, u_head))``."""
        ...

    def step_rows(self, rows: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The next rows and outputs of a stack of states."""
        ...


def steps_rows(model: Any) -> bool:
    """Whether ``model`` steps a stack of states in one call (:class:`RowStepping`)."""
    cls = type(model)
    names = ("state_row", "start_row", "step_rows")
    return all(callable(getattr(cls, name, None)) for name in names)


MEMBERS = (
    "max_lag",
    "n_parameters",
    "prepare_stream",
    "fit",
    "predict",
    "simulate",
    "start",
    "step",
    "observe",
    "equation",
    "save",
    "load",
    "from_archive",
)


def missing_members(model: Any) -> list[str]:
    """The protocol's members that ``model``'s class lacks.

    Looked up on the class, so that no property of an unfitted model is evaluated.
    """
    return [name for name in MEMBERS if not hasattr(type(model), name)]


def check_model(model: Any, who: str) -> None:
    """A TypeError naming what is missing unless ``model`` speaks :class:`Model`."""
    absent = missing_members(model)
    if absent:
        raise TypeError(
            f"{who} takes a model of the protocol (agents.core.protocol.Model); "
            f"{type(model).__name__} lacks {', '.join(absent)}"
        )


def check_channels(n_in: int, n_out: int, n_inputs: int, n_outputs: int, source: str) -> None:
    """A ValueError unless a model of ``n_in`` inputs and ``n_out`` outputs fits ``source``."""
    if (n_in, n_out) != (n_inputs, n_outputs):
        raise ValueError(
            f"the unit predicts {n_out} output(s) from {n_in} input(s); {source} has "
            f"{n_outputs} output and {n_inputs} input entries"
        )


def is_linear(model: Any) -> bool:
    """Whether online learners can adapt ``model`` (it has the regressor row)."""
    cls = type(model)
    return callable(getattr(cls, "adaptation", None)) and hasattr(cls, "parameters")


def run_signals(
    u: Any, y: Any, n_inputs: int, n_outputs: int, min_head: int, whole: bool, call: str
) -> tuple[np.ndarray, np.ndarray, bool]:
    """``u`` (N, n_inputs) and ``y`` (h, n_outputs) of one record for a model's run, checked.

    The shared checks of ``simulate`` and ``predict`` (every model gets the same
    errors): real numbers (no strings, no complex values silently truncated), the
    model's channel counts, finite inputs, at least ``min_head`` samples of ``y`` and,
    for ``whole`` (a prediction from measured outputs), one per input sample. Returns
    float arrays and whether ``y`` was one-dimensional.
    """
    arrays = []
    for name, value in (("u", u), ("y", y)):
        a = np.asarray(value)
        if a.dtype.kind not in "biuf":
            kind = "complex" if a.dtype.kind == "c" else a.dtype.name
            raise ValueError(f"{call}: {name} must hold real numbers, got {kind} values")
        a = a.astype(float)
        if a.ndim == 0 or a.ndim > 2:
            raise ValueError(f"{call}: {name} must be (N,) or (N, channels), got shape {a.shape}")
        arrays.append(a[:, None] if a.ndim == 1 else a)
    ua, ya = arrays
    one_d = np.ndim(y) == 1
    if ua.shape[0] == 0:
        raise ValueError(f"{call}: u is empty (no sample to run)")
    if ua.shape[1] != n_inputs:
        hint = " (transposed? samples go down the rows)" if ua.shape[0] == n_inputs else ""
        raise ValueError(f"{call}: u has {ua.shape[1]} input column(s), the model {n_inputs}{hint}")
    if ya.shape[1] != n_outputs:
        raise ValueError(f"{call}: y has {ya.shape[1]} output column(s), the model {n_outputs}")
    if not np.all(np.isfinite(ua)):
        bad = int(np.argmax(~np.all(np.isfinite(ua), axis=1)))
        raise ValueError(f"{call}: u must be finite; sample {bad} is not")
    if ya.shape[0] < min_head:
        raise ValueError(f"{call}: the model needs at least {min_head} measured sample(s) of y")
    if whole and ya.shape[0] < ua.shape[0]:
        raise ValueError(
            f"{call} needs y for every sample of u: u has {ua.shape[0]}, y {ya.shape[0]}"
        )
    return ua, ya, one_d


LARGEST = 1e100  # magnitudes above this overflow a fit's squares and products


def check_fit_records(recs: list, who: str) -> None:
    """The shared refusals of a fit's ``(u, y)`` records (every model gets the same words).

    Values beyond :data:`LARGEST` (their products overflow float64: rescale them), and
    an input that never changes (nothing separates its effect from a constant: the fit
    would report a gain it cannot see).
    """
    if not recs or any(len(r[0]) == 0 for r in recs):
        raise ValueError(f"{who}: a recording is empty (0 samples): pass recorded samples")
    for name, index in (("u", 0), ("y", 1)):
        top = max(float(np.max(np.abs(r[index]))) if r[index].size else 0.0 for r in recs)
        if not np.isfinite(top) or top > LARGEST:
            raise ValueError(
                f"{who}: {name} holds values up to {top:.3g}; their squares overflow "
                "float64: rescale the data (e.g. angles in rad, torques in N m) or normalize it"
            )
    if all(np.ptp(yi, axis=0).max(initial=0.0) == 0 for _, yi in recs):
        raise ValueError(
            f"{who}: the output never changes (every output column is constant): there is "
            "no response to identify; check the sensor channel or record while it moves"
        )
    if all(np.ptp(ui, axis=0).max(initial=0.0) == 0 for ui, _ in recs):
        raise ValueError(
            f"{who}: the input never changes (every input column is constant), so it does "
            "not excite the plant and its gain cannot be identified: record with a varying input"
        )
