"""The 7-joint robot plant (``honu_gym/RobotArm-v0``): known, unknown kinematics, subspace.

Two records per seed: at 100 Hz with references to 1 Hz (the known-kinematics chain's
base parameters against the plant's own, rotor inertia, damping and dry friction
included), and as an industrial log (references to 0.2 Hz, 2 Hz low-pass, 10 Hz:
:func:`honu_gym.robot.robot_log`), on which every model is scored by windowed free runs
of ``horizon`` samples from 20 measured ones (the per-joint RMSE in degrees against the
true angles) and by the free run over the whole test record.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from agents import MechanismHONU, RigidChain

HEAD = 20


def _windows(simulate, u: np.ndarray, y: np.ndarray, q: np.ndarray, horizon: int) -> np.ndarray:
    """Per-joint RMSE (deg) of free runs of ``horizon`` samples from every ``horizon``-th origin."""
    errors = []
    for t0 in range(HEAD, len(u) - horizon, horizon):
        with np.errstate(all="ignore"):
            run = simulate(u[t0 - HEAD : t0 + horizon], y[t0 - HEAD : t0])
        errors.append(run[HEAD:] - q[t0 : t0 + horizon])
    e = np.concatenate(errors)
    with np.errstate(all="ignore"):  # a diverged run scores inf or NaN, named as such
        return np.degrees(np.sqrt(np.mean(e**2, axis=0)))


def _score(name: str, simulate, log_test, horizons, seconds: float) -> dict[str, Any]:
    u, y, q = log_test.u, log_test.y, log_test.state[:, : log_test.y.shape[1]]
    with np.errstate(all="ignore"):
        free = simulate(u, y[:HEAD])
        free_rms = np.degrees(np.sqrt(np.mean((free[HEAD:] - q[HEAD:]) ** 2, axis=0)))
    out = {"model": name, "fit_seconds": seconds, "free_run_mean_deg": float(np.mean(free_rms))}
    for h in horizons:
        out[f"h{h}_mean_deg"] = float(np.mean(_windows(simulate, u, y, q, h)))
    return out


def robot_arm(
    seeds: tuple[int, ...] = (0, 1),
    noise: float = 1e-3,
    n_fast: int = 12000,
    n_log: int = 6000,
    n_test: int = 3630,
    horizons: tuple[int, ...] = (5, 20),
) -> dict[str, Any]:
    """Known kinematics (RigidChain), unknown (MechanismHONU, mass_degree=0), subspace."""
    from benchmarks import subspace
    from honu_gym.robot import record_robot, robot_description, robot_log

    runs = []
    for seed in seeds:
        fast = record_robot(n_fast, seed=seed, noise_std=noise, f_max=1.0, amplitude=0.8)
        chain = RigidChain(robot_description(), fast.dt, cutoff=5.0)
        result = chain.fit(fast.u, fast.y)
        n = chain.n
        truth = chain.true_parameters()
        truth[10 * n : 11 * n], truth[11 * n : 12 * n], truth[12 * n :] = 0.05, 2.0, 1.0
        base = chain.base_of(truth)
        log = robot_log(record_robot(n_log * 10, seed=seed, noise_std=noise))
        test = robot_log(record_robot(n_test * 10, seed=seed + 100, noise_std=noise))
        row: dict[str, Any] = {
            "seed": seed,
            "chain_base_error": float(np.linalg.norm(chain.beta - base) / np.linalg.norm(base)),
            "chain_fit_seconds": result.seconds,
            "models": [],
        }
        start = time.perf_counter()
        slow = RigidChain(robot_description(), log.dt)
        slow.fit(log.u, log.y)
        row["models"].append(
            _score(
                "RigidChain (10 Hz log)", slow.simulate, test, horizons, time.perf_counter() - start
            )
        )
        start = time.perf_counter()
        mech = MechanismHONU(log.dt, mass_degree=0)
        mech.fit(log.u, log.y)
        row["models"].append(
            _score(
                "MechanismHONU mass_degree=0",
                mech.simulate,
                test,
                horizons,
                time.perf_counter() - start,
            )
        )
        start = time.perf_counter()
        order, peer = subspace.best_model(log.u, log.y)
        row["models"].append(
            _score(
                f"subspace (order {order})",
                lambda u, y, peer=peer: subspace.simulate(peer, u, y),
                test,
                horizons,
                time.perf_counter() - start,
            )
        )
        runs.append(row)
    out: dict[str, Any] = {
        "worst_chain_base_error": max(r["chain_base_error"] for r in runs),
        "max_chain_fit_seconds": max(r["chain_fit_seconds"] for r in runs),
    }
    for i, model in enumerate(runs[0]["models"]):
        key = model["model"].split(" ")[0].lower()
        for metric in ["free_run_mean_deg", *[f"h{h}_mean_deg" for h in horizons], "fit_seconds"]:
            out[f"{key}_worst_{metric}"] = max(r["models"][i][metric] for r in runs)
    out["runs"] = runs
    return out
