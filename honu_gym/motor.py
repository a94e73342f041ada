"""A voltage-driven DC motor turning an off-centre mass: a pendulum-like laboratory rig.

Unlike the thesis's ideal pendulums it has what a real rig has: the motor's electrical
lag and back-EMF, viscous and Coulomb friction, an offset torque (a cable, an imbalance),
an encoder that quantizes the angle, and (with ``noise_std``) measurement noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from honu_gym.core import Plant, PlantEnv, check_positive, params_with_overrides, vector_entry_point
from honu_gym.integrators import check_integrator, integrate
from honu_gym.pendulum import angle_normalize
from honu_gym.rendering import draw_chain


@dataclass(frozen=True)
class MotorPendulumParams:
    """Physical constants of the motor rig (a small laboratory DC motor and arm).

    Attributes
    ----------
    J : float
        Inertia of rotor, arm and mass about the shaft (kg m^2), default 2e-3.
    m : float
        Off-centre mass (kg), default 0.1.
    r : float
        Its distance from the shaft (m), default 0.05 (``m g r = 0.049 N m``).
    g : float
        Gravity (m/s^2).
    R : float
        Armature resistance (ohm), default 4.
    L : float
        Armature inductance (H), default 8e-3 (electrical time constant L/R = 2 ms).
    Kt : float
        Torque constant (N m/A) = back-EMF constant (V s/rad), default 0.03.
    b : float
        Viscous friction (N m s/rad), default 5e-4.
    Fc : float
        Coulomb friction (N m), default 2e-3.
    w_c : float
        Velocity below which Coulomb friction is smoothed (``Fc tanh(w / w_c)``, rad/s),
        default 0.05.
    offset : float
        Offset torque (N m), default 1.5e-3.
    """

    J: float = 2e-3
    m: float = 0.1
    r: float = 0.05
    g: float = 9.81
    R: float = 4.0
    L: float = 8e-3
    Kt: float = 0.03
    b: float = 5e-4
    Fc: float = 2e-3
    w_c: float = 0.05
    offset: float = 1.5e-3

    def __post_init__(self) -> None:
        for name in ("J", "R", "L", "Kt", "w_c", "g"):
            check_positive(name, getattr(self, name))
        for name in ("m", "r", "b", "Fc"):
            check_positive(name, getattr(self, name), allow_zero=True)
        if not math.isfinite(self.offset):
            raise ValueError(f"offset must be finite, got {self.offset!r}")


def motor_pendulum_dynamics(t: np.ndarray, x: np.ndarray, u: np.ndarray, p: MotorPendulumParams):
    """``x = [theta, omega, i]``, ``u = [V]``; theta = 0 hanging down.

    ``L i' = V - R i - Kt omega``,
    ``J omega' = Kt i - m g r sin(theta) - b omega - Fc tanh(omega / w_c) + offset``.
    """
    theta, omega, current = x[:, 0], x[:, 1], x[:, 2]
    dxdt = np.empty_like(x)
    dxdt[:, 0] = omega
    torque = p.Kt * current - p.m * p.g * p.r * np.sin(theta) - p.b * omega
    dxdt[:, 1] = (torque - p.Fc * np.tanh(omega / p.w_c) + p.offset) / p.J
    dxdt[:, 2] = (u[:, 0] - p.R * current - p.Kt * omega) / p.L
    return dxdt


def _rk4(theta, omega, current, volts, p: MotorPendulumParams, dt, substeps, sin, tanh):
    """RK4 of :func:`motor_pendulum_dynamics` per component, on floats or arrays alike."""
    h = dt / substeps
    mgr, inv_j, inv_l = p.m * p.g * p.r, 1.0 / p.J, 1.0 / p.L

    def rates(th, w, i):
        torque = p.Kt * i - mgr * sin(th) - p.b * w - p.Fc * tanh(w / p.w_c) + p.offset
        return w, torque * inv_j, (volts - p.R * i - p.Kt * w) * inv_l

    for _ in range(substeps):
        a1, b1, c1 = rates(theta, omega, current)
        a2, b2, c2 = rates(theta + 0.5 * h * a1, omega + 0.5 * h * b1, current + 0.5 * h * c1)
        a3, b3, c3 = rates(theta + 0.5 * h * a2, omega + 0.5 * h * b2, current + 0.5 * h * c2)
        a4, b4, c4 = rates(theta + h * a3, omega + h * b3, current + h * c3)
        theta = theta + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        omega = omega + h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
        current = current + h / 6.0 * (c1 + 2.0 * c2 + 2.0 * c3 + c4)
    return theta, omega, current


class MotorPendulum(Plant):
    """The motor rig with a swing-up task; see :class:`MotorPendulumEnv`.

    Parameters
    ----------
    params : MotorPendulumParams or None
        Physical constants (None: the defaults); any field may be given as a keyword.
    dt : float
        Sampling period (s), default 0.025.
    substeps : int
        RK4 steps per period (default 10: 2.5 ms, near the electrical time constant).
    integrator : {"rk4", "euler"}
        The integration scheme.
    voltage_limit : float
        The action bound (V), default 5: the stall torque ``Kt V / R`` (0.0375 N m) is
        below ``m g r`` (0.049 N m), so swinging up takes pumping.
    counts : int
        Encoder counts per revolution (the angle is measured as a whole count); 0: exact.
    initial_spread : float
        Reset angle and velocity drawn uniformly in +-initial_spread; 0: at rest.
    """

    state_names = ("theta (rad)", "omega (rad/s)", "current (A)")
    output_names = ("theta (rad)",)
    action_names = ("voltage (V)",)

    def __init__(
        self,
        params: MotorPendulumParams | None = None,
        dt: float = 0.025,
        substeps: int = 10,
        integrator: str = "rk4",
        voltage_limit: float = 5.0,
        counts: int = 2000,
        initial_spread: float = 0.0,
        **overrides: Any,
    ) -> None:
        self.params = params_with_overrides(MotorPendulumParams, params, overrides)
        check_positive("dt", dt)
        check_positive("voltage_limit", voltage_limit)
        check_positive("initial_spread", initial_spread, allow_zero=True)
        check_integrator(integrator, substeps)
        if isinstance(counts, bool) or not isinstance(counts, (int, np.integer)) or counts < 0:
            raise ValueError(f"counts must be an integer >= 0, got {counts!r}")
        self.dt, self.substeps, self.integrator = float(dt), int(substeps), integrator
        self._check_step()
        self.counts = int(counts)
        self.initial_spread = float(initial_spread)
        self.action_low = np.array([-voltage_limit], dtype=np.float64)
        self.action_high = np.array([voltage_limit], dtype=np.float64)
        stall = voltage_limit / self.params.R
        self.state_bound = np.array([1000.0, 200.0, 10.0 * stall])
        self.output_bound = self.state_bound[:1]

    def _check_step(self) -> None:
        """Refuse an integration step the scheme cannot carry (it would blow up to 1e282).

        The fastest rate: the electrical ``R / L``, the friction's slope
        ``(b + Fc / w_c) / J``, the pendulum's ``sqrt(m g r / J)`` and the motor's coupling
        ``Kt / sqrt(L J)``; explicit schemes are stable for ``h lambda`` below 2.78 (RK4)
        or 2 (Euler) on the negative real axis: this asks for at most 2.5 and 1.9.
        """
        p = self.params
        rates = {
            "the electrical R/L": p.R / p.L,
            "the friction (b + Fc/w_c)/J": (p.b + p.Fc / p.w_c) / p.J,
            "the pendulum sqrt(m g r/J)": math.sqrt(p.m * p.g * p.r / p.J),
            "the coupling Kt/sqrt(L J)": p.Kt / math.sqrt(p.L * p.J),
        }
        name, fastest = max(rates.items(), key=lambda item: item[1])
        h, bound = self.dt / self.substeps, 2.5 if self.integrator == "rk4" else 1.9
        if h * fastest > bound:
            need = math.ceil(self.dt * fastest / bound)
            raise ValueError(
                f"dt / substeps = {h:.3g} s is too long a step for {name} = {fastest:.3g} 1/s "
                f"(h lambda = {h * fastest:.3g}; {self.integrator} is stable below about "
                f"{bound}): use substeps >= {need} or a shorter dt"
            )

    @property
    def random_start(self) -> bool:
        """Whether the start is drawn (``initial_spread > 0``)."""
        return self.initial_spread > 0

    def initial_state(self, rng: np.random.Generator) -> np.ndarray:
        """At rest hanging down (no current), plus +-initial_spread on angle and velocity."""
        if not self.random_start:
            return np.zeros(3)
        s = self.initial_spread
        return np.array([rng.uniform(-s, s), rng.uniform(-s, s), 0.0])

    def transition(self, t: np.ndarray, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Integrate the motor and the arm over one period with the voltage held.

        RK4 runs per component, on Python floats for one plant and on columns for a batch
        (the same operations: :func:`motor_pendulum_dynamics` is the reference); Euler
        runs through :func:`honu_gym.integrators.integrate`. ``tanh`` is numpy's on both
        (``math.tanh`` differs from it in the last bit on a quarter of the values;
        ``math.sin`` and ``np.sin`` agree).
        """
        if self.integrator == "euler":
            return integrate(
                motor_pendulum_dynamics, t, x, u, self.params, self.dt, self.substeps, "euler"
            )
        if x.shape[0] == 1:
            theta, omega, current = x[0].tolist()
            out = _rk4(
                theta,
                omega,
                current,
                float(u[0, 0]),
                self.params,
                self.dt,
                self.substeps,
                math.sin,
                np.tanh,  # not math.tanh: it differs from np.tanh in the last bit
            )
            return np.array([out])
        out = _rk4(
            x[:, 0], x[:, 1], x[:, 2], u[:, 0], self.params, self.dt, self.substeps, np.sin, np.tanh
        )
        return np.stack(out, axis=1)

    def output(self, x: np.ndarray) -> np.ndarray:
        """The encoder's angle: a whole number of counts (``2 pi / counts`` rad each)."""
        if not self.counts:
            return x[:, :1].copy()
        step = 2.0 * np.pi / self.counts
        return np.round(x[:, :1] / step) * step

    def reward(self, x: np.ndarray, u: np.ndarray, task: np.ndarray) -> np.ndarray:
        """Swing-up reward ``-(wrap(theta - pi)^2 + 0.1 omega^2 + 0.001 V^2)``."""
        err = angle_normalize(x[:, 0] - np.pi)
        return -(err * err + 0.1 * x[:, 1] * x[:, 1] + 0.001 * u[:, 0] * u[:, 0])

    def render_frame(self, x: np.ndarray, task: np.ndarray) -> np.ndarray:
        """Draw the arm; the upright target in grey."""
        return draw_chain(x[:1], np.array([1.0]), target=np.array([np.pi]))


class MotorPendulumEnv(PlantEnv):
    r"""A DC motor, driven by a voltage, turning an off-centre mass (a laboratory rig).

    ## Dynamics
    Armature current i, angle theta (0 hanging down), velocity omega::

        L i' = V - R i - Kt omega
        J omega' = Kt i - m g r sin(theta) - b omega - Fc tanh(omega / w_c) + offset

    with J = 2e-3 kg m^2, m g r = 0.049 N m, R = 4 ohm, L = 8 mH (L/R = 2 ms),
    Kt = 0.03 N m/A, b = 5e-4 N m s, Fc = 2e-3 N m (w_c = 0.05 rad/s), offset 1.5e-3 N m.
    RK4, 10 substeps of the period dt = 25 ms, the voltage held.

    ## Action space
    | index | name | min | max | unit |
    |---|---|---|---|---|
    | 0 | voltage V | -5 | 5 | V |

    ## Observation space
    ``[theta]`` as an encoder measures it: a whole number of counts of 2 pi / 2000 rad
    (``counts=0``: exact), plus ``noise_std`` Gaussian noise. ``observe="state"``:
    ``[theta, omega, i]`` (exact). float64.

    ## Reward
    Swing up and hold upright: ``-(wrap(theta - pi)^2 + 0.1 omega^2 + 0.001 V^2)``. The
    stall torque is below m g r: the arm must be pumped up.

    ## Starting state and episode end
    At rest hanging down (``initial_spread`` draws angle and velocity); truncated after
    400 steps (10 s) by registration.

    ## Arguments
    ``render_mode``, ``observe``, ``noise_std``, ``normalize_actions``, ``params``
    (:class:`MotorPendulumParams`) or its fields as keywords, ``dt``, ``substeps``,
    ``integrator``, ``voltage_limit``, ``counts``, ``initial_spread``.

    Examples
    --------
    >>> import gymnasium, honu_gym
    >>> env = gymnasium.make("honu_gym/MotorPendulum-v0")
    >>> obs, info = env.reset(seed=0)
    >>> obs, reward, terminated, truncated, info = env.step([5.0])
    >>> info["state"].shape, bool(obs[0] > 0)
    ((3,), True)

    ## Version history
    v0: first release.
    """

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        super().__init__(MotorPendulum, render_mode, **kwargs)


motor_pendulum_vector = vector_entry_point(MotorPendulum)
