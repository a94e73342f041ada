"""The mechanism HONU: one class, two structures, one observer, one fit (see the package)."""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

import agents.models.mechanism.files as files
import agents.models.mechanism.kernel as kernel
import agents.models.mechanism.observer as observer
from agents.core.archive import load_saved, save_archive, saved_model
from agents.core.checks import (
    check_array,
    check_bool,
    check_choice,
    check_count,
    check_int,
    check_positive,
)
from agents.core.protocol import check_channels, check_fit_records, run_signals
from agents.core.reprs import settings_repr
from agents.core.results import FitResult
from agents.learners.batch import LevenbergMarquardt
from agents.maths.regressors import as_head, as_recordings, is_recording_list, step_sample
from agents.models.mechanism.consistent import ConsistentTerms
from agents.models.mechanism.free import FreeTerms
from agents.models.mechanism.screen import fold_fits
from agents.models.mechanism.training import train

STRUCTURES = ("consistent", "free")
WIDTHS = (41, 81, 161)  # the test functions' widths a fit chooses among (samples)


@saved_model
class MechanismHONU:
    r"""A torque-driven mechanism ``M(q) q'' + r(q, q') = B x``, observed by its own filter.

    ``structure="consistent"`` (default): ``M = Phi^T P Phi`` with ``P`` positive definite,
    Coriolis from M, a potential, friction ``>= 0``: it cannot create energy
    (:mod:`.consistent`). ``structure="free"``: every entry a HONU, each joint's equation
    free (:mod:`.free`): exact where the data are clean, unstable where they are not.
    ``x`` the inputs, or with an actuator lag ``tau x' = u - x`` its torques.

    Parameters
    ----------
    dt : float
        Sampling period (s).
    structure : {"consistent", "free"}
    mass_joints : "serial", "all", sequence of int or None
        The joints whose angles the mass matrix depends on; None: ``"serial"`` (every joint
        but the first: a serial chain's inertia ignores its base joint) for the consistent
        structure, ``"all"`` for the free one.
    mass_degree : int
        Degree of the trigonometric HONU ``psi = col^rm([1, sin q_m, cos q_m])``.
    gravity_degree : int or None
        Consistent: waves ``k`` with ``|k|_1 <= degree`` in the potential (None: 1 for one
        joint, 2 for several); free: the degree of ``col^rg([1, sin q, cos q])`` (None: 2).
    velocity_degree, velocity_trig_degree : int
        Free only: the velocity terms ``col^rc([1, sin q, cos q]) (x) col^rv([1, q'])``.
    substeps : int or None
        Steps per sample; None (default): the fewest that keep every mode of the fitted
        model accurate (``h |lambda| <= 0.05``, :func:`.observer.step_count`).
    outputs : {"angles", "state"}
        What the data and every prediction hold: ``q`` (n columns) or ``[q, q']`` (2n).
    spring : bool
        Springs (consistent ``k_j q_j^2 / 2`` in V; free a term ``q`` in h).
    coulomb : bool or float
        Smooth Coulomb friction ``f tanh(q'/s)``; True fits ``s`` on a grid, a float fixes it.
    actuator_lag : None, "fit" or float
        The lag ``tau`` of ``tau x' = u - x``; "fit" chooses it on a grid, a float fixes it (s).
    offset : bool
        Consistent: a constant offset torque per joint (free: its gravity constant is one).
    reference : bool
        The inputs are reference angles of P loops, one per joint: the torque is ``B (u - q)``.
    stencil, stencil_order : int
        The Savitzky-Golay stencil of ``estimator="differences"`` and of the online rows
        (order default stencil - 1: exact on clean data; 3 for noisy angles).
    integrator : {"auto", "rk4", "implicit"}
        The step: RK4 where it is accurate in at most 64 steps a sample (or, with
        ``substeps`` given, stable), else the L-stable implicit ROS2 (``auto``); or either
        always. ``auto`` is stable for every admissible parameter vector.

    Parameter counts of the consistent defaults (``mass_degree=1``, one input per joint)
    for 2 / 3 / 6 / 7 joints: 39 / 156 / 2337 / 4354 (the inertia ``P`` sets 21 / 120 /
    2211 / 4186 of them); with ``mass_degree=0``: 21 / 42 / 147 / 196. A fit refuses
    before building anything when its memory estimate (about ``160 N n p`` bytes for
    ``N`` samples, ``n`` joints, ``p`` parameters) exceeds 80 % of the memory available
    (at most 8 GiB), naming the options that set ``p``.

    Examples
    --------
    >>> import numpy as np
    >>> dt, n = 0.05, 1500
    >>> u = np.repeat(np.random.default_rng(0).uniform(-2, 2, n // 30 + 1), 30)[:n, None]
    >>> def f(s, tau):  # a pendulum: 0.2 q'' + 0.5 q' + 2 sin q = tau
    ...     return np.array([s[1], (tau - 2.0 * np.sin(s[0]) - 0.5 * s[1]) / 0.2])
    >>> s, y, h = np.zeros(2), np.zeros(n), dt / 10
    >>> for k in range(n - 1):  # RK4, the torque held over each sample
    ...     for _ in range(10):
    ...         k1 = f(s, u[k, 0]); k2 = f(s + h / 2 * k1, u[k, 0])
    ...         k3 = f(s + h / 2 * k2, u[k, 0]); k4 = f(s + h * k3, u[k, 0])
    ...         s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    ...     y[k + 1] = s[0]
    >>> unit = MechanismHONU(dt, substeps=4)
    >>> _ = unit.fit(u, y)
    >>> print(unit.equation(3))  # doctest: +NORMALIZE_WHITESPACE
    T = 1/2 q'^T M(q) q' with
      M11 = 0.2
    V = -2 cos(q1)
    friction: 0.5 q1'
    input: 1 u1
    >>> float(np.max(np.abs(unit.simulate(u, y[:10]) - y))) < 1e-3
    True
    """

    max_lag = 2  # two samples fix the angle and the velocity
    SETTINGS = (
        "dt",
        "structure",
        "mass_joints",
        "mass_degree",
        "gravity_degree",
        "velocity_degree",
        "velocity_trig_degree",
        "substeps",
        "outputs",
        "spring",
        "coulomb",
        "actuator_lag",
        "offset",
        "reference",
        "stencil",
        "stencil_order",
        "integrator",
    )

    def __init__(
        self,
        dt: float,
        structure: str = "consistent",
        mass_joints: Any = None,
        mass_degree: int = 1,
        gravity_degree: int | None = None,
        velocity_degree: int = 2,
        velocity_trig_degree: int = 1,
        substeps: int | None = None,
        outputs: str = "angles",
        spring: bool = False,
        coulomb: bool | float = False,
        actuator_lag: str | float | None = None,
        offset: bool = False,
        reference: bool = False,
        stencil: int = 13,
        stencil_order: int | None = None,
        integrator: str = "auto",
    ) -> None:
        self.dt = check_positive("dt", dt, upper=1e4)
        self.structure = check_choice("structure", structure, STRUCTURES)
        free = structure == "free"
        if mass_joints is None or isinstance(mass_joints, str):  # None: the structure's own
            self.mass_joints = check_choice("mass_joints", mass_joints, (None, "serial", "all"))
        else:
            self.mass_joints = [check_int("mass_joints entry", j, 0, 99) for j in mass_joints]
        self.mass_degree = check_int("mass_degree", mass_degree, 0, 6)
        self.gravity_degree = (
            None if gravity_degree is None else check_int("gravity_degree", gravity_degree, 0, 8)
        )
        self.velocity_degree = check_int("velocity_degree", velocity_degree, 1, 6)
        self.velocity_trig_degree = check_int("velocity_trig_degree", velocity_trig_degree, 0, 6)
        self.substeps = None if substeps is None else check_int("substeps", substeps, 1, 10_000)
        self.outputs = check_choice("outputs", outputs, ("angles", "state"))
        self.spring, self.offset = check_bool("spring", spring), check_bool("offset", offset)
        self.reference = check_bool("reference", reference)
        if free and self.offset:
            raise ValueError("offset=True is the consistent structure's: a free one has it already")
        self.coulomb = _option("coulomb", coulomb, (False, True))
        self.actuator_lag = _option("actuator_lag", actuator_lag, (None, "fit"))
        self.coulomb_scale = None if isinstance(self.coulomb, bool) else float(self.coulomb)
        self.lag = None if self.actuator_lag in (None, "fit") else float(self.actuator_lag)
        self.stencil = check_int("stencil", stencil, 3, 1001)
        if self.stencil % 2 == 0:
            raise ValueError(f"stencil must be odd, got {stencil}")
        self.stencil_order = (
            None if stencil_order is None
            else check_int("stencil_order", stencil_order, 2, self.stencil - 1)
        )  # fmt: skip
        self.integrator = check_choice("integrator", integrator, ("auto", "rk4", "implicit"))
        self.terms: Any = None
        self.theta: np.ndarray | None = None
        self.fixed: np.ndarray | None = None  # the parameters held at +-1 (the torque unit)
        self.noise_std: np.ndarray | None = None  # measurement noise per output
        self.process_noise: np.ndarray | None = None  # random acceleration per joint
        self.angle_scale: np.ndarray | None = None  # the spread of the training data
        self.velocity_scale: np.ndarray | None = None
        self.result: FitResult | None = None
        self.learner: Any = None
        self.probes: tuple | None = None  # training states and inputs (not saved): the steps
        self._cache: dict = {}

    def __repr__(self) -> str:
        fitted = "" if self.theta is None else (
            f"{self.n_joints} joint(s), {self.n_inputs} input(s), {self.n_parameters} parameters"
        )  # fmt: skip
        return settings_repr(self, self.SETTINGS, fitted)

    # -- sizes and structure -------------------------------------------------------------
    def _require(self) -> None:
        if self.theta is None:
            raise RuntimeError("the unit is not fitted yet: call fit() first")

    @property
    def n_joints(self) -> int:
        """Joints (angles)."""
        self._require()
        return self.terms.n

    @property
    def n_inputs(self) -> int:
        """Inputs."""
        self._require()
        return self.terms.m

    @property
    def n_outputs(self) -> int:
        """Measured outputs: n (angles) or 2n (state)."""
        return self.n_joints * (2 if self.outputs == "state" else 1)

    @property
    def n_states(self) -> int:
        """The filter's state: ``[q, q']`` and one actuator torque per input with a lag."""
        return 2 * self.n_joints + (self.n_inputs if self.lag else 0)

    @property
    def n_parameters(self) -> int:
        """Fitted parameters (the fixed ones excluded)."""
        self._require()
        return self.terms.n_parameters - self.fixed.size

    @property
    def savgol_order(self) -> int:
        """The Savitzky-Golay polynomial order: ``stencil_order``, or ``stencil - 1``."""
        return self.stencil - 1 if self.stencil_order is None else self.stencil_order

    def mass_joint_list(self, n: int) -> list[int]:
        """The joints the mass depends on, for ``n`` joints."""
        joints = self.mass_joints or ("all" if self.structure == "free" else "serial")
        if joints == "serial":
            return list(range(1, n))
        return list(range(n)) if joints == "all" else list(joints)

    def gravity_of(self, n: int) -> int:
        """The gravity degree for ``n`` joints (the default where None)."""
        if self.gravity_degree is not None:
            return self.gravity_degree
        return 2 if self.structure == "free" else min(n, 2)

    def terms_for(self, n: int, m: int) -> Any:
        """The terms of this unit's settings for ``n`` joints and ``m`` inputs (sizes checked)."""
        files.check_sizes(self, n, m)
        common = {"mass_joints": self.mass_joint_list(n), "mass_degree": self.mass_degree}
        common.update(spring=self.spring, coulomb=self.coulomb is not False)
        if self.structure == "free":
            return FreeTerms(
                n, m, gravity_degree=self.gravity_of(n), velocity_degree=self.velocity_degree,
                velocity_trig_degree=self.velocity_trig_degree, reference=self.reference, **common
            )  # fmt: skip
        terms = ConsistentTerms(
            n, m, gravity_degree=self.gravity_of(n), offset=self.offset,
            reference=self.reference, **common
        )  # fmt: skip
        terms.dt = self.dt  # the inertia floor of the sampling period (constraints.mass_floor)
        return terms

    def size_hint(self, n: int | None = None, m: int | None = None) -> str:
        """What sets the parameter count (for refusals): the options and their share."""
        n = self.terms.n if n is None else n
        m = self.terms.m if m is None else m
        total, inertia = files.parameter_count(self, n, m)
        joints = self.mass_joint_list(n)
        return (
            f"mass_degree={self.mass_degree} over mass_joints={self.mass_joints!r} "
            f"({len(joints)} joints) set {inertia} of the {total}; mass_degree=0 or fewer "
            "mass_joints shrink it"
        )

    def divergence_hint(self) -> str:
        """Why a free run may diverge on its own data, and what to change."""
        if self.structure == "free":
            return "the free structure can create energy: try structure='consistent'"
        steps, implicit = self.integration
        return (
            f"the model is passive as an ODE, so this is its step ({steps} "
            f"{'implicit (ROS2)' if implicit else 'RK4'} steps of {self.dt / steps:.3g} s a "
            "sample): pass integrator='implicit' or a larger substeps"
        )

    def use_terms(self, terms: Any) -> None:
        """Take new terms: every table derived from the old ones is dropped."""
        self.terms = terms
        self._cache = {}

    # -- parameters ----------------------------------------------------------------------
    def set_theta(self, theta: np.ndarray, keep_steps: bool = False) -> None:
        """Set the full parameter vector, made admissible first (projected, fixed ones +-1).

        ``keep_steps``: keep the steps per sample (an online update's small change).
        """
        if self.terms is None or self.fixed is None:
            raise RuntimeError("the unit has no terms yet: fit it (or load one) first")
        theta = self.terms.project(np.asarray(theta, dtype=float))
        theta[self.fixed] = np.where(theta[self.fixed] >= 0, 1.0, -1.0)
        self.theta = theta
        kept = ("free", "steps") if keep_steps else ("free",)
        self._cache = {k: v for k, v in self._cache.items() if k in kept}

    @property
    def free_mask(self) -> np.ndarray:
        """Indices of theta an online learner adapts: all but the fixed ones."""
        if "free" not in self._cache:
            self._cache["free"] = np.setdiff1d(np.arange(self.terms.n_parameters), self.fixed)
        return self._cache["free"]

    @property
    def parameters(self) -> np.ndarray:
        """The parameters an online learner adapts (1, p): theta without the fixed ones."""
        self._require()
        return self.theta[self.free_mask][None, :]

    @parameters.setter
    def parameters(self, value: np.ndarray) -> None:
        w = check_array("parameters", value, (1, self.n_parameters))
        theta = self.theta.copy()
        theta[self.free_mask] = w[0]
        self.set_theta(theta, keep_steps=True)  # an online update: the fit's steps stand

    def kernel_model(self, theta: np.ndarray | None = None, scale=None, lag=None) -> tuple:
        """The compiled kernel's model tuple of ``theta`` (default: the unit's, cached)."""
        self._require()
        own = theta is None and scale is None and lag is None
        if own and "model" in self._cache:
            return self._cache["model"]
        model = self.terms.kernel(
            self.theta if theta is None else theta,
            self.coulomb_scale if scale is None else scale,
            self.lag if lag is None else lag,
            self.reference,
            self.integration[1],
        )
        if own:
            self._cache["model"] = model
        return model

    @property
    def steps(self) -> int:
        """Steps per sample (:func:`.observer.step_count`): ``substeps``, or derived."""
        return self.integration[0]

    @property
    def integration(self) -> tuple[int, bool]:
        """Steps per sample and whether they are implicit (:func:`.observer.step_count`)."""
        self._require()
        if "steps" not in self._cache:
            self._cache["steps"] = observer.step_count(
                self, self.theta, self.coulomb_scale, self.lag
            )
        return self._cache["steps"]

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """``M(q)`` (N, n, n) at angles ``q`` (N, n)."""
        self._require()
        return self.terms.mass(self.theta, np.atleast_2d(q))

    def accelerations(self, q: np.ndarray, v: np.ndarray, x: np.ndarray) -> np.ndarray:
        """``q''`` (N, n) at angles and velocities (N, n) under torques ``x`` (N, m) (compiled)."""
        self._require()
        q, v, x = (np.ascontiguousarray(np.atleast_2d(a), dtype=float) for a in (q, v, x))
        out = np.empty_like(q)
        kernel.batch_accelerations(q, v, x, self.kernel_model(), out)
        return out

    def energy(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``T + V`` (N,) at angles and velocities (N, n), in the model's torque unit."""
        self._require()
        if not self.terms.has_energy:
            raise ValueError("the free structure has no energy: it is not Lagrangian")
        return self.terms.energy(self.theta, np.atleast_2d(q), np.atleast_2d(v))

    # -- fitting -------------------------------------------------------------------------
    def _recordings(self, u: Any, y: Any) -> list:
        recs = as_recordings(u, y)
        check_fit_records(recs, "MechanismHONU.fit")
        n_out = recs[0][1].shape[1]
        if self.outputs == "state" and n_out % 2:
            raise ValueError(f'outputs="state" needs [q, q\'] (2n columns), got {n_out} columns')
        return recs

    def fit(
        self,
        u: Any,
        y: Any,
        learner: Any = None,
        mode: str = "static",
        init: str = "auto",
        width: int | None = None,
        iterations: int | None = None,
        sparsity: float = 0.0,
        horizon: int | None = None,
        smoothed: list | None = None,
        estimator: str = "auto",
        process_noise: float | None = None,
    ) -> FitResult:
        """Fit on one record or a list of records: equation error, smoother, output error.

        Parameters
        ----------
        u : array (N,) or (N, m), or a list of them
            Inputs, held over each sample period (``y[k+1]`` follows ``u[k]``).
        y : array (N, n) or (N, 2n), or a list of them
            Angles (rad), or the state with ``outputs="state"``.
        learner : LevenbergMarquardt, optional
            The refinement's learner (dynamic mode; default 20 epochs, ``tol=1e-6``).
        mode : {"static", "dynamic"}
            Static: the equation error (and the smoother). Dynamic: that, then the
            free-run error of windows of ``horizon`` samples, refined by L-M (:mod:`.refine`).
        init : {"auto", "current"}
            ``"current"``: start from the current parameters.
        width : int, optional
            Weak form: samples per test function; default the one of 41, 81 and 161 (those
            the records can carry) whose first fit predicts best (the filter's likelihood).
        iterations : int, optional
            Alternations of the model's own RTS smoother and the least squares after the
            first pass (default 2 consistent, 0 free: a free model's smoother may diverge).
        sparsity : float
            Drop terms contributing less than this fraction of the input's column.
        horizon : int, optional
            Dynamic: samples per window (default 100 consistent, 200 free).
        smoothed : list of (q, q', q'') arrays, optional
            Each record's model-free smoothed kinematics (:func:`.observer.kinematic`),
            reused instead of smoothed again (model selection smooths once).
        estimator : {"auto", "weak", "differences"}
            The equation error: the weak form (any input, noisy angles) or central
            differences where the inputs are held (exact on clean held-step data); auto:
            whichever's first fit the filter's innovations prefer (differences only where
            the inputs are held steps). ``result.learners`` says which.
        process_noise : float, optional
            The observer's random acceleration per joint as a multiple of the records'
            typical acceleration (RMS of the smoothed ``q''``). Default: the one whose
            filter innovations are likeliest (a search of about 8 filter passes over the
            records, most of a static fit's time); given, no search (model selection's
            race ranks its first rung so: the process noise only starts its free runs).

        Returns
        -------
        FitResult
            ``loss`` the equation residual per pass (relative to the input's column),
            ``status`` ``"diverged"`` if the free run diverges on a training record.
        """
        check_choice("mode", mode, ("static", "dynamic"))
        check_choice("init", init, ("auto", "current"))
        check_choice("estimator", estimator, ("auto", "weak", "differences"))
        free = self.structure == "free"
        horizon = check_int("horizon", (200 if free else 100) if horizon is None else horizon, 2)
        if learner is not None and not isinstance(learner, LevenbergMarquardt):
            raise TypeError(f"learner must be a LevenbergMarquardt, got {type(learner).__name__}")
        iterations = check_int(
            "iterations", (0 if free else 2) if iterations is None else iterations, 0
        )
        widths = WIDTHS if width is None else (check_int("width", width, 5),)
        if process_noise is not None:
            process_noise = check_positive("process_noise", process_noise)
        if not (isinstance(sparsity, (int, float)) and 0 <= sparsity < np.inf):
            raise ValueError(f"sparsity must be a number >= 0, got {sparsity!r}")
        recs = self._recordings(u, y)
        if smoothed is not None and len(smoothed) != len(recs):
            raise ValueError(f"smoothed has {len(smoothed)} records, the data {len(recs)}")
        self.result = train(
            self, recs, mode, init, widths, iterations, sparsity, horizon, learner, smoothed,
            estimator, process_noise,
        )  # fmt: skip
        return self.result

    def refine(self, u: Any, y: Any, horizon: int | None = None, learner: Any = None) -> FitResult:
        """The output-error refinement alone: ``fit(mode="dynamic", init="current")``."""
        self._require()
        return self.fit(u, y, learner, mode="dynamic", init="current", horizon=horizon)

    def screen(self, u, y, holdouts: list, smoothed=None, width: int = 81, sparsity: float = 0.0):
        """Cheap fits for model selection: one weak-form solve per fold (:mod:`.screen`).

        ``holdouts[f][r]`` is fold f's held-out ``(start, stop)`` block of record r (or None).
        """
        recs = self._recordings(u, y)
        for holdout in holdouts:
            if len(holdout) != len(recs):
                raise ValueError(f"a holdout lists {len(holdout)} records, the data {len(recs)}")
        width = check_int("width", width, 5)
        width = min(width, max(5, (min(len(ui) for ui, _ in recs) // 3) | 1))
        return fold_fits(self, recs, smoothed, holdouts, width, float(sparsity))

    # -- prediction ----------------------------------------------------------------------
    def _pairs(self, u: Any, y: Any, call: str, whole: bool = False):
        many = is_recording_list(u)
        us, ys = (list(u), list(y)) if many else ([u], [y])
        if len(us) != len(ys):
            raise ValueError(f"{call}: {len(us)} input records and {len(ys)} output records")
        pairs = [
            run_signals(ui, yi, self.n_inputs, self.n_outputs, 1, whole, call)
            for ui, yi in zip(us, ys, strict=True)
        ]
        for _, ya, _ in pairs:  # NaN is a lost sample; a head of nothing but lost ones is no start
            blind = ~np.isfinite(ya).any(axis=0)
            if blind.any():
                raise ValueError(
                    f"{call}: output {int(np.flatnonzero(blind)[0])} has no finite sample to "
                    "start from (every one is NaN)"
                )
        return many, pairs

    def simulate(self, u: Any, y_head: Any) -> Any:
        """The free run over ``u`` from the state fitted to the head ``y_head`` (NaN: diverged)."""
        self._require()
        many, pairs = self._pairs(u, y_head, "simulate")
        outs = [observer.simulate(self, ua, ya) for ua, ya, _ in pairs]
        outs = [o[:, 0] if one_d else o for o, (_, _, one_d) in zip(outs, pairs, strict=True)]
        return outs if many else outs[0]

    def predict(self, u: Any, y: Any, steps_ahead: int | None = 1) -> Any:
        """``out[t]`` predicted from outputs up to ``t - steps_ahead``, inputs up to ``t - 1``."""
        self._require()
        if steps_ahead is None:
            return self.simulate(u, y)
        steps = check_count("steps_ahead", steps_ahead)
        many, pairs = self._pairs(u, y, "predict", whole=True)
        outs = [observer.predict(self, ua, ya[: ua.shape[0]], steps) for ua, ya, _ in pairs]
        outs = [o[:, 0] if one_d else o for o, (_, _, one_d) in zip(outs, pairs, strict=True)]
        return outs if many else outs[0]

    # -- the step API (a filter) -----------------------------------------------------------
    def prepare_stream(self, n_inputs: int, n_outputs: int, source: str = "the stream") -> None:
        """Check that the unit is fitted for a stream of these channel counts."""
        self._require()
        check_channels(self.n_inputs, self.n_outputs, n_inputs, n_outputs, source)

    def start(self, y_head: Any, u_head: Any = None) -> observer.ObserverState:
        """A filter state from measured outputs ``y_head`` (h, n_out) and inputs ``u_head``."""
        self._require()
        y2, u2 = as_head(y_head, u_head, self.n_inputs, self.n_outputs)
        return observer.stream_start(self, y2, u2)

    def step(self, state: observer.ObserverState, u: Any) -> np.ndarray:
        """The filter's prediction of the next output under input ``u`` (held)."""
        return observer.stream_step(self, state, step_sample("step: u", u, self.n_inputs, float))

    def observe(self, state: observer.ObserverState, y: Any) -> None:
        """The measured output corrects the state (the filter's update)."""
        observer.stream_observe(self, state, step_sample("observe: y", y, self.n_outputs, float))

    def state_row(self, state: observer.ObserverState) -> np.ndarray:
        """The state as one row ``[q, q', x]``: a stack of them is what :meth:`step_rows` takes."""
        return state.x.copy()

    def start_row(self, y_head: Any, u_head: Any = None) -> np.ndarray:
        """``state_row(start(y_head, u_head))``."""
        return self.state_row(self.start(y_head, u_head))

    def step_rows(self, rows: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`step` of a stack of states ``rows`` (B, ns) under ``u`` (B, m): one call."""
        out = observer.runs_from(self, rows, np.asarray(u, dtype=float)[:, None, :], np.inf)[:, 0]
        return out, out[:, : self.n_outputs]

    def adaptation(self, state: observer.ObserverState, y: Any):
        """``(C, e)`` of the balance over one sample, from the measurements alone.

        ``int_(t_j)^(t_j+1) (dp/dt - c + (the rest) - B x) dt = 0`` with the momentum
        difference exact and the other terms by the trapezoid rule (:func:`.weak.balance_rows`)
        between two consecutive states estimated from the measured outputs, not from the
        model (:func:`.observer.measured_states`: a model's own filter would agree with its
        errors). ``C`` (n, p): every joint's row on the one parameter row; ``e`` (n,) its
        residual. None before the history is long enough.
        """
        if not state.pending or observer.is_outlier(state, np.asarray(y, dtype=float).ravel()):
            return None  # nothing predicted, or a glitch the update will refuse
        states = observer.measured_states(self, state, np.asarray(y, dtype=float).reshape(-1))
        if states is None:
            return None
        rows = self.balance_rows(*states)
        return rows[:, self.free_mask], -rows @ self.theta

    def balance_rows(self, s0: np.ndarray, s1: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Rows (n, p) of the balance between states ``s0`` and ``s1`` under ``u``."""
        return observer.balance(self, s0, s1, u)

    # -- printing and files ----------------------------------------------------------------
    def equation(self, precision: int = 4) -> str:
        """The fitted model as text (consistent: M, V, friction, input; free: a line a joint)."""
        self._require()
        return self.terms.describe(self.theta, precision, self.coulomb_scale, self.lag)

    def save(self, path: Any):
        """Save to one file (JSON settings, npz arrays, no pickle); return its Path."""
        self._require()
        return save_archive(path, files.meta_of(self), files.arrays_of(self))

    @classmethod
    def load(cls, path: Any) -> MechanismHONU:
        """Load a unit saved by :meth:`save` (or by the former classes); a damaged file raises."""
        return load_saved(path, MechanismHONU)

    @classmethod
    def from_archive(cls, meta: dict, arrays: dict) -> MechanismHONU:
        """The unit a file's metadata and arrays describe, every entry checked."""
        return files.restore(MechanismHONU, meta, arrays)


class LagrangianHONU(MechanismHONU):
    """Deprecated: ``MechanismHONU(dt, structure="consistent", ...)``, the same model."""

    def __init__(self, dt: float, **options: Any) -> None:
        warnings.warn(
            "LagrangianHONU is MechanismHONU(structure='consistent') now; the old name goes",
            DeprecationWarning,
            stacklevel=2,
        )
        super().__init__(dt, structure="consistent", **options)


def _option(name: str, value: Any, words: tuple) -> Any:
    """``value`` if it is one of ``words`` (by identity), else a positive finite float."""
    if any(value is w or (isinstance(w, str) and value == w) for w in words):
        return value
    if isinstance(value, (bool, str, np.bool_)) or value is None:
        raise ValueError(f"{name} must be one of {words} or a positive number, got {value!r}")
    return check_positive(name, value, upper=1e6)
