"""The thesis's claims as data: per experiment its figures, its claim, and the clauses.

Each clause is a sentence and a check that reads the measured numbers only
(``benchmarks.thesis`` measures them); the claim holds when every clause does.
"""

from __future__ import annotations

from typing import Any, Callable


def _free_ok(run: dict, bound: float) -> bool:
    return run["diverged_at"] is None and max(run["free_run_nrmse"]) <= bound


def _fails(run: dict, bound: float = 0.1) -> bool:
    return run["diverged_at"] is not None or max(run["free_run_nrmse"]) > bound


def _trained_ok(training: dict) -> bool:
    return training["loss_ratio"] <= 0.01


def _cg_ran(learners: list[str]) -> bool:
    return any(
        item.startswith("ConjugateGradient") and "(0 epochs)" not in item for item in learners
    )


Clause = tuple[str, Callable[[dict], bool]]

# per experiment: the thesis's figures, its claim, and the clauses the claim needs; each
# clause reads the measured numbers only, and the claim holds when every clause does
VERDICTS: dict[str, tuple[str, str, list[Clause]]] = {
    "second_order_online": (
        "fig 9-12",
        "NGD and Adam both adapt; Adam converges in about half the time; the frozen unit "
        "follows new steps",
        [
            (
                "both learners settle (best step size of each)",
                lambda m: all(m[k]["settle_sample"] is not None for k in ("NGD", "Adam")),
            ),
            (
                "Adam settles within 0.6x NGD's samples",
                lambda m: m["Adam"]["settle_sample"] <= 0.6 * m["NGD"]["settle_sample"],
            ),
            (
                "the frozen units follow new steps (free-run NRMSE <= 0.05)",
                lambda m: all(_free_ok(m[k]["test"], 0.05) for k in ("NGD", "Adam")),
            ),
        ],
    ),
    "p_controlled_pendulum": (
        "fig 13-15",
        "the dynamic CNU learns the P-controlled pendulum and follows it on new steps",
        [
            ("trained: the free-run loss fell 100x", lambda m: _trained_ok(m["training"])),
            ("follows new steps (free-run NRMSE <= 0.1)", lambda m: _free_ok(m["test"], 0.1)),
        ],
    ),
    "torsional_pendulum": (
        "fig 16-19",
        "the dynamic CNU approximates the pendulum only for small inputs and fails at large "
        "ones; the static CNU predicts one step ahead",
        [
            (
                "the dynamic CNU trained (loss fell 100x)",
                lambda m: _trained_ok(m["dynamic_training"]),
            ),
            (
                "the dynamic CNU follows small steps (free-run NRMSE <= 0.1)",
                lambda m: _free_ok(m["dynamic_free_run_small"], 0.1),
            ),
            (
                "the dynamic CNU fails at large steps (diverges or NRMSE > 0.1)",
                lambda m: _fails(m["dynamic_free_run"]),
            ),
            (
                "the static CNU predicts one step ahead (NRMSE <= 0.01, large steps)",
                lambda m: m["static_one_step_nrmse"] <= 0.01,
            ),
        ],
    ),
    "manipulator": (
        "fig 20-24",
        "trained by L-M then CG; for small inputs the dynamic HONUs work fine, for large "
        "inputs they fail; the static HONUs predict one step ahead for all inputs",
        [
            (
                "both joints' units trained (loss fell 100x), CG ran after L-M",
                lambda m: (
                    all(_trained_ok(t) for t in m["static_training"])
                    and all(_cg_ran(items) for items in m["learners"])
                ),
            ),
            (
                "one step ahead on small and large steps (NRMSE <= 0.01, both joints)",
                lambda m: (
                    max(m["static_small_one_step_nrmse"] + m["static_large_one_step_nrmse"]) <= 0.01
                ),
            ),
            (
                "free run on small steps (NRMSE <= 0.1, both joints, either pair of units)",
                lambda m: any(
                    all(_free_ok(s, 0.1) for s in m[f"{kind}_small_free_run"])
                    for kind in ("static", "dynamic")
                ),
            ),
            (
                "free run fails on large steps (every pair of units)",
                lambda m: all(
                    any(_fails(s) for s in m[f"{kind}_large_free_run"])
                    for kind in ("static", "dynamic")
                ),
            ),
        ],
    ),
    "impedance": (
        "fig 25-27",
        "the dynamic CV-HONU learns the real and the imaginary part",
        [
            (
                "L-M trained (loss fell 100x)",
                lambda m: _trained_ok(m["L-M dynamic"]["training"]),
            ),
            (
                "Re and Im follow new steps (free-run NRMSE <= 0.05, L-M and RLS)",
                lambda m: all(
                    max(r["free_run_nrmse_real"], r["free_run_nrmse_imag"]) <= 0.05
                    for r in (m["L-M dynamic"], m["RLS online"])
                ),
            ),
        ],
    ),
    "table1": (
        "table 1",
        "the ECV-HONU trains but is less accurate and far slower than the HONU",
        [
            (
                "the ECV-HONU trained (one-step mean |e| below persistence's)",
                lambda m: m["ECV-HONU r=1"]["mean_abs_error"] < m["persistence_mean_abs_error"],
            ),
            (
                "less accurate than the HONU",
                lambda m: m["ECV-HONU r=1"]["mean_abs_error"] > m["HONU r=1"]["mean_abs_error"],
            ),
            (
                "far slower (>= 10x the HONU's fit time)",
                lambda m: m["ECV-HONU r=1"]["seconds"] >= 10 * m["HONU r=1"]["seconds"],
            ),
        ],
    ),
}


def verdict(name: str, measured: dict[str, Any]) -> dict[str, Any]:
    """The record of one experiment: thesis reference, claim, clauses, holds or not.

    A clause whose numbers are missing (a diverged run leaves some out) does not hold.
    """
    thesis, claim, clauses = VERDICTS[name]
    checked = []
    for text, check in clauses:
        try:
            ok = bool(check(measured))
        except (KeyError, TypeError, ValueError):
            ok = False
        checked.append({"clause": text, "holds": ok})
    return {
        "experiment": name,
        "thesis": thesis,
        "claim": claim,
        "clauses": checked,
        "measured": measured,
        "holds": all(c["holds"] for c in checked),
    }
