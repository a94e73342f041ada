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


def _arm(n: int = 800) -> tuple[np.ndarray, np.ndarray]:
    """A 2-joint arm's angles (N, 2) under joint 1's held torque (N, 1): the README's shape.

    Two coupled pendulums, ``q1'' = u - 9 sin q1 - q1' + 2 sin(q2 - q1)``, ``q2'' =
    -9 sin q2 - q2' - 2 sin(q2 - q1)`` (semi-implicit Euler, 2 ms): the kernels compile
    for two joints and one input, as the arm's do, not for the physics.
    """
    u = np.repeat(np.random.default_rng(1).uniform(-8, 8, n // 40 + 1), 40)[:n]
    q, v, h = np.zeros(2), np.zeros(2), 0.002
    out = np.zeros((n, 2))
    for k in range(n):
        out[k] = q
        for _ in range(5):
            a1 = u[k] - 9 * np.sin(q[0]) - v[0] + 2 * np.sin(q[1] - q[0])
            a2 = -9 * np.sin(q[1]) - v[1] - 2 * np.sin(q[1] - q[0])
            v = v + h * np.array([a1, a2])
            q = q + h * v
    return u[:, None], out


def steps() -> list[tuple[str, object]]:
    """``(label, callable)`` for every kernel family."""
    from agents import CNU, MechanismHONU, TankCascadeHONU

    u, y = _pendulum()

    def consistent() -> None:
        for options in ({}, {"coulomb": True, "actuator_lag": "fit"}):
            unit = MechanismHONU(0.05, **options)
            unit.fit(u, y, mode="dynamic", horizon=50)
            unit.predict(u, y, steps_ahead=5)
            unit.accelerations(y[:3, None], y[:3, None], u[:3, None])  # the model's q''
            state = unit.start(y[:2, None], u[:1, None])
            unit.step(state, u[2:3])
            unit.adaptation(state, y[3:4])

    def mechanism() -> None:
        unit = MechanismHONU(
            0.05, structure="free", mass_degree=0, gravity_degree=1, velocity_trig_degree=0
        )
        unit.fit(u, y, mode="dynamic", horizon=100)
        unit.simulate(u, y[:6])

    def arm() -> None:  # the README's arm blocks: two joints compile their own variants
        tau, q = _arm()
        consistent = MechanismHONU(0.01)
        consistent.fit(tau, q, sparsity=0.01)
        consistent.predict(tau, q, steps_ahead=20)
        consistent.simulate(tau, q[:6])
        state = consistent.start(q[:1])
        consistent.step(state, tau[0])
        consistent.observe(state, q[1])
        consistent.adaptation(state, q[2])
        free = MechanismHONU(0.01, structure="free")
        free.fit(tau, q)
        free.simulate(tau, q[:2])
        # the online identifier's path (HonuIdentifier with RLS): the engine, stream by stream
        from agents import RLS
        from agents.online.engine import OnlineIdentification

        engine = OnlineIdentification(consistent, RLS(lam=0.999))
        engine.reset_stream(0, q[0])
        for k in range(120):
            engine.predict(0, tau[k])
            engine.observe(0, q[k + 1])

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
        ("mechanism, 2 joints (the arm)", arm),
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

    if jit.cache_refused():  # numba refused its cache: these compiles die with this process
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
