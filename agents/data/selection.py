"""A model that chooses itself: screen the documented candidates, refine the best, refit.

:func:`select` judges every candidate (:mod:`agents.data.candidates`) by blocked
time-series folds (:func:`agents.data.folds.blocked_folds`): fitted on the other blocks,
run free on each held-out block from its first ``head`` samples, scored by the worst
channel's NRMSE, averaged over the folds, and ranked by its excess over the measurement
noise (``sqrt(NRMSE^2 - noise^2)``: once the noise dominates, the total NRMSE hides
twofold differences of the model's own error). Candidates within :data:`TIE` of the best
are ordered by preference: the consistent family first (it stays stable outside the
blocks' range, where in-range validation cannot look), then fewer options. A cheap
static screen ranks them all; the best few that can be refined are fitted again with
their refinement and scored the same way; the winner is refitted on all the data. A
candidate whose fit fails or whose free run diverges (or leaves ten times the block's
range) on any fold never wins and is listed with the reason.

The verdict compares the winner with what the data allow: the validation NRMSE against
the noise floor (:func:`agents.data.folds.noise_floor_nrmse`), its one-step prediction
against persistence ``y(k) = y(k-1)``, and warns (printed and in
:attr:`Selection.warnings`), saying what to try, when the winner is a fallback (a more
accurate candidate diverged), worse than persistence or more than ten times the floor.
"""

from __future__ import annotations

import signal
import threading
import time
import warnings
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agents.core.checks import check_choice, check_int, check_positive
from agents.core.progress import Progress, quiet
from agents.data.candidates import KINDS, Candidate, candidates_for
from agents.data.folds import blocked_folds, noise_floor_nrmse, persistence_nrmse
from agents.estimation.kalman import noise_floor
from agents.maths.regressors import as_recordings
from agents.models.mechanism.observer import kinematic

TIE = 0.05  # excess errors this close (relative) cannot tell candidates apart
EXACT = 1e-6  # nor below this: both are exact to rounding and noise-free data
# among tied candidates the first family here wins: a consistent model stays stable
# outside the validation blocks' range, where in-range validation cannot look
PREFERENCE = ("CONS", "MECH", "ANG", "LNU", "QNU", "CNU")
# a long record's folds: per-fold fits use at most this many training samples and score
# at most VALID_SAMPLES of each block (the refit uses everything): the cost stays that
# of a 4000-sample record, the ranking needs no more
FOLD_SAMPLES = 4000
VALID_SAMPLES = 4000
ONE_STEP = 200  # validation samples per block the one-step verdict scores (and persistence)
STRUCTURAL = ("CONS", "MECH")  # families whose refinement is always worth a try
FLOOR_MIN = 1e-3  # the smallest noise floor a verdict uses: a free run's own start error
SPREAD = 3.0  # a fold this many times the median decides the ranking (the 5 % arm: 3.8)
REFIT_GROWTH = 3.0  # a refit whose free run on its data exceeds its validation this much
TIME_LIMIT = 300.0  # seconds a selection takes at most by default
FAILURES = (ValueError, RuntimeError, np.linalg.LinAlgError, FloatingPointError, ZeroDivisionError)


class SelectionWarning(UserWarning):
    """The selected model is a fallback, worse than persistence or far above the noise floor.

    ``message``: what is wrong and what to try.
    """

    def __init__(self, message: str) -> None:
        super().__init__(message)


class _OutOfTime(Exception):
    """The selection's time limit passed while a fit ran."""


@contextmanager
def _alarm(deadline: float | None):
    """Interrupt the fit running in this (main) thread when ``deadline`` passes.

    Where no timer signal is available (another thread, Windows) the stage checks the
    clock between fits only.
    """
    usable = (
        deadline is not None
        and hasattr(signal, "setitimer")
        and threading.current_thread() is threading.main_thread()
    )
    if not usable:
        yield
        return
    remaining = deadline - time.perf_counter()
    if remaining <= 0:
        raise _OutOfTime

    fired = [False]

    def ring(signum, frame):
        # raised inside a numba kernel it comes out as numba's SystemError, and a fit may
        # catch what it raises: ring again until the block is left
        fired[0] = True
        signal.setitimer(signal.ITIMER_REAL, 0.5)
        raise _OutOfTime

    previous = signal.signal(signal.SIGALRM, ring)
    signal.setitimer(signal.ITIMER_REAL, remaining)
    try:
        yield
    except _OutOfTime:
        raise
    except Exception as exc:
        if fired[0]:  # the alarm's exception, as a compiled kernel or a fit turned it
            raise _OutOfTime from exc
        raise
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


@dataclass(repr=False)
class Selection:
    """What :func:`select` chose, every candidate's figures and the verdict.

    ``name`` and ``kind``: the winner and the kind of data its candidates are for;
    ``model``: the winner (refitted on all the data unless ``refit`` is False);
    ``warnings``: the verdict's warnings; ``noise_floor``: the records' noise relative to
    their spread (at least 1e-3); ``persistence``: the one-step NRMSE of
    ``y(k) = y(k-1)`` on the validation blocks (worst fold).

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
    job = _Job(
        dt, n_in, n_out, outputs, head, splits, smoothed, [a for a, _ in recs], [b for _, b in recs]
    )
    n_samples = sum(len(a) for a, _ in recs)
    fold_samples = min(FOLD_SAMPLES, n_samples * (folds - 1) // folds)
    rows, usable = [], []
    for c in pool:  # applicability first: what cannot fit this data is never fitted
        why = c.inapplicable(dt, n_in, n_out, outputs, fold_samples)
        if why:
            rows.append(_skipped(c, "skipped", f"not applicable: {why}", folds))
        else:
            usable.append(c)
    late: list[str] = []
    bar = Progress(len(usable), enabled=progress, desc="select: screen", delay=0.0)
    screened = _run(job, [(c, c.screen, c.screen_folds) for c in usable], n_jobs, bar, deadline)
    for c, result in zip(usable, screened, strict=False):
        rows.append(_row(c, "screen", result))
    if len(screened) < len(usable) or _timed_out(screened):
        late.append(f"screened {len(screened) - _timed_out(screened)} of {len(usable)} candidates")
        note = "not run: the time limit passed"
        rows += [_skipped(c, "screen", note, folds) for c in usable[len(screened) :]]
    done = {r["name"]: r for r in rows if r["stage"] == "screen" and r["models"]}
    refinable = [done[c.name] for c in usable if c.refine is not None and c.name in done]
    names = _to_refine(refinable, refine) if not late else []
    ranked = [c for c in usable if c.name in names]
    if ranked:
        bar = Progress(len(ranked), enabled=progress, desc="select: refine", delay=0.0)
        refined = _run(job, [(c, c.refine, False) for c in ranked], n_jobs, bar, deadline)
        for c, result in zip(ranked, refined, strict=False):
            rows.append(_row(c, "refined", result))
        if len(refined) < len(ranked) or _timed_out(refined):
            late.append(f"refined {len(refined) - _timed_out(refined)} of {len(ranked)}")
    final = _finals(rows)
    finite = [r for r in final if np.isfinite(r["nrmse"])]
    if not finite:
        table = [{k: v for k, v in r.items() if k != "models"} for r in rows]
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
            r["one_step"] = max(
                _one_step(m, fold.valid, head) for m, fold in zip(r["models"], splits, strict=True)
            )
    best = _ranked(finite)[0]
    cand = next(c for c in pool if c.name == best["name"])
    fit_options = cand.refine if best["stage"] == "refined" else cand.screen
    model = None
    if refit and not late:
        try:
            with _alarm(deadline):
                model = job.fit(cand, fit_options, recs, smoothed)
            best["refit_nrmse"] = _free_run(model, recs, head)[0]
        except _OutOfTime:
            model = None
            late.append("the refit on all the data did not finish")
    if model is None:  # a fold's fit: no new fit (refit=False, or out of time)
        model = best["models"][0]
    for r in rows:
        del r["models"]
    chosen = Selection(
        best["name"],
        model,
        kind=cand.kind,
        table=rows,
        noise_floor=max(noise_floor_nrmse(recs), FLOOR_MIN),
        persistence=max(
            persistence_nrmse([(a, b[: head + ONE_STEP]) for a, b in fold.valid], head)
            for fold in splits
        ),
        options=dict(cand.options),
        fit_options=dict(fit_options),
        refit=refit and not late,
    )
    chosen.warnings = _verdict(chosen, best, final)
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


@dataclass
class _Job:
    """What every fit of one selection shares: the data, the folds, the smoothed records."""

    dt: float
    n_in: int
    n_out: int
    outputs: str
    head: int
    splits: list
    smoothed: list | None
    us: list = field(default_factory=list)
    ys: list = field(default_factory=list)

    def training(self, fold: int) -> tuple[list, list | None]:
        """Fold ``fold``'s training parts and their cut of the shared smoothed kinematics."""
        train = self.splits[fold].train
        total = sum(len(a) for a, _, _, _ in train)
        if total > FOLD_SAMPLES:  # a long record: every part's first share of the budget
            keep = FOLD_SAMPLES / total
            train = [(a[:n], b[:n], r, first) for a, b, r, first in train if (n := _share(a, keep))]
        recs = [(a, b) for a, b, _, _ in train]
        if self.smoothed is None:
            return recs, None
        cut = [
            tuple(s[first : first + len(a)] for s in self.smoothed[r][:3])
            for a, _, r, first in train
        ]
        return recs, cut

    def fit(self, cand: Candidate, options: dict, recs: list, smoothed: list | None) -> Any:
        model = cand.build(self.dt, self.n_in, self.n_out, self.outputs)
        extra = {"smoothed": smoothed} if cand.smoothed and smoothed is not None else {}
        us, ys = [a for a, _ in recs], [b for _, b in recs]
        model.fit(us, ys, **options, **extra)
        return model

    def score(self, cand: Candidate, options: dict, at_once: bool) -> list[dict[str, Any]]:
        """Every fold: fit on its training parts, run free on its validation blocks."""
        if at_once:  # the model fits every fold in one pass over the full records
            start = time.perf_counter()
            try:
                model = cand.build(self.dt, self.n_in, self.n_out, self.outputs)
                holdouts = [fold.holdout for fold in self.splits]
                models = model.screen(self.us, self.ys, holdouts, self.smoothed, **options)
            except FAILURES as exc:
                return [_failed(exc, time.perf_counter() - start)] * len(self.splits)
            seconds = (time.perf_counter() - start) / len(self.splits)
            return [self.validate(m, f, seconds) for f, m in enumerate(models)]
        out = []
        for f in range(len(self.splits)):
            start = time.perf_counter()
            try:
                recs, smoothed = self.training(f)
                fold_options = dict(options)
                if "horizon" in fold_options:  # windows no longer than half the shortest part
                    shortest = min(len(a) for a, _ in recs)
                    fold_options["horizon"] = max(10, min(fold_options["horizon"], shortest // 2))
                model = self.fit(cand, fold_options, recs, smoothed)
            except FAILURES as exc:
                out.append(_failed(exc, time.perf_counter() - start))
                continue
            out.append(self.validate(model, f, time.perf_counter() - start))
        return out

    def validate(self, model: Any, fold: int, seconds: float) -> dict[str, Any]:
        """A fitted fold model's free run on its validation blocks."""
        start = time.perf_counter()
        out = {"error": "", "model": model}
        try:
            valid = [(ui[:VALID_SAMPLES], yi[:VALID_SAMPLES]) for ui, yi in self.splits[fold].valid]
            out["nrmse"], out["excess"], out["diverged_at"] = _free_run(model, valid, self.head)
        except FAILURES as exc:
            return _failed(exc, seconds + time.perf_counter() - start)
        out["seconds"] = seconds + time.perf_counter() - start
        return out


def _share(part: np.ndarray, keep: float) -> int:
    """Samples of a training part a capped fold keeps (none of a part too short to fit)."""
    n = int(np.ceil(len(part) * keep))
    return n if n >= 60 else 0


def _failed(exc: BaseException, seconds: float) -> dict[str, Any]:
    return {
        "nrmse": np.inf,
        "excess": np.inf,
        "diverged_at": None,
        "error": f"{type(exc).__name__}: {exc}",
        "model": None,
        "seconds": seconds,
    }


def _task(job: _Job, cand: Candidate, options: dict, at_once: bool) -> list[dict[str, Any]]:
    with np.errstate(all="ignore"), warnings.catch_warnings(), quiet():
        warnings.simplefilter("ignore")
        return job.score(cand, options, at_once)


def _run(
    job: _Job, tasks: list, n_jobs: int, bar: Progress, deadline: float | None = None
) -> list[list[dict[str, Any]]]:
    """The ``(candidate, options, at once)`` tasks scored in order until ``deadline``.

    Serially (the running fit interrupted at the deadline: its row says so) or on joblib's
    workers in batches of ``n_jobs`` (the clock checked between batches). Returns the
    results of the tasks that ran: a prefix of ``tasks``.
    """
    out: list[list[dict[str, Any]]] = []
    if n_jobs == 1:
        for cand, options, at_once in tasks:
            if deadline is not None and time.perf_counter() >= deadline:
                break
            bar.running(cand.name)
            start = time.perf_counter()
            try:
                with _alarm(deadline):
                    out.append(_task(job, cand, options, at_once))
            except _OutOfTime:
                seconds = time.perf_counter() - start
                stopped = _failed(_OutOfTime("stopped at the time limit"), seconds)
                out.append([stopped] * len(job.splits))
                break
            bar.step(cand.name)
        bar.close()
        return out
    from joblib import Parallel, delayed, effective_n_jobs

    width = effective_n_jobs(n_jobs)
    with Parallel(n_jobs=n_jobs) as parallel:
        for lo in range(0, len(tasks), width):
            if deadline is not None and time.perf_counter() >= deadline:
                break
            batch = tasks[lo : lo + width]
            bar.running(", ".join(c.name for c, _, _ in batch))
            out += parallel(delayed(_task)(job, *t) for t in batch)
            for cand, _, _ in batch:
                bar.step(cand.name)
    bar.close()
    return out


def _timed_out(results: list[list[dict[str, Any]]]) -> int:
    """1 if the last task was stopped at the time limit (it is the last one that ran)."""
    return int(bool(results) and results[-1][0]["error"].startswith("_OutOfTime"))


def _skipped(cand: Candidate, stage: str, note: str, n_folds: int) -> dict[str, Any]:
    """The row of a candidate that was not fitted (not applicable, or out of time)."""
    row = _row(cand, stage, [_failed(RuntimeError(note), 0.0)] * n_folds)
    row.update(note=note, models=[])
    return row


def _row(cand: Candidate, stage: str, fold_results: list[dict]) -> dict[str, Any]:
    scores = [r["nrmse"] for r in fold_results]
    excess = [r["excess"] for r in fold_results]
    note = ""
    for f, r in enumerate(fold_results):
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
        "n_options": cand.n_options,
        "folds": scores,
        "one_step": np.nan,  # filled for every validated row once the stages are done
        "models": [r["model"] for r in fold_results],
        "refit_nrmse": np.nan,
        "seconds": float(sum(r["seconds"] for r in fold_results)),
        "note": note,
        "final": False,
    }


def _to_refine(rows: list[dict], per_family: int) -> list[str]:
    """The best ``per_family`` screened rows of every family (others: within 3x the best).

    Per family: a refinement can reorder families (an unconstrained fit may screen best
    and a consistent one refine best). The mechanisms' static fits are biased by their
    derivative or weak-form estimates and their refinement can gain any factor (the
    clean arm's MECH: 0.027 -> 1e-11), so theirs are always refined; a HONU's refinement
    gains little, so a HONU far behind is not refined.
    """
    ranked = _ranked(rows)
    if not ranked:
        return []
    bar = 3.0 * ranked[0]["excess"] + EXACT
    taken: dict[str, int] = {}
    names = []
    for r in ranked:
        family = _family(r["name"])
        close = r["excess"] <= bar or family in STRUCTURAL
        if close and taken.get(family, 0) < per_family:
            taken[family] = taken.get(family, 0) + 1
            names.append(r["name"])
    return names


def _family(name: str) -> str:
    return name.split()[0].split("(")[0].split("-")[0]


def _ranked(rows: list[dict]) -> list[dict]:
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


def _finals(rows: list[dict]) -> list[dict]:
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
        if kept is None or (r["stage"] == "refined" and better):
            by_name[r["name"]] = r
    for r in by_name.values():
        r["final"] = True
    return list(by_name.values())


def _verdict(chosen: Selection, best: dict, final: list[dict]) -> list[str]:
    """The warnings a user must read before trusting the winner, each saying what to try."""
    out = []
    beaten = [
        r
        for r in final
        if not np.isfinite(r["nrmse"])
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


def _free_run(model: Any, valid: list, head: int) -> tuple[float, float, int | None]:
    """Worst-channel free-run NRMSE over the validation parts, its excess, a divergence sample.

    The excess ``sqrt(max(mse - noise^2, 0)) / std`` per channel takes out the
    measurement noise (:func:`agents.estimation.kalman.noise_floor` of the part): what
    the model itself gets wrong, which the total hides once the noise dominates it.
    """
    worst = excess = 0.0
    for ui, yi in valid:
        start = max(head, getattr(model, "max_lag", 0))
        with np.errstate(all="ignore"):
            sim = np.asarray(model.simulate(ui, yi[:start]), dtype=float).reshape(yi.shape)
        err, ref = sim[start:] - yi[start:], yi[start:]
        span = np.ptp(ref, axis=0)
        bad = ~np.isfinite(err).all(axis=1) | np.any(np.abs(err) > 10 * span + 1e-12, axis=1)
        if bad.any():
            return np.inf, np.inf, int(start + np.argmax(bad))
        worst = max(worst, _nrmse(err, ref))
        scale = np.std(ref, axis=0)
        mse = np.maximum(np.mean(err**2, axis=0) - noise_floor(yi) ** 2, 0.0)
        excess = max(excess, float(np.max(np.sqrt(mse) / np.where(scale > 0, scale, 1.0))))
    return worst, excess, None


def _one_step(model: Any, valid: list, head: int) -> float:
    """Worst-channel one-step NRMSE on the validation parts (inf where not finite).

    Their first :data:`ONE_STEP` samples after ``head``: a verdict needs no more.
    """
    worst = 0.0
    for ui, yi in valid:
        ui, yi = ui[: head + ONE_STEP], yi[: head + ONE_STEP]
        start = max(head, getattr(model, "max_lag", 0))
        with np.errstate(all="ignore"):
            pred = np.asarray(model.predict(ui, yi, steps_ahead=1), dtype=float).reshape(yi.shape)
        err = pred[start:] - yi[start:]
        if not np.all(np.isfinite(err)):
            return np.inf
        worst = max(worst, _nrmse(err, yi[start:]))
    return worst


def _nrmse(err: np.ndarray, ref: np.ndarray) -> float:
    scale = np.std(ref, axis=0)
    return float(np.max(np.sqrt(np.mean(err**2, axis=0)) / np.where(scale > 0, scale, 1.0)))
