"""One call from 1,000 real steps to a tested policy, on an environment the project did not make.

Run: ``python examples/rl_on_model.py [--real-steps 1000] [--model-steps 1500000]
[--seed 0]``. Needs the ``rl`` extra (``plot`` for the figure). Gymnasium's own
``Pendulum-v1`` (swing up and hold a pendulum whose motor is too weak to lift it
directly) is observed as its angle and velocity; :func:`agents.online.rl.learn_on_model`
records ``--real-steps`` steps under held random torques, identifies the pendulum's
mechanism, trains PPO on 256 runs of the identified model at once, picks the
checkpoint that scores best on the model and tests it on the real environment. Prints a
line after each phase and the report, and writes ``rl_on_model.png`` (the angle of every
test episode). About 80 s on 2 cores (December 2026, seed 0: 77 s, return -142, 10 of 10
test episodes held upright; ``honu-bench rl``'s 5 seeds: 68-79 s, every episode held on 4
seeds, 70 % on the fifth: the model class lacks Pendulum-v1's velocity clip).
"""

import argparse

parser = argparse.ArgumentParser(
    description=__doc__.splitlines()[0], formatter_class=argparse.ArgumentDefaultsHelpFormatter
)
parser.add_argument("--real-steps", type=int, default=1000, help="real steps the model is fit on")
parser.add_argument("--model-steps", type=int, default=1_500_000, help="PPO's steps on the model")
parser.add_argument("--seed", type=int, default=0)
args = parser.parse_args()

# the heavy imports after the arguments: --help answers at once
import gymnasium  # noqa: E402
import numpy as np  # noqa: E402

from agents.online.rl import learn_on_model  # noqa: E402


def wrap(angle):
    return (angle + np.pi) % (2 * np.pi) - np.pi


# Pendulum-v1 observes [cos theta, sin theta, theta']: the mechanism wants [theta, theta']
env = gymnasium.wrappers.TransformObservation(
    gymnasium.make("Pendulum-v1"),
    lambda o: np.array([np.arctan2(o[1], o[0]), o[2]]),
    gymnasium.spaces.Box(np.array([-np.pi, -8.0]), np.array([np.pi, 8.0]), dtype=np.float64),
)


def reward(obs, action, next_obs, task):
    """Pendulum-v1's own cost of the step from ``obs`` (upright: theta = 0)."""
    torque = float(np.clip(action[0], -2.0, 2.0))
    return -(wrap(obs[0]) ** 2 + 0.1 * obs[1] ** 2 + 0.001 * torque**2)


result = learn_on_model(
    env,
    reward,
    args.real_steps,
    angles=[0],  # theta: unwrapped for the fit, cos and sin for the agent
    goal=lambda obs: abs(wrap(obs[0])) < 0.5,  # upright within 0.5 rad
    model_steps=args.model_steps,
    seed=args.seed,
    say=lambda line: print(line, flush=True),
)
report = result.report
print(report["equation"])
print(
    f"real return {report['return']:.0f} (mean of {len(report['returns'])} episodes), held "
    f"upright in {100 * report['held']:.0f} % of them, from {report['real_steps']} real steps; "
    f"the model's 10-step error on the test episodes {report['model_error']['worst']:.3g} "
    f"(worst); {report['fit_seconds'] + report['train_seconds']:.0f} s to fit and train"
)

try:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
except ImportError:
    raise SystemExit(0) from None
fig, ax = plt.subplots(figsize=(8, 4))
for episode in range(5):
    obs, _ = env.reset(seed=1000 + episode)
    angles, done = [obs[0]], False
    while not done:
        obs, _, terminated, truncated, _ = env.step(result.predict(obs)[0])
        angles.append(obs[0])
        done = terminated or truncated
    ax.plot(0.05 * np.arange(len(angles)), np.abs(wrap(np.array(angles))), label=f"start {episode}")
ax.axhline(0.5, color="grey", ls=":", label="goal: within 0.5 rad of upright")
ax.set_xlabel("time (s)")
ax.set_ylabel("|angle from upright| (rad)")
ax.set_title("Pendulum-v1: the policy trained on the identified model only, on the real thing")
ax.legend(fontsize=7)
fig.tight_layout()
fig.savefig("rl_on_model.png", dpi=110)
print("figure: rl_on_model.png")
