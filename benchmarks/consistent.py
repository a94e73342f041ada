"""The mechanism (:class:`agents.MechanismHONU`, consistent by default) against its goals.

- :func:`noise_recipe`: output noise of 1 % or 5 % of ``std(y)`` on training and test,
  worst case over 2 data seeds x 5 noise realizations: the free run from the first 6
  noisy test samples (beside the documented true parameters run from the same samples: what
  the head allows), the 100-step prediction (scored after its start-up, where it is a
  prediction from measured outputs), the one-step prediction beside a linear ARX model's
  fitted to the same noisy record, divergences (10x the test's range) and non-finite
  runs apart, fit seconds.
- :func:`motor_rig`: the voltage-driven motor rig (``honu_gym/MotorPendulum-v0``,
  encoder quantization and noise): in-band and broadband free runs, one-step prediction.
- :func:`costs`: ``simulate``, ``predict(steps_ahead=100)`` and the online identifier
  against the plant stepping the same samples, side by side in one run (best of N).
"""

from __future__ import annotations

import copy
import time
from itertools import product
from typing import Any

import gymnasium
import numpy as np

import honu_gym
from agents import NGD, RLS, HonuIdentifier, MechanismHONU
from benchmarks.figures import draw
from benchmarks.metrics import free_run_score, nrmse
from benchmarks.scoring import plant_data, plant_dt
from honu_gym.recording import excitation_signal

# plant: (model options, fit options): the documented recipe per plant
RECIPES: dict[str, tuple[dict[str, Any], dict[str, Any]]] = {
    "pendulum": ({}, {}),
    "p_pendulum": ({"reference": True}, {}),  # the input is the P loop's reference angle
    # windows of 400 samples: fewer window starts to fit than 100 (at 5 % noise the
    # worst 100-step NRMSE 0.094 -> 0.046, at 1 % 0.015 -> 0.0089, fits no slower)
    "manipulator": ({}, {"sparsity": 0.01, "mode": "dynamic", "horizon": 400}),
}
MOTOR = {"coulomb": True, "actuator_lag": "fit", "offset": True}  # the motor rig's recipe


def arx_one_step(u, y, u_test, y_test, na: int = 4, nb: int = 4) -> np.ndarray:
    """One-step predictions of a linear ARX model fitted by least squares on ``u, y``.

    ``na`` output and ``nb`` input lags and a constant; NaN for the first ``max(na, nb)``.
    """
    u, y, u_test, y_test = (
        np.asarray(a, float).reshape(len(a), -1) for a in (u, y, u_test, y_test)
    )
    k0 = max(na, nb)

    def regressors(u, y):
        rows = [
            np.concatenate(
                [y[k - na + 1 : k + 1][::-1].ravel(), u[k - nb + 1 : k + 1][::-1].ravel(), [1.0]]
            )
            for k in range(k0 - 1, len(y) - 1)
        ]
        return np.array(rows)

    weights = np.linalg.lstsq(regressors(u, y), y[k0:], rcond=None)[0]
    out = np.full(y_test.shape, np.nan)
    out[k0:] = regressors(u_test, y_test) @ weights
    return out


def true_theta(plant: str, unit: MechanismHONU) -> np.ndarray:
    """The documented parameters in ``unit``'s terms (its torque unit: the input gain 1).

    The pendulum: ``J q'' + fd q' + m g l sin q = u``; the P-controlled one divides by
    kp = 2 (``u`` its reference); the arm: uniform rods, ``M11 = 5/12 + 1/4 cos q2``,
    ``M12 = 1/12 + 1/8 cos q2``, ``M22 = 1/12``, gravity ``-7.3575 cos q1 - 2.4525 cos(q1 + q2)``.
    """
    t = unit.terms
    theta = np.zeros(t.n_parameters)
    names = t.feature_names()[1]
    pot = t.slices["potential"].start
    if plant in ("pendulum", "p_pendulum"):
        p = honu_gym.PendulumParams()
        scale = 2.0 if plant == "p_pendulum" else 1.0
        theta[t.slices["inertia"]] = p.J / scale
        theta[pot + names.index("cos(q1)")] = -p.mgl / scale
        theta[t.slices["viscous"]] = p.fd / scale
        theta[t.slices["gain"]] = 1.0
    else:
        p = np.zeros((t.k, t.k))
        p[0, 0], p[0, 2], p[0, 3], p[2, 3], p[3, 3] = 5 / 12, 0.125, 1 / 12, 0.125, 1 / 12
        theta[t.slices["inertia"]] = t.vech(p + np.triu(p, 1).T)
        theta[pot + names.index("cos(q1)")] = -9.81 * 0.75
        theta[pot + names.index("cos(q1+q2)")] = -9.81 * 0.25
        theta[t.slices["viscous"]] = 0.1
        theta[t.slices["gain"]] = [1.0, 0.0]
    return theta


def _noisy(y: np.ndarray, noise: float, rng: np.random.Generator) -> np.ndarray:
    return y + noise * np.std(y, axis=0) * rng.normal(size=np.shape(y))


def recipe_run(
    plant: str,
    noise: float,
    seed: int = 0,
    noise_seed: int = 0,
    head: int = 6,
    n_train: int = 4000,
    n_test: int = 2000,
    excitation: str = "steps",
    figures: str | None = None,
) -> dict[str, Any]:
    """One draw of :func:`noise_recipe`: fit, then score against the clean test record."""
    model_options, fit_options = RECIPES[plant]
    (u, y), (u_test, y_test) = plant_data(plant, seed, n_train, n_test, excitation)
    rng = np.random.default_rng(seed + 7 + 1000 * noise_seed)
    y_noisy, seen = _noisy(y, noise, rng), _noisy(y_test, noise, rng)
    model = MechanismHONU(plant_dt(plant), **model_options)
    start = time.perf_counter()
    result = model.fit(u, y_noisy, **fit_options)
    fit_seconds = time.perf_counter() - start
    free = model.simulate(u_test, seen[:head])
    score = free_run_score(free, y_test, head)
    h100 = model.predict(u_test, seen, steps_ahead=100)
    one = model.predict(u_test, seen)
    arx = arx_one_step(u, y_noisy, u_test, seen)
    k0 = 4
    # the same free run with the true parameters: what the head of noisy samples allows
    truth = copy.deepcopy(model)
    truth.fixed = np.array([truth.terms.slices["gain"].start])
    truth.set_theta(true_theta(plant, truth))
    reference = free_run_score(truth.simulate(u_test, seen[:head]), y_test, head)
    out = {
        "free_run_nrmse": score.nrmse,
        "diverged_at": score.diverged_at,
        "free_run_finite": bool(np.all(np.isfinite(free))),
        "true_parameters_free_run_nrmse": reference.nrmse,
        "true_parameters_diverged_at": reference.diverged_at,
        "h100_nrmse": nrmse(h100, y_test, model.max_lag + 100).tolist(),
        "one_step_nrmse": nrmse(one, y_test, k0).tolist(),
        "arx_one_step_nrmse": nrmse(arx, y_test, k0).tolist(),
        "fit_seconds": fit_seconds,
        "fit_status": result.status,
        "equation": model.equation(),
    }
    if figures:
        t = np.arange(len(u_test)) * plant_dt(plant)
        panels = []
        columns = np.reshape(y_test, (len(y_test), -1)).shape[1]
        for j in range(columns):

            def col(a, j=j):
                return np.reshape(a, (len(a), -1))[:, j]

            panels.append(
                (
                    f"joint {j + 1}: free run from {head} noisy samples, and 100 steps ahead",
                    [
                        (t, col(y_test), "plant (clean)"),
                        (t, col(free), "free run"),
                        (
                            t[model.max_lag + 100 :],
                            col(h100)[model.max_lag + 100 :],
                            "100 steps ahead",
                        ),
                    ],
                    {"ylabel": "angle (rad)", "xlabel": "time (s)"},
                )
            )
        out["figure"] = str(
            draw(
                f"{figures}/consistent_{plant}_noise{noise:g}_seed{seed}_{noise_seed}.png",
                f"MechanismHONU on the {plant}, {noise:.0%} output noise (test record)",
                panels,
            )
        )
    return out


def noise_recipe(
    plant: str,
    noise: float,
    seeds: tuple[int, ...] = (0, 1),
    realizations: int = 5,
    head: int = 6,
    n_train: int = 4000,
    n_test: int = 2000,
    excitation: str = "steps",
    figures: str | None = None,
) -> dict[str, Any]:
    """Worst and median over every draw of :func:`recipe_run` (the worst one drawn)."""
    runs = []
    for seed, noise_seed in product(seeds, range(realizations)):
        r = recipe_run(plant, noise, seed, noise_seed, head, n_train, n_test, excitation)
        runs.append({"seed": seed, "noise_seed": noise_seed, **r})
    free = [max(r["free_run_nrmse"]) if r["free_run_nrmse"] else np.inf for r in runs]
    h100 = [max(r["h100_nrmse"]) for r in runs]
    ratio = [max(np.divide(r["one_step_nrmse"], r["arx_one_step_nrmse"])) for r in runs]
    worst = runs[int(np.argmax(h100))]
    out = {
        "recipe": f"MechanismHONU {RECIPES[plant]}",
        "worst_free_run_nrmse": float(np.max(free)),
        "median_free_run_nrmse": float(np.median(free)),
        "worst_h100_nrmse": float(np.max(h100)),
        "median_h100_nrmse": float(np.median(h100)),
        "worst_one_step_over_arx": float(np.max(ratio)),
        "worst_one_step_nrmse": float(max(max(r["one_step_nrmse"]) for r in runs)),
        "diverged": int(sum(r["diverged_at"] is not None for r in runs)),
        "not_finite": int(sum(not r["free_run_finite"] for r in runs)),
        "true_parameters_worst_free_run_nrmse": float(
            max(max(r["true_parameters_free_run_nrmse"] or [np.inf]) for r in runs)
        ),
        "true_parameters_diverged": int(
            sum(r["true_parameters_diverged_at"] is not None for r in runs)
        ),
        "max_fit_seconds": float(max(r["fit_seconds"] for r in runs)),
        "runs": [{k: v for k, v in r.items() if k != "equation"} for r in runs],
        "worst_equation": worst["equation"],
    }
    if figures:  # the worst draw, drawn
        again = recipe_run(
            plant,
            noise,
            worst["seed"],
            worst["noise_seed"],
            head,
            n_train,
            n_test,
            excitation,
            figures,
        )
        out["figure"] = again["figure"]
    return out


def _rms(a: np.ndarray, b: np.ndarray, start: int = 0) -> float:
    return float(np.sqrt(np.mean((np.ravel(a)[start:] - np.ravel(b)[start:]) ** 2)))


def motor_rig(
    seeds: tuple[int, ...] = (0, 1),
    realizations: int = 5,
    noise_std: float = 0.001,
    n_train: int = 4000,
    n_test: int = 2000,
    f_train: float = 1.5,
    f_wide: float = 4.0,
    head: int = 6,
    figures: str | None = None,
) -> dict[str, Any]:
    """The motor rig: multisine voltages, a test in their band and a broadband one.

    Training and in-band test to ``f_train`` Hz, the broadband test to ``f_wide`` Hz;
    encoder counts plus ``noise_std`` rad of noise. RMSE in rad against the true angle:
    the free runs from ``head`` measured samples, the one-step prediction (against the
    measurement, as on a real rig), and a linear ARX model's one-step prediction fitted to
    the same record.
    """
    env = "honu_gym/MotorPendulum-v0"
    low, high = np.array([-5.0]), np.array([5.0])
    runs = []
    for seed, real in product(seeds, range(realizations)):
        u = excitation_signal("multisine", n_train, low, high, 0.025, seed, f_train)
        u_in = excitation_signal("multisine", n_test, low, high, 0.025, seed + 100, f_train)
        u_wide = excitation_signal("multisine", n_test, low, high, 0.025, seed + 200, f_wide)
        rec = honu_gym.record(env, u, seed=1000 * real + seed, noise_std=noise_std)
        inband = honu_gym.record(env, u_in, seed=1000 * real + seed + 1, noise_std=noise_std)
        wide = honu_gym.record(env, u_wide, seed=1000 * real + seed + 2, noise_std=noise_std)
        model = MechanismHONU(0.025, **MOTOR)
        start = time.perf_counter()
        result = model.fit(rec.u, rec.y, mode="dynamic")
        seconds = time.perf_counter() - start
        free_in = model.simulate(inband.u, inband.y[:head])
        free_wide = model.simulate(wide.u, wide.y[:head])
        one = model.predict(inband.u, inband.y)
        arx = arx_one_step(rec.u, rec.y, inband.u, inband.y)
        runs.append(
            {
                "seed": seed,
                "noise_seed": real,
                "inband_free_run_rad": _rms(free_in, inband.state[:, 0], head),
                "broadband_free_run_rad": _rms(free_wide, wide.state[:, 0], head),
                "broadband_diverged": bool(not np.all(np.isfinite(free_wide))),
                "one_step_rad": _rms(one, inband.y, 4),
                "arx_one_step_rad": _rms(arx, inband.y, 4),
                "fit_seconds": seconds,
                "fit_status": result.status,
            }
        )
        if figures and seed == seeds[0] and real == 0:
            t = np.arange(n_test) * 0.025
            runs[-1]["figure"] = str(
                draw(
                    f"{figures}/consistent_motor_rig.png",
                    "MechanismHONU on the motor rig: free runs from 6 measured samples",
                    [
                        (
                            f"in band (to {f_train:g} Hz)",
                            [(t, inband.state[:, 0], "plant (true angle)"), (t, free_in, "model")],
                            {"ylabel": "angle (rad)", "xlabel": "time (s)"},
                        ),
                        (
                            f"broadband (to {f_wide:g} Hz)",
                            [(t, wide.state[:, 0], "plant (true angle)"), (t, free_wide, "model")],
                            {"ylabel": "angle (rad)", "xlabel": "time (s)"},
                        ),
                    ],
                )
            )
            runs[-1]["equation"] = model.equation()
    keys = ("inband_free_run_rad", "broadband_free_run_rad", "one_step_rad", "arx_one_step_rad")
    out = {f"worst_{k}": float(max(r[k] for r in runs)) for k in keys}
    out["best_arx_one_step_rad"] = float(min(r["arx_one_step_rad"] for r in runs))
    out["broadband_diverged"] = int(sum(r["broadband_diverged"] for r in runs))
    out["max_fit_seconds"] = float(max(r["fit_seconds"] for r in runs))
    out["runs"] = runs
    return out


def _best_time(fn, repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def costs(n_samples: int = 2000, repeats: int = 5) -> dict[str, Any]:
    """Ratios to the plant stepping the same samples (best of ``repeats``, interleaved).

    ``simulate`` and ``predict(steps_ahead=100)`` of a fitted model over ``n_samples``,
    and one ``HonuIdentifier`` step (RLS, NGD, none) against one plant step.
    """
    out: dict[str, Any] = {}
    for plant, env_id, kw, options in (
        ("pendulum", "honu_gym/TorsionalPendulum-v0", {}, {}),
        ("manipulator", "honu_gym/PlanarManipulator-v0", {"drive": "joint1"}, {"sparsity": 0.01}),
    ):
        rec = honu_gym.record(env_id, "steps", 3000, seed=0, amplitude=0.3, **kw)
        test = honu_gym.record(env_id, "steps", n_samples, seed=1, amplitude=0.3, **kw)
        model = MechanismHONU(rec.dt)
        model.fit(rec.u, rec.y, **options)
        env = gymnasium.make(env_id, max_episode_steps=None, **kw)

        def step_plant(env=env, u=test.u):
            env.reset(seed=0)
            for k in range(len(u)):
                env.step(u[k])

        wrapped = {
            name: HonuIdentifier(gymnasium.make(env_id, max_episode_steps=None, **kw), model, lrn)
            for name, lrn in (("none", None), ("NGD", NGD(mu=0.1)), ("RLS", RLS(lam=0.999)))
        }

        def step_identifier(env, u=test.u[:500]):
            env.reset(seed=0)
            for k in range(len(u)):
                env.step(u[k])

        def simulate(model=model, test=test):
            model.simulate(test.u, test.y[:6])

        def predict(model=model, test=test):
            model.predict(test.u, test.y, steps_ahead=100)

        paths = {"plant": step_plant, "simulate": simulate, "predict100": predict}
        for name, env_w in wrapped.items():
            paths[name] = lambda e=env_w: step_identifier(e)
        simulate(), predict()  # compiled before timing
        timings = {k: np.inf for k in paths}
        for _ in range(repeats):  # interleaved: every path sees the same machine
            for name, fn in paths.items():
                timings[name] = min(timings[name], _best_time(fn, 1))
        plant_step = timings["plant"] / n_samples
        out[f"{plant}_plant_step_us"] = plant_step * 1e6
        out[f"{plant}_simulate_s"] = timings["simulate"]
        out[f"{plant}_simulate_over_plant"] = timings["simulate"] / timings["plant"]
        out[f"{plant}_predict100_s"] = timings["predict100"]
        out[f"{plant}_predict100_over_plant"] = timings["predict100"] / timings["plant"]
        for name in wrapped:
            out[f"{plant}_identifier_{name}_over_plant_step"] = timings[name] / 500 / plant_step
    return out


def pd_controlled_arm(
    seed: int, n_samples: int, noise: float = 0.01, kp=(30.0, 15.0), kd=(3.0, 1.5)
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """The arm (both joints driven) under a PD position controller with smooth references.

    References: multisines to 0.5 Hz of +-2.4 rad (RMS 0.8 rad) per joint; the controller
    ``tau = kp (r - q_m) - kd (q_m - q_m,prev) / dt`` (clipped to +-10 N m) sees the angles
    ``q_m`` with noise of ``noise`` times their spread, as a position-controlled robot's
    torques are its controller's. Returns the torques, the measured and the true angles,
    and dt.
    """
    env = gymnasium.make("honu_gym/PlanarManipulator-v0", max_episode_steps=None)
    dt = float(env.unwrapped.plant.dt)
    span = np.array([2.4, 2.4])
    ref = excitation_signal("multisine", n_samples, -span, span, dt, seed, 0.5)
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(seed + 99)
    sigma = noise * 0.8  # about 1 % of the angles' spread (the references' RMS)
    measured, truth, torques = [obs + sigma * rng.normal(size=2)], [info["state"][:2]], []
    previous = measured[0]
    for k in range(n_samples - 1):
        velocity = (measured[-1] - previous) / dt
        tau = np.clip(np.array(kp) * (ref[k] - measured[-1]) - np.array(kd) * velocity, -10, 10)
        obs, _, _, _, info = env.step(tau)
        torques.append(tau)
        previous = measured[-1]
        measured.append(obs + sigma * rng.normal(size=2))
        truth.append(info["state"][:2])
    torques.append(torques[-1])
    return np.array(torques), np.array(measured), np.array(truth), dt


def closed_loop_arm(
    seeds: tuple[int, ...] = (0, 1), noise: float = 0.01, n_train: int = 4000, n_test: int = 2000
) -> dict[str, Any]:
    """Torque -> angle models of the PD-controlled arm: the free runs' per-joint RMSE (deg).

    The consistent mechanism (sparse weak form, static and refined) against a subspace
    model (:mod:`benchmarks.subspace`: the stable order that runs best on the last
    quarter of the training record, refitted on all of it while that stays stable), each
    run from 20 measured samples of another reference trajectory.
    """
    from benchmarks import subspace

    head, runs = 20, []
    for seed in seeds:
        u, y, _, dt = pd_controlled_arm(seed, n_train, noise)
        u_test, y_test, q_test, _ = pd_controlled_arm(seed + 50, n_test, noise)
        order, peer = subspace.best_model(u, y)
        linear = subspace.simulate(peer, u_test, y_test[:head])
        row = {
            "seed": seed,
            "subspace_order": order,
            "subspace_deg": np.degrees(_joint_rms(linear, q_test, head)).tolist(),
        }
        for name, options in (("static", {}), ("dynamic", {"mode": "dynamic"})):
            model = MechanismHONU(dt)
            result = model.fit(u, y, sparsity=0.01, **options)
            run = model.simulate(u_test, y_test[:head])
            row[f"lagrangian_{name}_deg"] = np.degrees(_joint_rms(run, q_test, head)).tolist()
            row[f"lagrangian_{name}_status"] = result.status
        runs.append(row)
    ratio = [np.mean(r["lagrangian_dynamic_deg"]) / np.mean(r["subspace_deg"]) for r in runs]
    return {
        "worst_lagrangian_dynamic_deg": float(max(max(r["lagrangian_dynamic_deg"]) for r in runs)),
        "worst_lagrangian_static_deg": float(max(max(r["lagrangian_static_deg"]) for r in runs)),
        "best_subspace_deg": float(min(np.mean(r["subspace_deg"]) for r in runs)),
        "worst_ratio_to_subspace": float(max(ratio)),
        "diverged": int(
            sum(not np.all(np.isfinite(r[k])) for r in runs for k in r if k.endswith("_deg"))
        ),
        "runs": runs,
    }


def _joint_rms(run: np.ndarray, truth: np.ndarray, start: int) -> np.ndarray:
    return np.sqrt(np.mean((run[start:] - truth[start:]) ** 2, axis=0))
