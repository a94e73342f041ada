"""A 7-joint industrial robot on MuJoCo under its own position controller: a real robot's log.

The plant is the KUKA LBR iiwa 7 of ``pybullet_data`` (``kuka_iiwa/model.urdf``: 7 revolute
joints, 17.5 kg, inertials from the manufacturer's CAD), or any URDF / MJCF given by path,
loaded by MuJoCo (the extra ``robot``: ``pip install "honu-gym[robot]"``). What makes it
look like a real robot rather than the model class that identifies it:

- a PD position controller with gravity compensation runs at the physics rate (500 Hz)
  and tracks the reference angles the action holds; the torques it applies, averaged over
  each sample, are what a robot logs (``info["torque"]``);
- friction: viscous damping and MuJoCo's dry friction (``frictionloss``, a constraint,
  not the smooth ``tanh`` a model writes), rotor inertia (``armature``), joint limits;
- encoder quantization seen by the controller, measurement noise on the logged angles;
- :func:`robot_log` records as a held-back industrial log is recorded: a zero-phase 2 Hz
  low-pass, then decimation to 10 Hz.

MuJoCo integrates with ``implicitfast`` (joint damping unconditionally stable).
"""

from __future__ import annotations

import os
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from honu_gym.core import check_positive
from honu_gym.excitation import multisine
from honu_gym.recording import Recording

# the manufacturer's torque limits of the LBR iiwa 7 R800 (N m)
IIWA_EFFORT = (176.0, 176.0, 110.0, 110.0, 110.0, 40.0, 40.0)
IIWA_KP = (800.0, 800.0, 400.0, 400.0, 200.0, 100.0, 50.0)
IIWA_KD = (40.0, 40.0, 20.0, 20.0, 10.0, 5.0, 2.5)


def robot_description(name: str = "kuka_iiwa") -> str:
    """The path of a robot description: ``"kuka_iiwa"`` (from ``pybullet_data``) or a path."""
    if os.path.isfile(name):
        return name
    if name != "kuka_iiwa":
        raise ValueError(f"robot must be 'kuka_iiwa' or the path of a URDF/MJCF file, got {name!r}")
    try:
        import pybullet_data
    except ImportError as error:  # the robot extra is not installed
        raise ImportError(
            'the robot plant needs pybullet_data and mujoco: pip install "honu-gym[robot]"'
        ) from error
    return os.path.join(pybullet_data.getDataPath(), "kuka_iiwa", "model.urdf")


def _per_joint(name: str, value: Any, n: int, allow_zero: bool = True) -> np.ndarray:
    out = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
    if not np.all(np.isfinite(out)) or np.any(out < 0) or (not allow_zero and np.any(out == 0)):
        raise ValueError(
            f"{name} must be finite and {'>=' if allow_zero else '>'} 0, got {value!r}"
        )
    return out


class RobotArmEnv(gym.Env):
    """A serial robot on MuJoCo, driven by reference angles through its PD controller.

    Per physics step (``timestep``), the controller applies
    ``tau = clip(Kp (r - q_e) - Kd q'_e + g(q_e), -effort, effort)`` with ``q_e`` the
    encoder's angles (quantized to ``encoder_counts`` per turn), ``q'_e`` their difference
    quotient and ``g`` the gravity torque of the model; MuJoCo adds
    ``- damping q' - armature q''`` and the dry friction ``frictionloss``.

    Parameters
    ----------
    robot : str
        ``"kuka_iiwa"`` or the path of a URDF / MJCF file.
    dt : float
        Sampling period of the env step (s), a multiple of ``timestep``.
    timestep : float
        MuJoCo's physics step and the controller's period (s).
    control : {"position", "torque"}
        The action: reference angles for the controller, or the joint torques themselves.
    damping, frictionloss, armature : float or array
        Viscous friction (N m s/rad), dry friction (N m) and rotor inertia (kg m^2) per joint.
    kp, kd : float or array or None
        The controller's gains per joint (None: the iiwa's defaults).
    gravity_compensation : bool
        Whether the controller adds the model's gravity torque.
    encoder_counts : int
        Encoder resolution per turn seen by the controller.
    noise_std : float
        Standard deviation of the noise on the observed angles (rad).
    observe : {"angles", "state"}
        Observe ``q`` or ``[q, q']``.
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        robot: str = "kuka_iiwa",
        dt: float = 0.01,
        timestep: float = 0.002,
        control: str = "position",
        damping: Any = 2.0,
        frictionloss: Any = 1.0,
        armature: Any = 0.05,
        kp: Any = None,
        kd: Any = None,
        gravity_compensation: bool = True,
        encoder_counts: int = 2**20,
        noise_std: float = 0.0,
        observe: str = "angles",
    ) -> None:
        import mujoco

        if control not in ("position", "torque"):
            raise ValueError(f"control must be 'position' or 'torque', got {control!r}")
        if observe not in ("angles", "state"):
            raise ValueError(f"observe must be 'angles' or 'state', got {observe!r}")
        check_positive("dt", dt)
        check_positive("timestep", timestep)
        check_positive("noise_std", noise_std, allow_zero=True)
        self.frame_skip = round(dt / timestep)
        if self.frame_skip < 1 or abs(self.frame_skip * timestep - dt) > 1e-9 * dt:
            raise ValueError(f"dt must be a multiple of timestep, got dt={dt}, timestep={timestep}")
        self.model = mujoco.MjModel.from_xml_path(robot_description(robot))
        self.n = n = self.model.nv
        if self.model.nq != n or np.any(self.model.jnt_type != mujoco.mjtJoint.mjJNT_HINGE):
            raise ValueError("the robot must be a fixed-base chain of hinge joints")
        self.model.opt.timestep = timestep
        self.model.opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        self.model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT  # free space
        self.model.dof_damping[:] = _per_joint("damping", damping, n)
        self.model.dof_frictionloss[:] = _per_joint("frictionloss", frictionloss, n)
        self.model.dof_armature[:] = _per_joint("armature", armature, n)
        self.data = mujoco.MjData(self.model)
        self._gravity = mujoco.MjData(self.model)  # scratch: the gravity torque at q' = 0
        self._mujoco = mujoco
        default = n == 7 and robot == "kuka_iiwa"
        self.effort = np.asarray(IIWA_EFFORT) if default else np.full(n, 100.0)
        if kp is None:
            kp = IIWA_KP if default else 200.0
        if kd is None:
            kd = IIWA_KD if default else 10.0
        self.kp, self.kd = _per_joint("kp", kp, n, False), _per_joint("kd", kd, n)
        self.gravity_compensation = bool(gravity_compensation)
        if int(encoder_counts) < 2:
            raise ValueError(f"encoder_counts must be >= 2, got {encoder_counts!r}")
        self.resolution = 2 * np.pi / int(encoder_counts)
        self.dt, self.timestep, self.control = float(dt), float(timestep), control
        self.noise_std, self.observe = float(noise_std), observe
        self.low = self.model.jnt_range[:, 0].copy()
        self.high = self.model.jnt_range[:, 1].copy()
        if control == "position":
            self.action_space = spaces.Box(self.low, self.high, dtype=np.float64)
        else:
            self.action_space = spaces.Box(-self.effort, self.effort, dtype=np.float64)
        width = n if observe == "angles" else 2 * n
        self.observation_space = spaces.Box(-np.inf, np.inf, (width,), dtype=np.float64)
        self._previous = np.zeros(n)

    # -- the controller ----------------------------------------------------------------
    def gravity(self, q: np.ndarray) -> np.ndarray:
        """The gravity torque ``g(q)``: inverse dynamics at zero velocity and acceleration."""
        g = self._gravity
        g.qpos[:] = q
        g.qvel[:] = 0.0
        g.qacc[:] = 0.0
        self._mujoco.mj_inverse(self.model, g)
        return g.qfrc_inverse - g.qfrc_passive  # without MuJoCo's own passive forces

    def _encoder(self) -> np.ndarray:
        return np.round(self.data.qpos / self.resolution) * self.resolution

    def _control(self, reference: np.ndarray, q_e: np.ndarray) -> np.ndarray:
        velocity = (q_e - self._previous) / self.timestep
        tau = self.kp * (reference - q_e) - self.kd * velocity
        if self.gravity_compensation:
            tau = tau + self.gravity(q_e)
        return np.clip(tau, -self.effort, self.effort)

    # -- the Gymnasium interface ---------------------------------------------------------
    def _observation(self) -> np.ndarray:
        q = self.data.qpos + self.noise_std * self.np_random.normal(size=self.n)
        return q if self.observe == "angles" else np.concatenate([q, self.data.qvel])

    def _info(self, torque: np.ndarray) -> dict[str, Any]:
        state = np.concatenate([self.data.qpos, self.data.qvel])
        return {"state": state, "torque": torque}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start at rest at ``options["state"]`` (``[q, q']``) or at the zero pose."""
        super().reset(seed=seed)
        self._mujoco.mj_resetData(self.model, self.data)
        if options and "state" in options:
            state = np.asarray(options["state"], dtype=float)
            if state.shape != (2 * self.n,) or not np.all(np.isfinite(state)):
                raise ValueError(f"options['state'] must be {2 * self.n} finite values")
            self.data.qpos[:], self.data.qvel[:] = state[: self.n], state[self.n :]
        self._mujoco.mj_forward(self.model, self.data)
        self._previous = self._encoder()
        return self._observation(), self._info(np.zeros(self.n))

    def step(self, action: np.ndarray):
        """Hold the action for ``dt``: ``frame_skip`` physics steps of the controller."""
        action = np.asarray(action, dtype=float).reshape(self.n)
        if not np.all(np.isfinite(action)):
            raise ValueError(f"action must be finite, got {action!r}")
        applied = np.zeros(self.n)
        for _ in range(self.frame_skip):
            if self.control == "position":
                q_e = self._encoder()
                tau = self._control(np.clip(action, self.low, self.high), q_e)
                self._previous = q_e
            else:
                tau = np.clip(action, -self.effort, self.effort)
            self.data.qfrc_applied[:] = tau
            self._mujoco.mj_step(self.model, self.data)
            applied += tau
        applied /= self.frame_skip
        state_finite = bool(
            np.all(np.isfinite(self.data.qpos)) and np.all(np.isfinite(self.data.qvel))
        )
        if self.control == "position":
            reward = -float(np.sum((action - self.data.qpos) ** 2))
        else:
            reward = -float(np.sum(self.data.qvel**2))
        return self._observation(), reward, not state_finite, False, self._info(applied)

    def energy(self) -> float:
        """Kinetic plus potential energy of the current state (J)."""
        m, d = self.model, self.data
        m.opt.enableflags |= self._mujoco.mjtEnableBit.mjENBL_ENERGY
        self._mujoco.mj_forward(m, d)
        return float(d.energy[0] + d.energy[1])


def reference_angles(
    env: RobotArmEnv, n_samples: int, seed: int = 0, amplitude: float = 0.5, f_max: float = 0.2
) -> np.ndarray:
    """Smooth references: a multisine to ``f_max`` Hz per joint, RMS ``amplitude / 3`` of the range.

    Centred in each joint's range and clipped to ``amplitude`` of it.
    """
    if not 0 < amplitude <= 1:
        raise ValueError(f"amplitude must be in (0, 1], got {amplitude!r}")
    rng = np.random.default_rng(seed)
    centre, half = (env.high + env.low) / 2, (env.high - env.low) / 2 * amplitude
    waves = np.column_stack([multisine(rng, n_samples, env.dt, f_max) for _ in range(env.n)])
    return centre + np.clip(waves / 3.0, -1.0, 1.0) * half


def record_robot(
    n_samples: int = 6000, seed: int = 0, amplitude: float = 0.5, f_max: float = 0.2, **env_kwargs
) -> Recording:
    """The robot tracking smooth references: ``u`` its controller's torques, ``y`` the angles.

    ``y[k + 1]`` follows ``u[k]`` (the torque averaged over the sample), as every plant's
    recording; ``state`` holds the true ``[q, q']``. ``env_kwargs`` go to :class:`RobotArmEnv`
    (``control`` must stay ``"position"``).
    """
    if env_kwargs.get("control", "position") != "position":
        raise ValueError("record_robot records the position controller's torques")
    env = RobotArmEnv(**env_kwargs)
    references = reference_angles(env, n_samples, seed, amplitude, f_max)
    obs, info = env.reset(
        seed=seed, options={"state": np.concatenate([references[0], np.zeros(env.n)])}
    )
    u, y, state = np.zeros((n_samples, env.n)), [obs], [info["state"]]
    for k in range(n_samples - 1):
        obs, _, terminated, _, info = env.step(references[k])
        if terminated:
            raise RuntimeError(f"the robot's state turned non-finite at sample {k + 1}")
        u[k] = info["torque"]
        y.append(obs)
        state.append(info["state"])
    u[-1] = u[-2]
    return Recording(u=u, y=np.array(y)[:, : env.n], state=np.array(state), dt=env.dt)


def robot_log(recording: Recording, cutoff: float = 2.0, rate: float = 10.0) -> Recording:
    """As an industrial robot's log: a zero-phase low-pass at ``cutoff`` Hz, then ``rate`` Hz.

    A 4th-order Butterworth run forwards and backwards (``scipy.signal.sosfiltfilt``) on
    torques and angles, then every ``1 / (rate dt)``-th sample kept.
    """
    from scipy import signal

    step = round(1.0 / (rate * recording.dt))
    if step < 1 or abs(step * rate * recording.dt - 1.0) > 1e-6:
        raise ValueError(f"rate must divide the sampling rate {1 / recording.dt:g} Hz, got {rate}")
    if not 0 < cutoff < rate / 2 * step:
        raise ValueError(f"cutoff must be in (0, {rate / 2 * step:g}) Hz, got {cutoff}")
    sos = signal.butter(4, cutoff, fs=1.0 / recording.dt, output="sos")
    u = signal.sosfiltfilt(sos, recording.u, axis=0)[::step]
    y = signal.sosfiltfilt(sos, recording.y, axis=0)[::step]
    return Recording(u=u, y=y, state=recording.state[::step], dt=recording.dt * step)
