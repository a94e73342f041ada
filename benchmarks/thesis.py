"""The thesis's experiments (docs/equations.md section 6), each reproduced with its claim checked.

Every experiment returns a record: what the thesis claims, the figures measured here and
whether the claim holds, judged from the measured numbers only by the clauses of
:data:`benchmarks.thesis_verdicts.VERDICTS`.
``size="reduced"`` shortens the records for tests; ``"full"`` is the benchmark.

Run: ``python -m benchmarks.thesis [--out DIR] [--size full|reduced]``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from agents import (
    CNU,
    CVHONU,
    ECVHONU,
    HONU,
    LNU,
    NGD,
    RLS,
    Adam,
    ConjugateGradient,
    MechanismHONU,
    SinusoidalHONU,
    as_complex,
)
from agents import LevenbergMarquardt as LM
from benchmarks.figures import draw, loss_panel, weights_panel, ylim_of
from benchmarks.metrics import free_run_score, nrmse
from benchmarks.plants import record, steps
from benchmarks.thesis_verdicts import verdict

SIZES = {"full": 1.0, "reduced": 0.25}


def _n(size: str, n: int) -> int:
    if size not in SIZES:
        raise ValueError(f"size must be one of {sorted(SIZES)}, got {size!r}")
    return max(200, int(n * SIZES[size]))


def settle_sample(errors: np.ndarray, threshold: float, window: int = 50) -> int | None:
    """First sample from which every moving-RMS window of ``errors`` is below ``threshold``."""
    e2 = np.abs(np.asarray(errors).ravel()) ** 2
    if e2.size < window:
        return None
    rms = np.sqrt(np.convolve(e2, np.ones(window) / window, mode="valid"))
    above = np.flatnonzero(rms >= threshold)  # rms[i] covers samples i .. i + window - 1
    if above.size == 0:
        return 0
    first_clean = int(above[-1]) + 1
    return first_clean if first_clean < rms.size else None


def _free(unit: HONU, u: np.ndarray, y: np.ndarray, sim: np.ndarray | None = None):
    """Free-run score of ``unit`` on (u, y); ``sim`` passes its free run computed before."""
    sim = unit.simulate(u, y[: unit.max_lag]) if sim is None else sim
    score = free_run_score(sim, y, unit.max_lag)
    return {"free_run_nrmse": score.nrmse, "diverged_at": score.diverged_at}


# -- shared steps of the experiments -----------------------------------------------------


def small_start(unit: HONU, u: np.ndarray, y: np.ndarray, seed: int = 0, scale: float = 1e-3):
    """Small random weights for ``unit``, as the thesis starts its dynamic units.

    One static L-M epoch sets the channels and the normalization from the data; its
    weights are then replaced by ``scale`` times standard normal draws, so a dynamic fit
    from here learns everything (``init="current"``).
    """
    unit.fit(u, y, learner=LM(max_epochs=1, progress=False))
    rng = np.random.default_rng(seed)
    w = scale * rng.normal(size=unit.weights.shape)
    if np.iscomplexobj(unit.weights):
        w = w + 1j * scale * rng.normal(size=unit.weights.shape)
    unit.weights = w
    return unit


def dynamic_from_small_starts(make, u, y, epochs: int, starts: int = 3):
    """The best of ``starts`` dynamic L-M fits, each from other small random weights.

    From small weights the free-run loss has local minima (the pendulum's dynamic CNU
    ends at a loss of 0.02 from two of three starts, at 3e-11 from the third), so a
    practitioner restarts; the record keeps every start's final loss.
    Returns ``(unit, result, losses)``.
    """
    best, losses = None, []
    for seed in range(starts):
        unit = small_start(make(), u, y, seed=seed)
        result = unit.fit(u, y, mode="dynamic", learner=LM(max_epochs=epochs), init="current")
        losses.append(float(result.loss[-1]))
        if best is None or losses[-1] < best[1].loss[-1]:
            best = (unit, result)
    return best[0], best[1], losses


def _trained(result) -> dict[str, Any]:
    """Loss before and after the fit: the verdicts ask that it fell (``loss_ratio``)."""
    first, last = float(result.loss[0]), float(result.loss[-1])
    return {"loss_start": first, "loss_end": last, "loss_ratio": last / max(first, 1e-300)}


def _diverged_at(sim: np.ndarray, y: np.ndarray, start: int) -> int | None:
    """Where a run leaves 10x the measured signal's peak deviation (as the scores judge)."""
    return free_run_score(np.real(sim), np.real(y), start).diverged_at


def _cut(sim, y, start: int, name: str) -> tuple[np.ndarray, str]:
    """``sim`` up to where it diverges (NaN after), and the note saying where ('' if not)."""
    shown = np.array(sim, dtype=complex if np.iscomplexobj(sim) else float)
    at = _diverged_at(shown, y, start)
    if at is None:
        return shown, ""
    shown[at:] = np.nan
    return shown, f"{name}: diverges at sample {at}"


def _test_panels(title, y, runs, start, ylabel):
    """A test panel (plant solid, models dashed) and its error panel, side by side.

    A run that diverges is cut where it does and the sample is written on both panels;
    the error panel's scale follows the runs that stay.
    """
    curves, errors, notes, finite = [(None, y, "plant")], [], [], []
    for name, sim in runs:
        shown, note = _cut(sim, y, start, name)
        if note:
            notes.append(note)
        else:
            finite.append(np.max(np.abs(np.real(shown - y)[start:])))
        curves.append((None, shown, name))
        errors.append((None, shown - y, f"{name} - plant"))
    note = "; ".join(notes)
    error_options = {"ylabel": ylabel, "note": note, "xlim": (0, len(y))}
    if finite:
        bound = 1.2 * max(finite) + 1e-300
        error_options["ylim"] = (-bound, bound)
    return [
        (title, curves, {"ylim": ylim_of(y), "ylabel": ylabel, "note": note}),
        (f"{title}: error", errors, error_options),
    ]


# -- experiments ---------------------------------------------------------------------------

# fig 9-12: the step sizes swept (the thesis gives none; the defaults lie inside)
NGD_STEPS = (0.05, 0.1, 0.3, 0.5, 1.0, 1.5)
ADAM_STEPS = (0.001, 0.003, 0.01, 0.03, 0.1)


def second_order_online(size: str = "full", figures: str | None = None) -> dict[str, Any]:
    """Fig 9-12: a dynamic LNU (ny = nu = 6) adapting online on eq 49, NGD against Adam.

    A sweep of each learner's step size (NGD's mu, Adam's alpha): one online pass from
    zero weights each; the settling sample (the moving RMS of the a-priori error stays
    below 5 % of std(y)) and the frozen unit's free run on new steps. The verdict reads
    the best setting of each.
    """
    n = _n(size, 4000)
    u, u_test = steps(0, n, -1, 1, (10, 40)), steps(1, 800, -1, 1, (10, 40))
    y, y_test = record("honu_gym/SecondOrder-v0", u), record("honu_gym/SecondOrder-v0", u_test)
    threshold = 0.05 * float(np.std(y))
    out: dict[str, Any] = {"threshold": threshold, "sweep": {}}
    best: dict[str, Any] = {}
    for name, make, key, values in (
        ("NGD", lambda v: NGD(mu=v), "mu", NGD_STEPS),
        ("Adam", lambda v: Adam(alpha=v), "alpha", ADAM_STEPS),
    ):
        runs = []
        for value in values:
            unit = LNU(ny=6, nu=6)
            result = unit.fit(u, y, learner=make(value), mode="dynamic")
            with np.errstate(all="ignore"):
                sim = unit.simulate(u_test, y_test[: unit.max_lag])
            runs.append(
                {
                    key: value,
                    "settle_sample": settle_sample(result.errors, threshold),
                    "test": _free(unit, u_test, y_test, sim),
                    "errors": result.errors[:, 0],
                    "sim": sim,
                }
            )
        settled = [r for r in runs if r["settle_sample"] is not None]
        pick = min(settled, key=lambda r: r["settle_sample"]) if settled else runs[0]
        best[name] = pick
        out[name] = {k: pick[k] for k in (key, "settle_sample", "test")}
        out["sweep"][name] = {
            key: list(values),
            "settle_sample": [r["settle_sample"] for r in runs],
        }
    if figures:
        sweep = out["sweep"]
        settle = lambda v: np.array([np.nan if s is None else s for s in v], float)  # noqa: E731
        draw(
            Path(figures) / "thesis_fig09-12_second_order.png",
            "eq 49: a dynamic LNU(6, 6) adapting online, NGD against Adam",
            [
                (
                    "training data (fig 9)",
                    [(None, u, "input u"), (None, y, "plant output y")],
                    {"ylabel": "signal"},
                ),
                (
                    "step-size sweep: the settling sample (a gap: never settles)",
                    [
                        (
                            np.array(sweep["NGD"]["mu"]),
                            settle(sweep["NGD"]["settle_sample"]),
                            "NGD, mu",
                        ),
                        (
                            np.array(sweep["Adam"]["alpha"]),
                            settle(sweep["Adam"]["settle_sample"]),
                            "Adam, alpha",
                        ),
                    ],
                    {"xlabel": "step size (log)", "ylabel": "settling sample", "logx": True},
                ),
                (
                    "a-priori error of the best settings (fig 10-11)",
                    [
                        (None, best[k]["errors"], f"{k}, {out[k].get('mu', out[k].get('alpha'))}")
                        for k in ("NGD", "Adam")
                    ],
                    {"log": True, "ylabel": "|a-priori error|"},
                ),
                *_test_panels(
                    "frozen units on new steps (fig 12)",
                    y_test,
                    [(f"{k} LNU", best[k]["sim"]) for k in ("NGD", "Adam")],
                    6,
                    "y",
                ),
            ],
            columns=2,
        )
    return out


def p_controlled_pendulum(size: str = "full", figures: str | None = None) -> dict[str, Any]:
    """Fig 13-15: a dynamic CNU (ny = 6, nu = 4) by L-M on the P-controlled pendulum.

    From small random weights (as the thesis), 20 L-M epochs on the free-run error; the
    best of three starts (:func:`dynamic_from_small_starts`).
    """
    n = _n(size, 3000)
    u, u_test = steps(2, n, -1.0, 1.0, (20, 60)), steps(3, 1500, -1.0, 1.0, (20, 60))
    plant = "honu_gym/PControlledPendulum-v0"
    y, y_test = record(plant, u), record(plant, u_test)
    unit, result, losses = dynamic_from_small_starts(
        lambda: CNU(ny=6, nu=4, normalize=True), u, y, epochs=20
    )
    with np.errstate(all="ignore"):
        sim = unit.simulate(u_test, y_test[: unit.max_lag])
    if figures:
        draw(
            Path(figures) / "thesis_fig13-15_p_controlled.png",
            "P-controlled pendulum: a dynamic CNU(6, 4) by L-M from small random weights",
            [
                (
                    "training data (fig 13)",
                    [(None, u, "reference theta_d"), (None, y, "plant angle theta")],
                    {"ylabel": "angle (rad)"},
                ),
                weights_panel(result, title="weights per epoch (fig 14)"),
                *_test_panels("free run on new steps (fig 15)", y_test, [("CNU", sim)], 6, "rad"),
            ],
            columns=2,
        )
    return {
        "test": _free(unit, u_test, y_test, sim),
        "training": _trained(result),
        "start_losses": losses,
        "seconds": result.seconds,
        "epochs": result.n_epochs,
    }


def torsional_pendulum(size: str = "full", figures: str | None = None) -> dict[str, Any]:
    """Fig 16-19: CNU (ny = 6, nu = 4) by L-M on the pendulum, dynamic and static.

    Training on steps of +-2 N m; the dynamic CNU from small random weights (50 L-M
    epochs on the free-run error, the best of three starts: the thesis gives no epoch
    count, and 20 do not converge from any start here), the static one by L-M on the
    one-step error. Tests:
    small steps (+-1 N m, inside the training range) and large ones (+-2.5 N m).
    """
    n = _n(size, 4000)
    u = steps(4, n, -2.0, 2.0, (20, 60))
    u_small, u_large = steps(10, 2000, -1.0, 1.0, (20, 60)), steps(5, 2000, -2.5, 2.5, (20, 60))
    plant = "honu_gym/TorsionalPendulum-v0"
    y, y_small, y_large = record(plant, u), record(plant, u_small), record(plant, u_large)
    static = CNU(ny=6, nu=4)
    static.fit(u, y)
    dynamic, dyn, losses = dynamic_from_small_starts(
        lambda: CNU(ny=6, nu=4, normalize=True), u, y, epochs=50
    )
    # beyond the thesis: a unit periodic in the angle, one least-squares solve
    angle = SinusoidalHONU(3, 3, 3, angle_outputs=True)
    angle.fit(u, y)
    mechanism = MechanismHONU(
        0.05, structure="free", mass_degree=0, gravity_degree=1, velocity_trig_degree=0
    )
    mechanism.fit(u, y)
    with np.errstate(all="ignore"):
        sims = {
            "small": dynamic.simulate(u_small, y_small[:6]),
            "large": dynamic.simulate(u_large, y_large[:6]),
        }
        angle_sim = angle.simulate(u_large, y_large[: angle.max_lag])
    one_step = static.predict(u_large, y_large)
    if figures:
        draw(
            Path(figures) / "thesis_fig16-19_pendulum.png",
            "torsional pendulum: CNU(6, 4), dynamic (from small random weights) and static",
            [
                (
                    "training data (fig 16)",
                    [(None, u, "torque (N m)"), (None, y, "plant angle (rad)")],
                    {"ylabel": "N m, rad"},
                ),
                weights_panel(dyn, title="dynamic CNU weights per epoch (fig 17)"),
                *_test_panels(
                    "dynamic CNU, free run, small steps +-1 N m",
                    y_small,
                    [("CNU", sims["small"])],
                    6,
                    "rad",
                ),
                *_test_panels(
                    "dynamic CNU, free run, large steps +-2.5 N m (fig 18)",
                    y_large,
                    [("CNU", sims["large"])],
                    6,
                    "rad",
                ),
                *_test_panels(
                    "static CNU, one step ahead, large steps (fig 19)",
                    y_large,
                    [("CNU one-step", one_step)],
                    6,
                    "rad",
                ),
                *_test_panels(
                    "beyond the thesis: ANG-CNU(3, 3), free run, large steps",
                    y_large,
                    [("ANG-CNU", angle_sim)],
                    6,
                    "rad",
                ),
            ],
            columns=2,
        )
    return {
        "static_one_step_nrmse": float(nrmse(one_step, y_large, 6)[0]),
        "static_one_step_nrmse_small": float(
            nrmse(static.predict(u_small, y_small), y_small, 6)[0]
        ),
        "dynamic_free_run_small": _free(dynamic, u_small, y_small, sims["small"]),
        "dynamic_free_run": _free(dynamic, u_large, y_large, sims["large"]),
        "dynamic_training": _trained(dyn),
        "dynamic_start_losses": losses,
        "dynamic_seconds": dyn.seconds,
        "angle_unit_free_run": _free(angle, u_large, y_large, angle_sim),
        "mechanism_free_run": _free(mechanism, u_large, y_large),
    }


def _joint_units(kind: str, u: np.ndarray, y: np.ndarray):
    """The thesis's two CNUs (eq 63-66) trained by ``kind``: "static" or "dynamic".

    Joint 1: ``q1`` from its 6 lags and 4 lags of the torque; joint 2: ``q2`` from its 6
    lags and the current ``q1`` and torque (two inputs, one lag each).
    """
    units = [CNU(ny=6, nu=4, normalize=True), CNU(ny=6, nu=1, normalize=True)]
    data = [(u, y[:, 0]), (np.column_stack([y[:, 0], u]), y[:, 1])]
    results = []
    for unit, (ui, yi) in zip(units, data, strict=True):
        if kind == "static":  # "L-M starts the learning for several epochs, then CG"
            learners = [LM(max_epochs=2), ConjugateGradient(max_epochs=100)]
            results.append(unit.fit(ui, yi, learner=learners))
        else:
            shape = (unit.ny, unit.nu)
            units[len(results)], result, _ = dynamic_from_small_starts(
                lambda shape=shape: CNU(*shape, normalize=True), ui, yi, epochs=20
            )
            results.append(result)
    return units, results


def _joint_runs(units, u: np.ndarray, y: np.ndarray) -> dict[str, Any]:
    """Free runs and one-step predictions of both joints' units on one test."""
    inputs = [u, np.column_stack([y[:, 0], u])]  # joint 2 reads the measured q1
    out: dict[str, Any] = {"free": [], "one_step": [], "scores": []}
    for j, (unit, ui) in enumerate(zip(units, inputs, strict=True)):
        with np.errstate(all="ignore"):
            sim = unit.simulate(ui, y[:6, j])
        out["free"].append(sim)
        out["one_step"].append(unit.predict(ui, y[:, j]))
        out["scores"].append(_free(unit, ui, y[:, j], sim))
    out["one_step_nrmse"] = [float(nrmse(p, y[:, j], 6)[0]) for j, p in enumerate(out["one_step"])]
    return out


def manipulator(size: str = "full", figures: str | None = None) -> dict[str, Any]:
    """Fig 20-24: the 2-DOF arm, joint 1 driven; a CNU per joint (eq 63-66).

    Trained on steps of +-3 N m, tested on small (+-1.5) and large (+-4) steps. The
    units as the thesis trains them (L-M for 2 epochs, then CG) run one step ahead
    (fig 24) and free (fig 23, the "dynamic HONUs"); a second pair is trained on the
    free-run error from small random weights (20 L-M epochs). Joint 2's unit reads the
    measured q1 in every test.
    """
    n = _n(size, 3000)
    u = steps(6, n, -3.0, 3.0, (20, 60))
    tests = {
        "small": steps(11, 1500, -1.5, 1.5, (20, 60)),
        "large": steps(7, 1500, -4.0, 4.0, (20, 60)),
    }
    plant, kwargs = "honu_gym/PlanarManipulator-v0", {"drive": "joint1"}
    y = record(plant, u, **kwargs)
    ys = {k: record(plant, v, **kwargs) for k, v in tests.items()}
    static, static_results = _joint_units("static", u, y)
    dynamic, dynamic_results = _joint_units("dynamic", u, y)
    runs = {
        (kind, level): _joint_runs(units, tests[level], ys[level])
        for kind, units in (("static", static), ("dynamic", dynamic))
        for level in tests
    }
    # beyond the thesis: the arm's inverse dynamics as HONUs, run free on the larger torques
    mechanism = MechanismHONU(0.01, structure="free")
    mechanism.fit(u, y)
    mech_sim = mechanism.simulate(tests["large"], ys["large"][:2])
    if figures:
        panels = [
            (
                "training data (fig 20)",
                [
                    (None, u, "torque tau1 (N m)"),
                    (None, y[:, 0], "plant q1"),
                    (None, y[:, 1], "plant q2"),
                ],
                {"ylabel": "N m, rad"},
            ),
            weights_panel(static_results[0], title="joint-1 CNU weights, L-M then CG (fig 21)"),
            weights_panel(static_results[1], title="joint-2 CNU weights, L-M then CG (fig 22)"),
            weights_panel(dynamic_results[0], title="joint-1 CNU weights, dynamic L-M"),
        ]
        for level, label in (("small", "+-1.5 N m"), ("large", "+-4 N m (fig 23)")):
            for j in (0, 1):
                measured = ys[level][:, j]
                cut = [
                    _cut(runs[(kind, level)]["free"][j], measured, 6, name)
                    for kind, name in (("static", "L-M+CG unit"), ("dynamic", "dynamic-trained"))
                ]
                notes = "; ".join(note for _, note in cut if note)
                panels.append(
                    (
                        f"q{j + 1} free run, {label}",
                        [(None, measured, f"plant q{j + 1}")]
                        + [
                            (None, shown, name)
                            for (shown, _), name in zip(
                                cut, ("L-M+CG unit", "dynamic-trained"), strict=True
                            )
                        ],
                        {"ylim": ylim_of(measured), "ylabel": "rad", "note": notes},
                    )
                )
        for j in (0, 1):
            panels += _test_panels(
                f"q{j + 1} one step ahead, +-4 N m (fig 24)",
                ys["large"][:, j],
                [("L-M+CG unit", runs[("static", "large")]["one_step"][j])],
                6,
                "rad",
            )
        panels.append(
            (
                "beyond the thesis: mechanism HONU, free run, +-4 N m",
                [
                    (None, ys["large"][:, 0], "plant q1"),
                    (None, mech_sim[:, 0], "q1 mechanism"),
                    (None, ys["large"][:, 1], "plant q2"),
                    (None, mech_sim[:, 1], "q2 mechanism"),
                ],
                # the legend in a row above the signals: it covered q1's peak
                {
                    "ylabel": "rad",
                    "legend": "upper center",
                    "legend_columns": 4,
                    "ylim": ylim_of(ys["large"], margin=0.05, above=0.5),
                },
            )
        )
        draw(
            Path(figures) / "thesis_fig20-24_manipulator.png",
            "2-DOF manipulator, joint 1 driven: a CNU per joint (eq 63-66)",
            panels,
            columns=2,
        )
    out: dict[str, Any] = {
        "learners": [r.learners for r in static_results],
        "static_training": [_trained(r) for r in static_results],
        "dynamic_training": [_trained(r) for r in dynamic_results],
        "mechanism_free_run": _free(mechanism, tests["large"], ys["large"], mech_sim),
    }
    for (kind, level), run_ in runs.items():
        out[f"{kind}_{level}_one_step_nrmse"] = run_["one_step_nrmse"]
        out[f"{kind}_{level}_free_run"] = run_["scores"]
    return out


def impedance(size: str = "full", figures: str | None = None) -> dict[str, Any]:
    """Fig 25-27: a dynamic CV-HONU (r = 1, ny = nu = 2) on temperature steps.

    L-M on the free-run error from small random complex weights, and RLS online (one
    pass, one-step regressors) from zero weights.
    """
    n = _n(size, 6000)
    u, u_test = steps(8, n, 0, 100, (200, 600)), steps(9, 3000, 0, 100, (150, 500))
    z = as_complex(record("honu_gym/Impedance-v0", u))
    z_test = as_complex(record("honu_gym/Impedance-v0", u_test))
    out: dict[str, Any] = {}
    sims, learning = {}, []
    for name in ("L-M dynamic", "RLS online"):
        unit = CVHONU(order=1, ny=2, nu=2, normalize=True)
        if name == "L-M dynamic":
            small_start(unit, u, z)
            result = unit.fit(u, z, mode="dynamic", learner=LM(max_epochs=50), init="current")
            learning.append(
                (
                    "L-M dynamic: loss per epoch (fig 26)",
                    [(None, result.loss, "free-run MSE")],
                    {"log": True, "xlabel": "epoch", "ylabel": "mean squared error"},
                )
            )
        else:
            result = unit.fit(u, z, learner=RLS(delta=1e-6), mode="static", epochs=1)
            learning.append(
                (
                    "RLS online: a-priori error per sample (fig 26)",
                    [(None, np.abs(result.errors[:, 0]), "|a-priori error|")],
                    {"log": True, "ylabel": "|error| (normalized)"},
                )
            )
        z_sim = unit.simulate(u_test, z_test[: unit.max_lag])
        sims[name] = z_sim
        out[name] = {
            "free_run_nrmse_real": float(nrmse(z_sim.real, z_test.real, 2)[0]),
            "free_run_nrmse_imag": float(nrmse(z_sim.imag, z_test.imag, 2)[0]),
            "training": _trained(result),
            "seconds": result.seconds,
        }
    if figures:
        panels = [
            ("training data (fig 25): temperature", [(None, u, "T (C)")], {"ylabel": "C"}),
            (
                "training data (fig 25): impedance",
                [(None, z.real, "plant Re z"), (None, z.imag, "plant Im z")],
                {"ylabel": "ohm"},
            ),
            *learning,
        ]
        for part, f in (("Re z", np.real), ("Im z", np.imag)):
            panels += _test_panels(
                f"{part} on new steps (fig 27)",
                f(z_test),
                [(name, f(sim)) for name, sim in sims.items()],
                2,
                "ohm",
            )
        draw(
            Path(figures) / "thesis_fig25-27_impedance.png",
            "temperature-dependent impedance: a dynamic CV-HONU (r = 1, ny = nu = 2)",
            panels,
            columns=2,
        )
    return out


def table1(size: str = "full", figures: str | None = None) -> dict[str, Any]:
    """Table 1: static HONU r = 1 against static ECV-HONU r = 1 by L-M on the pendulum.

    ``persistence_mean_abs_error``: the predictor ``y_{k+1} = y_k``, the bar a trained
    one-step predictor must clear.
    """
    n = _n(size, 4000)
    u, u_test = steps(4, n, -2.0, 2.0, (20, 60)), steps(5, 2000, -2.5, 2.5, (20, 60))
    plant = "honu_gym/TorsionalPendulum-v0"
    y, y_test = record(plant, u), record(plant, u_test)
    out: dict[str, Any] = {
        "persistence_mean_abs_error": float(np.mean(np.abs(np.diff(y_test)[5:]))),
    }
    results, preds = {}, []
    for name, unit in (("HONU r=1", HONU(1, 6, 4)), ("ECV-HONU r=1", ECVHONU(1, 6, 4))):
        start = time.perf_counter()
        result = unit.fit(u, y, learner=LM())  # the thesis's learner
        seconds = time.perf_counter() - start
        results[name] = result
        pred = np.real(unit.predict(u_test, y_test))
        preds.append((name, pred))
        err = np.abs(pred - y_test)[6:]
        out[name] = {
            "mean_abs_error": float(np.mean(err)),
            "std_abs_error": float(np.std(err)),
            "seconds": seconds,
            "epochs": result.n_epochs,
        }
    if figures:
        draw(
            Path(figures) / "thesis_fig28-30_table1.png",
            "torsional pendulum: static HONU against static ECV-HONU (r = 1), L-M",
            [
                weights_panel(
                    results["ECV-HONU r=1"], title="ECV-HONU weights per epoch (fig 28), real parts"
                ),
                loss_panel(results, title="convergence (fig 30)"),
                *_test_panels("one step ahead on new steps (fig 29)", y_test, preds, 6, "rad"),
            ],
            columns=2,
        )
    return out


EXPERIMENTS: dict[str, Callable[[str, str | None], dict]] = {
    "second_order_online": second_order_online,
    "p_controlled_pendulum": p_controlled_pendulum,
    "torsional_pendulum": torsional_pendulum,
    "manipulator": manipulator,
    "impedance": impedance,
    "table1": table1,
}


def run_one(name: str, size: str = "full", figures: str | None = None) -> dict[str, Any]:
    """One experiment's verdict record (the ``thesis`` suite's task); PNGs into ``figures``."""
    if name not in EXPERIMENTS:
        raise ValueError(f"experiment must be one of {sorted(EXPERIMENTS)}, got {name!r}")
    record = verdict(name, EXPERIMENTS[name](size, figures))
    record["size"] = size  # a reduced run is a check, not the thesis verdict
    return record


def run(
    names: list[str] | None = None, size: str = "full", figures: str | None = None
) -> list[dict[str, Any]]:
    """Run experiments (all by default); return their records."""
    records = []
    for name in names or list(EXPERIMENTS):
        start = time.perf_counter()
        rec = run_one(name, size, figures)
        rec["seconds"] = time.perf_counter() - start
        records.append(rec)
    return records


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    """Command line: run and print the verdict table."""
    parser = argparse.ArgumentParser(description="Reproduce the thesis's experiments.")
    parser.add_argument("--size", choices=sorted(SIZES), default="full")
    parser.add_argument("--only", nargs="*", choices=sorted(EXPERIMENTS))
    parser.add_argument("--out", type=Path, default=None, help="write records and figures here")
    args = parser.parse_args(argv)
    records = run(args.only, args.size, None if args.out is None else str(args.out / "figures"))
    for rec in records:
        failed = [c["clause"] for c in rec["clauses"] if not c["holds"]]
        print(
            f"{rec['thesis']:10s} {'holds' if rec['holds'] else 'does not hold':14s} "
            f"{rec['experiment']}" + (f" (not: {'; '.join(failed)})" if failed else "")
        )
    if args.out:
        import json

        from benchmarks import thesis_report

        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "thesis.json").write_text(json.dumps(records, indent=2, default=str))
        thesis_report.write(records, args.out)
    return records


if __name__ == "__main__":
    main()
