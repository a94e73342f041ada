"""Run benchmark tasks serially, on local cores (joblib) or on a Dask cluster.

A :class:`Task` names a module-level function and its keyword arguments, so it pickles
to any worker; every task returns a record (a dict, see :mod:`benchmarks.schema`). The
records are returned in task order whatever the backend, and a task carries its own seed,
so the results are the same on every backend.
"""

from __future__ import annotations

import importlib
import platform
import sys
import time
import traceback
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable

from agents.core.progress import Progress, quiet
from benchmarks.names import BACKENDS  # noqa: E402, F401


@dataclass(frozen=True)
class Task:
    """One benchmark run: ``module:function(**kwargs)`` under a suite and a name."""

    suite: str
    name: str
    function: str
    kwargs: dict[str, Any] = field(default_factory=dict)


def versions() -> dict[str, str]:
    """Versions of the packages that shape the results."""
    out = {"python": sys.version.split()[0]}
    for name in ("numpy", "scipy", "gymnasium", "control", "honu_gym", "agents"):
        try:
            out[name] = str(importlib.import_module(name).__version__)
        except (ImportError, AttributeError):
            out[name] = "missing"
    return out


def machine() -> dict[str, Any]:
    """The machine the results come from."""
    import os

    return {
        "platform": platform.platform(),
        "processor": platform.machine(),
        "cpus": os.cpu_count(),
    }


def execute(task: Task) -> dict[str, Any]:
    """Run one task; a failure becomes a record with ``status="error"``, never a crash."""
    from threadpoolctl import threadpool_limits

    module, func = task.function.split(":")
    start = time.perf_counter()
    try:
        # one BLAS thread in every run, whatever the backend: serial, joblib and dask
        # give identical numbers, and small problems do not lose time to threading
        with threadpool_limits(limits=1, user_api="blas"), quiet():  # the suite has its bar
            metrics = getattr(importlib.import_module(module), func)(**task.kwargs)
        status, error = "ok", None
    except Exception as exc:  # noqa: BLE001 - one broken run must not end the suite
        metrics, status = {}, "error"
        error = f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=3)}"
    return {
        "suite": task.suite,
        "name": task.name,
        "params": dict(task.kwargs),
        "seed": task.kwargs.get("seed"),
        "metrics": metrics,
        "seconds": time.perf_counter() - start,
        "status": status,
        "error": error,
        "versions": versions(),
        "machine": machine(),
    }


def run_tasks(
    tasks: Iterable[Task],
    backend: str = "serial",
    n_jobs: int = -1,
    scheduler: str | Any | None = None,
    progress: bool = True,
    on_record: Callable[[dict], None] | None = None,
) -> list[dict[str, Any]]:
    """Run ``tasks`` on ``backend``; return their records in task order.

    Parameters
    ----------
    backend : {"serial", "joblib", "dask"}
        ``joblib`` uses the local cores; ``dask`` takes ``scheduler`` (None: a local
        cluster is started), an address
        (``tcp://host:8786``) or a ``distributed.Client``.
    on_record : callable, optional
        Called with each record as it arrives (the CLI saves partial results with it,
        so a crash loses nothing finished).
    """
    tasks = list(tasks)
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    bar = Progress(len(tasks), progress, desc="honu-bench", delay=0.0)
    records: list[dict[str, Any] | None] = [None] * len(tasks)

    def collect(i: int, rec: dict) -> None:
        records[i] = rec
        if on_record is not None:
            on_record(rec)
        bar.step(rec["name"])

    if backend == "serial":
        for i, task in enumerate(tasks):
            bar.running(task.name)
            collect(i, execute(task))
    elif backend == "joblib":
        from joblib import Parallel, delayed

        results = Parallel(n_jobs=n_jobs, return_as="generator")(delayed(execute)(t) for t in tasks)
        for i, rec in enumerate(results):
            collect(i, rec)
    else:
        from distributed import Client, LocalCluster, as_completed

        cluster = None
        if scheduler is None:  # no scheduler given: a local cluster, one process per core
            cluster = LocalCluster(threads_per_worker=1, dashboard_address=None)
            scheduler = cluster.scheduler_address
        client = scheduler if isinstance(scheduler, Client) else Client(scheduler)
        try:
            futures = {client.submit(execute, t, pure=False): i for i, t in enumerate(tasks)}
            for future in as_completed(futures):
                collect(futures[future], future.result())
        finally:
            if client is not scheduler:
                client.close()
            if cluster is not None:
                cluster.close()
    return [r for r in records if r is not None]
