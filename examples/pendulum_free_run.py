"""The thesis's open problem: identify the pendulum in free run at larger inputs than trained.

Run: ``python examples/pendulum_free_run.py [--noise 0.01] [--excitation multisine]
[--plot out.png]``. Records random torque steps up to 2 N m on
``honu_gym/TorsionalPendulum-v0`` (training) and up to 2.5 N m (test: the pendulum swings
over the top, to 14 rad) -- or smooth multisines of the same ranges -- fits
``MechanismHONU`` (inverse dynamics ``q'' + g . [1, sin q, cos q] + c . [q', q'^2] = b u``,
6 weights) by least squares, refines it on the free-run error when the angles are noisy,
and scores the free run of the test, started from its first 6 (noisy) samples, against
the clean test angles.
"""

import argparse
import time

parser = argparse.ArgumentParser(
    description=__doc__.splitlines()[0],
    formatter_class=argparse.ArgumentDefaultsHelpFormatter,
)
parser.add_argument("--noise", type=float, default=0.0, help="output noise, fraction of std(y)")
parser.add_argument("--excitation", choices=("steps", "multisine"), default="steps")
parser.add_argument("--plot", default=None, help="write the test's free run to this PNG")
args = parser.parse_args()

# the heavy imports after the arguments: --help answers at once
import gymnasium  # noqa: E402
import numpy as np  # noqa: E402

import honu_gym  # noqa: E402
from agents import MechanismHONU  # noqa: E402

PLANT = "honu_gym/TorsionalPendulum-v0"
dt = gymnasium.make(PLANT).unwrapped.plant.dt
if args.excitation == "steps":
    u_train = honu_gym.random_steps(np.random.default_rng(0), 4000, -2.0, 2.0, 20, 60)
    u_test = honu_gym.random_steps(np.random.default_rng(1000), 2000, -2.5, 2.5, 20, 60)
else:  # band-limited to 0.5 Hz, RMS a third of the range, clipped to it
    u_train, u_test = (
        np.clip(honu_gym.multisine(np.random.default_rng(s), n, dt, 0.5, a / 3), -a, a)
        for s, n, a in ((0, 4000, 2.0), (1000, 2000, 2.5))
    )
y_train, y_test = (
    honu_gym.record(PLANT, u).y[:, 0] for u in (u_train, u_test)
)  # y[k+1] after u[k]
y_seen = y_test  # what the model is given of the test: its head
if args.noise:
    rng = np.random.default_rng(7)
    y_train = y_train + args.noise * np.std(y_train) * rng.normal(size=y_train.shape)
    y_seen = y_test + args.noise * np.std(y_test) * rng.normal(size=y_test.shape)

# one joint, constant inertia: gravity [1, sin, cos], friction [q', q'^2]. Noisy angles:
# the weak form with a wide low-order velocity fit, then the free-run refinement with one
# RK4 step per sample (the README's recipe)
smooth = {"stencil": 21, "stencil_order": 3, "substeps": 1} if args.noise else {}
unit = MechanismHONU(
    dt, structure="free", mass_degree=0, gravity_degree=1, velocity_trig_degree=0, **smooth
)
start = time.perf_counter()
if args.noise:
    unit.fit(u_train, y_train, mode="dynamic", estimator="weak", horizon=1000)
else:
    unit.fit(u_train, y_train)  # held steps: central differences; a multisine: weak form
seconds = time.perf_counter() - start

HEAD = 6
y_sim = unit.simulate(u_test, y_seen[:HEAD])  # the initial state fitted to the head
nrmse = np.sqrt(np.mean((y_sim - y_test)[HEAD:] ** 2)) / np.std(y_test[HEAD:])
peak = np.max(np.abs(y_test))
print(f"training |u| <= 2 N m, test |u| <= 2.5 N m, test angles up to {peak:.1f} rad")
print(f"output noise {args.noise:g} of std(y); fit {seconds:.2f} s, {unit.n_parameters} weights")
print(f"free-run NRMSE on the test: {nrmse:.2e}")
if args.plot:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.arange(y_test.size) * dt
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    top.plot(t, y_test, label="plant")
    top.plot(t, y_sim, "--", label="unit")
    top.set_ylabel("angle (rad)")
    top.legend(loc="upper right")
    bottom.plot(t, y_sim - y_test)
    bottom.set_ylabel("free-run error (rad)")
    bottom.set_xlabel("time (s)")
    top.set_title(f"MechanismHONU, pendulum free run (noise {args.noise:g})")
    fig.tight_layout()
    fig.savefig(args.plot, dpi=110)
    print(f"figure: {args.plot}")
