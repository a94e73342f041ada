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
