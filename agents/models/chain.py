r"""A serial robot of known kinematics: its inertial base parameters, by linear least squares.

The rigid-body dynamics of a chain is linear in the ten inertial parameters of every link
(mass, first moments, inertia tensor: Pinocchio's ``computeJointTorqueRegressor``), and
so are a rotor inertia, a viscous and a smooth Coulomb friction per joint:

``tau = Y(q, q', q'') theta``, ``Y = [Y_rb, diag(q''), diag(q'), diag(tanh(q'/s))]``.

Not every parameter acts (a base link's mass; combinations along parallel axes), so the
fit identifies the *base parameters* ``beta = theta_1 + K theta_2``: a pivoted QR of ``Y``
stacked at random states picks ``r`` independent columns ``theta_1`` (Gautier and Khalil
1990); ``Y theta = Y_1 beta`` for every state. The velocities and accelerations come from
the measured angles (zero-phase low-pass of angles and torques alike, then
Savitzky-Golay derivatives); the normal equations are summed over blocks of samples
(memory independent of the record's length), weighted per joint by the first pass's
residual (two-step weighted least squares).

The free run integrates ``M(q) q'' = tau - h(q, q') - f(q')`` with ``M`` and ``h`` from
``Y_1 beta`` (``h = Y_1(q, q', 0) beta``; ``M``'s columns from unit accelerations), a
semi-implicit step whose friction is implicit (stable at any friction).

Needs Pinocchio (``pip install "honu-gym[robot]"``). Parameter counts: ``10 n + 3 n`` before
the reduction; for the LBR iiwa's 7 joints, 91 of which 62 are base parameters.
"""

from __future__ import annotations

import math
import os
import time
import warnings
from typing import Any

import numpy as np

from agents.core.archive import load_saved, save_archive, saved_model
from agents.core.checks import check_array, check_count, check_int, check_positive
from agents.core.protocol import check_channels
from agents.core.results import FitResult
from agents.maths.regressors import as_head, as_recordings, step_sample

BLOCK = 2000  # samples per block of the normal equations


def _pinocchio():
    try:
        import pinocchio
    except ImportError as error:  # the robot extra
        raise ImportError(
            'RigidChain needs Pinocchio: pip install "honu-gym[robot]" (the PyPI package "pin")'
        ) from error
    return pinocchio


@saved_model
class RigidChain:
    """A fixed-base chain of revolute joints described by a URDF; torque in, angles out.

    Parameters
    ----------
    description : str
        The URDF file's path, or its XML text.
    dt : float
        Sampling period (s); the torque is held over each sample.
    coulomb_scale : float
        ``s`` of the smooth Coulomb friction ``f tanh(q'/s)`` (rad/s).
    substeps : int or None
        Integration steps per sample (None: steps of at most 10 ms).
    window : int
        The Savitzky-Golay window of the derivatives (odd, samples; order 3).
    cutoff : float or None
        Zero-phase low-pass of angles and torques before the derivatives (Hz); None: none.
    """

    max_lag = 2

    def __init__(
        self,
        description: str,
        dt: float,
        coulomb_scale: float = 0.02,
        substeps: int | None = None,
        window: int = 9,
        cutoff: float | None = None,
    ) -> None:
        pin = _pinocchio()
        self.dt = check_positive("dt", dt, upper=1e4)
        self.coulomb_scale = check_positive("coulomb_scale", coulomb_scale)
        self.substeps = (
            max(1, math.ceil(self.dt / 0.01)) if substeps is None
            else check_int("substeps", substeps, 1, 10_000)
        )  # fmt: skip
        self.window = check_int("window", window, 5, 1001)
        if self.window % 2 == 0:
            raise ValueError(f"window must be odd, got {window}")
        self.cutoff = None if cutoff is None else check_positive("cutoff", cutoff)
        if not isinstance(description, str):
            raise TypeError(f"description must be a URDF path or text, got {type(description)}")
        if os.path.isfile(description):
            with open(description, encoding="utf-8") as handle:
                description = handle.read()
        self.description = description
        try:
            self.pin_model = pin.buildModelFromXML(description)
        except Exception as error:  # noqa: BLE001 - Pinocchio raises its own kinds
            raise ValueError(f"description is not a URDF Pinocchio can read: {error}") from error
        self.pin_data = self.pin_model.createData()
        self.n = self.pin_model.nv
        if self.pin_model.nq != self.n:
            raise ValueError("the chain must have revolute / prismatic joints only (nq == nv)")
        self.independent, self.K = self._base_columns()
        self.beta: np.ndarray | None = None
        self.result: FitResult | None = None

    # -- the regressor and its base columns ---------------------------------------------
    @property
    def n_full(self) -> int:
        """Parameters before the reduction: 10 per link, 3 per joint."""
        return 13 * self.n

    @property
    def n_parameters(self) -> int:
        """The base parameters identified."""
        return int(self.independent.size)

    def regressor(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """``Y(q, q', q'')`` (n, 13 n): rigid body, rotor inertia, viscous, Coulomb."""
        pin = _pinocchio()
        rigid = pin.computeJointTorqueRegressor(self.pin_model, self.pin_data, q, v, a)
        friction = np.tanh(v / self.coulomb_scale)
        return np.hstack([rigid, np.diag(a), np.diag(v), np.diag(friction)])

    def true_parameters(self) -> np.ndarray:
        """The description's own inertial parameters, with no rotor inertia nor friction."""
        links = [self.pin_model.inertias[i].toDynamicParameters() for i in range(1, self.n + 1)]
        return np.concatenate(links + [np.zeros(3 * self.n)])

    def base_of(self, theta: np.ndarray) -> np.ndarray:
        """The base parameters of a full parameter vector: ``theta_1 + K theta_2``."""
        theta = check_array("theta", theta, (self.n_full,))
        dependent = np.setdiff1d(np.arange(self.n_full), self.independent)
        return theta[self.independent] + self.K @ theta[dependent]

    def _base_columns(self) -> tuple[np.ndarray, np.ndarray]:
        from scipy.linalg import qr, solve_triangular

        rng = np.random.default_rng(0)  # generic states: the column space does not depend on them
        low = np.where(
            np.isfinite(self.pin_model.lowerPositionLimit),
            self.pin_model.lowerPositionLimit,
            -np.pi,
        )
        high = np.where(
            np.isfinite(self.pin_model.upperPositionLimit), self.pin_model.upperPositionLimit, np.pi
        )
        rows = [
            self.regressor(rng.uniform(low, high), rng.normal(size=self.n), rng.normal(size=self.n))
            for _ in range(20 * self.n)
        ]
        _, r, pivots = qr(np.vstack(rows), mode="economic", pivoting=True)
        diagonal = np.abs(np.diag(r))
        rank = int(np.sum(diagonal > 1e-8 * diagonal[0]))
        independent = np.sort(pivots[:rank])
        order = np.concatenate([independent, np.setdiff1d(np.arange(self.n_full), independent)])
        _, r = qr(np.vstack(rows)[:, order], mode="economic")
        k = solve_triangular(r[:rank, :rank], r[:rank, rank:])
        return independent, k

    # -- the fit -------------------------------------------------------------------------
    def derivatives(self, u: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, ...]:
        """Filtered torques and angles, velocities and accelerations of one recording."""
        from scipy import signal

        if self.cutoff is not None:
            sos = signal.butter(4, self.cutoff, fs=1.0 / self.dt, output="sos")
            u, y = signal.sosfiltfilt(sos, u, axis=0), signal.sosfiltfilt(sos, y, axis=0)
        window = min(self.window, y.shape[0] - (1 - y.shape[0] % 2))
        v = signal.savgol_filter(y, window, 3, deriv=1, delta=self.dt, axis=0)
        a = signal.savgol_filter(y, window, 3, deriv=2, delta=self.dt, axis=0)
        q = signal.savgol_filter(y, window, 3, axis=0)
        return u, q, v, a

    def fit(
        self, u: Any, y: Any, learner: Any = None, progress: bool = False, **options: Any
    ) -> FitResult:
        """Base parameters by two-step weighted least squares on the whole record(s).

        ``u`` (N, n) torques, ``y`` (N, n) angles, or lists of recordings. The torque of
        sample ``k`` is the one held from ``k`` to ``k + 1``: the regressor is taken at the
        midpoint (the average of samples ``k`` and ``k + 1``). A KeyboardInterrupt during
        the first pass keeps the blocks summed so far and says so.
        """
        if learner is not None or options:
            raise ValueError(f"RigidChain.fit takes no learner nor options, got {sorted(options)}")
        start = time.perf_counter()
        recordings = as_recordings(u, y)
        for ur, yr in recordings:
            check_channels(ur.shape[1], yr.shape[1], self.n, self.n, "the record")
            if ur.shape[0] < self.window + 2:
                raise ValueError(
                    f"a recording needs at least {self.window + 2} samples, got {ur.shape[0]}"
                )
        weights, interrupted = np.ones(self.n), False
        for _pass in range(2):
            a_mat = np.zeros((self.n_parameters, self.n_parameters))
            b_vec, count = np.zeros(self.n_parameters), 0
            residual = np.zeros(self.n)
            try:
                for rows, torque in self._blocks(recordings):
                    w = np.tile(weights, rows.shape[0] // self.n)
                    a_mat += rows.T @ (rows * w[:, None] ** 2)
                    b_vec += rows.T @ (torque * w**2)
                    count += rows.shape[0]
            except KeyboardInterrupt:
                interrupted = True
            if count < self.n_parameters:
                raise ValueError(
                    f"too few equations: {count} for {self.n_parameters} base parameters"
                )
            scale = np.sqrt(np.diag(a_mat)) + 1e-300
            beta = np.linalg.lstsq(a_mat / np.outer(scale, scale), b_vec / scale, rcond=1e-12)[0]
            self.beta = beta / scale
            if interrupted:
                break
            for rows, torque in self._blocks(recordings):
                e = (rows @ self.beta - torque).reshape(-1, self.n)
                residual += np.sum(e**2, axis=0)
            weights = 1.0 / np.sqrt(residual / (count / self.n) + 1e-12)
        seconds = time.perf_counter() - start
        status = "interrupted" if interrupted else "converged"
        indefinite = self._indefinite(recordings)
        if indefinite:  # a mass matrix that is not positive: its free run cannot be trusted
            warnings.warn(
                f"the base parameters give a mass matrix that is not positive definite at "
                f"{indefinite} of the probed training states: the free run may diverge; "
                "excite the joints more (faster, wider references) or record longer",
                UserWarning,
                stacklevel=2,
            )
        message = (
            "stopped by the user: the base parameters of the blocks summed so far"
            if interrupted else f"{self.n_parameters} base parameters by weighted least squares"
        )  # fmt: skip
        if indefinite:
            message += f"; M(q) not positive definite at {indefinite} probed states"
        self.result = FitResult(
            theta=self.beta.copy(), loss=[float(np.sum(residual) / max(count, 1))],
            thetas=[self.beta.copy()], status=status, message=message, n_epochs=1,
            seconds=seconds, learners=["weighted least squares"],
        )  # fmt: skip
        return self.result

    def _indefinite(self, recordings, probes: int = 20) -> int:
        """At how many of ``probes`` training angles the fitted ``M(q)`` is not positive."""
        angles = np.vstack([yr for _, yr in recordings])
        picks = angles[np.linspace(0, len(angles) - 1, probes).astype(int)]
        return int(sum(np.linalg.eigvalsh(self.mass_matrix(q))[0] <= 0 for q in picks))

    def _blocks(self, recordings):
        for ur, yr in recordings:
            torque, q, v, a = self.derivatives(ur, yr)
            qm, vm, am = [(x[:-1] + x[1:]) / 2 for x in (q, v, a)]
            for lo in range(0, qm.shape[0], BLOCK):
                hi = min(lo + BLOCK, qm.shape[0])
                rows = np.vstack([self.regressor(qm[k], vm[k], am[k]) for k in range(lo, hi)])
                yield rows[:, self.independent], torque[lo:hi].reshape(-1)

    # -- the model's dynamics ------------------------------------------------------------
    def _require(self) -> np.ndarray:
        if self.beta is None:
            raise RuntimeError("the model is not fitted yet: call fit() first")
        return self.beta

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """``M(q)`` of the base parameters (rotor inertia included)."""
        beta, zero = self._require(), np.zeros(self.n)
        g = self.regressor(q, zero, zero)[:, self.independent] @ beta
        columns = [
            self.regressor(q, zero, e)[:, self.independent] @ beta - g for e in np.eye(self.n)
        ]
        return np.column_stack(columns)

    def bias(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``h(q, q') + f(q')``: Coriolis, gravity and friction torques."""
        return self.regressor(q, v, np.zeros(self.n))[:, self.independent] @ self._require()

    def _friction_slope(self, v: np.ndarray) -> np.ndarray:
        """``d f / d q'`` per joint (diagonal): viscous plus the Coulomb tanh's slope."""
        beta = self._require()
        full = np.zeros(self.n_full)
        full[self.independent] = beta  # friction columns are never combined with others
        viscous, coulomb = full[11 * self.n : 12 * self.n], full[12 * self.n :]
        s = self.coulomb_scale
        return np.maximum(viscous, 0) + np.maximum(coulomb, 0) / s / np.cosh(v / s) ** 2

    def advance(self, state: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """One sample: ``substeps`` semi-implicit steps, friction implicit, ``tau`` held."""
        q, v = state[: self.n].copy(), state[self.n :].copy()
        h = self.dt / self.substeps
        for _ in range(self.substeps):
            m = self.mass_matrix(q)
            rhs = tau - self.bias(q, v)
            dv = np.linalg.solve(m + h * np.diag(self._friction_slope(v)), h * rhs)
            v = v + dv
            q = q + h * v
        return np.concatenate([q, v])

    # -- the model protocol ----------------------------------------------------------------
    def prepare_stream(self, n_inputs: int, n_outputs: int, source: str = "the stream") -> None:
        """Check that the model is fitted for a stream of these channel counts."""
        self._require()
        check_channels(self.n, self.n, n_inputs, n_outputs, source)

    def start(self, y_head: Any, u_head: Any = None) -> dict[str, Any]:
        """The state at the head's last sample: a parabola through its last five samples."""
        self._require()
        y2, _ = as_head(y_head, u_head, self.n, self.n)
        if y2.shape[0] < 2:
            raise ValueError("the head needs two samples (the angle and its velocity)")
        y2 = y2[-5:]
        t = (np.arange(y2.shape[0]) - (y2.shape[0] - 1)) * self.dt
        fit = np.polyfit(t, y2, min(2, y2.shape[0] - 1))
        slope, intercept = fit[-2], fit[-1]
        return {"x": np.concatenate([intercept, slope])}

    def step(self, state: dict[str, Any], u: Any) -> np.ndarray:
        """Advance one sample under the torque ``u``; return the angles."""
        tau = step_sample("step: u", u, self.n, float)
        if not math.isfinite(float(np.sum(tau * tau))):
            raise ValueError("step: u must be finite (its square too); the state is kept")
        state["x"] = self.advance(state["x"], tau)
        return state["x"][: self.n].copy()

    def observe(self, state: dict[str, Any], y: Any) -> None:
        """The measured angles replace the model's; a non-finite sample is skipped."""
        q = step_sample("observe: y", y, self.n, float)
        if math.isfinite(float(np.sum(q * q))):
            state["x"][: self.n] = q

    def _signal(self, name: str, value: Any) -> np.ndarray:
        arr = np.asarray(value, dtype=float)
        return check_array(name, arr, (arr.shape[0] if arr.ndim else 1, self.n))

    def simulate(self, u: Any, y_head: Any) -> np.ndarray:
        """The free run from the head (``h`` samples): row ``k + 1`` follows ``u[k]``."""
        u = self._signal("u", u)
        head = np.atleast_2d(np.asarray(y_head, dtype=float))
        state = self.start(head)
        out = np.full((u.shape[0], self.n), np.nan)
        out[: head.shape[0]] = head
        for k in range(head.shape[0] - 1, u.shape[0] - 1):
            out[k + 1] = self.step(state, u[k])
        return out

    def predict(self, u: Any, y: Any, steps_ahead: int = 1) -> np.ndarray:
        """``out[t]`` from the angles measured up to ``t - steps_ahead`` (velocity from two)."""
        k_ahead = check_count("steps_ahead", steps_ahead)
        u = self._signal("u", u)
        y = check_array("y", y, (u.shape[0], self.n))
        out = y.copy()
        for origin in range(1, u.shape[0] - k_ahead):
            state = self.start(y[origin - 1 : origin + 1])
            for j in range(k_ahead):
                q = self.step(state, u[origin + j])
            out[origin + k_ahead] = q
        return out

    def equation(self, digits: int = 4) -> str:
        """The base parameters, each with the columns it combines."""
        beta = self._require()
        return f"tau = Y_1(q, q', q'') beta, {beta.size} base parameters: " + ", ".join(
            f"{b:.{digits}g}" for b in beta
        )

    def save(self, path: Any):
        """Save the description, settings and base parameters to one file; return its Path."""
        beta = self._require()
        meta = {
            "class": type(self).__name__, "description": self.description, "dt": self.dt,
            "coulomb_scale": self.coulomb_scale, "substeps": self.substeps,
            "window": self.window, "cutoff": self.cutoff,
        }  # fmt: skip
        return save_archive(path, meta, {"beta": beta})

    @classmethod
    def load(cls, path: Any) -> RigidChain:
        """Load a model saved by :meth:`save`."""
        return load_saved(path, cls)

    @classmethod
    def from_archive(cls, meta: dict, arrays: dict) -> RigidChain:
        """The model a file describes, its parameter count checked against the description."""
        keys = ("description", "dt", "coulomb_scale", "substeps", "window", "cutoff")
        model = cls(**{k: meta[k] for k in keys})
        model.beta = check_array("beta", arrays["beta"], (model.n_parameters,))
        return model
