"""Train a Stable-Baselines3 agent on a plant while a CNU identifies the plant online.

Run: ``python examples/sb3_identify.py [--steps 20000] [--algo SAC|PPO]``. Needs the ``rl``
extra. The agent learns to swing up the torsional pendulum; an IdentifierCallback adapts
a cubic neural unit (ny = 3, nu = 2, NGD) on every transition the agent collects, and the
script prints how its one-step error fell and saves the unit.
"""

import argparse

import gymnasium
import numpy as np
from stable_baselines3 import PPO, SAC

import honu_gym  # noqa: F401 - registers the plants
from agents import CNU, NGD
from agents.online.sb3 import IdentifierCallback

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--steps", type=int, default=20000)
parser.add_argument("--algo", choices=("SAC", "PPO"), default="SAC")
parser.add_argument("--out", default="pendulum_cnu.honu")
args = parser.parse_args()

env = gymnasium.make("honu_gym/TorsionalPendulum-v0", normalize_actions=True)
unit = CNU(ny=3, nu=2)
callback = IdentifierCallback(unit, NGD(mu=0.5))
algo = {"SAC": SAC, "PPO": PPO}[args.algo]
model = algo("MlpPolicy", env, seed=0, verbose=0)
model.learn(total_timesteps=args.steps, callback=callback)

errors = np.array(callback.errors)
quarter = max(1, len(errors) // 4)
print(
    f"{args.algo} trained {args.steps} steps; CNU one-step |error|: first quarter "
    f"{errors[:quarter].mean():.2e} rad, last quarter {errors[-quarter:].mean():.2e} rad; "
    f"running NRMSE {callback.nrmse[-1]:.3g}"
)
unit.save(args.out)
print(f"saved the identified unit to {args.out}")
