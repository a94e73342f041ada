"""A model that chooses itself: screen the documented candidates, refine the best, refit.

:func:`select` judges every candidate (:mod:`agents.data.candidates`) by blocked
time-series folds (:func:`agents.data.folds.blocked_folds`): fitted on the other blocks,
run free on each held-out block from its first ``head`` samples, scored by the worst
channel's NRMSE, averaged over the folds, and ranked by its excess over the measurement
noise (``sqrt(NRMSE^2 - noise^2)``: once the noise dominates, the total NRMSE hides
twofold differences of the model's own error). Candidates within :data:`TIE` of the best
are ordered by preference: the consistent family first (it stays stable outside the
blocks' range, where in-range validation cannot look), then fewer options.

The stages race the candidates (successive halving). The candidates that screen every
fold at once (one solve each: the consistent family) are screened first, on the full
folds. On a long record every other candidate's static fit is first scored on a
subsample (evenly spaced chunks, their own folds; at one weak-form width and a fixed
process noise) and only the best third and each family's best go on to their static fit
on the full folds. Of all those the best few that can be refined are refined from their
static fits (unless the best static fit already lies within the noise band: no
refinement could show on validation; nor one whose folds score as another's taken:
the same model) and scored the same way (one whose first fold scores over 10 % worse than
its screen's stops there: pruned); the winner is refitted on all the data. A
candidate whose fit fails or whose free run diverges (or leaves ten times the block's
range) on any fold never wins and is listed with the reason.

The verdict compares the winner with what the data allow: the validation NRMSE against
the noise floor (:func:`agents.data.folds.noise_floor_nrmse`), its one-step prediction
against persistence ``y(k) = y(k-1)``, and warns (printed and in
:attr:`Selection.warnings`), saying what to try, when the winner is a fallback (a more
accurate candidate diverged), worse than persistence or more than ten times the floor.
"""

from __future__ import annotations

import time
import warnings
from contextlib import nullcontext
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agents.core.checks import check_bool, check_choice, check_int, check_positive
from agents.core.progress import Progress, quiet
from agents.data.candidates import FOLD_ONLY, KINDS, Candidate, candidates_for
from agents.data.fold_fits import (
    FOLD_SAMPLES,
    ONE_STEP,
    Job,
    OutOfTime,
    alarm,
    free_run,
    one_step,
    race_job,
    run,
    timed_out,
)
from agents.data.folds import blocked_folds, noise_floor_nrmse, persistence_nrmse
from agents.data.ranking import (
    ETA,
    TIE,
    finals,
    promote,
    ranked,
    row,
    rule_of,
    skipped,
    to_refine,
    verdict,
)
from agents.maths.regressors import as_recordings
from agents.models.mechanism.observer import kinematic

FLOOR_MIN = 1e-3  # the smallest noise floor a verdict uses: a free run's own start error
TIME_LIMIT = 300.0  # seconds a selection takes at most by default
# a screen whose excess error is below this fraction of the noise floor is within TIE of
# the floor in total ((1 + TIE)^2 = 1 + band^2): no refinement can show on validation
NOISE_BAND = float(np.sqrt((1 + TIE) ** 2 - 1))


class SelectionWarning(UserWarning):
    """The selected model is a fallback, worse than persistence or far above the noise floor.

    ``message``: what is wrong and what to try.
    """

    def __init__(self, message: str) -> None:
        super().__init__(message)


@dataclass(repr=False)
class Selection:
    """What :func:`select` chose, every candidate's figures and the verdict.

    ``name`` and ``kind``: the winner and the kind of data its candidates are for;
    ``model``: the winner (refitted on all the data unless ``refit`` is False);
    ``warnings``: the verdict's warnings; ``noise_floor``: the records' noise relative to
    their spread (at least 1e-3); ``persistence``: the one-step NRMSE of
    ``y(k) = y(k-1)`` on the validation blocks (worst fold).

    ``rule``: what decided between the best rows (the lowest excess error, or the
    preference among candidates tied with it).

    ``options`` and ``fit_options``: the winner's constructor and fit options (the
    model is ``type(model)(dt, **options)`` fitted with ``fit(u, y, **fit_options)``).

    ``table`` rows: ``name``, ``kind``, ``stage`` (``"screen"`` or ``"refined"``),
    ``nrmse`` (mean over the folds of the worst channel's validation free-run NRMSE; inf
    if a fold diverged or failed), ``excess`` (the same with the measurement noise taken
    out: what ranks them), ``folds`` (each fold's NRMSE), ``one_step`` (the winner's
    validation one-step NRMSE, worst fold), ``refit_nrmse`` (the winner refitted on all
    the data: its free run on them), ``seconds``, ``note`` (why it failed or where it
    diverged).
    """

    name: str
    model: Any
    kind: str = ""
    table: list[dict[str, Any]] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    noise_floor: float = float("nan")
    persistence: float = float("nan")
    options: dict[str, Any] = field(default_factory=dict)
    fit_options: dict[str, Any] = field(default_factory=dict)
    refit: bool = True
    rule: str = ""

    @property
    def row(self) -> dict[str, Any]:
        """The winner's row of the table."""
        return next(r for r in self.table if r["name"] == self.name and r["final"])

    def __repr__(self) -> str:
        if not self.name:
            return f"Selection(no winner, {len(self.table)} rows)"
        return (
            f"Selection({self.name!r}, kind={self.kind!r}, validation NRMSE "
            f"{self.row['nrmse']:.4g}, {len(self.table)} rows, {len(self.warnings)} warning(s))"
        )

    def __str__(self) -> str:
        lines = [
            f"{'candidate':44s} {'stage':8s} {'valid NRMSE':>11s} {'excess':>8s} {'1-step':>8s} "
            f"{'s':>6s}  note"
        ]
        for r in sorted(self.table, key=lambda r: (r["excess"], r["stage"] != "refined")):
            mark = " <- chosen" if r["name"] == self.name and r["final"] else ""
            one_step = f"{r['one_step']:8.3g}" if np.isfinite(r["one_step"]) else f"{'-':>8s}"
            lines.append(
                f"{r['name'][:44]:44s} {r['stage']:8s} {r['nrmse']:11.4g} {r['excess']:8.3g} "
                f"{one_step} {r['seconds']:6.2f}  {r['note']}{mark}"
            )
        if self.name:
            refit = (
                f"; refitted on all the data: free run {self.row['refit_nrmse']:.4g}"
                if self.refit
                else "; fitted on the folds' training blocks (refit=False)"
            )
            lines.append(
                f"chosen: {self.name} ({self.kind}), validation NRMSE {self.row['nrmse']:.4g} "
                f"against a noise floor of {self.noise_floor:.3g} and persistence's one-step "
                f"{self.persistence:.3g}{refit}"
            )
            if self.rule:
                lines.append(f"decided by {self.rule}")
        lines += [f"warning: {w}" for w in self.warnings]
        return "\n".join(lines)


def select(
    u: Any,
    y: Any,
    dt: float,
    kind: str = "auto",
    outputs: str = "angles",
    folds: int = 3,
    head: int = 10,
    refine: int = 2,
    refit: bool = True,
    candidates: list[str] | None = None,
    n_jobs: int = 1,
    progress: bool = True,
    time_limit: float | None = TIME_LIMIT,
    race: bool = True,
) -> Selection:
    """Screen the candidates for ``kind`` by blocked folds, refine the best, refit the winner.

    Parameters
    ----------
    u, y : arrays (N, ...) or lists of them
        Inputs and measured outputs: angles in rad (``outputs="angles"``), the state
        ``[q, q']`` (``outputs="state"``), or any signals (``kind="generic"``).
    dt : float
        Sampling period (s).
    kind : {"auto", "mechanism", "closed_loop", "generic"}
        ``"mechanism"``: a torque or voltage drives it; ``"closed_loop"``: a controller
        closes the loop and the input is its reference; ``"generic"``: any plant;
        ``"auto"`` (default): every kind's candidates, the result says which kind won.
    outputs : {"angles", "state"}
        ``"state"``: ``y`` holds ``[q, q']`` and the winner predicts the whole state (what
        :class:`agents.HonuModelEnv` needs for a state-based reward).
    folds : int
        Contiguous validation blocks per recording (at least 2).
    head : int
        Samples that start each validation free run (not scored).
    refine : int
        How many of the best screened candidates of each family with a refinement are
        refined (those within three times the best screen's excess error).
    refit : bool
        Refit the winner on all the data (default); False keeps a fold's training fit.
    candidates : list of str, optional
        A subset of the candidates' names (:func:`agents.data.candidates.candidates_for`).
    n_jobs : int
        Worker processes for the fits (joblib; -1 all cores). The same winner for any
        value: every fit is deterministic.
    progress : bool
        A progress bar over the fits, naming the candidate running.
    time_limit : float or None
        Seconds the whole selection may take (default 300; None: no limit). Every stage
        stops when it passes (a running fit is interrupted, on the main thread; with
        ``n_jobs > 1`` the workers' batch finishes first) and the result is partial: the
        best candidate so far (a fold's fit if the refit did not start in time), the
        table so far, a warning.

    race : bool
        Race the candidates first (default): on a record of more than 3,000 samples every
        candidate fitted fold by fold is scored on 1,500 of them (evenly spaced chunks)
        and only the best third and each family's best go on to the full screen
        (successive halving); False screens every candidate on the full folds.

    Candidates that cannot fit the data's shape (a reference structure without one
    reference per joint, more weights than equations, a memory estimate over the
    budget) are not fitted: their row's stage is ``"skipped"`` with the reason.

    Returns
    -------
    Selection
        ``model`` the winner (refitted on all the data unless ``refit=False``), ``table``
        every candidate's figures, ``warnings`` the verdict's warnings.
    """
    dt = check_positive("dt", dt)
    if isinstance(candidates, str):
        raise ValueError(f"candidates must be a list of names, got the string {candidates!r}")
    if candidates is not None and len(candidates) == 0:
        raise ValueError("candidates is empty: pass None for every candidate, or some names")
    check_choice("kind", kind, ("auto", *KINDS))
    check_choice("outputs", outputs, ("angles", "state"))
    folds = check_int("folds", folds, 2)
    head = check_int("head", head, 2)
    refine = check_int("refine", refine, 0)
    refit = check_bool("refit", refit)
    progress = check_bool("progress", progress)
    race = check_bool("race", race)
    if time_limit is not None:
        time_limit = check_positive("time_limit", time_limit)
    started = time.perf_counter()
    deadline = None if time_limit is None else started + time_limit
    recs = as_recordings(u, y)
    n_in, n_out = recs[0][0].shape[1], recs[0][1].shape[1]
    if outputs == "state" and n_out % 2:
        raise ValueError(f'outputs="state" needs [q, q\'] (2n columns), got {n_out} columns')
    n_joints = n_out // 2 if outputs == "state" else n_out
    pool = _pool(kind, n_joints, outputs, candidates)
    splits = blocked_folds(recs, folds, min_block=max(5 * head, 60))
    smoothed = None
    if any(c.smoothed for c in pool):  # one model-free smoother pass per recording
        smoothed = [kinematic(yi, dt, outputs) for _, yi in recs]
    job = Job(
        dt, n_in, n_out, outputs, head, splits, smoothed, [a for a, _ in recs], [b for _, b in recs]
    )
    n_samples = sum(len(a) for a, _ in recs)
    fold_samples = min(FOLD_SAMPLES, n_samples * (folds - 1) // folds)
    rows, usable = [], []
    for c in pool:  # applicability first: what cannot fit this data is never fitted
        why = c.inapplicable(dt, n_in, n_out, outputs, fold_samples)
        if why:
            rows.append(skipped(c, "skipped", f"not applicable: {why}", folds))
        else:
            usable.append(c)
    late: list[str] = []

    def screen(cands: list[Candidate], desc: str) -> None:
        """The screen's fits of ``cands`` on the full folds, into ``rows`` (``late`` if cut)."""
        if not cands:
            return
        bar = Progress(len(cands), enabled=progress, desc=desc, delay=0.0)
        screened = run(
            job, [(c, c.screen, c.screen_folds, None) for c in cands], n_jobs, bar, deadline
        )
        for c, result in zip(cands, screened, strict=False):
            rows.append(row(c, "screen", result))
        if cands and (len(screened) < len(cands) or timed_out(screened)):
            late.append(
                f"screened {len(screened) - timed_out(screened)} of {len(cands)} candidates"
            )
            note = "not run: the time limit passed"
            rows.extend(skipped(c, "screen", note, folds) for c in cands[len(screened) :])

    # those that screen every fold at once first: one solve each, no dearer on the full
    # folds than on a subsample's, and the preferred family
    at_once = [c for c in usable if c.screen_folds]
    screen(at_once, "select: screen")
    per_fold = [c for c in usable if not c.screen_folds]
    small = None
    if race and len(per_fold) > ETA and not late:
        small = race_job(job, recs, folds, head)
    contenders = per_fold if not late else []
    if small is not None:  # the first rung: the per-fold fits on a subsample of the record
        race_samples = sum(len(a) for a in small.us)
        cheap = race_samples * (folds - 1) // folds
        raceable = [c for c in per_fold if not c.inapplicable(dt, n_in, n_out, outputs, cheap)]
        bar = Progress(len(raceable), enabled=progress, desc="select: race", delay=0.0)
        tasks = [(c, c.first_rung, False, None) for c in raceable]
        raced = run(small, tasks, n_jobs, bar, deadline)
        race_rows = [row(c, "race", result) for c, result in zip(raceable, raced, strict=False)]
        for r in race_rows:
            r["splits"] = small.splits
        rows += race_rows
        if len(raced) < len(raceable) or timed_out(raced):
            late.append(f"raced {len(raced) - timed_out(raced)} of {len(raceable)} candidates")
            contenders = []
        else:  # the promoted, and those too large for the subsample
            keep = promote(race_rows) | {c.name for c in per_fold if c not in raceable}
            contenders = [c for c in per_fold if c.name in keep]
            for r in race_rows:
                if r["name"] not in keep:
                    r["note"] = r["note"] or f"not promoted: behind the best 1/{ETA}"
                    r["note"] += f" on {race_samples} samples"
    if not late:
        screen(contenders, "select: screen the rest" if at_once else "select: screen")
    seen = {r["name"] for r in rows}
    note = "not run: the time limit passed"
    rows.extend(skipped(c, "screen", note, folds) for c in usable if c.name not in seen)
    done = {r["name"]: r for r in rows if r["stage"] == "screen" and r["models"]}
    refinable = [done[c.name] for c in usable if c.refine is not None and c.name in done]
    measured_floor = noise_floor_nrmse(recs)
    floor = max(measured_floor, FLOOR_MIN)
    names = to_refine(refinable, refine, floor) if not late else []
    band = NOISE_BAND * measured_floor
    leader = ranked(list(done.values()))
    if names and leader and leader[0]["excess"] <= band:
        names = []  # the best screen is within the noise band: a refinement cannot show
        leader[0]["note"] = leader[0]["note"] or (
            f"nothing refined: excess {leader[0]['excess']:.3g} within the noise band ({band:.3g})"
        )
    # the best first: what the time limit cuts is the least promising
    refining = [next(c for c in usable if c.name == n) for n in names]
    if refining:
        bar = Progress(len(refining), enabled=progress, desc="select: refine", delay=0.0)
        # each refinement starts from its screen's fold fits
        tasks = [
            (c, c.refine, False, done[c.name]["models"], done[c.name]["fold_excess"])
            for c in refining
        ]
        refined = run(job, tasks, n_jobs, bar, deadline)
        for c, result in zip(refining, refined, strict=False):
            rows.append(row(c, "refined", result))
        if len(refined) < len(refining) or timed_out(refined):
            late.append(f"refined {len(refined) - timed_out(refined)} of {len(refining)}")
    final = finals(rows)
    finite = [r for r in final if np.isfinite(r["nrmse"])]
    if any(r["stage"] != "race" for r in finite):  # a race row wins only if nothing went on
        finite = [r for r in finite if r["stage"] != "race"]
    if not finite:
        table = [{k: v for k, v in r.items() if k not in ("models", "splits")} for r in rows]
        if late:  # partial: the table is kept, with the warning
            text = (
                f"the time limit of {time_limit:g} s passed ({', '.join(late)}) before any "
                "candidate validated: pass a larger time_limit, fewer candidates or less data"
            )
            warnings.warn(text, SelectionWarning, stacklevel=2)
            return Selection("", None, table=table, warnings=[text])
        raise RuntimeError(
            "every candidate failed or diverged on validation:\n"
            + str(Selection("", None, table=table))
        )
    for r in rows:  # the one-step column, for every row with fold models
        if np.isfinite(r["nrmse"]) and (deadline is None or time.perf_counter() < deadline):
            on = r.get("splits", splits)
            r["one_step"] = max(
                one_step(m, fold.valid, head) for m, fold in zip(r["models"], on, strict=True)
            )
    order = ranked(finite)
    best = order[0]
    rule = rule_of(order)
    cand = next(c for c in pool if c.name == best["name"])
    fit_options = cand.refine if best["stage"] == "refined" else cand.screen
    # what only the fold fits take (the refit searches the process noise)
    fit_options = {k: v for k, v in fit_options.items() if k not in FOLD_ONLY}
    model = None
    if refit and not late:
        try:
            with alarm(deadline), nullcontext() if progress else quiet():
                model = job.fit(cand, fit_options, recs, smoothed)
            best["refit_nrmse"] = free_run(model, recs, head)[0]
        except OutOfTime:
            model = None
            late.append("the refit on all the data did not finish")
    if model is None:  # a fold's fit: no new fit (refit=False, or out of time)
        model = best["models"][0]
    for r in rows:
        del r["models"]
        r.pop("splits", None)
    chosen = Selection(
        best["name"],
        model,
        kind=cand.kind,
        table=rows,
        noise_floor=floor,
        persistence=max(
            persistence_nrmse([(a, b[: head + ONE_STEP]) for a, b in fold.valid], head)
            for fold in splits
        ),
        options=dict(cand.options),
        fit_options=dict(fit_options),
        refit=refit and not late,
        rule=rule,
    )
    chosen.warnings = verdict(chosen, best, final)
    if late:
        chosen.warnings.insert(
            0,
            f"the time limit of {time_limit:g} s passed ({', '.join(late)}): the result is "
            f"partial, {chosen.name} the best so far (a fold's fit). Pass a larger time_limit, "
            "fewer candidates, or a shorter record",
        )
    for text in chosen.warnings:
        warnings.warn(text, SelectionWarning, stacklevel=2)
    return chosen


def _pool(kind: str, n_joints: int, outputs: str, names: list[str] | None) -> list[Candidate]:
    pool: dict[str, Candidate] = {}
    for k in KINDS if kind == "auto" else (kind,):
        for c in candidates_for(k, n_joints, outputs):
            pool.setdefault(c.name, c)  # a candidate two kinds share is tried once
    if names is None:
        return list(pool.values())
    unknown = [n for n in names if n not in pool]
    if unknown:
        raise ValueError(f"unknown candidates {unknown} for kind {kind!r}; known: {list(pool)}")
    return [pool[n] for n in names]
