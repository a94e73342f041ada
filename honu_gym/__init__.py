"""honu_gym: the thesis's plants as Gymnasium environments, and excitation signals.

Importing the package registers the environment ids::

    honu_gym/TorsionalPendulum-v0     honu_gym/PControlledPendulum-v0
    honu_gym/PlanarManipulator-v0     honu_gym/Impedance-v0
    honu_gym/SecondOrder-v0           honu_gym/FirstOrder-v0
    honu_gym/MotorPendulum-v0         honu_gym/RobotArm-v0 (7 joints on MuJoCo: the extra "robot")

Each has a native vectorized version: ``gymnasium.make_vec(id, num_envs=N,
vectorization_mode="vector_entry_point")``. Without importing the package, gymnasium
imports it from the id's module prefix:
``gymnasium.make("honu_gym:honu_gym/TorsionalPendulum-v0")``.
:func:`record` excites any of them and returns ``u, y`` and the true state.
"""

from __future__ import annotations

import gymnasium

from honu_gym.core import Plant, PlantEnv, PlantVectorEnv
from honu_gym.excitation import aprbs, chirp, multisine, random_steps
from honu_gym.integrators import integrate
from honu_gym.linear import (
    FirstOrder,
    FirstOrderEnv,
    FirstOrderParams,
    Impedance,
    ImpedanceEnv,
    ImpedanceParams,
    SecondOrder,
    SecondOrderEnv,
    SecondOrderParams,
)
from honu_gym.manipulator import (
    ManipulatorParams,
    PayloadSchedule,
    PlanarManipulator,
    PlanarManipulatorEnv,
    manipulator_dynamics,
    manipulator_energy,
)
from honu_gym.motor import (
    MotorPendulum,
    MotorPendulumEnv,
    MotorPendulumParams,
    motor_pendulum_dynamics,
)
from honu_gym.pendulum import (
    PControlledPendulum,
    PControlledPendulumEnv,
    PendulumParams,
    TorsionalPendulum,
    TorsionalPendulumEnv,
    pendulum_dynamics,
    pendulum_energy,
)
from honu_gym.recording import Recording, record

__version__ = "0.1.0"

# id -> (module:env class, module:vector creator, max_episode_steps)
ENVIRONMENTS = {
    "TorsionalPendulum-v0": ("pendulum:TorsionalPendulumEnv", "torsional_pendulum_vector", 200),
    "PControlledPendulum-v0": (
        "pendulum:PControlledPendulumEnv",
        "p_controlled_pendulum_vector",
        200,
    ),
    "PlanarManipulator-v0": ("manipulator:PlanarManipulatorEnv", "planar_manipulator_vector", 500),
    "Impedance-v0": ("linear:ImpedanceEnv", "impedance_vector", 1800),
    "SecondOrder-v0": ("linear:SecondOrderEnv", "second_order_vector", 400),
    "FirstOrder-v0": ("linear:FirstOrderEnv", "first_order_vector", 200),
    "MotorPendulum-v0": ("motor:MotorPendulumEnv", "motor_pendulum_vector", 400),
}
ENV_IDS = tuple(f"honu_gym/{name}" for name in ENVIRONMENTS)

for _name, (_entry, _vector, _steps) in ENVIRONMENTS.items():
    _module = _entry.split(":")[0]
    if f"honu_gym/{_name}" not in gymnasium.registry:
        gymnasium.register(
            id=f"honu_gym/{_name}",
            entry_point=f"honu_gym.{_entry}",
            vector_entry_point=f"honu_gym.{_module}:{_vector}",
            max_episode_steps=_steps,
        )

# the MuJoCo robot imports mujoco only when made: the core install stays light
if "honu_gym/RobotArm-v0" not in gymnasium.registry:
    gymnasium.register(
        id="honu_gym/RobotArm-v0", entry_point="honu_gym.robot:RobotArmEnv", max_episode_steps=1000
    )

__all__ = [
    "Recording",
    "record",
    "ENV_IDS",
    "FirstOrder",
    "FirstOrderEnv",
    "FirstOrderParams",
    "Impedance",
    "ImpedanceEnv",
    "ImpedanceParams",
    "ManipulatorParams",
    "MotorPendulum",
    "MotorPendulumEnv",
    "MotorPendulumParams",
    "PControlledPendulum",
    "PControlledPendulumEnv",
    "PayloadSchedule",
    "PendulumParams",
    "PlanarManipulator",
    "PlanarManipulatorEnv",
    "Plant",
    "PlantEnv",
    "PlantVectorEnv",
    "SecondOrder",
    "SecondOrderEnv",
    "SecondOrderParams",
    "TorsionalPendulum",
    "TorsionalPendulumEnv",
    "aprbs",
    "chirp",
    "integrate",
    "manipulator_dynamics",
    "manipulator_energy",
    "motor_pendulum_dynamics",
    "multisine",
    "pendulum_dynamics",
    "pendulum_energy",
    "random_steps",
]
