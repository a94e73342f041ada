"""Torsional pendulum and P-controlled pendulum (thesis chapter 3.1, eq 16-19)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from honu_gym.core import Plant, PlantEnv, check_positive, params_with_overrides, vector_entry_point
from honu_gym.integrators import check_integrator, integrate_second_order
from honu_gym.rendering import draw_chain


@dataclass(frozen=True)
class PendulumParams:
    """Physical constants of the torsional pendulum (docs/equations.md section 5).

    Attributes
    ----------
    m : float
        Mass (kg), default 1/3.
    l : float
        Length (m), default 2/3.
    g : float
        Gravity (m/s^2), default 9.81.
    fd : float
        Viscous damping in the joint (N m s/rad), default 0.6.
    """

    m: float = 1.0 / 3.0
    l: float = 2.0 / 3.0  # noqa: E741 - the thesis's symbol
    g: float = 9.81
    fd: float = 0.6
    J: float = field(init=False, repr=False)  # moment of inertia 4/3 m l^2 (kg m^2)
    mgl: float = field(init=False, repr=False)  # gravity torque amplitude m g l (N m)

    def __post_init__(self) -> None:
        for name in ("m", "l", "g"):
            check_positive(name, getattr(self, name))
        check_positive("fd", self.fd, allow_zero=True)
        # derived constants, computed once (the dynamics runs 16 times per env step)
        object.__setattr__(self, "J", 4.0 / 3.0 * self.m * self.l**2)
        object.__setattr__(self, "mgl", self.m * self.g * self.l)


def pendulum_dynamics(t: np.ndarray, x: np.ndarray, u: np.ndarray, p: PendulumParams):
    """Torsional pendulum, thesis eq 18, theta = 0 hanging down.

    ``theta' = omega``, ``omega' = (u - m g l sin(theta) - fd omega) / J``.

    Parameters
    ----------
    t : ndarray, shape (B,)
        Time (s), unused (time-invariant plant).
    x : ndarray, shape (B, 2)
        ``[theta (rad), omega (rad/s)]``.
    u : ndarray, shape (B, 1)
        Joint torque (N m).
    p : PendulumParams
        Constants.

    Returns
    -------
    ndarray, shape (B, 2)
        ``[theta', omega']``.
    """
    dxdt = np.empty_like(x)
    dxdt[:, 0] = x[:, 1]
    dxdt[:, 1] = pendulum_acceleration(x[:, 0], x[:, 1], u[:, 0], p)
    return dxdt


def pendulum_acceleration(theta, omega, torque, p: PendulumParams, sin=np.sin):
    """``omega' = (u - m g l sin(theta) - fd omega) / J`` (eq 18) on floats or arrays.

    One plant passes floats and ``math.sin``, a batch arrays and ``np.sin`` (the two
    agree to the bit on float64).
    """
    return (torque - p.mgl * sin(theta) - p.fd * omega) / p.J


def p_controlled_dynamics(t: np.ndarray, x: np.ndarray, u: np.ndarray, p: tuple):
    """P-controlled pendulum, thesis eq 19: torque ``kp (theta_d - theta)`` in eq 18.

    ``u`` holds the reference angle theta_d (rad), shape (B, 1); ``p`` is
    ``(PendulumParams, kp)``.
    """
    params, kp = p
    torque = kp * (u[:, :1] - x[:, :1])
    return pendulum_dynamics(t, x, torque, params)


def _one_or_batch(x: np.ndarray) -> tuple[bool, Any, Any]:
    """Whether ``x`` (B, 2) is one plant, and its angle and velocity as floats or columns.

    One plant steps on Python floats: arithmetic on arrays of one costs 10x more.
    """
    if x.shape[0] == 1:
        theta, omega = x[0].tolist()
        return True, theta, omega
    return False, x[:, 0], x[:, 1]


def _stack(one: bool, theta, omega) -> np.ndarray:
    return np.array([[theta, omega]]) if one else np.stack((theta, omega), axis=1)


def pendulum_energy(x: np.ndarray, p: PendulumParams) -> np.ndarray:
    """Mechanical energy ``1/2 J omega^2 + m g l (1 - cos theta)`` (J), shape (B,)."""
    return 0.5 * p.J * x[:, 1] ** 2 + p.m * p.g * p.l * (1.0 - np.cos(x[:, 0]))


def angle_normalize(a: np.ndarray) -> np.ndarray:
    """Wrap angles to [-pi, pi)."""
    return (a + np.pi) % (2.0 * np.pi) - np.pi


class TorsionalPendulum(Plant):
    """Torsional pendulum plant (eq 16-18) with a swing-up task; see TorsionalPendulumEnv.

    Parameters
    ----------
    params : PendulumParams or None
        Physical constants (None: the defaults); any of its fields may also be given as
        a keyword (``fd=...``).
    dt : float
        Sampling period (s).
    substeps : int
        Integrator steps per sample period.
    integrator : {"rk4", "euler"}
        The integration scheme.
    torque_limit : float
        The action bound (N m).
    initial_spread : float
        Reset angle drawn uniformly in +-initial_spread (rad); 0: at rest, hanging.
    """

    state_names = ("theta (rad)", "omega (rad/s)")
    output_names = ("theta (rad)",)
    action_names = ("torque (N m)",)

    def __init__(
        self,
        params: PendulumParams | None = None,
        dt: float = 0.05,
        substeps: int = 4,
        integrator: str = "rk4",
        torque_limit: float = 3.0,
        initial_spread: float = 0.0,
        **overrides: Any,
    ) -> None:
        self.params = params_with_overrides(PendulumParams, params, overrides)
        check_positive("dt", dt)
        check_positive("torque_limit", torque_limit)
        check_positive("initial_spread", initial_spread, allow_zero=True)
        check_integrator(integrator, substeps)
        self.dt, self.substeps, self.integrator = float(dt), int(substeps), integrator
        self.initial_spread = float(initial_spread)
        self.action_low = np.array([-torque_limit], dtype=np.float64)
        self.action_high = np.array([torque_limit], dtype=np.float64)
        # envelope: a few hundred radians of spinning, speeds of tens of rad/s
        self.state_bound = np.array([1000.0, 100.0])
        self.output_bound = self.state_bound[:1]

    def initial_state(self, rng: np.random.Generator) -> np.ndarray:
        """At rest hanging down, plus uniform noise of +-initial_spread on both entries."""
        if not self.random_start:
            return np.zeros(2)
        return rng.uniform(-self.initial_spread, self.initial_spread, size=2)

    @property
    def random_start(self) -> bool:
        """Whether the start is drawn (``initial_spread > 0``)."""
        return self.initial_spread > 0

    def transition(self, t: np.ndarray, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Integrate eq 18 over one period with the torque held."""
        one, theta, omega = _one_or_batch(x)
        torque, sin = (float(u[0, 0]), math.sin) if one else (u[:, 0], np.sin)
        p = self.params
        return _stack(
            one,
            *integrate_second_order(
                lambda q, v: pendulum_acceleration(q, v, torque, p, sin),
                theta,
                omega,
                self.dt,
                self.substeps,
                self.integrator,
            ),
        )

    def output(self, x: np.ndarray) -> np.ndarray:
        """Measured angle theta, eq 17."""
        return x[:, :1]

    def reward(self, x: np.ndarray, u: np.ndarray, task: np.ndarray) -> np.ndarray:
        """Swing-up reward ``-(wrap(theta - pi)^2 + 0.1 omega^2 + 0.001 u^2)``."""
        one, theta, omega = _one_or_batch(x)
        torque = float(u[0, 0]) if one else u[:, 0]
        err = angle_normalize(theta - np.pi)
        # products, not ** 2: a float's pow may differ from numpy's square in the last bit
        return np.reshape(-(err * err + 0.1 * (omega * omega) + 0.001 * (torque * torque)), -1)

    def render_frame(self, x: np.ndarray, task: np.ndarray) -> np.ndarray:
        """Draw the pendulum; the upright target in grey."""
        return draw_chain(x[:1], np.array([self.params.l]), target=np.array([np.pi]))


class PControlledPendulum(TorsionalPendulum):
    """Pendulum under a P controller (eq 19) with a set-point task; see PControlledPendulumEnv.

    Parameters
    ----------
    params : PendulumParams or None
        Physical constants (None: the defaults); any of its fields may also be given as
        a keyword (``fd=...``).
    dt : float
        Sampling period (s).
    kp : float
        Controller gain: the torque is ``kp (theta_d - theta)``.
    reference_limit : float
        Bound of the reference angle theta_d, the action (rad).
    reference : float
        The set point of the task (rad).
    substeps, integrator, initial_spread
        As :class:`TorsionalPendulum`.
    """

    action_names = ("reference angle theta_d (rad)",)
    option_keys = ("reference",)

    def __init__(
        self,
        params: PendulumParams | None = None,
        kp: float = 2.0,
        reference_limit: float = np.pi,
        reference: float = np.pi / 4,
        dt: float = 0.05,
        substeps: int = 4,
        integrator: str = "rk4",
        initial_spread: float = 0.0,
        **overrides: Any,
    ) -> None:
        super().__init__(params, dt, substeps, integrator, 1.0, initial_spread, **overrides)
        check_positive("kp", kp)
        check_positive("reference_limit", reference_limit)
        self.kp = float(kp)
        self.reference = float(reference)
        self.action_low = np.array([-reference_limit], dtype=np.float64)
        self.action_high = np.array([reference_limit], dtype=np.float64)

    def task(self, options: dict[str, Any]) -> np.ndarray:
        """The set-point angle (rad): ``options["reference"]`` or the constructor's."""
        ref = options.get("reference", self.reference)
        if not np.isscalar(ref) or not np.isfinite(ref):
            raise ValueError(f"options['reference'] must be a finite angle, got {ref!r}")
        return np.array([float(ref)])

    def transition(self, t: np.ndarray, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Integrate the closed loop over one period with theta_d held."""
        one, theta, omega = _one_or_batch(x)
        ref, sin = (float(u[0, 0]), math.sin) if one else (u[:, 0], np.sin)
        p, kp = self.params, self.kp
        return _stack(
            one,
            *integrate_second_order(
                # torque kp (theta_d - theta), eq 19
                lambda q, v: pendulum_acceleration(q, v, kp * (ref - q), p, sin),
                theta,
                omega,
                self.dt,
                self.substeps,
                self.integrator,
            ),
        )

    def reward(self, x: np.ndarray, u: np.ndarray, task: np.ndarray) -> np.ndarray:
        """Tracking reward ``-((theta - theta_ref)^2 + 0.1 omega^2)``."""
        one, theta, omega = _one_or_batch(x)
        ref = float(task[0, 0]) if one else task[:, 0]
        err = theta - ref
        return np.reshape(-(err * err + 0.1 * (omega * omega)), -1)

    def render_frame(self, x: np.ndarray, task: np.ndarray) -> np.ndarray:
        """Draw the pendulum; the set point in grey."""
        return draw_chain(x[:1], np.array([self.params.l]), target=task[:1])


class TorsionalPendulumEnv(PlantEnv):
    r"""Torsional pendulum driven by a joint torque (thesis eq 16-18).

    ## Dynamics
    A point mass m on a massless link of length l, a motor and viscous damping fd in the
    joint, theta = 0 hanging down:

        theta'' = (u - m g l sin(theta) - fd theta') / J,   J = 4/3 m l^2

    with m = 1/3 kg, l = 2/3 m, g = 9.81 m/s^2, fd = 0.6 N m s. m g l = 2.18 N m, so
    torques above that swing it over the top. Integrated by RK4 (4 substeps of the period
    dt = 0.05 s, torque held) or by forward Euler (``integrator="euler"``, thesis eq 11).

    ## Action space
    | index | name | min | max | unit |
    |---|---|---|---|---|
    | 0 | joint torque u | -3 | 3 | N m |

    Out-of-range torques are clipped. With ``normalize_actions=True`` the space is
    ``Box(-1, 1, float32)`` mapped onto [-torque_limit, torque_limit].

    ## Observation space
    ``observe="output"`` (default): ``[theta]`` (rad, not wrapped). ``observe="state"``:
    ``[theta, omega]``. float64, unbounded. ``noise_std`` adds Gaussian noise.

    ## Reward
    Swing up and hold upright: ``-(wrap(theta - pi)^2 + 0.1 omega^2 + 0.001 u^2)``, as
    gymnasium's Pendulum-v1.

    ## Starting state and episode end
    At rest hanging down (``initial_spread`` adds uniform noise); ``options={"state": ...}``
    sets it. Never terminates; truncated after 200 steps (10 s) by registration.

    ## Info
    ``state`` (true [theta, omega]) and ``time`` (s), after reset and after each step.

    ## Arguments
    ``render_mode``, ``observe``, ``noise_std``, ``normalize_actions``, ``params``
    (:class:`PendulumParams`) or its fields ``m, l, g, fd`` as keywords, ``dt``,
    ``substeps``, ``integrator``, ``torque_limit``, ``initial_spread``.

    Examples
    --------
    >>> import gymnasium, honu_gym
    >>> env = gymnasium.make("honu_gym/TorsionalPendulum-v0", fd=0.3)
    >>> obs, info = env.reset(seed=0)
    >>> obs, reward, terminated, truncated, info = env.step([1.0])
    >>> round(info["time"], 2), obs.shape
    (0.05, (1,))

    ## Version history
    v0: first release.
    """

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        super().__init__(TorsionalPendulum, render_mode, **kwargs)


class PControlledPendulumEnv(PlantEnv):
    r"""Pendulum under a proportional controller; the action is its reference (eq 19).

    ## Dynamics
    The torsional pendulum of :class:`TorsionalPendulumEnv` with the joint torque
    ``u = kp (theta_d - theta)`` applied continuously (an analog P loop), kp = 2 N m/rad.

    ## Action space
    | index | name | min | max | unit |
    |---|---|---|---|---|
    | 0 | reference angle theta_d | -pi | pi | rad |

    Clipped; ``normalize_actions=True`` maps ``Box(-1, 1)`` onto the range.

    ## Observation space
    ``[theta]`` (rad) or, with ``observe="state"``, ``[theta, omega]``; float64.

    ## Reward
    Track a set point: ``-((theta - theta_ref)^2 + 0.1 omega^2)``; theta_ref is the
    ``reference`` argument (default pi/4) or ``reset(options={"reference": ...})``.

    ## Starting state and episode end
    At rest hanging down; truncated after 200 steps (10 s).

    ## Arguments
    As :class:`TorsionalPendulumEnv` (without ``torque_limit``), plus ``kp``,
    ``reference_limit`` and ``reference``.

    Examples
    --------
    >>> import gymnasium, honu_gym
    >>> env = gymnasium.make("honu_gym/PControlledPendulum-v0", kp=3.0)
    >>> obs, info = env.reset(seed=0, options={"reference": 0.5})
    >>> env.unwrapped.plant.kp
    3.0

    Arguments: ``render_mode`` ("rgb_array", "human" or None), every keyword of
    :class:`PControlledPendulum` and of :class:`honu_gym.PlantEnv`.

    ## Version history
    v0: first release.
    """

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        super().__init__(PControlledPendulum, render_mode, **kwargs)


torsional_pendulum_vector = vector_entry_point(TorsionalPendulum)
p_controlled_pendulum_vector = vector_entry_point(PControlledPendulum)
