"""``agents.select`` against the best documented candidate chosen in hindsight.

For every plant of the suite at each noise level of the recipes (output noise of 0, 1 and
5 % of ``std(y)``) and for the motor rig: :func:`agents.select` on the noisy training
record (default kind "auto"), its winner's free run on the clean test record from the
first ``head`` noisy test samples; beside it every documented candidate fitted on the
whole training record with each of its fits (screen and, where it has one, refinement),
scored the same way, the best of them being the hindsight choice. Reported: the ratio
of the two (goal <= 1.2; NRMSEs below 1e-4 count as 1e-4: both models are exact
there, a ratio of 1e-6 to 1e-15 says nothing a user can see), whether a winner more
than 10x above the noise floor carried the warning, select's wall time, and the
README's recipe for the plant beside it.
"""

from __future__ import annotations

import time
import warnings
from typing import Any

import numpy as np

import honu_gym
from agents import MechanismHONU, select
from agents.core.progress import quiet
from agents.data.candidates import candidates_for
from agents.data.selection import SelectionWarning
from benchmarks.consistent import MOTOR, RECIPES
from benchmarks.scoring import plant_data, plant_dt
from honu_gym.recording import excitation_signal

PLANTS = ("pendulum", "p_pendulum", "manipulator")
RESOLUTION = 1e-4  # test NRMSEs below this count as this in the ratio: both are exact
NOISES = (0.0, 0.01, 0.05)


def _score(model: Any, u: np.ndarray, y_clean: np.ndarray, y_seen: np.ndarray, head: int) -> float:
    """Worst channel's free-run NRMSE on the clean test (inf if it diverges or fails)."""
    try:
        with np.errstate(all="ignore"):
            run = np.asarray(model.simulate(u, y_seen[:head]), float).reshape(y_clean.shape)
    except (ValueError, RuntimeError, np.linalg.LinAlgError):
        return np.inf
    err, ref = run[head:] - y_clean[head:], y_clean[head:]
    if not np.all(np.isfinite(err)):
        return np.inf
    return float(np.max(np.sqrt(np.mean(err**2, axis=0)) / np.std(ref, axis=0)))


def hindsight(u, y, dt, u_test, y_test, seen, head: int) -> tuple[str, float]:
    """The best documented candidate on the test: every candidate, every fit, on all of u, y."""
    y2 = np.asarray(y).reshape(len(y), -1)
    best = ("", np.inf)
    names = set()
    for kind in ("mechanism", "closed_loop", "generic"):
        for cand in candidates_for(kind, y2.shape[1]):
            if cand.name in names:
                continue
            names.add(cand.name)
            fits = [("screen", cand.screen)]
            if cand.refine is not None:
                fits.append(("refined", cand.refine))
            for stage, options in fits:
                model = cand.build(
                    dt, np.shape(u)[1] if np.ndim(u) > 1 else 1, y2.shape[1], "angles"
                )
                try:
                    with np.errstate(all="ignore"), warnings.catch_warnings(), quiet():
                        warnings.simplefilter("ignore")
                        model.fit(u, y, **options)
                except (ValueError, RuntimeError, np.linalg.LinAlgError, FloatingPointError):
                    continue
                score = _score(model, u_test, y_test, seen, head)
                if score < best[1]:
                    best = (f"{cand.name} ({stage})", score)
    return best


def recipe(plant: str, u, y, dt, u_test, y_test, seen, head: int) -> float:
    """The README's recipe for ``plant`` (``benchmarks.consistent``), scored the same way."""
    options, fit_options = (MOTOR, {"mode": "dynamic"}) if plant == "motor" else RECIPES[plant]
    model = MechanismHONU(dt, **options)
    with np.errstate(all="ignore"), warnings.catch_warnings(), quiet():
        warnings.simplefilter("ignore")
        model.fit(u, y, **fit_options)
    return _score(model, u_test, y_test, seen, head)


def case(
    u, y_noisy, dt, u_test, y_test, seen, head: int, label: str, plant: str, hindsight_too=True
) -> dict[str, Any]:
    """Select against hindsight and against the README's recipe on one data set.

    ``hindsight_too=False``: against the recipe only (hindsight fits every candidate's
    refinement on the whole record: over 30 min a case on the arm).
    """
    start = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", SelectionWarning)
        chosen = select(u, y_noisy, dt, progress=False)
    seconds = time.perf_counter() - start
    ours = _score(chosen.model, u_test, y_test, seen, head)
    name, best = ("not run", np.nan)
    if hindsight_too:
        name, best = hindsight(u, y_noisy, dt, u_test, y_test, seen, head)
    over_floor = chosen.row["nrmse"] > 10 * chosen.noise_floor
    by_recipe = recipe(plant, u, y_noisy, dt, u_test, y_test, seen, head)
    return {
        "recipe_nrmse": by_recipe,
        "ratio_to_recipe": max(ours, RESOLUTION) / max(by_recipe, RESOLUTION),
        "case": label,
        "chosen": chosen.name,
        "stage": chosen.row["stage"],
        "test_nrmse": ours,
        "hindsight": name,
        "hindsight_nrmse": best,
        "ratio": max(ours, RESOLUTION) / max(best, RESOLUTION),
        "validation_nrmse": chosen.row["nrmse"],
        "noise_floor": chosen.noise_floor,
        "over_floor": bool(over_floor),
        "warned": [str(w.message)[:80] for w in caught],
        "over_floor_warned": (not over_floor)
        or any("noise floor" in str(w.message) for w in caught),
        "seconds": seconds,
    }


def plant_case(
    plant: str,
    noise: float,
    seed: int = 0,
    n_train: int = 4000,
    n_test: int = 2000,
    head: int = 10,
    draw: int = 0,
    hindsight_too: bool = True,
) -> dict[str, Any]:
    """One plant of the suite at one output-noise level (a fraction of ``std(y)``).

    ``draw``: which noise realization (0 is the one earlier reports used);
    ``hindsight_too=False``: against the recipe only.
    """
    (u, y), (u_test, y_test) = plant_data(plant, seed, n_train, n_test)
    rng = np.random.default_rng(seed + 7 + int(1000 * noise) + 100_003 * draw)
    noisy = y + noise * np.std(y, axis=0) * rng.normal(size=np.shape(y))
    seen = y_test + noise * np.std(y_test, axis=0) * rng.normal(size=np.shape(y_test))
    seen = np.asarray(seen).reshape(len(seen), -1)
    clean = np.reshape(y_test, seen.shape)
    label = f"{plant} {noise:g}" + (f" draw {draw}" if draw else "")
    row = case(u, noisy, plant_dt(plant), u_test, clean, seen, head, label, plant, hindsight_too)
    print(_line(row), flush=True)
    return row


def motor_case(
    seed: int = 0, n_train: int = 4000, n_test: int = 2000, head: int = 10
) -> dict[str, Any]:
    """The motor rig (encoder counts plus 0.001 rad noise), scored against the true angle."""
    env = "honu_gym/MotorPendulum-v0"
    low, high = np.array([-5.0]), np.array([5.0])
    u = excitation_signal("multisine", n_train, low, high, 0.025, seed, 1.5)
    u_in = excitation_signal("multisine", n_test, low, high, 0.025, seed + 100, 1.5)
    rec = honu_gym.record(env, u, seed=seed, noise_std=0.001)
    test = honu_gym.record(env, u_in, seed=seed + 1, noise_std=0.001)
    row = case(rec.u, rec.y, 0.025, test.u, test.state[:, :1], test.y, head, "motor rig", "motor")
    print(_line(row), flush=True)
    return row


def timing(n_samples: int = 20000, n_jobs: int = 1, repeats: int = 2) -> dict[str, Any]:
    """Select's wall time on a 1 %-noisy pendulum record of ``n_samples`` (best of ``repeats``).

    The kernels are compiled (cached) before the clock starts.
    """
    (u, y), _ = plant_data("pendulum", 0, n_samples, 100)
    noisy = y + 0.01 * np.std(y) * np.random.default_rng(0).normal(size=np.shape(y))
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SelectionWarning)
            chosen = select(u, noisy, 0.05, n_jobs=n_jobs, progress=False)
        best = min(best, time.perf_counter() - start)
    return {"n_samples": n_samples, "n_jobs": n_jobs, "seconds": best, "chosen": chosen.name}


def run(seed: int = 0) -> dict[str, Any]:
    """Every plant x noise level and the motor rig, serially."""
    rows = [plant_case(plant, noise, seed) for plant in PLANTS for noise in NOISES]
    rows.append(motor_case(seed))
    return {
        "rows": rows,
        "worst_ratio": float(max(r["ratio"] for r in rows)),
        "all_over_floor_warned": bool(all(r["over_floor_warned"] for r in rows)),
        "worst_seconds": float(max(r["seconds"] for r in rows)),
    }


def _line(r: dict) -> str:
    return (
        f"{r['case']:16s} chosen {r['chosen'][:34]:34s} test {r['test_nrmse']:.4g}  "
        f"hindsight {r['hindsight'][:34]:34s} {r['hindsight_nrmse']:.4g}  ratio {r['ratio']:.2f}  "
        f"recipe {r['recipe_nrmse']:.4g}  {r['seconds']:.1f} s  warnings {len(r['warned'])}"
    )


if __name__ == "__main__":
    import json
    import sys

    out = run()
    print(json.dumps({k: v for k, v in out.items() if k != "rows"}, indent=1))
    if len(sys.argv) > 1:
        with open(sys.argv[1], "w") as f:
            json.dump(out, f, indent=1, default=float)
