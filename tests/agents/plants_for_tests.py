"""Independent reference plants and signals for the agents tests."""

import numpy as np

EQ49 = np.array([0.0, 1.305, -0.6049, 0.1628, 0.1374])


def simulate_eq49(u, noise=0.0, rng=None):
    """Independent recursion of thesis eq 49 (y_{k+1} from y_k, y_{k-1}, u_k, u_{k-1})."""
    y = np.zeros(len(u))
    for k in range(1, len(u) - 1):
        y[k + 1] = 1.305 * y[k] - 0.6049 * y[k - 1] + 0.1628 * u[k] + 0.1374 * u[k - 1]
    if noise:
        y = y + noise * rng.normal(size=y.shape)
    return y


def steps(rng, n, low=-1.0, high=1.0, hold=(10, 40)):
    out = np.empty(n)
    k = 0
    while k < n:
        h = int(rng.integers(*hold))
        out[k : k + h] = rng.uniform(low, high)
        k += h
    return out


def record(env_id, u, seed=0, **env_kwargs):
    """A fresh plant's outputs under ``u`` (``y[k+1]`` follows ``u[k]``; one output 1-D)."""
    import honu_gym

    y = honu_gym.record(env_id, u, seed=seed, **env_kwargs).y
    return y[:, 0] if y.shape[1] == 1 else y


def plant_steps(seed, n, low, high, hold=(20, 60)):
    """The thesis's training signal: random held steps (:func:`honu_gym.random_steps`)."""
    import honu_gym

    return honu_gym.random_steps(np.random.default_rng(seed), n, low, high, *hold)


PLANT_RECORDS = {  # env id, keyword arguments, training range
    "pendulum": ("honu_gym/TorsionalPendulum-v0", {}, (-2.0, 2.0)),
    "manipulator": ("honu_gym/PlanarManipulator-v0", {"drive": "joint1"}, (-3.0, 3.0)),
}


def plant_record(plant, seed, n):
    """A training record ``(u, y)`` of a plant under random held steps."""
    env_id, kwargs, (low, high) = PLANT_RECORDS[plant]
    u = plant_steps(seed, n, low, high)
    return u, record(env_id, u, **kwargs)


def one_model_of_every_class():
    """A fitted model of each class (kind -> (model, u, y)) on one pendulum record.

    CNU (normalized, RLS), mechanism, consistent mechanism and a two-tank cascade with
    weights set (its input kept non-negative); for the crafted-input and crafted-file tests.
    """
    from agents import CNU, RLS, MechanismHONU, TankCascadeHONU

    u = plant_steps(0, 600, -2.0, 2.0)
    y = record("honu_gym/TorsionalPendulum-v0", u)
    models = {
        "cnu": CNU(2, 2, normalize=True),
        "mechanism": MechanismHONU(
            0.05, structure="free", mass_degree=0, gravity_degree=1, velocity_trig_degree=0
        ),
        "consistent": MechanismHONU(0.05),
    }
    models["cnu"].fit(u, y, learner=RLS())
    for key in ("mechanism", "consistent"):
        models[key].fit(u, y)
    tanks = TankCascadeHONU(4.0, n_tanks=2)
    tanks.set_weights([[0.1, 0.2, -0.3, 0.0], [0.0, 0.3, -0.3, 0.0]], [0.0])
    tanks.n_inputs = 1
    models["tanks"] = tanks
    return {key: (m, np.abs(u) if key == "tanks" else u, y) for key, m in models.items()}
