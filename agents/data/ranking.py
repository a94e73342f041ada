"""Ranking the candidates' rows and the verdict on the winner.

A row is one candidate at one stage (``race``, ``screen``, ``refined``, ``skipped``).
:func:`ranked` orders rows by excess error, those tied with the best by preference;
:func:`promote` picks who leaves the race; :func:`to_refine` who is refined;
:func:`finals` each candidate's deciding row; :func:`verdict` the warnings.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from agents.data.candidates import Candidate
from agents.data.fold_fits import failed

TIE = 0.05  # excess errors this close (relative) cannot tell candidates apart
EXACT = 1e-6  # nor below this: both are exact to rounding and noise-free data
# among tied candidates the first family here wins: a consistent model stays stable
# outside the validation blocks' range, where in-range validation cannot look
PREFERENCE = ("CONS", "MECH", "ANG", "LNU", "QNU", "CNU")
STRUCTURAL = ("CONS", "MECH")  # families whose refinement is always worth a try
SPREAD = 3.0  # a fold this many times the median decides the ranking (the 5 % arm: 3.8)
REFIT_GROWTH = 3.0  # a refit whose free run on its data exceeds its validation this much
STRUCTURAL_ROOM = 3.0  # a best screen this many noise floors above it leaves room to gain
ETA = 3  # successive halving: the race keeps the best 1 / ETA (and each family's best)


def skipped(cand: Candidate, stage: str, note: str, n_folds: int) -> dict[str, Any]:
    """The row of a candidate that was not fitted (not applicable, or out of time)."""
    out = row(cand, stage, [failed(RuntimeError(note), 0.0)] * n_folds)
    out.update(note=note, models=[])
    return out


def row(cand: Candidate, stage: str, fold_results: list[dict]) -> dict[str, Any]:
    """A candidate's row at ``stage`` from its folds' results (mean NRMSE, the first failure)."""
    scores = [r["nrmse"] for r in fold_results]
    excess = [r["excess"] for r in fold_results]
    note = ""
    for f, r in enumerate(fold_results):
        if r.get("pruned"):
            note = r["pruned"]
            break
        if r["error"]:
            note = f"fold {f}: {r['error']}"
            break
        if r["diverged_at"] is not None:
            note = f"diverged on fold {f} at validation sample {r['diverged_at']}"
            break
    return {
        "name": cand.name,
        "kind": cand.kind,
        "stage": stage,
        "nrmse": float(np.mean(scores)) if np.all(np.isfinite(scores)) else np.inf,
        "excess": float(np.mean(excess)) if np.all(np.isfinite(excess)) else np.inf,
        "fold_excess": excess,
        "pruned": any(r.get("pruned") for r in fold_results),
        "n_options": cand.n_options,
        "folds": scores,
        "one_step": np.nan,  # filled for every validated row once the stages are done
        "models": [r["model"] for r in fold_results],
        "refit_nrmse": np.nan,
        "seconds": float(sum(r["seconds"] for r in fold_results)),
        "note": note,
        "final": False,
    }


def to_refine(rows: list[dict], per_family: int, floor: float = 0.0) -> list[str]:
    """The best ``per_family`` screened rows of every family (others: within 3x the best).

    Per family: a refinement can reorder families (an unconstrained fit may screen best
    and a consistent one refine best). The mechanisms' static fits are biased by their
    derivative or weak-form estimates and their refinement can gain any factor (the
    clean arm's MECH: 0.027 -> 1e-11), so theirs are refined however far behind while
    the best screen's excess lies above ``STRUCTURAL_ROOM`` times the noise ``floor`` (below
    it no refinement can gain that factor on validation: the 1 %-noisy arm's MECH, 15x
    behind, cost 180 s to stay 15x behind); a HONU's refinement gains little, so a HONU
    far behind is not refined.

    A row whose every fold scores as one already taken (its extra options fitted to
    nothing: the arm's Coulomb friction) is the same model: not refined again.
    """
    order = ranked(rows)
    if not order:
        return []
    bar = 3.0 * order[0]["excess"] + EXACT
    room = order[0]["excess"] > STRUCTURAL_ROOM * floor
    taken: dict[str, list] = {}
    names = []
    for r in order:
        family = _family(r["name"])
        close = r["excess"] <= bar or (room and family in STRUCTURAL)
        same = any(np.allclose(r["folds"], t, rtol=1e-9, atol=0) for t in taken.get(family, []))
        if close and not same and len(taken.get(family, [])) < per_family:
            taken.setdefault(family, []).append(r["folds"])
            names.append(r["name"])
    return names


def _family(name: str) -> str:
    return name.split()[0].split("(")[0].split("-")[0]


def ranked(rows: list[dict]) -> list[dict]:
    """Finite rows by excess error (then total); those tied with the best by preference.

    Tied: within :data:`TIE` (plus :data:`EXACT`) of the best in excess and in total.

    The preference: the family (:data:`PREFERENCE`), then fewer options, then the excess.
    """
    rows = sorted(
        (r for r in rows if np.isfinite(r["nrmse"])), key=lambda r: (r["excess"], r["nrmse"])
    )
    if not rows:
        return []
    # tied: as good in excess and in total (an overestimated noise floor zeroes the excess
    # of clean-data candidates whose totals still differ tenfold)
    bar = rows[0]["excess"] * (1 + TIE) + EXACT
    total = rows[0]["nrmse"] * (1 + TIE) + EXACT
    tied = [r for r in rows if r["excess"] <= bar and r["nrmse"] <= total]
    rest = [r for r in rows if not (r["excess"] <= bar and r["nrmse"] <= total)]

    def preference(r: dict) -> tuple:
        family = _family(r["name"])
        order = PREFERENCE.index(family) if family in PREFERENCE else len(PREFERENCE)
        return (order, r["n_options"], r["excess"])

    return sorted(tied, key=preference) + rest


def rule_of(order: list[dict]) -> str:
    """What put ``order[0]`` first (``order`` as :func:`ranked` returns it)."""
    lowest = min(order, key=lambda r: (r["excess"], r["nrmse"]))
    tied = sum(
        r["excess"] <= lowest["excess"] * (1 + TIE) + EXACT
        and r["nrmse"] <= lowest["nrmse"] * (1 + TIE) + EXACT
        for r in order
    )
    if tied == 1:
        return "the lowest excess error (no other row within 5 %)"
    who = "it" if order[0] is lowest else f"{lowest['name']} ({lowest['stage']})"
    return (
        f"preference among {tied} rows within 5 % of the lowest excess error ({who}): "
        "the consistent family first, then fewer options"
    )


def finals(rows: list[dict]) -> list[dict]:
    """Each candidate's deciding row: the refined one if clearly better, else the screen's.

    Clearly: by more than :data:`TIE` (a refinement the folds cannot tell from the
    static fit is not worth its cost or its risk).
    """
    by_name: dict[str, dict] = {}
    for r in rows:
        kept = by_name.get(r["name"])
        better = (
            kept is None
            or r["excess"] + EXACT < kept["excess"] / (1 + TIE)
            or (r["excess"] <= kept["excess"] and r["nrmse"] + EXACT < kept["nrmse"] / (1 + TIE))
        )
        if kept is None or kept["stage"] == "race" or (r["stage"] == "refined" and better):
            by_name[r["name"]] = r
    for r in by_name.values():
        r["final"] = True
    return list(by_name.values())


def promote(rows: list[dict]) -> set[str]:
    """The raced candidates that go on: the best ``1 / ETA`` and each family's best.

    Each family's best (by the ranking of :func:`ranked`): a family's static fit can
    trail on a subsample and win once refined.
    """
    order = ranked(rows)
    keep = {r["name"] for r in order[: int(np.ceil(len(order) / ETA))]}
    seen: set[str] = set()
    for r in order:
        family = _family(r["name"])
        if family not in seen:
            seen.add(family)
            keep.add(r["name"])
    return keep


def verdict(chosen: Any, best: dict, final: list[dict]) -> list[str]:
    """The warnings a user must read before trusting the winner, each saying what to try."""
    out = []
    beaten = [
        r
        for r in final
        if not np.isfinite(r["nrmse"])
        and r["stage"] != "race"  # its folds are the subsample's: not comparable
        and not r["pruned"]  # stopped as no better than its screen: not a failure
        and best["stage"] != "race"
        and any(a < b for a, b in zip(r["folds"], best["folds"], strict=True))
    ]
    if beaten:
        names = ", ".join(f"{r['name']} ({r['note']})" for r in beaten[:3])
        out.append(
            f"{chosen.name} is a fallback: {len(beaten)} candidate(s) more accurate on some "
            f"fold failed or diverged on another: {names}. Try longer recordings that stay in "
            "the range you will use, less noise, or the consistent candidates (kind='mechanism')"
        )
    if best["one_step"] > chosen.persistence:
        out.append(
            f"{chosen.name}'s one-step prediction (NRMSE {best['one_step']:.3g}) is worse than "
            f"persistence y(k) = y(k-1) ({chosen.persistence:.3g}): check dt and that y(k+1) "
            "follows u(k), or sample slower"
        )
    ratio = best["nrmse"] / chosen.noise_floor
    if ratio > 10:
        out.append(
            f"{chosen.name}'s validation free-run NRMSE {best['nrmse']:.3g} is {ratio:.0f}x the "
            f"noise floor ({chosen.noise_floor:.3g}): the candidates miss structure of this "
            "plant. Try another kind (kind='auto'), an input that excites the whole range, "
            "or the options the table's best rows lack"
        )
    folds = np.asarray(best["folds"], dtype=float)
    if folds.size > 2 and folds.max() > SPREAD * np.median(folds) + EXACT:
        worst = int(np.argmax(folds))
        out.append(
            f"{chosen.name}'s validation is dominated by fold {worst} (NRMSE {folds[worst]:.3g} "
            f"against a median of {np.median(folds):.3g}): that block lies where the others "
            "do not reach, so the ranking mostly measures it. Check the block, or record the "
            "range you will use in every part"
        )
    refit = best.get("refit_nrmse", np.nan)
    if chosen.refit and not refit <= REFIT_GROWTH * best["nrmse"] + EXACT:
        out.append(
            f"{chosen.name} refitted on all the data runs free at NRMSE {refit:.3g} on them, "
            f"against {best['nrmse']:.3g} on validation: the refit is worse than its folds "
            "promised. Try refit=False (a fold's fit) or a longer horizon"
        )
    return out
