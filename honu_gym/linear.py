"""Plants built with python-control: impedance (eq 39-40), second- and first-order systems.

Each is a transfer function, discretized (zero-order hold) once at construction, then
stepped as the state-space recursion ``x_{k+1} = A x_k + B (u_k - u_0)``,
``y_k = C x_k + y_0``: one small matrix product per step, no ``forced_response`` call.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import control
import numpy as np
import scipy.linalg

from honu_gym.core import Plant, PlantEnv, check_positive, params_with_overrides, vector_entry_point


def discrete_state_space(systems: list[control.TransferFunction], dt: float):
    """Realize SISO transfer functions fed by one common input as one discrete system.

    Continuous systems are sampled with a zero-order hold; discrete ones must already
    have period ``dt``. Returns ``(A, B, C)`` with B of shape (nx, 1) and C (ny, nx);
    every system must be strictly proper (the output is read before the input acts).
    """
    blocks = []
    for sys in systems:
        if sys.isctime():
            sys = sys.sample(dt, method="zoh")
        elif not math.isclose(sys.dt, dt):
            raise ValueError(f"discrete system has dt={sys.dt}, expected {dt}")
        ss = control.ss(sys)
        if np.any(ss.D != 0):
            raise ValueError("systems must be strictly proper (D = 0)")
        blocks.append(ss)
    a = scipy.linalg.block_diag(*[np.asarray(s.A) for s in blocks])
    b = np.vstack([np.asarray(s.B) for s in blocks])
    c = scipy.linalg.block_diag(*[np.asarray(s.C) for s in blocks])
    return a, b, c


class LinearPlant(Plant):
    """A discrete state-space plant with a set-point tracking task.

    Parameters
    ----------
    a, b, c : ndarray
        Discrete matrices (nx, nx), (nx, 1), (ny, nx).
    dt : float
        Sampling period (s).
    y0 : ndarray, shape (ny,)
        Output at rest (offset added to ``C x``).
    u0 : float
        Input at rest (subtracted before ``B``).
    limits : (float, float)
        Action range.
    reference : array, shape (ny,)
        Default set point; ``reset(options={"reference": ...})`` overrides it.
    """

    option_keys = ("reference",)

    def __init__(self, a, b, c, dt, y0, u0, limits, reference) -> None:
        self.a, self.b, self.c = np.asarray(a), np.asarray(b), np.asarray(c)
        self.at, self.bt, self.ct = self.a.T.copy(), self.b.T.copy(), self.c.T.copy()
        self.dt = float(dt)
        self.y0 = np.asarray(y0, dtype=np.float64).reshape(-1)
        self.u0 = float(u0)
        low, high = limits
        if not (math.isfinite(low) and math.isfinite(high) and low < high):
            raise ValueError(f"action limits must be finite with low < high, got {limits!r}")
        self.action_low = np.array([low], dtype=np.float64)
        self.action_high = np.array([high], dtype=np.float64)
        self.state_names = tuple(f"x{i}" for i in range(self.a.shape[0]))
        self.reference = self._check_reference(reference)
        self.state_bound, self.output_bound = self._bibo_envelope()

    def _bibo_envelope(self, horizon: int = 20000) -> tuple[np.ndarray, np.ndarray]:
        """Envelopes ``sum_k |h_k| max|u - u0|`` of states and outputs, plus a margin.

        The l1 norm of the impulse response bounds every output from rest under
        bounded inputs (BIBO); the plants here are stable, so the sum converges.
        """
        u_max = max(abs(self.action_low[0] - self.u0), abs(self.action_high[0] - self.u0))
        x = self.b[:, 0].copy()
        state_l1 = np.zeros_like(x)
        for _ in range(horizon):
            state_l1 += np.abs(x)
            x = self.a @ x
        output_l1 = np.abs(self.c) @ state_l1
        return 1.5 * state_l1 * u_max + 1.0, 1.5 * output_l1 * u_max + 1.0

    @property
    def output_centre(self) -> np.ndarray:
        """The output at rest, ``y0``."""
        return self.y0

    def _check_reference(self, ref: Any) -> np.ndarray:
        arr = np.asarray(ref, dtype=np.float64).reshape(-1)
        if arr.shape != self.y0.shape or not np.all(np.isfinite(arr)):
            raise ValueError(
                f"reference must be {self.y0.size} finite number(s) for {self.output_names}, "
                f"got {ref!r}"
            )
        return arr

    def initial_state(self, rng: np.random.Generator) -> np.ndarray:
        """At rest: the state of a constant input u0."""
        return np.zeros(self.a.shape[0])

    @property
    def random_start(self) -> bool:
        """Always False: the plant starts at rest."""
        return False

    def task(self, options: dict[str, Any]) -> np.ndarray:
        """The set point: ``options["reference"]`` or the constructor's."""
        return self._check_reference(options.get("reference", self.reference))

    def transition(self, t: np.ndarray, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``x_{k+1} = A x_k + B (u_k - u0)``, batched."""
        return _rows_times(x, self.at) + _rows_times(u - self.u0, self.bt)

    def output(self, x: np.ndarray) -> np.ndarray:
        """``y_k = C x_k + y0``."""
        return _rows_times(x, self.ct) + self.y0

    def reward(self, x: np.ndarray, u: np.ndarray, task: np.ndarray) -> np.ndarray:
        """Tracking reward ``-|y - reference|^2``."""
        return self.output_reward(self.output(x), u, task)

    def output_reward(self, y: np.ndarray, u: np.ndarray, task: np.ndarray) -> np.ndarray:
        """The same reward from the outputs ``y`` (B, ny)."""
        return -np.sum((y - task) ** 2, axis=1)


def _rows_times(x: np.ndarray, m: np.ndarray) -> np.ndarray:
    """``x @ m`` summed in one fixed order, so a batch of one gives the batch's bits.

    BLAS picks other kernels (and summation orders) for other batch sizes; the single
    environment and the vector environment must agree exactly.
    """
    out = x[:, :1] * m[0]
    for j in range(1, m.shape[0]):
        out = out + x[:, j : j + 1] * m[j]
    return out


@dataclass(frozen=True)
class ImpedanceParams:
    """Constants of the temperature-dependent impedance (eq 39-40, default, docs/equations.mds).

    ``z = z_nom + alpha (k1 / (tau1 s + 1) + j k2 / (tau2 s + 1)) [T - T_ref]`` with
    z_nom = 10 + 2j ohm, alpha = 0.004 1/K, k1 = 10 ohm, k2 = 5 ohm, tau1 = 60 s,
    tau2 = 120 s, T_ref = 20 C.
    """

    z_nom: complex = 10.0 + 2.0j
    alpha: float = 0.004
    k1: float = 10.0
    k2: float = 5.0
    tau1: float = 60.0
    tau2: float = 120.0
    T_ref: float = 20.0  # noqa: N815 - the thesis's symbol

    def __post_init__(self) -> None:
        for name in ("tau1", "tau2"):
            check_positive(name, getattr(self, name))
        for name in ("alpha", "k1", "k2", "T_ref"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise ValueError(f"{name} must be a finite number, got {value!r}")


class Impedance(LinearPlant):
    """Temperature-dependent complex impedance; see ImpedanceEnv.

    Parameters
    ----------
    params : ImpedanceParams or None
        Physical constants (None: the defaults); any of its fields may also be given as
        a keyword (``alpha=...``).
    dt : float
        Sampling period (s).
    temperature_limits : (float, float)
        The action's range (C).
    reference : (float, float) or None
        The task's ``[Re z, Im z]`` (ohm); None: the nominal impedance.
    """

    output_names = ("Re z (ohm)", "Im z (ohm)")
    action_names = ("temperature T (C)",)

    def __init__(
        self,
        params: ImpedanceParams | None = None,
        dt: float = 1.0,
        temperature_limits: tuple[float, float] = (0.0, 100.0),
        reference: tuple[float, float] | None = None,
        **overrides: Any,
    ) -> None:
        p = params_with_overrides(ImpedanceParams, params, overrides)
        check_positive("dt", dt)
        self.params = p
        a, b, c = discrete_state_space(self.transfer_functions(), dt)
        z_nom = complex(p.z_nom)
        y0 = [z_nom.real, z_nom.imag]
        if reference is None:
            # steady state at 40 C
            reference = (y0[0] + 20 * p.alpha * p.k1, y0[1] + 20 * p.alpha * p.k2)
        super().__init__(a, b, c, dt, y0, p.T_ref, temperature_limits, reference)

    def transfer_functions(self) -> list[control.TransferFunction]:
        """The continuous lags from ``T - T_ref`` to Re z and to Im z."""
        p = self.params
        return [
            control.tf([p.alpha * p.k1], [p.tau1, 1.0]),
            control.tf([p.alpha * p.k2], [p.tau2, 1.0]),
        ]


@dataclass(frozen=True)
class SecondOrderParams:
    """Coefficients of eq 49: ``y_{k+1} = a1 y_k + a2 y_{k-1} + b1 u_k + b2 u_{k-1}``."""

    a1: float = 1.305
    a2: float = -0.6049
    b1: float = 0.1628
    b2: float = 0.1374


class SecondOrder(LinearPlant):
    """The discrete second-order system of eq 49; see SecondOrderEnv.

    Parameters
    ----------
    params : SecondOrderParams or None
        Physical constants (None: the defaults); any of its fields may also be given as
        a keyword (``a1=...``).
    dt : float
        Sampling period (s).
    action_limit : float
        The input bound.
    reference : float
        The tracking task's set point.
    """

    output_names = ("y",)
    action_names = ("u",)

    def __init__(
        self,
        params: SecondOrderParams | None = None,
        dt: float = 0.5,
        action_limit: float = 10.0,
        reference: float = 1.0,
        **overrides: Any,
    ) -> None:
        p = params_with_overrides(SecondOrderParams, params, overrides)
        check_positive("dt", dt)
        check_positive("action_limit", action_limit)
        self.params = p
        sys = control.tf([p.b1, p.b2], [1.0, -p.a1, -p.a2], dt)
        a, b, c = discrete_state_space([sys], dt)
        super().__init__(a, b, c, dt, [0.0], 0.0, (-action_limit, action_limit), reference)


@dataclass(frozen=True)
class FirstOrderParams:
    """First-order lag ``tau y' + y = K u`` (defaults K = 1, tau = 1 s)."""

    K: float = 1.0  # noqa: N815
    tau: float = 1.0

    def __post_init__(self) -> None:
        check_positive("tau", self.tau)
        if not (isinstance(self.K, (int, float)) and math.isfinite(self.K)):
            raise ValueError(f"K must be a finite number, got {self.K!r}")


class FirstOrder(LinearPlant):
    """The first-order lag of chapter 6; see FirstOrderEnv.

    Parameters
    ----------
    params : FirstOrderParams or None
        Physical constants (None: the defaults); any of its fields may also be given as
        a keyword (``tau=...``).
    dt : float
        Sampling period (s).
    action_limit : float
        The input bound.
    reference : float
        The tracking task's set point.
    """

    output_names = ("y",)
    action_names = ("u",)

    def __init__(
        self,
        params: FirstOrderParams | None = None,
        dt: float = 0.1,
        action_limit: float = 10.0,
        reference: float = 1.0,
        **overrides: Any,
    ) -> None:
        p = params_with_overrides(FirstOrderParams, params, overrides)
        check_positive("dt", dt)
        check_positive("action_limit", action_limit)
        self.params = p
        a, b, c = discrete_state_space([control.tf([p.K], [p.tau, 1.0])], dt)
        super().__init__(a, b, c, dt, [0.0], 0.0, (-action_limit, action_limit), reference)


class ImpedanceEnv(PlantEnv):
    r"""Temperature-dependent complex impedance (thesis eq 39-40).

    ## Dynamics
    ``z = z_nom + alpha (k1 / (tau1 s + 1) + j k2 / (tau2 s + 1)) [T - 20]``: the real and
    the imaginary part follow the temperature through first-order thermal lags.
    z_nom = 10 + 2j ohm, alpha = 0.004 1/K, k1 = 10 ohm, k2 = 5 ohm, tau1 = 60 s,
    tau2 = 120 s, dt = 1 s; exact zero-order-hold discretization (python-control).

    ## Action space
    | index | name | min | max | unit |
    |---|---|---|---|---|
    | 0 | temperature T | 0 | 100 | C |

    ## Observation space
    ``[Re z, Im z]`` (ohm); ``z = obs[0] + 1j * obs[1]``. ``observe="state"`` gives the
    two lag states.

    ## Reward
    ``-|[Re z, Im z] - reference|^2``; the default reference is the steady state at 40 C.

    ## Starting state and episode end
    Steady state at 20 C (z = z_nom); truncated after 1800 steps (30 min).

    Examples
    --------
    >>> import gymnasium, honu_gym
    >>> env = gymnasium.make("honu_gym/Impedance-v0")
    >>> obs, info = env.reset(seed=0)
    >>> complex(obs[0], obs[1])
    (10+2j)

    Arguments: ``render_mode`` (None: these plants do not render), every keyword of
    :class:`Impedance` and of :class:`honu_gym.PlantEnv` (``observe``, ``noise_std``,
    ``normalize_actions``).

    ## Version history
    v0: first release.
    """

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        super().__init__(Impedance, render_mode, **kwargs)


class SecondOrderEnv(PlantEnv):
    r"""The oscillating second-order discrete system of thesis eq 49.

    ## Dynamics
    ``y_{k+1} = 1.305 y_k - 0.6049 y_{k-1} + 0.1628 u_k + 0.1374 u_{k-1}``, dt = 0.5 s:
    poles of modulus 0.78, unit static gain.

    ## Action space
    ``u`` in [-10, 10]. ## Observation space: ``[y]``; ``observe="state"`` gives the
    realization's state. ## Reward: ``-(y - reference)^2``. Starts at rest; truncated
    after 400 steps.

    Examples
    --------
    >>> import gymnasium, honu_gym
    >>> env = gymnasium.make("honu_gym/SecondOrder-v0")
    >>> _ = env.reset(seed=0)
    >>> _ = env.step([1.0])
    >>> round(float(env.step([1.0])[0][0]), 6)  # y1 = 0.1628, y2 = 1.305 y1 + 0.3002
    0.512654

    Arguments: ``render_mode`` (None: these plants do not render), every keyword of
    :class:`SecondOrder` and of :class:`honu_gym.PlantEnv` (``observe``, ``noise_std``,
    ``normalize_actions``).

    ## Version history
    v0: first release.
    """

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        super().__init__(SecondOrder, render_mode, **kwargs)


class FirstOrderEnv(PlantEnv):
    r"""First-order lag ``tau y' + y = K u`` (K = 1, tau = 1 s, dt = 0.1 s, ZOH-exact).

    Action ``u`` in [-10, 10]; observation ``[y]``; reward ``-(y - reference)^2``; starts
    at rest; truncated after 200 steps.

    Examples
    --------
    >>> import gymnasium, honu_gym
    >>> env = gymnasium.make("honu_gym/FirstOrder-v0", tau=2.0)
    >>> _ = env.reset(seed=0)
    >>> round(float(env.step([1.0])[0][0]), 6)  # 1 - exp(-0.1 / 2)
    0.048771

    Arguments: ``render_mode`` (None: these plants do not render), every keyword of
    :class:`FirstOrder` and of :class:`honu_gym.PlantEnv` (``observe``, ``noise_std``,
    ``normalize_actions``).

    ## Version history
    v0: first release.
    """

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        super().__init__(FirstOrder, render_mode, **kwargs)


impedance_vector = vector_entry_point(Impedance)
second_order_vector = vector_entry_point(SecondOrder)
first_order_vector = vector_entry_point(FirstOrder)
