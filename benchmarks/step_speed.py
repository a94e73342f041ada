"""Per-step cost against what a user would write or pick, measured side by side in one run.

Each ``bench_*`` returns rows ``(path, ours, reference, ratio, goal)``: ``ours`` and
``reference`` in the unit the path's row names, ``ratio = ours / reference`` (a cost
ratio: below 1 is faster). The references are written out here (the hand-written numpy
loops a user of the field would write, with the same arithmetic) or are the peers
(gymnasium's Pendulum-v1, padasip, scipy). Run: ``python -m benchmarks.step_speed``.
"""

from __future__ import annotations

import re
import time
from typing import Callable

import gymnasium
import numpy as np

import honu_gym  # noqa: F401 - registers the ids
from agents import CNU, NGD, RLS, HonuIdentifier, VectorHonuIdentifier
from agents.maths.polynomial import index_table
from benchmarks.unit_speed import best_of

Row = tuple[str, float, float, float, str]


def per_step(run: Callable[[], object], n_steps: int, repeat: int = 5) -> float:
    """Best microseconds per step of ``run`` (which does ``n_steps`` steps).

    The best of ``repeat``: the machines are shared and noisy.
    """
    return best_of(run, repeat) / n_steps * 1e6


def _row(path: str, ours: float, ref: float, goal: str) -> Row:
    return (path, ours, ref, ours / ref, _judged(ours / ref, goal))


def _judged(ratio: float, goal: str) -> str:
    """A ratio goal ``"<= 2"`` becomes ``"<= 2: met"`` or ``"<= 2: missed"``; others stay."""
    bound = re.fullmatch(r"<=\s*([0-9.]+)", goal.strip())
    if bound:
        return f"{goal}: {'met' if ratio <= float(bound.group(1)) else 'missed'}"
    return goal


def _env_loop(env, actions) -> Callable[[], None]:
    def run() -> None:
        env.reset(seed=0)
        for a in actions:
            env.step(a)

    return run


def bench_plant_step(n_steps: int = 3000) -> list[Row]:
    """One ``TorsionalPendulum-v0`` step (``gymnasium.make``, defaults) against Pendulum-v1's."""
    actions = [np.array([a]) for a in np.random.default_rng(0).uniform(-2, 2, n_steps)]
    ours = gymnasium.make("honu_gym/TorsionalPendulum-v0", max_episode_steps=None)
    theirs = gymnasium.make("Pendulum-v1", max_episode_steps=None)
    us = per_step(_env_loop(ours, actions), n_steps)
    ref = per_step(_env_loop(theirs, actions), n_steps)
    return [_row("TorsionalPendulum-v0 step (us) / Pendulum-v1 step", us, ref, "<= 2")]


def nlms_user_loop(env, actions, ny: int, nu: int, mu: float, output: int) -> Callable:
    """The 20-line numpy loop a user writes: a CNU's features by a gather, NLMS on them."""
    n = 1 + ny + nu
    idx = index_table(n, 3).T  # (3, l): x[i] x[j] x[k] of every cubic term

    def run() -> None:
        obs, _ = env.reset(seed=0)
        ybuf, ubuf = np.zeros(ny), np.zeros(nu)
        ybuf[0] = obs[output]
        w = np.zeros(idx.shape[1])
        x = np.empty(n)
        x[0] = 1.0
        for a in actions:
            ubuf[1:] = ubuf[:-1]
            ubuf[0] = a[0]
            x[1 : 1 + ny], x[1 + ny :] = ybuf, ubuf
            f = x[idx]
            phi = f[0] * f[1] * f[2]
            yhat = w @ phi
            obs, *_ = env.step(a)
            e = obs[output] - yhat
            w += (mu * e / (1.0 + phi @ phi)) * phi
            ybuf[1:] = ybuf[:-1]
            ybuf[0] = obs[output]

    return run


def bench_identifier(n_steps: int = 3000) -> list[Row]:
    """``HonuIdentifier(Pendulum-v1)``, CNU(6, 4) + NGD and + RLS, against the user's loops."""
    rng = np.random.default_rng(1)
    actions = [np.array([a]) for a in rng.uniform(-2, 2, n_steps)]
    make = lambda: gymnasium.make("Pendulum-v1", max_episode_steps=None)  # noqa: E731
    output = 1  # sin(theta): one output, 286 weights
    ours = per_step(
        _env_loop(HonuIdentifier(make(), CNU(6, 4), NGD(), outputs=[output]), actions), n_steps
    )
    user = per_step(nlms_user_loop(make(), actions, 6, 4, 0.5, output), n_steps)
    bare = per_step(_env_loop(make(), actions), n_steps)
    rows = [
        _row(
            "HonuIdentifier(Pendulum-v1) CNU(6,4)+NGD (us/step) / user's loop", ours, user, "<= 1.3"
        )
    ]
    rls_steps = n_steps // 3
    rls = per_step(
        _env_loop(HonuIdentifier(make(), CNU(6, 4), RLS(), outputs=[output]), actions[:rls_steps]),
        rls_steps,
    )
    alone = rls_update_alone(rls_steps)
    rows.append(
        _row(
            "  wrapper's cost with RLS (us/step over the bare step) / RLS update alone",
            rls - bare,
            alone,
            "<= 1.5",
        )
    )
    return rows


def rls_update_alone(n_steps: int, n_w: int = 286) -> float:
    """Microseconds of one RLS update of ``n_w`` weights (the learner's own cost)."""
    rng = np.random.default_rng(2)
    c = rng.normal(size=(n_steps, 1, n_w)) * 0.1
    learner = RLS()

    def run() -> None:
        learner.reset((1, n_w))
        w = np.zeros((1, n_w))
        for ck in c:
            w, _ = learner.update(w, ck, np.array([0.01]))

    return per_step(run, n_steps, repeat=3)


def bench_ngd_update(n_steps: int = 3000, n_w: int = 286) -> list[Row]:
    """The NGD update of 286 weights against numpy's NLMS line and padasip's FilterNLMS."""
    rng = np.random.default_rng(3)
    c = rng.normal(size=(n_steps, n_w)) * 0.1
    t = c @ rng.normal(size=n_w)
    learner = NGD()

    def ours() -> None:
        learner.reset((1, n_w))
        w = np.zeros((1, n_w))
        for ck, tk in zip(c, t, strict=True):
            ck = ck[None]
            w, _ = learner.update(w, ck, np.array([tk - w[0] @ ck[0]]))

    def numpy_nlms() -> None:
        w = np.zeros(n_w)
        for ck, tk in zip(c, t, strict=True):
            w += (0.5 * (tk - w @ ck) / (1.0 + ck @ ck)) * ck

    us, ref = per_step(ours, n_steps), per_step(numpy_nlms, n_steps)
    rows = [_row("NGD update, 286 weights (us) / numpy NLMS line", us, ref, "")]
    try:
        import padasip
    except ImportError:
        return rows

    def pa() -> None:
        f = padasip.filters.FilterNLMS(n_w, mu=0.5)
        for ck, tk in zip(c, t, strict=True):
            f.adapt(tk, ck)

    rows.append(
        _row("  NGD update (us) / padasip FilterNLMS", us, per_step(pa, n_steps, 3), "<= 1.5")
    )
    return rows


def bench_free_run(n_steps: int = 4000) -> list[Row]:
    """Free run of a dynamic CNU(6, 4) against a plain numpy loop of the same arithmetic."""
    rng = np.random.default_rng(4)
    unit = CNU(6, 4)
    unit.prepare_stream(1, 1)
    w = np.zeros((1, unit.weights.shape[1] if unit.weights is not None else 286))
    w[0, 1], w[0, 7] = 0.9, 0.1
    unit.weights = w + 1e-4 * rng.normal(size=w.shape)
    u = rng.uniform(-1, 1, n_steps)
    y0 = np.zeros(6)
    idx = index_table(11, 3).T
    wv = unit.weights[0]

    def numpy_loop() -> np.ndarray:
        y = np.zeros(n_steps)
        x = np.empty(11)
        x[0] = 1.0
        for k in range(5, n_steps - 1):
            x[1:7] = y[k - 5 : k + 1][::-1]
            x[7:] = u[k - 3 : k + 1][::-1]
            f = x[idx]
            y[k + 1] = wv @ (f[0] * f[1] * f[2])
        return y

    ours = best_of(lambda: unit.simulate(u, y0)) / n_steps * 1e6
    ref = best_of(numpy_loop) / n_steps * 1e6
    return [
        _row("free run, dynamic CNU(6,4), 4000 steps (us/step) / numpy loop", ours, ref, "<= 1.2")
    ]


def bench_vector_identifier(num_envs: int = 256, n_steps: int = 50) -> list[Row]:
    """``VectorHonuIdentifier`` CNU(2, 2) + NGD per sub-env step against batched numpy NLMS."""
    env_id = "honu_gym/TorsionalPendulum-v0"
    rng = np.random.default_rng(5)
    actions = rng.uniform(-2, 2, (n_steps, num_envs, 1))
    make = lambda: gymnasium.make_vec(  # noqa: E731
        env_id,
        num_envs=num_envs,
        vectorization_mode="vector_entry_point",
        max_episode_steps=None,
    )
    rows = []
    bare = per_step(_env_loop(make(), actions), n_steps * num_envs, 3)
    user = per_step(batched_nlms_loop(make(), actions, 2, 2, 0.5), n_steps * num_envs, 3)
    for shared in (False, True):
        wrapped = VectorHonuIdentifier(make(), CNU(2, 2), NGD(), shared=shared)
        us = per_step(_env_loop(wrapped, actions), n_steps * num_envs, 3)
        kind = "shared unit" if shared else "per-env units"
        rows.append(
            _row(
                f"VectorHonuIdentifier x{num_envs}, {kind} (us/sub-env step) / batched numpy NLMS",
                us,
                user,
                "<= 1.5 and <= 1.5 us",
            )
        )
    rows.append(
        _row(f"  bare make_vec x{num_envs} step (us/sub-env step) / batched NLMS", bare, user, "")
    )
    return rows


def batched_nlms_loop(env, actions, ny: int, nu: int, mu: float) -> Callable:
    """A user's batched NLMS over N weight rows (one per sub-env), CNU features by a gather."""
    n_env = actions.shape[1]
    n = 1 + ny + nu
    idx = index_table(n, 3).T

    def run() -> None:
        obs, _ = env.reset(seed=0)
        ybuf, ubuf = np.zeros((n_env, ny)), np.zeros((n_env, nu))
        ybuf[:, 0] = obs[:, 0]
        w = np.zeros((n_env, idx.shape[1]))
        x = np.empty((n_env, n))
        x[:, 0] = 1.0
        for a in actions:
            ubuf[:, 1:] = ubuf[:, :-1]
            ubuf[:, 0] = a[:, 0]
            x[:, 1 : 1 + ny], x[:, 1 + ny :] = ybuf, ubuf
            f = x[:, idx]
            phi = f[:, 0] * f[:, 1] * f[:, 2]
            yhat = np.einsum("ij,ij->i", w, phi)
            obs, *_ = env.step(a)
            e = obs[:, 0] - yhat
            w += (mu * e / (1.0 + np.einsum("ij,ij->i", phi, phi)))[:, None] * phi
            ybuf[:, 1:] = ybuf[:, :-1]
            ybuf[:, 0] = obs[:, 0]

    return run


def bench_vector_reset(num_envs: int = 65_536) -> list[Row]:
    """``make_vec(...).reset(seed=0)`` of 65,536 pendulums against CartPoleVectorEnv's."""
    ours = gymnasium.make_vec(
        "honu_gym/TorsionalPendulum-v0",
        num_envs=num_envs,
        vectorization_mode="vector_entry_point",
    )
    from gymnasium.envs.classic_control.cartpole import CartPoleVectorEnv

    theirs = CartPoleVectorEnv(num_envs=num_envs)
    us = best_of(lambda: ours.reset(seed=0), 3) * 1e3
    ref = best_of(lambda: theirs.reset(seed=0), 3) * 1e3
    drawn = gymnasium.make_vec(
        "honu_gym/TorsionalPendulum-v0",
        num_envs=num_envs,
        vectorization_mode="vector_entry_point",
        initial_spread=0.1,
    )
    random = best_of(lambda: drawn.reset(seed=0), 1) * 1e3
    return [
        _row(f"make_vec x{num_envs} reset (ms) / CartPoleVectorEnv reset", us, ref, ""),
        _row("  the same with random starts (a generator per plant) / CartPole", random, ref, ""),
    ]


def bench_ecv(n_samples: int = 4000) -> list[Row]:
    """Table 1's static ECV-HONU r = 1: variable projection against scipy's least_squares.

    Both from the same start (``[W_ls(omega0) | omega0]``); scipy's ``method="lm"`` on
    every weight with the analytic Jacobian (real and imaginary parts as real unknowns).
    Ours is timed to scipy's final mean squared error ``sum |e|^2 / N``.
    """
    from scipy.optimize import least_squares

    from agents import ECVHONU, VariableProjection
    from benchmarks.plants import record
    from benchmarks.thesis import steps

    u = steps(4, n_samples, -2.0, 2.0, (20, 60))
    y = record("honu_gym/TorsionalPendulum-v0", u)
    unit = ECVHONU(1, 6, 4)
    unit.fit(u, y, learner=VariableProjection(max_epochs=1))  # sets the channels
    recs = [unit.inward(ui, yi) for ui, yi in unit.recordings(u, y)[0]]
    x, t = unit.lags.stacked(recs)
    start = unit.static_solution(recs).ravel()
    basis, p = unit.basis, start.size

    def residual(theta):
        e = t[:, 0] - basis.outputs(x, (theta[:p] + 1j * theta[p:])[None])[:, 0]
        return np.concatenate([e.real, e.imag])

    def jacobian(theta):
        jc = basis.jacobian(x, (theta[:p] + 1j * theta[p:])[None])[:, 0, :]  # dy/dtheta
        return -np.block([[jc.real, -jc.imag], [jc.imag, jc.real]])

    x0 = np.concatenate([start.real, start.imag])
    t0 = time.perf_counter()
    fit = least_squares(residual, x0, jac=jacobian, method="lm")
    scipy_s = time.perf_counter() - t0
    target = 2 * float(np.mean(fit.fun**2))  # sum |e|^2 / N

    def ours(epochs):
        return ECVHONU(1, 6, 4).fit(u, y, learner=VariableProjection(max_epochs=epochs))

    full = ours(300).loss  # to convergence
    epochs = next((k for k, v in enumerate(full) if v <= target), None)
    seconds = best_of(lambda: ours(epochs), 3) if epochs else float("nan")
    return [
        _row(
            f"ECV-HONU r=1 VarPro to scipy's MSE {target:.3g} ({epochs} epochs; it converges "
            f"at {full[-1]:.3g}) (s) / scipy lm",
            seconds,
            scipy_s,
            "<= 0.05 s",
        ),
        _row(
            "  VarPro, its default 50 epochs (s) / scipy lm",
            best_of(lambda: ours(50), 3),
            scipy_s,
            "",
        ),
    ]


def bench_mechanism_step(n_steps: int = 2000) -> list[Row]:
    """One step of a fitted pendulum ``MechanismHONU`` against one step of its plant.

    The model's step is a model environment's per-step path.
    """
    from agents import MechanismHONU
    from benchmarks.scoring import plant_data

    (u, y), _ = plant_data("pendulum", 0, 2000, 100)
    unit = MechanismHONU(0.05)
    unit.fit(u, y)
    state = unit.start(y[:10], u[:9, None])
    torques = [np.array([a]) for a in np.random.default_rng(7).uniform(-2, 2, n_steps)]

    def model() -> None:
        for a in torques:
            unit.step(state, a)

    plant = gymnasium.make("honu_gym/TorsionalPendulum-v0", max_episode_steps=None)
    us = per_step(model, n_steps)
    ref = per_step(_env_loop(plant, torques), n_steps)
    return [
        _row("MechanismHONU step, pendulum model (us) / TorsionalPendulum-v0 step", us, ref, "")
    ]


def bench_model_env(
    n_steps: int = 2000, num_envs: int = 1024, n_vector_steps: int = 400
) -> list[Row]:
    """The model environment's step against its plant's, single and batched.

    The pendulum's mechanism model (state observed, identified from 1,000 real steps as
    the rl suite does) in ``agents/HonuModel-v0`` against ``TorsionalPendulum-v0`` with
    the same options (episodes of 200 steps, resets included), and the same two made
    with ``make_vec(..., num_envs=1024, vectorization_mode="vector_entry_point")``: the
    goal there is 2 us per sub-environment step.
    """
    from benchmarks.rl import PLANT, PLANT_KWARGS, identify

    unit, _ = identify(1000, seed=0)
    rng = np.random.default_rng(8)
    actions = rng.uniform(-1, 1, (n_steps, 1)).astype(np.float32)
    model = gymnasium.make("agents/HonuModel-v0", unit=unit, plant=PLANT, plant_kwargs=PLANT_KWARGS)
    plant = gymnasium.make(PLANT, **PLANT_KWARGS)
    single = per_step(_env_loop(model, actions), n_steps)
    ref = per_step(_env_loop(plant, actions), n_steps)
    batch = rng.uniform(-1, 1, (n_vector_steps, num_envs, 1))
    kw = {"num_envs": num_envs, "vectorization_mode": "vector_entry_point"}
    model_vec = gymnasium.make_vec(
        "agents/HonuModel-v0", unit=unit, plant=PLANT, plant_kwargs=PLANT_KWARGS, **kw
    )
    plant_vec = gymnasium.make_vec(PLANT, **PLANT_KWARGS, **kw)
    total = n_vector_steps * num_envs
    vec = per_step(_env_loop(model_vec, batch), total, 3)
    vec_ref = per_step(_env_loop(plant_vec, batch), total, 3)
    return [
        _row(
            "model env step (us) / its plant's step, pendulum MechanismHONU", single, ref, "<= 1.2"
        ),
        (
            f"batched model env, N={num_envs} (us per sub-env step) / plant's make_vec",
            vec,
            vec_ref,
            vec / vec_ref,
            f"ours <= 2 us: {'met' if vec <= 2.0 else 'missed'}",
        ),
    ]


BENCHES = (
    bench_plant_step,
    bench_identifier,
    bench_ngd_update,
    bench_free_run,
    bench_vector_identifier,
    bench_vector_reset,
    bench_ecv,
    bench_mechanism_step,
    bench_model_env,
)


def table(benches=BENCHES) -> list[Row]:
    """Every row of every bench, measured in this one run."""
    rows: list[Row] = []
    for bench in benches:
        rows.extend(bench())
    return rows


def per_step_table() -> dict:
    """The ``honu-bench speed`` task: every row as a dict (results.md draws the table)."""
    keys = ("path", "ours", "reference", "ratio", "goal")
    return {"rows": [dict(zip(keys, row, strict=True)) for row in table()]}


def vector_cost_vs_envs(
    sizes: tuple[int, ...] = (1, 4, 16, 64, 256, 1024, 4096, 16384, 65536),
) -> dict:
    """Cost per sub-env step of VectorHonuIdentifier (CNU(2, 2) + NGD) against N.

    Beside it, the bare ``make_vec`` step and the user's batched numpy NLMS loop
    (:func:`batched_nlms_loop`); ``speed_vector_identifier_cost_vs_N.png`` plots them.
    """
    out: dict = {"num_envs": list(sizes), "identifier_us": [], "numpy_nlms_us": [], "bare_us": []}
    rng = np.random.default_rng(6)
    for n in sizes:
        n_steps = int(min(500, max(4, 100_000 // n)))
        actions = rng.uniform(-2, 2, (n_steps, n, 1))
        make = lambda n=n: gymnasium.make_vec(  # noqa: E731
            "honu_gym/TorsionalPendulum-v0",
            num_envs=n,
            vectorization_mode="vector_entry_point",
            max_episode_steps=None,
        )
        total = n_steps * n
        wrapped = VectorHonuIdentifier(make(), CNU(2, 2), NGD(), shared=False)
        out["identifier_us"].append(per_step(_env_loop(wrapped, actions), total, 3))
        out["numpy_nlms_us"].append(
            per_step(batched_nlms_loop(make(), actions, 2, 2, 0.5), total, 3)
        )
        out["bare_us"].append(per_step(_env_loop(make(), actions), total, 3))
    return out


def main() -> list[Row]:
    """Measure and print the table; return its rows."""
    rows = table()
    width = max(len(r[0]) for r in rows) + 2
    print(f"{'path':{width}s} {'ours':>10s} {'reference':>10s} {'ratio':>7s}  goal")
    for path, ours, ref, ratio, goal in rows:
        print(f"{path:{width}s} {ours:10.3g} {ref:10.3g} {ratio:7.2f}  {goal}")
    return rows


if __name__ == "__main__":
    main()
