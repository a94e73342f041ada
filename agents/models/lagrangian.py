"""A physically consistent mechanism HONU with a state observer (Lagrangian structure).

:class:`LagrangianHONU` models a torque-driven mechanism by its kinetic energy, potential
and friction (:mod:`agents.models.lagrangian_terms`): the mass matrix is a sum of squares
of trigonometric-HONU velocity features, ``M(q) = Phi(q)^T P Phi(q)`` with ``P`` positive
definite, the Coriolis and centrifugal terms come from M through the Euler-Lagrange
equation, gravity and springs from a potential, and friction is non-negative. Whatever
the weights, the unforced energy ``T + V`` never increases, so the model cannot create
energy, and under a bounded input its velocities stay bounded.

It speaks the one model protocol (:mod:`agents.core.protocol`). Its hidden velocity is
estimated by an extended Kalman filter on its own RK4 step
(:mod:`agents.models.lagrangian_observer`): ``start``/``observe`` are filter updates,
``simulate`` starts from the state filtered over the head, ``predict(k)`` is one filter
pass and k steps from every origin. Online learners adapt it through the momentum
balance over one sample (:meth:`LagrangianHONU.adaptation`), built from the filter's
estimates, on any input.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from agents.core.archive import load_saved, save_archive, saved_model
from agents.core.checks import (
    check_array,
    check_choice,
    check_count,
    check_int,
    check_optional_positive,
    check_positive,
    check_real,
)
from agents.core.protocol import check_channels, check_fit_records, run_signals
from agents.core.reprs import settings_repr
from agents.core.results import FitResult
from agents.learners.batch import LevenbergMarquardt
from agents.maths.regressors import as_head, as_recordings, is_recording_list, step_sample
from agents.models import lagrangian_fit as fitting
from agents.models import lagrangian_kernel as kernel
from agents.models import lagrangian_observer as observer
from agents.models.lagrangian_screen import fold_fits
from agents.models.lagrangian_terms import BLOCKS, LagrangianTerms
from agents.models.lagrangian_training import train

WIDTHS = (41, 81, 161)  # the test functions' widths a fit chooses among (samples)


@saved_model
class LagrangianHONU:
    r"""Consistent mechanism: ``d/dt dT/dq' - dT/dq + dV/dq + d q' + f tanh(q'/s) = B x + tau0``.

    ``T = 1/2 q'^T M(q) q'``, ``M(q) = Phi(q)^T P Phi(q)`` (``P`` positive definite, so M
    is at every q), ``V`` a trigonometric potential plus springs ``k >= 0``, viscous
    ``d >= 0`` and Coulomb ``f >= 0`` friction; ``x`` the inputs, or with an actuator lag
    ``tau x' = u - x`` its torques. See :mod:`agents.models.lagrangian_terms`.

    Parameters
    ----------
    dt : float
        Sampling period (s).
    mass_joints : "serial", "all" or sequence of int
        The joints whose angles the mass matrix depends on: ``"serial"`` (default) every
        joint but the first (a serial chain's inertia does not depend on the angle of
        its base joint; one joint: a constant inertia).
    mass_degree : int
        Degree of the trigonometric HONU of the velocity features (1: ``[1, sin q, cos q]``,
        which covers a planar arm's ``M11 = a + 2 b cos q2``).
    gravity_degree : int or None
        Waves ``k`` with ``|k|_1 <= degree`` in the potential (``cos(k . q)``, ``sin(k . q)``);
        None: 1 for one joint, 2 for several (``cos(q1 + q2)``).
    substeps : int
        RK4 steps per sample at least; more where the model is stiff (:attr:`steps`).
    outputs : {"angles", "state"}
        What the data and every prediction hold: the angles ``q`` (n columns) or the state
        ``[q, q']`` (2n columns).
    spring : bool
        Springs ``k_j q_j^2 / 2`` in V (a P controller closing the loop on the angle).
    coulomb : bool or float
        Smooth Coulomb friction ``f tanh(q'/s)``; True fits ``s`` on a grid, a float fixes it.
    actuator_lag : None, "fit" or float
        The lag ``tau`` of ``tau x' = u - x`` between the input and the torque (a voltage
        driving a motor's current); "fit" chooses it on a grid, a float fixes it (s).
    offset : bool
        A constant offset torque ``tau0`` per joint.
    reference : bool
        The inputs are reference angles of proportional controllers (one per joint): the
        torque is ``B (u - q)``, the loop's spring ``B`` itself (the P-controlled pendulum).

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
    >>> unit = LagrangianHONU(dt, substeps=4)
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

    _SETTINGS = (
        "dt",
        "mass_joints",
        "mass_degree",
        "gravity_degree",
        "substeps",
        "outputs",
        "spring",
        "coulomb",
        "actuator_lag",
        "offset",
        "reference",
    )

    def __init__(
        self,
        dt: float,
        mass_joints: Any = "serial",
        mass_degree: int = 1,
        gravity_degree: int | None = None,
        substeps: int = 1,
        outputs: str = "angles",
        spring: bool = False,
        coulomb: bool | float = False,
        actuator_lag: str | float | None = None,
        offset: bool = False,
        reference: bool = False,
    ) -> None:
        self.dt = check_positive("dt", dt)
        self.reference = bool(reference)
        if isinstance(mass_joints, str):
            check_choice("mass_joints", mass_joints, ("serial", "all"))
            self.mass_joints = mass_joints
        else:
            self.mass_joints = [check_int("mass_joints entry", j, 0) for j in mass_joints]
        self.mass_degree = check_int("mass_degree", mass_degree, 0, 6)
        self.gravity_degree = (
            None if gravity_degree is None else check_int("gravity_degree", gravity_degree, 0, 8)
        )
        self.substeps = check_int("substeps", substeps, 1, 10_000)
        self.outputs = check_choice("outputs", outputs, ("angles", "state"))
        self.spring, self.offset = bool(spring), bool(offset)
        self.coulomb = _option("coulomb", coulomb, (False, True))
        self.actuator_lag = _option("actuator_lag", actuator_lag, (None, "fit"))
        self.coulomb_scale = None if isinstance(self.coulomb, bool) else float(self.coulomb)
        self.lag = None if self.actuator_lag in (None, "fit") else float(self.actuator_lag)
        self.terms: LagrangianTerms | None = None
        self.theta: np.ndarray | None = None
        self.fixed: int | None = None  # the index of theta held at +-1 (the torque unit)
        self.noise_std: np.ndarray | None = None  # measurement noise per output
        self.process_noise: np.ndarray | None = None  # random acceleration per joint
        self.angle_scale: np.ndarray | None = None  # the spread of the training data
        self.velocity_scale: np.ndarray | None = None
        self.result: FitResult | None = None
        self.learner: Any = None
        self._model_cache: tuple | None = None
        self._layout: tuple | None = None  # the compiled balance rows' index tables
        self._free_index: np.ndarray | None = None
        self._constants: tuple | None = None  # the kernel's index tables (fixed by the terms)
        self._steps: int | None = None

    def __repr__(self) -> str:
        fitted = (
            ""
            if self.theta is None
            else (
                f"{self.n_joints} joint(s), {self.n_inputs} input(s), "
                f"{self.n_parameters} parameters"
            )
        )
        return settings_repr(self, self._SETTINGS, fitted)

    # -- sizes -------------------------------------------------------------------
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
        """Filter state size: ``[q, q']`` plus one actuator torque per input with a lag."""
        return 2 * self.n_joints + (self.n_inputs if self.lag else 0)

    @property
    def n_parameters(self) -> int:
        """Fitted parameters (the fixed gain excluded)."""
        self._require()
        return self.terms.n_parameters - 1

    def terms_for(self, n: int, m: int) -> LagrangianTerms:
        """The terms of this unit's settings for ``n`` joints and ``m`` inputs."""
        joints = (
            range(1, n)
            if self.mass_joints == "serial"
            else range(n)
            if self.mass_joints == "all"
            else self.mass_joints
        )
        degree = min(n, 2) if self.gravity_degree is None else self.gravity_degree
        return LagrangianTerms(
            n,
            m,
            mass_joints=tuple(joints),
            mass_degree=self.mass_degree,
            gravity_degree=degree,
            spring=self.spring,
            coulomb=self.coulomb is not False,
            offset=self.offset,
            reference=self.reference,
        )

    def use_terms(self, terms: LagrangianTerms) -> None:
        """Take new terms: every table derived from the old ones is dropped."""
        self.terms = terms
        self._model_cache = self._constants = self._layout = None

    # -- parameters ----------------------------------------------------------------
    def set_theta(self, theta: np.ndarray) -> None:
        """Set the full parameter vector, projected onto the consistent set first."""
        if self.terms is None or self.fixed is None:
            raise RuntimeError("the unit has no terms yet: fit it (or load one) first")
        theta = fitting.project(self.terms, np.asarray(theta, dtype=float))
        theta[self.fixed] = 1.0 if theta[self.fixed] >= 0 else -1.0
        self.theta = theta
        self._model_cache = self._steps = None

    @property
    def free_mask(self) -> np.ndarray:
        """Indices of theta an online learner adapts: all but the fixed gain."""
        if self._free_index is None or self._free_index[0] != (self.fixed, self.terms):
            index = np.arange(self.terms.n_parameters)
            self._free_index = ((self.fixed, self.terms), index[index != self.fixed])
        return self._free_index[1]

    @property
    def parameters(self) -> np.ndarray:
        """The parameters an online learner adapts (1, p): theta without the fixed gain."""
        self._require()
        return self.theta[self.free_mask][None, :]

    @parameters.setter
    def parameters(self, value: np.ndarray) -> None:
        w = check_array("parameters", value, (1, self.n_parameters))
        theta = self.theta.copy()
        theta[self.free_mask] = w[0]
        self.set_theta(theta)

    def kernel_model(self, theta: np.ndarray | None = None, scale=None, lag=None) -> tuple:
        """The compiled kernel's model tuple of ``theta`` (default: the unit's, cached).

        ``scale``, ``lag``: a Coulomb scale and actuator lag other than the unit's (the
        refinement's trials). The blocks are views of theta (contiguous slices); only P
        is assembled, so an online step that changes the parameters rebuilds it in a few
        microseconds.
        """
        self._require()
        own = theta is None and scale is None and lag is None
        if own and self._model_cache is not None:
            return self._model_cache
        t, th = self.terms, np.ascontiguousarray(self.theta if theta is None else theta)
        if self._constants is None:
            self._constants = (
                t.mass_joints,
                np.ascontiguousarray(t.mass_rows, dtype=np.int64),
                np.ascontiguousarray(t.waves, dtype=np.int64),
            )
        model = (
            t.inertia(th),
            th[t.slices["potential"]],
            th[t.slices["spring"]],
            th[t.slices["viscous"]],
            th[t.slices["coulomb"]],
            th[t.slices["gain"]].reshape(t.n, t.m),
            th[t.slices["offset"]],
            *self._constants,
            np.array(
                [
                    (self.coulomb_scale if scale is None else scale) or 1.0,
                    (self.lag if lag is None else lag) or 0.0,
                    1.0 if self.reference else 0.0,
                ]
            ),
        )
        if own:
            self._model_cache = model
        return model

    @property
    def steps(self) -> int:
        """RK4 steps per sample: ``substeps``, or more where the model is stiff.

        RK4 is stable for ``h lambda`` up to 2.8 but accurate only well below: each step
        is kept at or below a fifth of the time ``s m / f`` in which the Coulomb slope
        ``f / s`` stops a joint of the smallest inertia ``m`` (measured on the motor rig:
        free-run error 0.0225 rad at ``h lambda`` 0.5, 0.0031 at 0.17, no better below). The
        actuator's lag is integrated exactly.
        """
        self._require()
        if self._steps is None:
            self._steps = self.steps_for(self.theta, self.coulomb_scale, self.lag)
        return self._steps

    def steps_for(self, theta: np.ndarray, scale: float | None, lag: float | None) -> int:
        """:attr:`steps` of other parameters (the refinement's trials)."""
        fastest = 0.0
        friction = self.terms.block(theta, "coulomb")
        if friction.size and scale:
            smallest = float(
                np.linalg.eigvalsh(self.terms.mass(theta, np.zeros((1, self.terms.n)))[0])[0]
            )
            fastest = max(fastest, float(friction.max()) / scale / max(smallest, 1e-300))
        return max(self.substeps, int(np.ceil(5.0 * self.dt * fastest)))

    def filter_matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The observer's ``Q`` (process), ``R`` (measurement) and ``H`` (measured part)."""
        self._require()
        return (
            observer.process_covariance(self),
            observer.noise_matrix(self),
            observer.measurement(self),
        )

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """``M(q)`` (N, n, n) at angles ``q`` (N, n)."""
        self._require()
        return self.terms.mass(self.theta, np.atleast_2d(q))

    def energy(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``T + V`` (N,) at angles and velocities (N, n), in the model's torque unit."""
        self._require()
        return self.terms.energy(self.theta, np.atleast_2d(q), np.atleast_2d(v))

    # -- fitting -------------------------------------------------------------------
    def _recordings(self, u: Any, y: Any) -> list:
        recs = as_recordings(u, y)
        check_fit_records(recs, "LagrangianHONU.fit")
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
        iterations: int = 2,
        sparsity: float = 0.0,
        horizon: int = 100,
        smoothed: list | None = None,
    ) -> FitResult:
        """Fit on one record or a list of records: weak-form least squares, smoother, repeat.

        Parameters
        ----------
        u : array (N,) or (N, m), or a list of them
            Inputs, held over each sample period (``y[k+1]`` follows ``u[k]``).
        y : array (N, n) or (N, 2n), or a list of them
            Angles (rad), or the state with ``outputs="state"``.
        learner : LevenbergMarquardt, optional
            The refinement's learner (dynamic mode; default 20 epochs, ``tol=1e-6``).
        mode : {"static", "dynamic"}
            Static: the weak form alternating with the smoother. Dynamic: that, then the
            free-run error of windows of ``horizon`` samples, refined by L-M
            (:mod:`agents.models.lagrangian_refine`), which removes the bias noise leaves.
        init : {"auto", "current"}
            ``"current"``: start the smoother alternation from the current parameters.
        width : int, optional
            Samples per test function; default: the one of 41, 81 and 161 (at most a
            third of the shortest record) whose first fit predicts best (the filter's
            innovation likelihood).
        iterations : int
            Alternations of the model's own RTS smoother and the least squares after the
            first (model-free) pass.
        sparsity : float
            Drop terms contributing less than this fraction of the input's column.
        horizon : int
            Dynamic: samples per window of the refinement.
        smoothed : list of (q, q', q'') arrays, optional
            The model-free smoothed kinematics of each record
            (:func:`agents.models.lagrangian_training.kinematic`), reused instead of
            smoothed again: model selection smooths each recording once for every
            candidate and fold.

        Returns
        -------
        FitResult
            ``loss`` the weak residual per pass (relative to the input's column),
            ``status`` ``"diverged"`` if the model's free run diverges on a training
            record (the message says which), else ``"converged"``.
        """
        check_choice("mode", mode, ("static", "dynamic"))
        check_choice("init", init, ("auto", "current"))
        horizon = check_int("horizon", horizon, 2)
        if learner is not None and not isinstance(learner, LevenbergMarquardt):
            raise TypeError(f"learner must be a LevenbergMarquardt, got {type(learner).__name__}")
        iterations = check_int("iterations", iterations, 0)
        widths = WIDTHS if width is None else (check_int("width", width, 5),)
        if not (isinstance(sparsity, (int, float)) and 0 <= sparsity < np.inf):
            raise ValueError(f"sparsity must be a number >= 0, got {sparsity!r}")
        recs = self._recordings(u, y)
        if smoothed is not None and len(smoothed) != len(recs):
            raise ValueError(f"smoothed has {len(smoothed)} records, the data {len(recs)}")
        self.result = train(
            self, recs, mode, init, widths, iterations, sparsity, horizon, learner, smoothed
        )
        return self.result

    def screen(
        self,
        u: Any,
        y: Any,
        holdouts: list,
        smoothed: list | None = None,
        width: int = 81,
        sparsity: float = 0.0,
    ) -> list[LagrangianHONU]:
        """Cheap fits for model selection: one weak-form solve per fold, no refinement.

        ``holdouts[f][r]`` is fold f's held-out ``(start, stop)`` block of record r (or
        None); fold f's copy of the unit is fitted on the weak rows whose test functions
        lie outside its blocks (:func:`agents.models.lagrangian_screen.fold_fits`), so
        it can be validated on them. The unit itself gets the terms, no parameters.
        """
        recs = self._recordings(u, y)
        for holdout in holdouts:
            if len(holdout) != len(recs):
                raise ValueError(f"a holdout lists {len(holdout)} records, the data {len(recs)}")
        width = check_int("width", width, 5)
        width = min(width, max(5, (min(len(ui) for ui, _ in recs) // 3) | 1))
        return fold_fits(self, recs, smoothed, holdouts, width, float(sparsity))

    # -- prediction ------------------------------------------------------------------
    def _pairs(self, u: Any, y: Any, call: str, whole: bool = False):
        many = is_recording_list(u)
        us, ys = (list(u), list(y)) if many else ([u], [y])
        if len(us) != len(ys):
            raise ValueError(f"{call}: {len(us)} input records and {len(ys)} output records")
        pairs = [
            run_signals(ui, yi, self.n_inputs, self.n_outputs, 1, whole, call)
            for ui, yi in zip(us, ys, strict=True)
        ]
        return many, pairs

    def simulate(self, u: Any, y_head: Any) -> Any:
        """The free run over ``u`` from the state filtered over ``y_head`` (NaN once diverged)."""
        self._require()
        many, pairs = self._pairs(u, y_head, "simulate")
        outs = []
        for ua, ya, one_d in pairs:
            out = observer.simulate(self, ua, ya)
            outs.append(out[:, 0] if one_d else out)
        return outs if many else outs[0]

    def predict(self, u: Any, y: Any, steps_ahead: int = 1) -> Any:
        """``out[t]`` predicted from outputs up to ``t - steps_ahead``, inputs up to ``t - 1``."""
        self._require()
        if steps_ahead is None:
            return self.simulate(u, y)
        steps = check_count("steps_ahead", steps_ahead)
        many, pairs = self._pairs(u, y, "predict", whole=True)
        outs = []
        for ua, ya, one_d in pairs:
            out = observer.predict(self, ua, ya[: ua.shape[0]], steps)
            outs.append(out[:, 0] if one_d else out)
        return outs if many else outs[0]

    # -- the step API ----------------------------------------------------------------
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

    def adaptation(self, state: observer.ObserverState, y: Any):
        """``(C, e)`` of the momentum balance over the last sample, from the filter's states.

        ``int_(t_k)^(t_k+1) (dp/dt - dT/dq + dV/dq + k q + d q' + f tanh - B x - tau0) dt = 0``
        with the momentum difference exact and the other terms by the trapezoid rule, at
        the posteriors of samples k and k + 1 (the update with ``y``, kept for
        :meth:`observe`). ``C`` (n, p): every joint's row on the one parameter row;
        ``e`` (n,) its residual. None before a prediction.
        """
        if not state.pending or state.x_prev is None:
            return None
        y = np.asarray(y, dtype=float).reshape(-1)
        x_new, _ = observer.posterior(self, state, y)
        rows = self.balance_rows(state.x_prev, x_new, state.u_last)
        c = rows[:, self.free_mask]
        return c, -rows @ self.theta  # the residual: target - C w with the fixed gain moved

    def balance_rows(self, s0: np.ndarray, s1: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Rows (n, p) of the momentum balance between states ``s0`` and ``s1`` under ``u``.

        Compiled (:func:`agents.models.lagrangian_kernel.balance_rows`);
        :meth:`balance_rows_reference` is the numpy reference of the tests.
        """
        t = self.terms
        if self._layout is None:
            offsets = [t.slices[b].start for b in BLOCKS] + [t.n_parameters]
            self._layout = (
                t.pair_a.astype(np.int64),
                t.pair_b.astype(np.int64),
                np.array(offsets, dtype=np.int64),
            )
        return kernel.balance_rows(
            np.ascontiguousarray(s0, dtype=float),
            np.ascontiguousarray(s1, dtype=float),
            np.ascontiguousarray(u, dtype=float),
            self.kernel_model(),
            t.n,
            self.dt,
            *self._layout,
        )

    def balance_rows_reference(self, s0: np.ndarray, s1: np.ndarray, u: np.ndarray):
        """:meth:`balance_rows` in numpy, from :class:`LagrangianTerms` (the reference)."""
        t, n = self.terms, self.n_joints
        q = np.stack([s0[:n], s1[:n]])
        v = np.stack([s0[n : 2 * n], s1[n : 2 * n]])
        x = np.stack([s0[2 * n :], s1[2 * n :]]) if self.lag else np.stack([u, u])
        ends = t.rows(q, v, np.zeros_like(q), x, self.coulomb_scale or 1.0)
        rows = 0.5 * self.dt * (ends[0] + ends[1])  # the trapezoid of every term but dp/dt
        p, grad = t.momentum(q, v), t.kinetic_gradient(q, v)
        rows[:, t.slices["inertia"]] = p[1] - p[0] - 0.5 * self.dt * (grad[0] + grad[1])
        return rows

    # -- printing and files ------------------------------------------------------------
    def equation(self, precision: int = 4) -> str:
        """The fitted mass matrix, potential, friction and input, a line each."""
        self._require()
        return self.terms.describe(self.theta, precision, self.coulomb_scale, self.lag)

    def save(self, path: Any):
        """Save to one file (JSON settings, npz arrays, no pickle); return its Path."""
        self._require()
        meta = {"class": type(self).__name__}
        for k in self._SETTINGS:
            meta[k] = getattr(self, k)
        meta.update(
            n_joints=self.n_joints,
            n_inputs=self.n_inputs,
            fixed=self.fixed,
            coulomb_scale=self.coulomb_scale,
            lag=self.lag,
        )
        arrays = {
            "theta": self.theta,
            "noise_std": self.noise_std,
            "process_noise": self.process_noise,
            "angle_scale": self.angle_scale,
            "velocity_scale": self.velocity_scale,
        }
        return save_archive(path, meta, arrays)

    @classmethod
    def load(cls, path: Any) -> LagrangianHONU:
        """Load a unit saved by :meth:`save`; a damaged file raises ``ValueError``."""
        return load_saved(path, cls)

    @classmethod
    def from_archive(cls, meta: dict, arrays: dict) -> LagrangianHONU:
        """The unit a file's metadata and arrays describe, every array checked."""
        unit = cls(**{k: meta[k] for k in cls._SETTINGS if k in meta})
        n_joints = check_int("n_joints", meta["n_joints"], 1, 100)
        unit.use_terms(unit.terms_for(n_joints, check_int("n_inputs", meta["n_inputs"], 1, 1000)))
        unit.fixed = check_int("fixed", meta["fixed"], 0)
        unit.coulomb_scale = check_optional_positive("coulomb_scale", meta["coulomb_scale"])
        unit.lag = check_optional_positive("lag", meta["lag"])
        theta = check_array("theta", arrays["theta"], (unit.terms.n_parameters,))
        if not fitting.is_consistent(unit.terms, theta):
            raise ValueError("its inertia is not positive definite or a friction is negative")
        unit.theta = theta
        n_meas = unit.n_outputs
        for name, size in (
            ("noise_std", n_meas),
            ("process_noise", unit.n_joints),
            ("angle_scale", unit.n_joints),
            ("velocity_scale", unit.n_joints),
        ):
            a = check_real(name, arrays[name])
            if a.shape != (size,) or not np.all(np.isfinite(a)) or np.any(a < 0):
                raise ValueError(f"{name} must be ({size},) finite and >= 0, got {a.shape}")
            setattr(unit, name, a)
        return unit


def _option(name: str, value: Any, words: tuple) -> Any:
    """``value`` if it is one of ``words`` (by identity), else a positive finite float."""
    if any(value is w or (isinstance(w, str) and value == w) for w in words):
        return value
    if isinstance(value, (bool, str)) or value is None:
        raise ValueError(f"{name} must be one of {words} or a positive number, got {value!r}")
    return check_positive(name, value)
