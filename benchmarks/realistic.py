"""The noise recipes: one documented recipe per plant, scored on every noise realization.

Each run draws output noise of ``noise * std(y)`` on the training and the test record
(realization ``noise_seed``), fits the recipe on the noisy training record, starts the
free run from the first ``head`` noisy test samples and scores it against the clean test
record (:func:`benchmarks.scoring.score_unit`). The report is the worst case over data
seeds and realizations, not the median.
"""

from __future__ import annotations

from itertools import product
from typing import Any

import numpy as np

from benchmarks.scoring import score_unit

SMOOTH = {"stencil": 21, "stencil_order": 3, "substeps": 1}  # wide, low-order velocities
WEAK = {"estimator": "weak"}

# plant: (unit, learner, model options, fit options) -- the README's recipe per plant;
# one RK4 step per sample in the refinement (4x faster, the same accuracy measured)
RECIPES: dict[str, tuple[str, str, dict[str, Any], dict[str, Any]]] = {
    "pendulum": ("MECH minimal", "LS+OE", SMOOTH, WEAK),
    "p_pendulum": ("MECH minimal", "LS+OE", {**SMOOTH, "spring": True}, WEAK),
    # the arm's velocities need the narrow high-order stencil (smoothing biases them);
    # the sparse weak fit then short windows
    "manipulator": ("MECH", "LS+OE", {"substeps": 1}, {**WEAK, "sparsity": 0.003, "horizon": 50}),
}


def noise_recipe(
    plant: str,
    noise: float,
    seeds: tuple[int, ...] = (0, 1),
    realizations: int = 5,
    excitation: str = "steps",
    head: int = 6,
    n_train: int = 4000,
    n_test: int = 2000,
) -> dict[str, Any]:
    """Worst and median free-run and 100-step NRMSE of ``plant``'s recipe over every draw."""
    unit, learner, model_options, fit_options = RECIPES[plant]
    runs = []
    for seed, noise_seed in product(seeds, range(realizations)):
        r = score_unit(
            unit,
            learner,
            "dynamic",
            plant,
            seed=seed,
            n_train=n_train,
            n_test=n_test,
            noise=noise,
            noise_seed=noise_seed,
            head=head,
            excitation=excitation,
            model_options=model_options,
            fit_options=fit_options,
            horizons=(100,),
        )
        free = max(r["free_run_nrmse"]) if r["free_run_nrmse"] else np.inf
        h100 = max(r["h100_nrmse"]) if r["h100_nrmse"] else np.inf
        runs.append(
            {
                "seed": seed,
                "noise_seed": noise_seed,
                "free_run": free,
                "h100": h100,
                "diverged_at": r["diverged_at"],
                "fit_seconds": r["fit_seconds"],
            }
        )
    free = [r["free_run"] for r in runs]
    h100 = [r["h100"] for r in runs]
    return {
        "recipe": f"{unit} {learner} {model_options} {fit_options}",
        "worst_free_run_nrmse": float(np.max(free)),
        "median_free_run_nrmse": float(np.median(free)),
        "worst_h100_nrmse": float(np.max(h100)),
        "diverged": int(sum(r["diverged_at"] is not None for r in runs)),
        "max_fit_seconds": float(max(r["fit_seconds"] for r in runs)),
        "runs": runs,
    }
