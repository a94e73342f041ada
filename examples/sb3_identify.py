"""Train a Stable-Baselines3 agent on a plant while a HONU identifies the plant online.

Run: ``python examples/sb3_identify.py [--steps 20000] [--algo PPO|SAC]``. Needs the
``rl`` extra. The defaults (PPO, 20,000 steps) take about 35 s on 2 quiet cores (23 s of CPU;
under a load of 6-12 it took 177 s, December 2026); SAC learns
more per step but runs far slower per step on a CPU (``--algo SAC --steps 5000``:
minutes). The agent learns to swing up the torsional pendulum; an IdentifierCallback
adapts a quadratic angle unit (ny = 3, nu = 2, NGD; periodic in the angle, so a pendulum
that spins over the top stays inside what it knows) on every transition the agent
collects, and the script prints how its one-step error fell and saves the unit.
"""

import argparse

parser = argparse.ArgumentParser(
    description=__doc__.splitlines()[0],
    formatter_class=argparse.ArgumentDefaultsHelpFormatter,
)
parser.add_argument("--steps", type=int, default=20000, help="agent steps")
parser.add_argument("--algo", choices=("PPO", "SAC"), default="PPO", help="the SB3 algorithm")
parser.add_argument("--out", default="pendulum_cnu.honu", help="where the unit is saved")
args = parser.parse_args()

# the heavy imports after the arguments: --help answers at once
import gymnasium  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from stable_baselines3 import PPO, SAC  # noqa: E402

import honu_gym  # noqa: E402, F401 - registers the plants
from agents import NGD, SinusoidalHONU  # noqa: E402
from agents.online.sb3 import IdentifierCallback  # noqa: E402

torch.set_num_threads(1)  # small networks: one thread is faster than two shared ones

env = gymnasium.make("honu_gym/TorsionalPendulum-v0", normalize_actions=True)
unit = SinusoidalHONU(2, ny=3, nu=2, angle_outputs=True)  # periodic in the angle
callback = IdentifierCallback(unit, NGD(mu=0.5))
algo = {"SAC": SAC, "PPO": PPO}[args.algo]
try:  # SB3's bar needs tqdm and rich (the rl extra's sb3[extra]); without them: none
    import rich  # noqa: F401

    PROGRESS = True
except ImportError:
    PROGRESS = False
model = algo("MlpPolicy", env, seed=0, verbose=0)
print(f"training {args.algo} for {args.steps} steps while a HONU identifies the pendulum ...")
model.learn(total_timesteps=args.steps, callback=callback, progress_bar=PROGRESS)

errors = np.array(callback.errors)
quarter = max(1, len(errors) // 4)
print(
    f"{args.algo} trained {args.steps} steps; the unit's one-step |error|: first quarter "
    f"{errors[:quarter].mean():.2e} rad, last quarter {errors[-quarter:].mean():.2e} rad; "
    f"running NRMSE {callback.nrmse[-1]:.3g}"
)
unit.save(args.out)
print(f"saved the identified unit to {args.out}")
