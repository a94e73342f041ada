"""Identify a plant from a budget of real steps, train SB3 on the learned model, test on the plant.

Run: ``python examples/rl_on_model.py [--real-steps 1000] [--agent-steps 3000]
[--model-steps 3000]``. Needs the ``rl`` and ``plot`` extras. The model is a
``MechanismHONU`` of the torsional pendulum (its state observed) identified from
``--real-steps`` plant steps; prints the real-plant return of a SAC agent trained on it
for ``--model-steps`` model steps, of one trained on the plant for ``--agent-steps`` real
steps and of the random policy (10 episodes from random starts, the same for every
agent), with a line after each phase, and writes ``rl_return_vs_real_steps.png``. The
defaults take about 3 minutes on 2 busy cores (measured on seed 0 only, December 2026:
model-trained -835 from 1,000 real steps, plant-trained -752 after 3,000, random -1665);
the benchmark's setting (``honu-bench rl``) is ``--agent-steps 15000 --model-steps 20000
--model-checkpoints 4 --candidates 2 --score-episodes 30`` (about 20 minutes a seed).
"""

import argparse
import json
from pathlib import Path

parser = argparse.ArgumentParser(
    description=__doc__.splitlines()[0],
    formatter_class=argparse.ArgumentDefaultsHelpFormatter,
)
parser.add_argument(
    "--real-steps", type=int, default=1000, help="plant steps that identify the model"
)
parser.add_argument("--agent-steps", type=int, default=3000, help="real steps of the plant agent")
parser.add_argument(
    "--model-steps", type=int, default=None, help="model steps (default: agent steps)"
)
parser.add_argument(
    "--model-checkpoints", type=int, default=1, help="keep the best of these, scored on the model"
)
parser.add_argument(
    "--candidates", type=int, default=1, help="agents trained on the model; the best on it is kept"
)
parser.add_argument(
    "--score-episodes", type=int, default=10, help="model episodes that score each checkpoint"
)
parser.add_argument("--algo", choices=("SAC", "PPO"), default="SAC")
args = parser.parse_args()

# the heavy imports after the arguments: --help answers at once
from benchmarks.rl import figure, model_vs_plant  # noqa: E402

metrics = model_vs_plant(
    args.real_steps,
    args.agent_steps,
    algo=args.algo,
    model_steps=args.model_steps,
    model_checkpoints=args.model_checkpoints,
    candidates=args.candidates,
    score_episodes=args.score_episodes,
    say=lambda line: print(line, flush=True),  # a line after each phase
)
print(json.dumps(metrics, indent=1))
print(
    f"real-plant return: trained on the model {metrics['on_model']['return']:.0f} "
    f"({args.real_steps} real steps), trained on the plant "
    f"{metrics['on_plant']['curve'][-1]['return']:.0f} ({args.agent_steps} real steps), "
    f"random policy {metrics['random_policy_return']:.0f}"
)
print(f"figure: {figure(metrics, Path('rl_return_vs_real_steps.png'))}")
