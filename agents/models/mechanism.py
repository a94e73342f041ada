"""A HONU for torque-driven mechanisms: inverse dynamics linear in its weights.

Rigid mechanisms (pendulums, serial manipulators) obey ``M(q) q'' + h(q, q') = B u``:
the mass matrix depends on the joint angles through sines and cosines, the rest is
gravity (trigonometric in q), Coriolis and friction (polynomial in q'), and the torques
enter linearly. :class:`MechanismHONU` writes every entry as a HONU over those signals,

- ``M_ij(q) = m_ij . col^rm([1, sin q, cos q])`` with ``M_ii``'s constant fixed at 1
  (the scale of each joint's equation),
- ``h_i(q, q') = g_i . col^rg([1, sin q, cos q]) + c_i . (col^rc([1, sin q, cos q])
  (x) col^rv([1, q'])_{>0})``,
- ``B``: a weight per joint and input,

so the equation is linear in all weights and one least-squares solve fits them from
velocities and accelerations estimated by central differences of the sampled angles
(:func:`scipy.signal.savgol_filter`). Only samples whose stencil lies inside one held
input are used: the acceleration jumps where a zero-order-hold input steps. The model
is simulated in continuous time (RK4 with the input held, like the plants), solving
``M a = B u - h`` for the accelerations.

Because every term is periodic in the angles and the velocity and torque dependence is
that of rigid-body dynamics, the unit does not extrapolate when a test swings farther,
faster or harder than its training (the thesis's open problem, docs/equations.md section 6).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from scipy.signal import savgol_filter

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
from agents.core.integrators import rk4_step
from agents.core.protocol import check_channels, check_fit_records, run_signals
from agents.core.reprs import settings_repr
from agents.core.results import FitResult
from agents.learners.batch import LevenbergMarquardt
from agents.maths.polynomial import term_names
from agents.maths.regressors import as_recordings, is_recording_list
from agents.models import mechanism_stream as stream
from agents.models import mechanism_tangent as tangent
from agents.models.mechanism_fit import inverse_dynamics_least_squares
from agents.models.mechanism_stream import MechanismState
from agents.models.mechanism_structure import angle_base, trig_col
from agents.models.mechanism_weak import weak_least_squares
from agents.models.mechanism_windows import refine_on_windows

_NO_COLUMNS = np.zeros((4, 0), dtype=np.int64)  # the compiled run without a Jacobian
_NO_SENSITIVITY = np.empty((0, 0, 0, 0))


@saved_model
class MechanismHONU:
    """Inverse-dynamics unit ``M(q) q'' + h(q, q') = B u``, simulated in continuous time.

    Parameters
    ----------
    dt : float
        Sampling period of the recordings (s).
    mass_degree : int
        Degree r_m of the trigonometric HONU of each mass-matrix entry (1 covers a
        planar serial arm: ``M11 = a + b cos q2``).
    gravity_degree : int
        Degree r_g of the velocity-free terms (2 covers ``sin(q1 + q2)``).
    velocity_degree : int
        Degree r_v in the velocities (2: Coriolis and centrifugal terms).
    velocity_trig_degree : int
        Degree r_c of the trigonometric factor of the velocity terms (1: ``sin q2 q1'^2``).
    stencil : int
        Odd number of samples of the central differences.
    stencil_order : int, optional
        Polynomial order of the Savitzky-Golay fit over the stencil; default
        ``stencil - 1`` (the highest-order difference, for noise-free data).
    substeps : int
        RK4 steps per sample in simulation.
    outputs : {"angles", "state"}
        What the data and every prediction hold: the joint angles ``q`` (n columns), or
        the state ``[q, q']`` (2n columns: a plant whose velocities are measured, such as
        an environment with ``observe="state"``). The fit uses the angles alone; with
        the state measured, a free run starts from the measured velocity.
    spring : bool
        Add a term linear in each angle to h (a spring, or a P controller closing the
        loop on the angle: its input is then the reference).
    coulomb : bool or float
        Add smooth Coulomb friction ``tanh(q' / s)`` per joint to h; True fits ``s`` on a
        grid by the weak form's residual, a float fixes it (rad/s).
    actuator_lag : None, "fit" or float
        A first-order lag ``tau x' = u - x`` between the input and the torque (a voltage
        driving a motor current); "fit" chooses ``tau`` on a grid, a float fixes it (s).

    Examples
    --------
    >>> import numpy as np
    >>> dt, n = 0.05, 1500
    >>> u = np.repeat(np.random.default_rng(0).uniform(-2, 2, n // 30 + 1), 30)[:n]
    >>> def f(s, tau):  # a pendulum: 0.2 q'' + 0.5 q' + 2 sin q = tau
    ...     return np.array([s[1], (tau - 2.0 * np.sin(s[0]) - 0.5 * s[1]) / 0.2])
    >>> s, y, h = np.zeros(2), np.zeros(n), dt / 10
    >>> for k in range(n - 1):  # RK4, the torque held over each sample
    ...     for _ in range(10):
    ...         k1 = f(s, u[k]); k2 = f(s + h / 2 * k1, u[k]); k3 = f(s + h / 2 * k2, u[k])
    ...         s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + f(s + h * k3, u[k]))
    ...     y[k + 1] = s[0]
    >>> unit = MechanismHONU(dt, velocity_degree=1, velocity_trig_degree=0)
    >>> _ = unit.fit(u, y)
    >>> round(float(unit.gain[0, 0]), 4)  # B / M = 1 / 0.2
    5.0
    >>> float(np.max(np.abs(unit.simulate(u, y[:10]) - y))) < 1e-5  # a head of 10
    True
    """

    max_lag = 2  # the shortest head: an angle and a velocity (a longer head is fitted)

    def __init__(
        self,
        dt: float,
        mass_degree: int = 1,
        gravity_degree: int = 2,
        velocity_degree: int = 2,
        velocity_trig_degree: int = 1,
        stencil: int = 13,
        stencil_order: int | None = None,
        substeps: int = 4,
        outputs: str = "angles",
        spring: bool = False,
        coulomb: bool | float = False,
        actuator_lag: str | float | None = None,
    ) -> None:
        self.outputs = check_choice("outputs", outputs, ("angles", "state"))
        self.spring = bool(spring)
        self.coulomb = _check_option("coulomb", coulomb, (False, True))
        self.actuator_lag = _check_option("actuator_lag", actuator_lag, (None, "fit"))
        # the fitted (or given) Coulomb velocity scale and actuator time constant
        self.coulomb_scale = None if isinstance(self.coulomb, bool) else self.coulomb
        self.lag = None if self.actuator_lag in (None, "fit") else self.actuator_lag
        self.dt = check_positive("dt", dt)
        self.mass_degree = check_int("mass_degree", mass_degree, 0, 6)
        self.gravity_degree = check_int("gravity_degree", gravity_degree, 0, 8)
        # bounded as mass and gravity are: a file's degree of 10**9 would take minutes
        self.velocity_degree = check_int("velocity_degree", velocity_degree, 1, 6)
        self.velocity_trig_degree = check_int("velocity_trig_degree", velocity_trig_degree, 0, 6)
        self.stencil = check_int("stencil", stencil, 3)
        if self.stencil % 2 == 0:
            raise ValueError(f"stencil must be odd, got {stencil}")
        order = self.stencil - 1 if stencil_order is None else stencil_order
        self.stencil_order = check_int("stencil_order", order, 2)
        if self.stencil_order >= self.stencil:
            raise ValueError(f"stencil_order must be below stencil ({self.stencil}), got {order}")
        self.substeps = check_int("substeps", substeps, 1, 10_000)
        self.mass: np.ndarray | None = None  # (n, n, l_m): M_ij = mass[i, j] . trig
        self.bias: np.ndarray | None = None  # (n, l_h): h_i = bias[i] . h-features
        self.gain: np.ndarray | None = None  # (n, n_in): B
        self.result: FitResult | None = None
        self.support: np.ndarray | None = None  # the terms a sparse fit kept (n, p), or all
        self.learner: Any = None  # the online learner adapting it (not saved)

    def smooth(self, y: np.ndarray, deriv: int) -> np.ndarray:
        """The angles (deriv 0), velocities (1) or accelerations (2) by the stencil (N, n)."""
        return savgol_filter(
            y, self.stencil, self.stencil_order, deriv=deriv, delta=self.dt, axis=0
        )

    # -- persistence -------------------------------------------------------------------
    _SETTINGS = (
        "dt",
        "mass_degree",
        "gravity_degree",
        "velocity_degree",
        "velocity_trig_degree",
        "stencil",
        "stencil_order",
        "substeps",
        "outputs",
        "spring",
        "coulomb",
        "actuator_lag",
        "coulomb_scale",
        "lag",
    )

    def __repr__(self) -> str:
        fitted = (
            ""
            if self.mass is None
            else (
                f"{self.mass.shape[0]} joint(s), {self.gain.shape[1]} input(s), "
                f"{self.mass.size + self.bias.size + self.gain.size} weights"
            )
        )
        names = self._SETTINGS[:-2]
        if self.stencil_order == self.stencil - 1:  # the default, derived from the stencil
            names = tuple(n for n in names if n != "stencil_order")
        return settings_repr(self, names, fitted)

    def save(self, path: Any):
        """Save to one file (JSON settings and npz weights, no pickle); return its Path."""
        if self.mass is None:
            raise RuntimeError("the unit is not fitted yet: nothing to save")
        meta = {"class": type(self).__name__, **{k: getattr(self, k) for k in self._SETTINGS}}
        arrays = {"mass": self.mass, "bias": self.bias, "gain": self.gain}
        return save_archive(path, meta, arrays)

    @classmethod
    def load(cls, path: Any) -> MechanismHONU:
        """Load a unit saved by :meth:`save`; a corrupt or foreign file raises ``ValueError``."""
        return load_saved(path, cls)

    @classmethod
    def from_archive(cls, meta: dict, arrays: dict) -> MechanismHONU:
        """The unit a file's metadata and arrays describe, every array checked."""
        unit = cls(**{k: meta[k] for k in cls._SETTINGS[:-2] if k in meta})
        unit.coulomb_scale = check_optional_positive("coulomb_scale", meta.get("coulomb_scale"))
        unit.lag = check_optional_positive("lag", meta.get("lag"))
        gain = check_real("gain", arrays["gain"])
        if gain.ndim != 2 or not (1 <= gain.shape[0] <= 100 and 1 <= gain.shape[1] <= 1000):
            raise ValueError(f"gain must be (joints, inputs), got shape {gain.shape}")
        n, n_in = gain.shape
        l_m, l_h, _ = unit.sizes(n, n_in)
        unit.mass = check_array("mass", arrays["mass"], (n, n, l_m))
        unit.bias = check_array("bias", arrays["bias"], (n, l_h))
        unit.gain = check_array("gain", gain, (n, n_in))
        return unit

    def angles_of(self, y: np.ndarray) -> np.ndarray:
        """The angles of output samples (..., n or 2n)."""
        return y[..., : y.shape[-1] // 2] if self.outputs == "state" else y

    def _recordings(self, u: Any, y: Any) -> list:
        """Validated recordings with the angles as outputs."""
        recs = as_recordings(u, y)
        check_fit_records(recs, "MechanismHONU.fit")
        return [(ui, self.angles_of(yi)) for ui, yi in recs]

    # -- features ----------------------------------------------------------------------
    def bias_features(self, base: np.ndarray, v: np.ndarray, q: np.ndarray) -> np.ndarray:
        """The features of h: gravity, trigonometric times velocity monomials, options.

        The options follow: the spring ``q`` and smooth Coulomb friction
        ``tanh(q' / scale)``. The gravity terms' constant is an offset torque.
        """
        grav = trig_col(base, self.gravity_degree)
        trig = trig_col(base, self.velocity_trig_degree)
        vel = trig_col(
            np.concatenate([np.ones(v.shape[:-1] + (1,)), v], axis=-1), self.velocity_degree
        )
        prod = trig[..., :, None] * vel[..., None, 1:]
        parts = [grav, prod.reshape(*prod.shape[:-2], -1)]
        if self.spring:
            parts.append(q)
        if self.coulomb is not False:
            parts.append(np.tanh(v / (self.coulomb_scale or 1.0)))
        return np.concatenate(parts, axis=-1)

    def term_name_lists(self, n: int) -> tuple[list[str], list[str]]:
        """Names of a mass entry's terms and of h's terms."""
        base = ["1", *[f"sin(q{j + 1})" for j in range(n)], *[f"cos(q{j + 1})" for j in range(n)]]
        vel = ["1", *[f"q{j + 1}'" for j in range(n)]]

        def names(b: list[str], degree: int) -> list[str]:
            return ["1"] if degree == 0 else term_names(degree, b)

        trig = names(base, self.velocity_trig_degree)
        prods = [
            v if t == "1" else f"{t}{v}" for t in trig for v in names(vel, self.velocity_degree)[1:]
        ]
        extra = [f"q{j + 1}" for j in range(n)] if self.spring else []
        if self.coulomb is not False:
            extra += [f"tanh(q{j + 1}'/{self.coulomb_scale or 1.0:.3g})" for j in range(n)]
        return names(base, self.mass_degree), names(base, self.gravity_degree) + prods + extra

    def equation(self, precision: int = 4) -> str:
        """The fitted inverse dynamics, one line per joint: ``sum_j M_ij q_j'' + h_i = B_i u``."""
        if self.mass is None:
            raise RuntimeError("the unit is not fitted yet")
        n = self.mass.shape[0]
        mass_names, h_names = self.term_name_lists(n)

        def poly(w: np.ndarray, names: list[str]) -> str:
            terms = [
                f"{c:+.{precision}g}" + ("" if t == "1" else f" {t}")
                for c, t in zip(w, names, strict=True)
                if abs(c) >= 0.5 * 10.0**-precision
            ]
            return " ".join(terms) or "0"

        lines = []
        for i in range(n):
            acc = " + ".join(f"({poly(self.mass[i, j], mass_names)}) q{j + 1}''" for j in range(n))
            gain = " + ".join(f"{g:.{precision}g} u{k + 1}" for k, g in enumerate(self.gain[i]))
            lines.append(f"{acc} + ({poly(self.bias[i], h_names)}) = {gain}")
        return "\n".join(lines)

    @property
    def n_parameters(self) -> int:
        """Fitted weights (the fixed constants of the diagonal excluded)."""
        if self.mass is None:
            raise RuntimeError("the unit is not fitted yet")
        n = self.mass.shape[0]
        return self.mass.size - n + self.bias.size + self.gain.size

    # -- fitting -----------------------------------------------------------------------
    def fit(
        self,
        u: Any,
        y: Any,
        learner: Any = None,
        mode: str = "static",
        init: str = "auto",
        horizon: int = 200,
        estimator: str = "auto",
        width: int | None = None,
        sparsity: float = 0.0,
    ) -> FitResult:
        """Fit the weights: the inverse dynamics by least squares, then optionally the free run.

        Parameters
        ----------
        u : array (N,) or (N, n_inputs), or a list of them
            Torques, held over each sample period (``y[k+1]`` follows ``u[k]``).
        y : array (N,) or (N, n_joints), or a list of them
            Joint angles (rad).
        learner : LevenbergMarquardt, optional
            The learner of :meth:`refine` (dynamic); the static fit is closed form and
            needs none (one given, as by :func:`agents.data.offline.fit_episodes`, is
            not used).
        mode : {"static", "dynamic"}
            Static: one least-squares solve of the equation error (the inverse dynamics
            on central differences). Dynamic: that, then :meth:`refine` on the free-run
            error of windows of ``horizon`` samples.
        init : {"auto", "current"}
            Dynamic: ``"current"`` refines the current weights (no least-squares start).
        horizon : int
            Dynamic: samples per window of :meth:`refine`.
        estimator : {"auto", "weak", "differences"}
            How the equation error is formed. ``"weak"``: the equation integrated against
            test functions (:mod:`agents.models.mechanism_weak`), for any input signal
            and for noisy angles; ``"differences"``: central differences at the samples
            whose stencil lies inside one held input (exact on clean held-step data);
            ``"auto"``: differences when the inputs are held steps (they change at
            under 20 % of the samples), else weak.
        width : int, optional
            Weak form: samples per test function (default 41).
        sparsity : float
            Weak form: drop every term whose contribution is below ``sparsity`` times the
            equation's RMS (thresholded least squares, the weak SINDy method); the
            refinement keeps the dropped terms at zero. 0: every term.

        Returns
        -------
        FitResult
            Static: ``loss`` the mean squared equation error, ``message`` the samples used.
        """
        check_choice("mode", mode, ("static", "dynamic"))
        check_choice("init", init, ("auto", "current"))
        check_choice("estimator", estimator, ("auto", "weak", "differences"))
        if learner is not None and not isinstance(learner, LevenbergMarquardt):
            raise TypeError(f"learner must be a LevenbergMarquardt, got {type(learner).__name__}")
        start = time.perf_counter()
        if mode == "static" or init == "auto" or self.mass is None:
            result = self._least_squares(u, y, estimator, width, sparsity)
        if mode == "dynamic":
            result = self.refine(u, y, horizon=horizon, learner=learner)
        self.result = result = self._diagnose(u, y, result).but(seconds=time.perf_counter() - start)
        return result

    def _diagnose(self, u: Any, y: Any, result: FitResult) -> FitResult:
        """The result, ``"diverged"`` if the free run diverges on a training record.

        A fit that ends cleanly can still give a model whose free run leaves 1000 times
        the data's range at once (the equation error never sees the free run); the
        status and the message then say so, and where.
        """
        for i, (ui, yi) in enumerate(as_recordings(u, y)):
            with np.errstate(all="ignore"):
                run = self.predict(ui, yi[: min(6, len(yi))], steps_ahead=None)
            bad = ~np.all(np.isfinite(np.reshape(run, (len(run), -1))), axis=1)
            if bad.any():
                return result.but(
                    status="diverged",
                    message=result.message
                    + f"; but its free run diverges on training record {i} at sample "
                    f"{int(np.argmax(bad))} (try LagrangianHONU, which cannot create energy)",
                )
        return result

    def sizes(self, n: int, n_in: int) -> tuple[int, int, int]:
        """Lengths of a mass entry's and of h's features, and the weights per joint."""
        zero = np.zeros((1, n))
        l_m = trig_col(angle_base(zero), self.mass_degree).shape[1]
        l_h = self.bias_features(angle_base(zero), zero, zero).shape[1]
        return l_m, l_h, n * l_m - 1 + l_h + n_in

    def design(self, q: np.ndarray, v: np.ndarray, a: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Regressor rows of the inverse dynamics, (B, n, p): joint i's row at each sample.

        ``row_i . w_i = -q''_i`` is joint i's equation ``sum_j M_ij q''_j + h_i - B_i u = 0``
        with ``M_ii``'s constant (fixed at 1) moved to the right: the rows hold
        ``col(trig) q''_j`` (``M_ii``'s constant left out), h's features and ``-u``.
        """
        n = q.shape[1]
        base = angle_base(q)
        trig, hf = trig_col(base, self.mass_degree), self.bias_features(base, v, q)
        rows = []
        for i in range(n):
            blocks = [trig[:, 1:] * a[:, [j]] if j == i else trig * a[:, [j]] for j in range(n)]
            rows.append(np.hstack([*blocks, hf, -u]))
        return np.stack(rows, axis=1)

    def _least_squares(
        self, u: Any, y: Any, estimator: str, width: int | None, sparsity: float
    ) -> FitResult:
        """One least-squares solve per joint of the equation error (see :meth:`fit`)."""
        recs = self._recordings(u, y)
        if estimator == "auto":  # held steps: the inputs change at under 20 % of the samples
            changes = sum(int(np.any(np.diff(ui, axis=0) != 0, axis=1).sum()) for ui, _ in recs)
            held = changes < 0.2 * sum(len(ui) for ui, _ in recs)
            estimator = "differences" if held else "weak"
        if estimator == "weak":
            width = 41 if width is None else check_int("width", width, 5)
            if not (isinstance(sparsity, (int, float)) and 0 <= sparsity < np.inf):
                raise ValueError(f"sparsity must be a number >= 0, got {sparsity!r}")
            self.result = weak_least_squares(self, recs, width, sparsity)
        else:
            self.result = inverse_dynamics_least_squares(self, recs)
        return self.result

    def set_weights(self, weights: np.ndarray) -> None:
        """Allocate the weight arrays for ``weights`` (n, p) of a fit and set them."""
        n = weights.shape[0]
        n_in = weights.shape[1] - self.sizes(n, 0)[2]
        l_m, l_h, _ = self.sizes(n, n_in)
        self.mass = np.zeros((n, n, l_m))
        self.bias, self.gain = np.zeros((n, l_h)), np.zeros((n, n_in))
        self.parameters = weights

    def torques(self, u: np.ndarray) -> np.ndarray:
        """The torques (N, m) that inputs ``u`` (N, m) apply: the inputs, or their lagged values.

        With an actuator lag ``tau`` the torque ``x`` follows ``tau x' = u - x`` (from
        ``x = u[0]``); each sample period holds the exact mean of ``x`` over the period,
        ``u[k] + (x[k] - u[k]) (tau / dt) (1 - exp(-dt / tau))``.
        """
        if not self.lag:
            return u
        a = np.exp(-self.dt / self.lag)
        x, out = u[0].astype(float), np.empty_like(u, dtype=float)
        mean = self.lag / self.dt * (1.0 - a)
        for k in range(u.shape[0]):
            out[k] = u[k] + (x - u[k]) * mean
            x = a * x + (1.0 - a) * u[k]
        return out

    @property
    def parameters(self) -> np.ndarray:
        """The weights as joint rows (n, p), in the order of :meth:`design`'s rows."""
        if self.mass is None:
            raise RuntimeError("the unit is not fitted yet: call fit() first")
        n = self.mass.shape[0]
        rows = []
        for i in range(n):
            blocks = [self.mass[i, j, 1:] if j == i else self.mass[i, j] for j in range(n)]
            rows.append(np.concatenate([*blocks, self.bias[i], self.gain[i]]))
        return np.array(rows)

    @parameters.setter
    def parameters(self, value: np.ndarray) -> None:
        w = np.asarray(value, dtype=float)
        n, l_m = self.mass.shape[0], self.mass.shape[2]
        n_w = n * l_m - 1 + self.bias.shape[1] + self.gain.shape[1]
        w = check_array("parameters", w, (n, n_w))
        mass = np.zeros_like(self.mass)
        for i in range(n):
            pos = 0
            for j in range(n):
                width = l_m - 1 if j == i else l_m
                mass[i, j, l_m - width :] = w[i, pos : pos + width]
                pos += width
            mass[i, i, 0] = 1.0
            self.bias[i], self.gain[i] = (
                w[i, pos : pos + self.bias.shape[1]],
                w[i, -self.gain.shape[1] :],
            )
        self.mass = mass

    # -- dynamics ----------------------------------------------------------------------
    def accelerations(self, q: np.ndarray, v: np.ndarray, u: np.ndarray, weights=None):
        """``q'' = M(q)^-1 (B u - h(q, q'))`` for states (B, n) and inputs (B, n_in).

        ``weights``: ``(mass, bias, gain)`` to use instead of the unit's, optionally with
        a leading axis of one weight set per state (the refinement's perturbations).
        """
        if self.mass is None:
            raise RuntimeError("the unit is not fitted yet: call fit() first")
        mass, bias, gain = (self.mass, self.bias, self.gain) if weights is None else weights
        base = angle_base(q)  # sin and cos once: M and both parts of h reuse them
        if self.mass_degree == 0:  # a constant mass matrix: no trigonometric factor
            m = mass[..., 0]
        else:
            m = np.einsum("...ijt,...t->...ij", mass, trig_col(base, self.mass_degree))
        rhs = np.einsum("...ik,...k->...i", gain, u)
        rhs = rhs - np.einsum("...il,...l->...i", bias, self.bias_features(base, v, q))
        if q.shape[-1] == 1:  # one joint: a division, not a batched LAPACK call
            return rhs / m[..., 0]
        return np.linalg.solve(m, rhs[..., None])[..., 0]

    def advance(self, q, v, u, weights=None):
        """Angles and velocities (B, n) one sample period later, the input held (RK4).

        ``substeps`` RK4 steps per sample, compiled (:mod:`agents.models.mechanism_tangent`):
        a step of one state costs microseconds. ``weights``: ``(mass, bias, gain)`` with a
        leading axis of one weight set per state, stepped in numpy on :meth:`accelerations`
        (the forward-difference reference of the refinement's tests). A singular mass
        matrix gives NaN.
        """
        if weights is not None:
            return self._advance_sets(q, v, u, weights)
        rows = _is_rows(q) and _is_rows(v) and _is_rows(u)
        if rows and q.shape == v.shape and u.shape[0] == q.shape[0]:
            _, q_end, v_end = self._runs(q, v, u[:, None, :], np.inf)  # the stream's path
            return q_end, v_end
        shape = np.shape(q)
        q2 = np.array(q, dtype=float, ndmin=2)
        v2 = np.array(np.broadcast_to(np.reshape(v, q2.shape), q2.shape), dtype=float)
        u = np.asarray(u, dtype=float)
        u2 = np.ascontiguousarray(
            np.broadcast_to(u.reshape(-1, u.shape[-1]), (q2.shape[0], u.shape[-1]))
        )
        _, q_end, v_end = self._runs(q2, v2, u2[:, None, :], np.inf)
        return q_end.reshape(shape), v_end.reshape(shape)

    def free_run(self, q0, v0, inputs, limit: float) -> np.ndarray:
        """The angles (H, n) after each of ``inputs`` (H, n_in) from one state: one compiled call.

        ``inputs`` as :meth:`advance` takes them (after an actuator lag's
        :meth:`torques`). What :meth:`advance` gives sample by sample; NaN from where ``|q|`` leaves
        ``limit`` or the mass matrix is singular.
        """
        q2 = np.array(q0, dtype=float).reshape(1, -1)
        v2 = np.array(v0, dtype=float).reshape(1, -1)
        inputs = np.asarray(inputs, dtype=float)
        trajectory, _, _ = self._runs(q2, v2, inputs.reshape(1, inputs.shape[0], -1), limit)
        return trajectory[0]

    def _runs(self, q0, v0, inputs, limit: float):
        """Compiled free runs of windows ``q0, v0`` (W, n) under ``inputs`` (W, H, n_in).

        Returns the angles after every sample (W, H, n) and the last state (W, n) twice.
        """
        tables, options = self.kernel_settings(q0.shape[1])
        trajectory = np.empty((q0.shape[0], inputs.shape[1], q0.shape[1]))
        q_end, v_end = np.empty_like(q0), np.empty_like(q0)
        tangent.run(
            q0,
            v0,
            np.ascontiguousarray(inputs),
            np.ascontiguousarray(self.mass),
            np.ascontiguousarray(self.bias),
            np.ascontiguousarray(self.gain),
            tables,
            options,
            _NO_COLUMNS,
            self.dt / self.substeps,
            self.substeps,
            float(limit),
            trajectory,
            _NO_SENSITIVITY,
            q_end,
            v_end,
        )
        return trajectory, q_end, v_end

    def _advance_sets(self, q, v, u, weights):
        """:meth:`advance` with one weight set per state, in numpy (the reference)."""
        h, n = self.dt / self.substeps, q.shape[-1]

        def rates(s: np.ndarray) -> np.ndarray:  # [q', q''] of the state s = [q, q']
            q_s, v_s = s[..., :n], s[..., n:]
            return np.concatenate([v_s, self.accelerations(q_s, v_s, u, weights)], axis=-1)

        s = np.concatenate([q, v], axis=-1)
        for _ in range(self.substeps):
            s = rk4_step(rates, s, h)
        return s[..., :n], s[..., n:]

    def kernel_settings(self, n: int) -> tuple[tuple, tuple]:
        """The compiled run's factor tables (mass, gravity, trig, velocity) and options."""
        if self.mass is None:
            raise RuntimeError("the unit is not fitted yet: call fit() first")
        key = (
            n,
            self.mass_degree,
            self.gravity_degree,
            self.velocity_trig_degree,
            self.velocity_degree,
        )
        cached = getattr(self, "_kernel_tables", None)
        if cached is None or cached[0] != key:
            angles = 1 + 2 * n
            cached = self._kernel_tables = (
                key,
                (
                    tangent.rows_of(angles, self.mass_degree),
                    tangent.rows_of(angles, self.gravity_degree),
                    tangent.rows_of(angles, self.velocity_trig_degree),
                    tangent.rows_of(1 + n, self.velocity_degree),
                ),
            )
        scale = 0.0 if self.coulomb is False else float(self.coulomb_scale or 1.0)
        return cached[1], (self.spring, scale)

    # -- output-error refinement -------------------------------------------------------
    def free_masks(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Which weights the refinement fits: masks of ``mass``, ``bias`` and ``gain``.

        Every weight but each diagonal's constant (fixed at 1), and with a sparse fit's
        ``support`` only the terms it kept.
        """
        free = np.ones(self.mass.shape, dtype=bool)
        free[np.arange(free.shape[0]), np.arange(free.shape[0]), 0] = False
        if self.support is None:
            return free, np.ones(self.bias.shape, bool), np.ones(self.gain.shape, bool)
        kept = (self.mass, self.bias.copy(), self.gain.copy())  # the setter writes in place
        self.parameters = self.support.astype(float)  # the support in the arrays' layout
        masks = (free & (self.mass != 0), self.bias != 0, self.gain != 0)
        self.mass, self.bias, self.gain = kept
        return masks

    def pack_weights(self) -> np.ndarray:
        """The refined weights as one vector (see :meth:`_free`)."""
        masks = self.free_masks()
        arrays = (self.mass, self.bias, self.gain)
        return np.concatenate([a[m] for a, m in zip(arrays, masks, strict=True)])

    def unpack_weights(self, theta: np.ndarray):
        """``(mass, bias, gain)`` of parameter vectors (P, n_theta), a leading axis P each."""
        out, pos = [], 0
        for array, mask in zip((self.mass, self.bias, self.gain), self.free_masks(), strict=True):
            full = np.broadcast_to(array, (theta.shape[0], *array.shape)).copy()
            full[:, mask] = theta[:, pos : pos + int(mask.sum())]
            pos += int(mask.sum())
            out.append(full)
        return tuple(out)

    def refine(self, u: Any, y: Any, horizon: int = 200, learner: Any = None) -> FitResult:
        """Refine the least-squares weights on the free-run (output) error.

        The equation error of :meth:`fit` is biased when the angles are noisy (their
        differences amplify the noise); the simulation error is not. The records are cut
        into windows of ``horizon`` samples, each started inside a held input, and
        simulated in one batch (multiple shooting). Each window's starting angle and
        velocity are fitted too, from the smoothed values (the fit's Savitzky-Golay
        stencil). :class:`LevenbergMarquardt` runs on the windows' errors with their exact
        Jacobian: each window runs once, compiled, carrying its sensitivity through the
        RK4 stages (:mod:`agents.models.mechanism_tangent`).

        Parameters
        ----------
        u, y : as :meth:`fit`
        horizon : int
            Samples per window.
        learner : LevenbergMarquardt, optional
            Default ``LevenbergMarquardt(max_epochs=20, tol=1e-6)``: it stops once an
            epoch gains less than 1e-6 of the loss (at the noise floor, on noisy data).

        Returns
        -------
        FitResult
        """
        if self.mass is None:
            raise RuntimeError("the unit is not fitted yet: call fit() first")
        horizon = check_int("horizon", horizon, 1)
        learner = LevenbergMarquardt(max_epochs=20, tol=1e-6) if learner is None else learner
        if not isinstance(learner, LevenbergMarquardt):
            raise TypeError(f"learner must be a LevenbergMarquardt, got {type(learner).__name__}")
        result = refine_on_windows(self, self._recordings(u, y), horizon, learner)
        self.result = result
        return result

    def shoot_velocity(self, y0, y1, u0, iterations: int = 6, v_start=None):
        """Velocities at the second sample: shoot from ``y0`` so the model reaches ``y1``.

        Gauss-Newton on the initial velocity (finite-difference Jacobian, n x n per
        trajectory), starting from the difference quotient (or ``v_start``); batched over
        trajectories.
        """
        v0 = (y1 - y0) / self.dt if v_start is None else v_start
        n = y0.shape[1]
        eps = 1e-6
        for _ in range(iterations):
            q1, _ = self.advance(y0, v0, u0)
            r = q1 - y1
            jac = np.empty((y0.shape[0], n, n))
            for j in range(n):
                dv = np.zeros(n)
                dv[j] = eps
                jac[:, :, j] = (self.advance(y0, v0 + dv, u0)[0] - q1) / eps
            v0 = v0 - np.linalg.solve(jac, r[..., None])[..., 0]
        return self.advance(y0, v0, u0)[1]

    # -- the step API (agents.core.protocol) --------------------------------------------
    def prepare_stream(self, n_inputs: int, n_outputs: int, source: str = "the stream") -> None:
        """Check that the unit is fitted for a stream of these channel counts."""
        if self.mass is None:
            raise RuntimeError("the unit is not fitted yet: call fit() first")
        n_out = self.mass.shape[0] * (2 if self.outputs == "state" else 1)
        check_channels(self.gain.shape[1], n_out, n_inputs, n_outputs, source)

    def start(self, y_head: Any, u_head: Any = None) -> MechanismState:
        """A state from measured angles ``y_head`` (h, n) and torques ``u_head`` (h - 1, m).

        Two samples fix the angle and velocity (shooting, as :meth:`simulate`); a head of
        one gives a state whose :meth:`step` returns None until :meth:`observe` adds one.
        ``u_head`` None: zero torque. With ``outputs="state"`` one sample is enough.
        """
        return stream.start(self, y_head, u_head)

    def step(self, state: MechanismState, u: Any) -> np.ndarray | None:
        """Advance angle and (hidden) velocity one sample under torque ``u`` (held)."""
        return stream.step(self, state, u)

    def state_row(self, state: MechanismState) -> np.ndarray:
        """The state as one row ``[q, v]``: a stack of them is what :meth:`step_rows` takes."""
        return stream.state_row(self, state)

    def start_row(self, y_head: Any, u_head: Any = None) -> np.ndarray:
        """``state_row(start(y_head, u_head))``, without the state object."""
        return stream.start_row(self, y_head, u_head)

    def step_rows(self, rows: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`step` of a stack of states ``rows`` (B, 2n) under ``u`` (B, m): one call."""
        return stream.step_rows(self, rows, u)

    def observe(self, state: MechanismState, y: Any) -> None:
        """The measured angles replace the prediction; the velocity is shot anew to reach them."""
        stream.observe(self, state, y)

    def adaptation(self, state: MechanismState, y: Any) -> tuple[np.ndarray, np.ndarray] | None:
        """``(C, e)`` of the inverse dynamics at the stencil centre (``mechanism_stream``)."""
        return stream.adaptation(self, state, y)

    # -- prediction --------------------------------------------------------------------
    def simulate(self, u: Any, y_head: Any) -> np.ndarray:
        """Free run over ``u`` from the head ``y_head`` (NaN after a divergence).

        The start is the free run that best fits every head sample (least squares,
        :func:`agents.models.mechanism_stream.head_fit`; at least two samples), and the
        output over the head is that fitted run. Returns an array shaped like ``u``'s
        samples by ``y_head``'s channels (a list of them for a list of recordings).
        """
        return self.predict(u, y_head, steps_ahead=None)

    def predict(self, u: Any, y: Any, steps_ahead: int | None = 1) -> np.ndarray:
        """Predict ``steps_ahead`` samples ahead (None: the free run), as :meth:`HONU.predict`.

        ``out[t]`` is predicted from the outputs measured up to ``t - steps_ahead`` (each
        origin's state fitted to the ``stencil`` samples up to it,
        :func:`agents.models.mechanism_stream.origin_states`) and the inputs up to
        ``t - 1``; before that the first trajectory's shorter predictions fill in, and
        the first two samples are copied.
        """
        if steps_ahead is not None:
            check_count("steps_ahead", steps_ahead)
        many = is_recording_list(u)
        us = list(u) if many else [u]
        ys = list(y) if many else [y]
        outs = []
        if self.mass is None:
            raise RuntimeError("the unit is not fitted yet: call fit() first")
        if len(us) != len(ys):
            raise ValueError(f"{len(us)} input records and {len(ys)} output records")
        call = "simulate" if steps_ahead is None else "predict"
        n_out = self.mass.shape[0] * (2 if self.outputs == "state" else 1)
        for ui, yi in zip(us, ys, strict=True):
            ua, ya, one_d = run_signals(
                ui, yi, self.gain.shape[1], n_out, 2, steps_ahead is not None, call
            )
            out = stream.runs(self, ua, ya, steps_ahead)
            outs.append(out[:, 0] if one_d else out)
        return outs if many else outs[0]


def _is_rows(a: Any) -> bool:
    """A C-contiguous float64 array (B, k): what the compiled run takes as it is."""
    return (
        isinstance(a, np.ndarray) and a.ndim == 2 and a.dtype == np.float64 and a.flags.c_contiguous
    )


def _check_option(name: str, value: Any, words: tuple) -> Any:
    """``value`` if it is one of ``words`` or else a positive finite number (a float).

    Compared by identity, so True is not taken for 1.0.
    """
    if any(value is w or (isinstance(w, str) and value == w) for w in words):
        return value
    if isinstance(value, (bool, str)) or value is None:
        raise ValueError(f"{name} must be one of {words} or a positive number, got {value!r}")
    return check_positive(name, value)
