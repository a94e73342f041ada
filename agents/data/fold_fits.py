"""Fitting a candidate on every fold and scoring its free run, within a deadline.

:class:`Job` holds what every fit of one selection shares (the data, the folds, the
smoothed records) and scores one candidate fold by fold: fitted on the training parts
(a long record's capped at :data:`FOLD_SAMPLES`), run free on the validation blocks. A
candidate stops at its first fold that fails or diverges. :func:`race_job` is the same
job on a subsample of the records (the first rung of the race); :func:`run` scores a
list of candidates in order, serially (the running fit interrupted at the deadline by
:func:`alarm`) or on joblib's workers.
"""

from __future__ import annotations

import copy
import signal
import threading
import time
import warnings
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agents.core.progress import Progress, quiet
from agents.data.candidates import Candidate
from agents.data.folds import blocked_folds
from agents.estimation.kalman import noise_floor
from agents.models.mechanism.observer import kinematic

# a long record's folds: per-fold fits use at most this many training samples and score
# at most VALID_SAMPLES of each block (the refit uses everything): the cost stays that
# of a 4000-sample record, the ranking needs no more
FOLD_SAMPLES = 4000
VALID_SAMPLES = 4000
ONE_STEP = 200  # validation samples per block the one-step verdict scores (and persistence)
# racing: on a record of more than twice RACE_SAMPLES every candidate is first scored on
# RACE_SAMPLES of it, cut as evenly spaced chunks of RACE_CHUNK samples (the record's
# range, not one stretch of it)
RACE_SAMPLES = 1500
RACE_CHUNK = 500
# a refinement whose first fold's excess error exceeds its start's by this factor stops:
# the 1 %-noisy arm's refinement that generalized (test 0.018, its static start 4.1) was
# 1 % worse on fold 0, the one that did not 27 % worse on the mean
PRUNE = 1.1
FAILURES = (ValueError, RuntimeError, np.linalg.LinAlgError, FloatingPointError, ZeroDivisionError)


class OutOfTime(Exception):
    """The selection's time limit passed while a fit ran."""


@contextmanager
def alarm(deadline: float | None):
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
        raise OutOfTime

    fired = [False]

    def ring(signum, frame):
        # raised inside a numba kernel it comes out as numba's SystemError, and a fit may
        # catch what it raises: ring again until the block is left
        fired[0] = True
        signal.setitimer(signal.ITIMER_REAL, 0.5)
        raise OutOfTime

    previous = signal.signal(signal.SIGALRM, ring)
    signal.setitimer(signal.ITIMER_REAL, remaining)
    try:
        yield
    except OutOfTime:
        raise
    except Exception as exc:
        if fired[0]:  # the alarm's exception, as a compiled kernel or a fit turned it
            raise OutOfTime from exc
        raise
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


@dataclass
class Job:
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

    def fit(
        self, cand: Candidate, options: dict, recs: list, smoothed: list | None, start=None
    ) -> Any:
        """``cand`` fitted on ``recs``; from a copy of the model ``start`` if one is given."""
        if start is None:
            model = cand.build(self.dt, self.n_in, self.n_out, self.outputs)
        else:
            model, options = copy.deepcopy(start), {**options, "init": "current"}
        extra = {"smoothed": smoothed} if cand.smoothed and smoothed is not None else {}
        us, ys = [a for a, _ in recs], [b for _, b in recs]
        model.fit(us, ys, **options, **extra)
        return model

    def score(
        self,
        cand: Candidate,
        options: dict,
        at_once: bool,
        warm: list | None = None,
        say=None,
        no_worse: list | None = None,
    ) -> list[dict[str, Any]]:
        """Every fold: fit on its training parts, run free on its validation blocks.

        ``warm``: each fold's model of an earlier stage, the fit's start (``init="current"``);
        ``say``: called with what runs now, fold by fold (the progress bar's label);
        ``no_worse``: each fold's excess error of that stage: a fit whose first fold
        scores over :data:`PRUNE` times worse stops there (pruned: a refinement that
        hurts on one fold is not worth the others; the arm's spent 30-60 s each so).
        """
        if at_once:  # the model fits every fold in one pass over the full records
            start = time.perf_counter()
            try:
                model = cand.build(self.dt, self.n_in, self.n_out, self.outputs)
                holdouts = [fold.holdout for fold in self.splits]
                models = model.screen(self.us, self.ys, holdouts, self.smoothed, **options)
            except FAILURES as exc:
                return [failed(exc, time.perf_counter() - start)] * len(self.splits)
            seconds = (time.perf_counter() - start) / len(self.splits)
            return [self.validate(m, f, seconds) for f, m in enumerate(models)]
        out = []
        for f in range(len(self.splits)):
            if say is not None:
                say(f"{cand.name}, fold {f + 1} of {len(self.splits)}")
            start = time.perf_counter()
            try:
                recs, smoothed = self.training(f)
                fold_options = dict(options)
                if "horizon" in fold_options:  # windows no longer than half the shortest part
                    shortest = min(len(a) for a, _ in recs)
                    fold_options["horizon"] = max(10, min(fold_options["horizon"], shortest // 2))
                start_from = None if warm is None else warm[f]
                model = self.fit(cand, fold_options, recs, smoothed, start_from)
            except FAILURES as exc:
                out.append(failed(exc, time.perf_counter() - start))
                break
            out.append(self.validate(model, f, time.perf_counter() - start))
            if out[-1]["error"] or out[-1]["diverged_at"] is not None:
                break
            if f == 0 and no_worse is not None and out[0]["excess"] > PRUNE * no_worse[0]:
                out[0]["pruned"] = (
                    f"pruned: fold 0 excess {out[0]['excess']:.3g}, its start's {no_worse[0]:.3g}"
                )
                break
        # diverged or failed on a fold: it cannot win, its other folds are not fitted
        return out + [_not_fitted(len(out) - 1)] * (len(self.splits) - len(out))

    def validate(self, model: Any, fold: int, seconds: float) -> dict[str, Any]:
        """A fitted fold model's free run on its validation blocks."""
        start = time.perf_counter()
        out = {"error": "", "model": model}
        try:
            valid = [(ui[:VALID_SAMPLES], yi[:VALID_SAMPLES]) for ui, yi in self.splits[fold].valid]
            out["nrmse"], out["excess"], out["diverged_at"] = free_run(model, valid, self.head)
        except FAILURES as exc:
            return failed(exc, seconds + time.perf_counter() - start)
        out["seconds"] = seconds + time.perf_counter() - start
        return out


def race_job(job: Job, recs: list, folds: int, head: int) -> Job | None:
    """The first rung's job: :data:`RACE_SAMPLES` of the records, or None (not worth it).

    Evenly spaced chunks of :data:`RACE_CHUNK` samples over all the records (a shorter
    record whole), each its own recording with its own blocked folds.
    """
    lengths = [len(a) for a, _ in recs]
    if sum(lengths) <= 2 * RACE_SAMPLES:
        return None
    offsets = np.concatenate([[0], np.cumsum(lengths)])
    chunks: dict[tuple[int, int], tuple] = {}
    for at in np.linspace(0, offsets[-1] - RACE_CHUNK, RACE_SAMPLES // RACE_CHUNK).astype(int):
        r = int(np.searchsorted(offsets, at, side="right") - 1)
        first = max(0, min(int(at - offsets[r]), lengths[r] - RACE_CHUNK))
        ui, yi = recs[r]
        chunks[(r, first)] = (ui[first : first + RACE_CHUNK], yi[first : first + RACE_CHUNK])
    parts = list(chunks.values())
    try:
        splits = blocked_folds(parts, folds, min_block=max(5 * head, 60))
    except ValueError:  # chunks too short for these folds: no race
        return None
    smoothed = None
    if job.smoothed is not None:
        smoothed = [kinematic(yi, job.dt, job.outputs) for _, yi in parts]
    return Job(
        job.dt, job.n_in, job.n_out, job.outputs, head, splits, smoothed,
        [a for a, _ in parts], [b for _, b in parts],
    )  # fmt: skip


def _share(part: np.ndarray, keep: float) -> int:
    """Samples of a training part a capped fold keeps (none of a part too short to fit)."""
    n = int(np.ceil(len(part) * keep))
    return n if n >= 60 else 0


def failed(exc: BaseException, seconds: float) -> dict[str, Any]:
    """A fold's result for a fit that raised ``exc`` (inf, no model, the error named)."""
    return {
        "nrmse": np.inf,
        "excess": np.inf,
        "diverged_at": None,
        "error": f"{type(exc).__name__}: {exc}",
        "model": None,
        "seconds": seconds,
    }


def _not_fitted(fold: int) -> dict[str, Any]:
    """A fold left out after fold ``fold`` failed or diverged (its row's note names that one)."""
    out = failed(RuntimeError(f"not fitted: fold {fold} failed or diverged"), 0.0)
    out["error"] = ""  # the note names the fold that did fail
    out["diverged_at"] = None
    return out


def _task(
    job: Job,
    cand: Candidate,
    options: dict,
    at_once: bool,
    warm: list | None,
    no_worse: list | None = None,
    say=None,
) -> list[dict[str, Any]]:
    with np.errstate(all="ignore"), warnings.catch_warnings(), quiet():
        warnings.simplefilter("ignore")
        return job.score(cand, options, at_once, warm, say, no_worse)


def run(
    job: Job, tasks: list, n_jobs: int, bar: Progress, deadline: float | None = None
) -> list[list[dict[str, Any]]]:
    """The ``(candidate, options, at once, warm start[, no_worse])`` tasks until ``deadline``.

    Serially (the running fit interrupted at the deadline: its row says so) or on joblib's
    workers in batches of ``n_jobs`` (the clock checked between batches). Returns the
    results of the tasks that ran: a prefix of ``tasks``.
    """
    out: list[list[dict[str, Any]]] = []
    if n_jobs == 1:
        for task in tasks:
            if deadline is not None and time.perf_counter() >= deadline:
                break
            cand = task[0]
            bar.running(cand.name)
            start = time.perf_counter()
            try:
                with alarm(deadline):
                    out.append(_task(job, *task, say=bar.running))
            except OutOfTime:
                seconds = time.perf_counter() - start
                stopped = failed(OutOfTime("stopped at the time limit"), seconds)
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
            bar.running(", ".join(t[0].name for t in batch))
            out += parallel(delayed(_task)(job, *t) for t in batch)
            for t in batch:
                bar.step(t[0].name)
    bar.close()
    return out


def timed_out(results: list[list[dict[str, Any]]]) -> int:
    """1 if the last task was stopped at the time limit (it is the last one that ran)."""
    return int(bool(results) and results[-1][0]["error"].startswith("OutOfTime"))


def free_run(model: Any, valid: list, head: int) -> tuple[float, float, int | None]:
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


def one_step(model: Any, valid: list, head: int) -> float:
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
