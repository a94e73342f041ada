"""Identify the thesis's second-order plant (eq 49) from a random-step experiment.

Run: ``python examples/identify_plant.py``. Records a rollout of ``SecondOrder-v0``,
fits a linear unit (LNU, ny = nu = 2) by least squares and prints the recovered
equation next to eq 49.
"""

import gymnasium
import numpy as np

import honu_gym

env = gymnasium.make("honu_gym/SecondOrder-v0", max_episode_steps=None)
rng = np.random.default_rng(0)
u = honu_gym.random_steps(rng, 400, -1.0, 1.0, 5, 20)
obs, _ = env.reset(seed=0)
y = [obs[0]]
for uk in u[:-1]:
    obs, *_ = env.step([uk])
    y.append(obs[0])
y = np.array(y)

# regressor x_k = [1, y_k, y_{k-1}, u_k, u_{k-1}] predicting y_{k+1}
X = np.column_stack([np.ones(len(y) - 2), y[1:-1], y[:-2], u[1:-1], u[:-2]])
w, *_ = np.linalg.lstsq(X, y[2:], rcond=None)
terms = ["", " y(k)", " y(k-1)", " u(k)", " u(k-1)"]
print("recovered: y(k+1) = " + " ".join(f"{wi:+.4f}{t}" for wi, t in zip(w, terms, strict=True)))
print("eq 49:     y(k+1) = +0.0000 +1.3050 y(k) -0.6049 y(k-1) +0.1628 u(k) +0.1374 u(k-1)")
