"""Identify the thesis's second-order plant (eq 49) with an LNU, statically and online.

Run: ``python examples/identify_plant.py``. Records a random-step experiment on
``honu_gym/SecondOrder-v0``, fits a linear neural unit by Levenberg-Marquardt (static) and a
dynamic one online by NGD, and scores both in free run on new steps.
"""

import argparse

parser = argparse.ArgumentParser(
    description=__doc__.splitlines()[0],
    formatter_class=argparse.ArgumentDefaultsHelpFormatter,
)
parser.add_argument("--samples", type=int, default=3000, help="training samples")
args = parser.parse_args()

# the heavy imports after the arguments: --help answers at once
import numpy as np  # noqa: E402

import honu_gym  # noqa: E402
from agents import LNU, NGD  # noqa: E402

u_train = honu_gym.random_steps(np.random.default_rng(0), args.samples, -1.0, 1.0, 10, 40)
u_test = honu_gym.random_steps(np.random.default_rng(1), 600, -1.0, 1.0, 10, 40)
plant = "honu_gym/SecondOrder-v0"
y_train = honu_gym.record(plant, u_train, seed=0).y[:, 0]  # no episode limit
y_test = honu_gym.record(plant, u_test, seed=1).y[:, 0]

static = LNU(ny=2, nu=2)
static.fit(u_train, y_train)
print("static L-M fit:  ", static.equation(precision=4))
print("thesis eq 49:     y(k) = 1.3050 y(k-1) - 0.6049 y(k-2) + 0.1628 u1(k-1) + 0.1374 u1(k-2)")

online = LNU(ny=6, nu=6)
result = online.fit(u_train, y_train, learner=NGD(), mode="dynamic")
for name, unit in (("static LNU(2, 2)", static), ("online NGD LNU(6, 6)", online)):
    y_sim = unit.simulate(u_test, y_test[: unit.max_lag])
    nrmse = np.sqrt(np.mean((y_sim - y_test) ** 2)) / np.std(y_test)
    print(f"{name:22s} free-run NRMSE on new steps: {nrmse:.2e}")
print(f"online adaptation: {result.seconds * 1e6 / len(u_train):.1f} us per sample")
