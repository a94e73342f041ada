"""Planar 2-DOF manipulator in the vertical plane (thesis chapter 3.2, eq 20-38)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from honu_gym.core import Plant, PlantEnv, check_positive, params_with_overrides, vector_entry_point
from honu_gym.integrators import check_integrator, integrate
from honu_gym.pendulum import angle_normalize
from honu_gym.rendering import draw_chain

DRIVES = ("both", "joint1")


@dataclass(frozen=True)
class ManipulatorParams:
    """Physical constants of the two-link arm (docs/equations.md section 5 defaults).

    Links are uniform rods of mass ``m_i`` and length ``l_i``; ``I_i`` is the inertia
    about the link's centre (None: ``m_i l_i^2 / 12``). ``friction_i`` is joint viscous
    friction (N m s/rad). The gearbox of eq 35-38 has ratio ``eta_i``, motor inertia
    ``Im_i`` (kg m^2) and motor friction ``fm_i``; the defaults (1, 0, 0) remove it.

    Parameters
    ----------
    m1, m2 : float
        Link masses (kg).
    l1, l2 : float
        Link lengths (m).
    I1, I2 : float or None
        Inertias about the links' centres (kg m^2); None: ``m l^2 / 12``.
    g : float
        Gravity (m/s^2).
    friction1, friction2 : float
        Joint viscous friction (N m s/rad).
    eta1, eta2 : float
        Gear ratios.
    Im1, Im2 : float
        Motor inertias (kg m^2).
    fm1, fm2 : float
        Motor viscous friction (N m s/rad).
    """

    m1: float = 1.0
    m2: float = 1.0
    l1: float = 0.5
    l2: float = 0.5
    I1: float | None = None  # noqa: E741 - the thesis's symbol
    I2: float | None = None
    g: float = 9.81
    friction1: float = 0.1
    friction2: float = 0.1
    eta1: float = 1.0
    eta2: float = 1.0
    Im1: float = 0.0
    Im2: float = 0.0
    fm1: float = 0.0
    fm2: float = 0.0

    def __post_init__(self) -> None:
        for name in ("m1", "m2", "l1", "l2", "g", "eta1", "eta2"):
            check_positive(name, getattr(self, name))
        for name in ("friction1", "friction2", "Im1", "Im2", "fm1", "fm2"):
            check_positive(name, getattr(self, name), allow_zero=True)
        for i in (1, 2):
            name = f"I{i}"
            if getattr(self, name) is None:
                m, length = getattr(self, f"m{i}"), getattr(self, f"l{i}")
                object.__setattr__(self, name, m * length**2 / 12.0)
            check_positive(name, getattr(self, name), allow_zero=True)


@dataclass(frozen=True)
class PayloadSchedule:
    """Mass of a point payload at the tip of link 2 over time.

    ``mass(t) = max(0, (mass if t < switch_time else mass_after) + drift * t)``: a tool
    switch at ``switch_time`` and a slowly varying cable mass ``drift`` (kg/s), the
    thesis's X-ray robot.
    """

    mass: float = 0.0
    mass_after: float | None = None
    switch_time: float = math.inf
    drift: float = 0.0

    def __post_init__(self) -> None:
        check_positive("payload mass", self.mass, allow_zero=True)
        if self.mass_after is not None:
            check_positive("payload mass_after", self.mass_after, allow_zero=True)
        if not (isinstance(self.switch_time, (int, float)) and self.switch_time >= 0):
            raise ValueError(f"payload switch_time must be >= 0, got {self.switch_time!r}")
        if not (isinstance(self.drift, (int, float)) and math.isfinite(self.drift)):
            raise ValueError(f"payload drift must be a finite number, got {self.drift!r}")

    def at(self, t: np.ndarray) -> np.ndarray:
        """Payload mass (kg) at times ``t``, shape of ``t``."""
        after = self.mass if self.mass_after is None else self.mass_after
        base = np.where(t < self.switch_time, self.mass, after)
        return np.maximum(0.0, base + self.drift * t)


def _link2_with_payload(p: ManipulatorParams, mp: np.ndarray):
    """Mass, centre distance and centre inertia of link 2 carrying a tip mass ``mp``."""
    m2 = p.m2 + mp
    lc2 = (p.m2 * 0.5 * p.l2 + mp * p.l2) / m2
    i2 = p.I2 + p.m2 * (0.5 * p.l2 - lc2) ** 2 + mp * (p.l2 - lc2) ** 2
    return m2, lc2, i2


def mass_matrix(q2: np.ndarray, p: ManipulatorParams, mp: np.ndarray | float = 0.0):
    """Inertia matrix of eq 32 plus the reflected motor inertia of eq 38.

    With ``lc_i = l_i / 2`` and no payload (``mp = 0``) this is the documented
    ``M11 = 0.25 m1 l1^2 + m2 l1^2 + m2 l1 l2 cos q2 + I1 + I2 + 0.25 m2 l2^2``,
    ``M12 = I2 + 0.25 m2 l2 (2 l1 cos q2 + l2)``, ``M22 = 0.25 m2 l2^2 + I2``; a payload
    moves link 2's centre ``lc2`` and inertia. Returns (M11, M12, M22), each shape of q2.
    """
    m2, lc2, i2 = _link2_with_payload(p, np.asarray(mp, dtype=float))
    c2 = np.cos(q2)
    m22 = m2 * lc2**2 + i2
    m12 = m22 + m2 * p.l1 * lc2 * c2
    m11 = 0.25 * p.m1 * p.l1**2 + p.I1 + m2 * p.l1**2 + 2.0 * m2 * p.l1 * lc2 * c2 + m22
    return m11 + p.Im1 * p.eta1**2, m12, m22 + p.Im2 * p.eta2**2


def manipulator_dynamics(t: np.ndarray, x: np.ndarray, u: np.ndarray, params: tuple):
    """Manipulator, eq 31/38: ``(M + diag(Im eta^2)) q'' + V q' + F q' + G = eta tau_m``.

    ``V = [[-h q2', -h (q1' + q2')], [h q1', 0]]`` with ``h = m2 l1 lc2 sin q2`` (eq 33),
    ``G = [g (0.5 m1 l1 + m2 l1) sin q1 + g m2 lc2 sin(q1+q2), g m2 lc2 sin(q1+q2)]``
    (eq 34 with the erratum, docs/equations.md), ``F = diag(friction_i + fm_i eta_i^2)``.

    Parameters
    ----------
    t : ndarray, shape (B,)
        Time (s): sets the payload mass.
    x : ndarray, shape (B, 4)
        ``[q1, q2, q1', q2']`` (rad, rad/s); q1 from straight down, q2 relative to link 1.
    u : ndarray, shape (B, 2)
        Motor torques (N m); joint torques are ``eta_i u_i``.
    params : tuple
        ``(ManipulatorParams, PayloadSchedule)``.

    Returns
    -------
    ndarray, shape (B, 4)
    """
    p, payload = params
    mp = payload.at(t)
    q1, q2, dq1, dq2 = x[:, 0], x[:, 1], x[:, 2], x[:, 3]
    m2, lc2, _ = _link2_with_payload(p, mp)
    m11, m12, m22 = mass_matrix(q2, p, mp)
    h = m2 * p.l1 * lc2 * np.sin(q2)
    s12 = np.sin(q1 + q2)
    g2 = p.g * m2 * lc2 * s12
    g1 = p.g * (0.5 * p.m1 * p.l1 + m2 * p.l1) * np.sin(q1) + g2
    f1 = p.friction1 + p.fm1 * p.eta1**2
    f2 = p.friction2 + p.fm2 * p.eta2**2
    r1 = p.eta1 * u[:, 0] + h * (2.0 * dq1 * dq2 + dq2**2) - g1 - f1 * dq1
    r2 = p.eta2 * u[:, 1] - h * dq1**2 - g2 - f2 * dq2
    det = m11 * m22 - m12**2
    ddq1 = (m22 * r1 - m12 * r2) / det
    ddq2 = (m11 * r2 - m12 * r1) / det
    dxdt = np.empty_like(x)
    dxdt[:, :2] = x[:, 2:]
    dxdt[:, 2] = ddq1
    dxdt[:, 3] = ddq2
    return dxdt


def manipulator_energy(
    x: np.ndarray, p: ManipulatorParams, mp: np.ndarray | float = 0.0
) -> np.ndarray:
    """Kinetic plus potential energy (J) of the arm, shape (B,).

    ``1/2 q'^T M q' - g [(0.5 m1 l1 + m2 l1) cos q1 + m2 lc2 cos(q1 + q2)]``.
    """
    m2, lc2, _ = _link2_with_payload(p, np.asarray(mp, dtype=float))
    m11, m12, m22 = mass_matrix(x[:, 1], p, mp)
    dq1, dq2 = x[:, 2], x[:, 3]
    kinetic = 0.5 * (m11 * dq1**2 + 2.0 * m12 * dq1 * dq2 + m22 * dq2**2)
    potential = -p.g * (
        (0.5 * p.m1 * p.l1 + m2 * p.l1) * np.cos(x[:, 0]) + m2 * lc2 * np.cos(x[:, 0] + x[:, 1])
    )
    return kinetic + potential


class PlanarManipulator(Plant):
    """Two-link arm with a reach task and an optional payload; see PlanarManipulatorEnv.

    Parameters
    ----------
    params : ManipulatorParams or None
        Physical constants (None: the defaults); any of its fields may also be given as
        a keyword (``m2=...``).
    dt : float
        Sampling period (s).
    drive : {"both", "joint1"}
        Which joints have a motor (the action's size).
    torque_limit : float or (float, float)
        Motor torque bounds (N m).
    target : (float, float)
        The reach task's joint angles (rad).
    substeps, integrator, initial_spread
        As :class:`honu_gym.TorsionalPendulum`.
    """

    state_names = ("q1 (rad)", "q2 (rad)", "q1' (rad/s)", "q2' (rad/s)")
    output_names = ("q1 (rad)", "q2 (rad)")
    option_keys = ("target",)

    def __init__(
        self,
        params: ManipulatorParams | None = None,
        payload: PayloadSchedule | None = None,
        drive: str = "both",
        torque_limit: float | tuple[float, float] = 10.0,
        target: tuple[float, float] = (np.pi / 2, 0.0),
        dt: float = 0.01,
        substeps: int = 4,
        integrator: str = "rk4",
        initial_spread: float = 0.0,
        **overrides: Any,
    ) -> None:
        self.params = params_with_overrides(ManipulatorParams, params, overrides)
        if payload is not None and not isinstance(payload, PayloadSchedule):
            raise TypeError(f"payload must be a PayloadSchedule, got {type(payload).__name__}")
        self.payload = PayloadSchedule() if payload is None else payload
        if drive not in DRIVES:
            raise ValueError(f"drive must be one of {DRIVES}, got {drive!r}")
        limits = np.broadcast_to(np.asarray(torque_limit, dtype=np.float64), (2,)).copy()
        for lim in limits:
            check_positive("torque_limit", float(lim))
        check_positive("dt", dt)
        check_positive("initial_spread", initial_spread, allow_zero=True)
        check_integrator(integrator, substeps)
        self.drive = drive
        self.target = self._check_target(target)
        self.dt, self.substeps, self.integrator = float(dt), int(substeps), integrator
        self.initial_spread = float(initial_spread)
        n = 2 if drive == "both" else 1
        self.action_names = ("tau1 (N m)", "tau2 (N m)")[:n]
        self.action_low, self.action_high = -limits[:n], limits[:n]
        self.state_bound = np.array([1000.0, 1000.0, 200.0, 200.0])
        self.output_bound = self.state_bound[:2]

    @staticmethod
    def _check_target(target: Any) -> np.ndarray:
        arr = np.asarray(target, dtype=np.float64)
        if arr.shape != (2,) or not np.all(np.isfinite(arr)):
            raise ValueError(f"target must be two finite joint angles (rad), got {target!r}")
        return arr

    def initial_state(self, rng: np.random.Generator) -> np.ndarray:
        """At rest hanging down, plus uniform noise of +-initial_spread on every entry."""
        if not self.random_start:
            return np.zeros(4)
        return rng.uniform(-self.initial_spread, self.initial_spread, size=4)

    @property
    def random_start(self) -> bool:
        """Whether the start is drawn (``initial_spread > 0``)."""
        return self.initial_spread > 0

    def task(self, options: dict[str, Any]) -> np.ndarray:
        """Target joint angles: ``options["target"]`` or the constructor's."""
        return self._check_target(options.get("target", self.target))

    def transition(self, t: np.ndarray, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Integrate eq 38 over one period with the motor torques held."""
        if self.drive == "joint1":
            u = np.concatenate([u, np.zeros_like(u)], axis=1)
        return integrate(
            manipulator_dynamics,
            t,
            x,
            u,
            (self.params, self.payload),
            self.dt,
            self.substeps,
            self.integrator,
        )

    def output(self, x: np.ndarray) -> np.ndarray:
        """Measured joint angles ``[q1, q2]``."""
        return x[:, :2]

    def reward(self, x: np.ndarray, u: np.ndarray, task: np.ndarray) -> np.ndarray:
        """Reach reward ``-(|wrap(q - q_target)|^2 + 0.01 |q'|^2 + 0.001 |tau|^2)``."""
        err = angle_normalize(x[:, :2] - task)
        return -(
            np.sum(err**2, axis=1)
            + 0.01 * np.sum(x[:, 2:] ** 2, axis=1)
            + 0.001 * np.sum(u**2, axis=1)
        )

    def extra_info(self, t: np.ndarray, x: np.ndarray) -> dict[str, np.ndarray]:
        """The payload mass (kg) in force at time ``t``."""
        return {"payload_mass": self.payload.at(t)}

    def render_frame(self, x: np.ndarray, task: np.ndarray) -> np.ndarray:
        """Draw both links; the target pose in grey."""
        lengths = np.array([self.params.l1, self.params.l2])
        absolute = np.array([x[0], x[0] + x[1]])
        return draw_chain(absolute, lengths, target=np.array([task[0], task[0] + task[1]]))


class PlanarManipulatorEnv(PlantEnv):
    r"""Planar two-link manipulator in the vertical plane (thesis eq 20-38).

    ## Dynamics
    ``(M(q) + diag(Im_i eta_i^2)) q'' + V(q, q') q' + diag(f_i + fm_i eta_i^2) q' + G(q)
    = eta tau_m`` with M, V, G of docs/equations.md section 5 (uniform rods, c12 erratum), defaults
    m1 = m2 = 1 kg, l1 = l2 = 0.5 m, I_i = m_i l_i^2 / 12, joint friction 0.1 N m s,
    no gearbox (eta = 1, Im = fm = 0). q1 is measured from straight down, q2 relative to
    link 1. RK4, 4 substeps of dt = 0.01 s. Without friction the energy is conserved.

    A point payload at the tip follows a :class:`PayloadSchedule` (a tool switch at a
    given time, a drifting cable mass); its mass is in ``info["payload_mass"]``.

    ## Action space
    | index | name | min | max | unit |
    |---|---|---|---|---|
    | 0 | motor torque tau1 | -10 | 10 | N m |
    | 1 | motor torque tau2 (``drive="both"`` only) | -10 | 10 | N m |

    ``drive="joint1"`` drives joint 1 only (tau2 = 0), as the thesis's experiment.
    Clipped; ``normalize_actions=True`` maps ``Box(-1, 1)`` onto the limits.

    ## Observation space
    ``[q1, q2]`` (rad), or the state ``[q1, q2, q1', q2']`` with ``observe="state"``.

    ## Reward
    Reach a target pose: ``-(|wrap(q - q_target)|^2 + 0.01 |q'|^2 + 0.001 |tau|^2)``;
    the target is ``target`` (default [pi/2, 0], the arm horizontal) or
    ``reset(options={"target": [...]})``.

    ## Starting state and episode end
    At rest hanging down; truncated after 500 steps (5 s).

    ## Arguments
    ``params`` (:class:`ManipulatorParams`) or its fields as keywords, ``payload``,
    ``drive``, ``torque_limit``, ``target``, ``dt``, ``substeps``, ``integrator``,
    ``initial_spread``, and the common ``render_mode``, ``observe``, ``noise_std``,
    ``normalize_actions``.

    Examples
    --------
    >>> import gymnasium, honu_gym
    >>> from honu_gym import PayloadSchedule
    >>> env = gymnasium.make("honu_gym/PlanarManipulator-v0", drive="joint1",
    ...                      payload=PayloadSchedule(mass=0.2, mass_after=0.5, switch_time=1.0))
    >>> obs, info = env.reset(seed=0)
    >>> env.action_space.shape, info["payload_mass"]
    ((1,), 0.2)

    ## Version history
    v0: first release.
    """

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        super().__init__(PlanarManipulator, render_mode, **kwargs)


planar_manipulator_vector = vector_entry_point(PlanarManipulator)
