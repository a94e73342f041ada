"""Compile every numba kernel ahead: ``python -m agents.warmup`` (a bar, then the seconds).

A fresh install compiles its kernels at their first call (1-3 minutes in all, once:
numba keeps them on disk). Run this once after installing, so that no first fit or run
is silent for a minute. Each step fits and runs one small model of a class, which
compiles the kernels it calls.
"""

from __future__ import annotations

import sys
import time

import numpy as np


def _pendulum(n: int = 600) -> tuple[np.ndarray, np.ndarray]:
    """A pendulum ``0.2 q'' + 0.5 q' + 2 sin q = u`` under held steps (RK4, 50 ms)."""
    u = np.repeat(np.random.default_rng(0).uniform(-2, 2, n // 30 + 1), 30)[:n]

    def f(s: np.ndarray, tau: float) -> np.ndarray:
        return np.array([s[1], (tau - 2.0 * np.sin(s[0]) - 0.5 * s[1]) / 0.2])

    y, s, h = np.zeros(n), np.zeros(2), 0.01
    for k in range(n - 1):
        for _ in range(5):
            k1 = f(s, u[k])
            k2 = f(s + h / 2 * k1, u[k])
            k3 = f(s + h / 2 * k2, u[k])
            k4 = f(s + h * k3, u[k])
            s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        y[k + 1] = s[0]
    return u, y


def steps() -> list[tuple[str, object]]:
    """``(label, callable)`` for every kernel family."""
    from agents import CNU, MechanismHONU, TankCascadeHONU

    u, y = _pendulum()

    def consistent() -> None:
        for options in ({}, {"coulomb": True, "actuator_lag": "fit"}):
            unit = MechanismHONU(0.05, **options)
            unit.fit(u, y, mode="dynamic", horizon=50)
            unit.predict(u, y, steps_ahead=5)
            state = unit.start(y[:2, None], u[:1, None])
            unit.step(state, u[2:3])
            unit.adaptation(state, y[3:4])

    def mechanism() -> None:
        unit = MechanismHONU(
            0.05, structure="free", mass_degree=0, gravity_degree=1, velocity_trig_degree=0
        )
        unit.fit(u, y, mode="dynamic", horizon=100)
        unit.simulate(u, y[:6])

    def honu() -> None:
        unit = CNU(2, 2)
        unit.fit(u, y, mode="dynamic", learner=None)
        unit.simulate(u, y[:2])

    def online() -> None:
        from agents import NGD, RLS

        for learner in (NGD(), RLS()):
            CNU(2, 2).fit(u[:100], y[:100], learner=learner)

    def tanks() -> None:
        unit = TankCascadeHONU(4.0, n_tanks=2)
        unit.set_weights([[0.1, 0.2, -0.3, 0.0], [0.0, 0.3, -0.3, 0.0]], [0.0])
        unit.simulate(np.abs(u[:200]), np.full((1, 1), 0.5))
        unit.predict(np.abs(u[:100]), np.full(100, 0.5), steps_ahead=3)  # the step kernel

    return [
        ("mechanism, consistent (filter, smoother, runs)", consistent),
        ("mechanism, free", mechanism),
        ("HONU free runs", honu),
        ("online learners (GD, NGD, RLS updates)", online),
        ("tank cascade", tanks),
    ]


def main() -> int:
    """Run every step with a bar; print what each took."""
    from agents.core.progress import Progress

    todo = steps()
    bar = Progress(len(todo), desc="compiling numba kernels", delay=0.0)
    start = time.perf_counter()
    for label, run in todo:
        t0 = time.perf_counter()
        bar.running(label)
        run()
        bar.step(f"{label}: {time.perf_counter() - t0:.1f} s")
    seconds = time.perf_counter() - start
    from agents.core import jit

    if jit._WARNED[0]:  # numba refused its cache: these compiles die with this process
        print(
            f"compiled in memory in {seconds:.1f} s, and nothing was kept: numba has no writable "
            "cache directory here. Set NUMBA_CACHE_DIR to a writable directory (the same in "
            "every later run) and run this again.",
            flush=True,
        )
        return 1
    print(f"compiled (or loaded from the cache) in {seconds:.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
