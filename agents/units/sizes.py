"""How big a HONU fit is, known before anything is allocated, and the guard against too big.

A HONU of order r over ``n = 1 + ny n_out + nu n_in`` regressors has ``C(n + r - 1, r)``
weights per output (eq 8). A batch fit holds the features (samples x weights) or, in
dynamic mode, the Jacobian (samples x outputs x all weights), and L-M's normal matrix
(all weights squared); an online fit holds the weights and, for RLS, one covariance
(weights squared) per output.
"""

from __future__ import annotations

import os

from agents.maths.polynomial import n_features


def machine_memory() -> int:
    """Physical memory in bytes (8 GiB if the system does not say)."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 8 * 2**30


def fit_bytes(
    n_weights: int, n_out: int, n_samples: int, mode: str, learner: str, itemsize: int
) -> int:
    """Bytes a fit needs at its peak: ``learner`` "batch", "RLS" or another online one."""
    total = n_weights * n_out
    if learner == "batch":
        rows = n_samples * (n_out * total if mode == "dynamic" else n_weights)
        return (rows + total**2) * itemsize
    if learner == "RLS":
        return (n_out * n_weights**2 + total) * itemsize
    return 4 * total * itemsize


def check_fit_size(
    unit, n_in: int, n_out: int, n_samples: int, mode: str, learner: str, limit: int | None
) -> None:
    """Refuse a fit whose weights or memory pass ``limit`` bytes (None: half the machine's)."""
    limit = machine_memory() // 2 if limit is None else int(limit)
    n_weights = n_features(1 + unit.ny * n_out + unit.nu * n_in, unit.order)
    need = fit_bytes(n_weights, n_out, n_samples, mode, learner, unit.itemsize)
    if need <= limit:
        return
    raise ValueError(
        f"{type(unit).__name__}(order={unit.order}, ny={unit.ny}, nu={unit.nu}) on "
        f"{n_in} input(s) and {n_out} output(s) has {n_weights:,} weights per output; a "
        f"{mode} {learner} fit on {n_samples:,} samples needs about {need / 2**30:,.1f} GiB, "
        f"over the limit of {limit / 2**30:,.1f} GiB (fit's memory_limit). Ways out: a "
        "lower order, fewer lags (ny, nu), shorter or fewer recordings, or an online "
        "learner such as NGD (its memory does not grow with the samples)"
    )
