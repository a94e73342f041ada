"""Identify a plant from a budget of real steps, train SB3 on the learned model, test on the plant.

Run: ``python examples/rl_on_model.py [--real-steps 2000] [--agent-steps 15000]``. Needs the
``rl`` and ``plot`` extras. Prints the real-plant return of a SAC agent trained on the HONU
model (using ``--real-steps`` plant steps) and of one trained on the plant itself, and
writes ``rl_return_vs_real_steps.png``.
"""

import argparse
import json
from pathlib import Path

from benchmarks.rl import figure, model_vs_plant

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--real-steps", type=int, default=2000)
parser.add_argument("--agent-steps", type=int, default=15000)
parser.add_argument("--algo", choices=("SAC", "PPO"), default="SAC")
args = parser.parse_args()

metrics = model_vs_plant(args.real_steps, args.agent_steps, algo=args.algo)
print(json.dumps(metrics, indent=1))
print(f"figure: {figure(metrics, Path('rl_return_vs_real_steps.png'))}")
