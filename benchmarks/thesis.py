"""The thesis's experiments (SPEC section 6), each reproduced with its claim checked.

Every experiment returns a record: what the thesis claims, the figures measured here and
whether the claim holds, judged by :data:`VERDICTS` from the measured numbers only.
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


# -- experiments ---------------------------------------------------------------------------


def second_order_online(size: str = "full", figures: str | None = None) -> dict[str, Any]:
    """Fig 9-12: a dynamic LNU (ny = nu = 6) adapting online on eq 49, NGD against Adam."""
    n = _n(size, 4000)
    u, u_test = steps(0, n, -1, 1, (10, 40)), steps(1, 800, -1, 1, (10, 40))
    y, y_test = record("honu_gym/SecondOrder-v0", u), record("honu_gym/SecondOrder-v0", u_test)
    out: dict[str, Any] = {}
    threshold = 0.05 * float(np.std(y))
    errors, tests = [], [(None, y_test, "plant")]
    for name, learner in (("NGD", NGD()), ("Adam", Adam())):
        unit = LNU(ny=6, nu=6)
        result = unit.fit(u, y, learner=learner, mode="dynamic")
        out[name] = {
            "settle_sample": settle_sample(result.errors, threshold),
            "test": _free(unit, u_test, y_test),
            "seconds": result.seconds,
        }
        errors.append((None, result.errors[:, 0], f"{name} a-priori error"))
        tests.append((None, unit.simulate(u_test, y_test[: unit.max_lag]), f"frozen {name} LNU"))
    if figures:
        draw(
            Path(figures) / "thesis_fig09-12_second_order.png",
            "eq 49, dynamic LNU online",
            [
                ("training data", [(None, u, "u"), (None, y, "y")], {}),
                ("adaptation (fig 10-11)", errors, {"log": True}),
                ("frozen units on new steps (fig 12)", tests, {}),
            ],
        )
    return out


def p_controlled_pendulum(size: str = "full", figures: str | None = None) -> dict[str, Any]:
    """Fig 13-15: a dynamic CNU (ny = 6, nu = 4) by L-M on the P-controlled pendulum."""
    n = _n(size, 3000)
    u, u_test = steps(2, n, -1.0, 1.0, (20, 60)), steps(3, 1500, -1.0, 1.0, (20, 60))
    plant = "honu_gym/PControlledPendulum-v0"
    y, y_test = record(plant, u), record(plant, u_test)
    unit = CNU(ny=6, nu=4, normalize=True)
    result = unit.fit(u, y, mode="dynamic", learner=LM(max_epochs=20))
    if figures:
        sim = unit.simulate(u_test, y_test[: unit.max_lag])
        draw(
            Path(figures) / "thesis_fig13-15_p_controlled.png",
            "P-controlled pendulum, CNU",
            [
                ("training data (fig 13)", [(None, u, "theta_d"), (None, y, "theta")], {}),
                weights_panel(result, title="weights per epoch (fig 14)"),
                (
                    "test on new steps (fig 15)",
                    [(None, y_test, "plant"), (None, sim, "CNU free run")],
                    {"ylim": ylim_of(y_test)},
                ),
            ],
        )
    return {
        "test": _free(unit, u_test, y_test),
        "seconds": result.seconds,
        "epochs": result.n_epochs,
    }


def torsional_pendulum(size: str = "full", figures: str | None = None) -> dict[str, Any]:
    """Fig 16-19: CNU (ny = 6, nu = 4) by L-M on the pendulum, dynamic and static."""
    n = _n(size, 4000)
    u, u_test = steps(4, n, -2.0, 2.0, (20, 60)), steps(5, 2000, -2.5, 2.5, (20, 60))
    plant = "honu_gym/TorsionalPendulum-v0"
    y, y_test = record(plant, u), record(plant, u_test)
    static, dynamic = CNU(ny=6, nu=4), CNU(ny=6, nu=4)
    static.fit(u, y)
    dyn = dynamic.fit(u, y, mode="dynamic", learner=LM(max_epochs=20))
    # beyond the thesis: a unit periodic in the angle, one least-squares solve
    angle = SinusoidalHONU(3, 3, 3, angle_outputs=True)
    angle.fit(u, y)
    angle_sim = angle.simulate(u_test, y_test[: angle.max_lag])
    mechanism = MechanismHONU(0.05, mass_degree=0, gravity_degree=1, velocity_trig_degree=0)
    mechanism.fit(u, y)
    if figures:
        with np.errstate(all="ignore"):
            sim = dynamic.simulate(u_test, y_test[: dynamic.max_lag])
        draw(
            Path(figures) / "thesis_fig16-19_pendulum.png",
            "torsional pendulum, CNU",
            [
                ("training data (fig 16)", [(None, u, "torque"), (None, y, "theta")], {}),
                weights_panel(dyn, title="dynamic CNU weights per epoch (fig 17)"),
                (
                    "dynamic CNU on larger steps (fig 18)",
                    [(None, y_test, "plant"), (None, sim, "free run")],
                    {"ylim": ylim_of(y_test)},
                ),
                (
                    "static CNU, one step ahead (fig 19)",
                    [(None, y_test, "plant"), (None, static.predict(u_test, y_test), "one-step")],
                    {},
                ),
                (
                    "beyond the thesis: ANG-CNU(3,3) free run (over the top)",
                    [(None, y_test, "plant"), (None, angle_sim, "free run")],
                    {},
                ),
                (
                    "ANG-CNU(3,3) free-run error (rad)",
                    [(None, angle_sim - y_test, "free run - plant")],
                    {},
                ),
            ],
        )
    return {
        "static_one_step_nrmse": float(nrmse(static.predict(u_test, y_test), y_test, 6)[0]),
        "static_free_run": _free(static, u_test, y_test),
        "dynamic_free_run": _free(dynamic, u_test, y_test),
        "dynamic_seconds": dyn.seconds,
        "angle_unit_free_run": _free(angle, u_test, y_test, angle_sim),
        "mechanism_free_run": _free(mechanism, u_test, y_test),
    }


def manipulator(size: str = "full", figures: str | None = None) -> dict[str, Any]:
    """Fig 20-24: the 2-DOF arm, joint 1 driven; a CNU over both joints by L-M then CG.

    One MIMO CNU (ny = 3 lags of both joints, nu = 3 of tau1) holds a weight row per
    joint, as the thesis's unit per joint with the other joint's signals (eq 63-66).
    """
    n = _n(size, 3000)
    u, u_test = steps(6, n, -3.0, 3.0, (20, 60)), steps(7, 1500, -4.0, 4.0, (20, 60))
    plant, kwargs = "honu_gym/PlanarManipulator-v0", {"drive": "joint1"}
    y, y_test = record(plant, u, **kwargs), record(plant, u_test, **kwargs)
    learners = [LM(max_epochs=10), ConjugateGradient(max_epochs=50)]
    static = CNU(ny=3, nu=3, normalize=True)
    static.fit(u, y, learner=learners)
    pred = static.predict(u_test, y_test)
    one_step = nrmse(pred, y_test, 3)
    # beyond the thesis: the arm's inverse dynamics as HONUs, run free on the larger torques
    mechanism = MechanismHONU(0.01)
    mechanism.fit(u, y)
    mech_sim = mechanism.simulate(u_test, y_test[:2])
    if figures:
        draw(
            Path(figures) / "thesis_fig20-24_manipulator.png",
            "2-DOF manipulator, CNU",
            [
                (
                    "training data (fig 20)",
                    [(None, u, "tau1"), (None, y[:, 0], "q1"), (None, y[:, 1], "q2")],
                    {},
                ),
                weights_panel(
                    static.result,
                    n_out=2,
                    title="joint-1 weights per epoch, L-M then CG (fig 21-22)",
                ),
                (
                    "one step ahead on larger torques (fig 23-24)",
                    [
                        (None, y_test[:, 0], "q1"),
                        (None, pred[:, 0], "q1 CNU"),
                        (None, y_test[:, 1], "q2"),
                        (None, pred[:, 1], "q2 CNU"),
                    ],
                    {},
                ),
                (
                    "beyond the thesis: mechanism HONU, free run on larger torques",
                    [
                        (None, y_test[:, 0], "q1"),
                        (None, mech_sim[:, 0], "q1 free run"),
                        (None, y_test[:, 1], "q2"),
                        (None, mech_sim[:, 1], "q2 free run"),
                    ],
                    {},
                ),
                (
                    "mechanism HONU free-run error (rad)",
                    [
                        (None, mech_sim[:, 0] - y_test[:, 0], "q1"),
                        (None, mech_sim[:, 1] - y_test[:, 1], "q2"),
                    ],
                    {},
                ),
            ],
        )
    return {
        "static_one_step_nrmse": [float(v) for v in one_step],
        "static_free_run": _free(static, u_test, y_test),
        "learners": static.result.learners,
        "mechanism_free_run": _free(mechanism, u_test, y_test, mech_sim),
    }


def impedance(size: str = "full", figures: str | None = None) -> dict[str, Any]:
    """Fig 25-27: a dynamic CV-HONU (r = 1, ny = nu = 2) on temperature steps."""
    n = _n(size, 6000)
    u, u_test = steps(8, n, 0, 100, (200, 600)), steps(9, 3000, 0, 100, (150, 500))
    z = as_complex(record("honu_gym/Impedance-v0", u))
    z_test = as_complex(record("honu_gym/Impedance-v0", u_test))
    out: dict[str, Any] = {}
    tests = [(None, z_test.real, "Re z plant"), (None, z_test.imag, "Im z plant")]
    for name, learner, mode, epochs in (
        ("L-M dynamic", None, "dynamic", 1),
        ("RLS online", RLS(delta=1e-6), "static", 1),
    ):
        unit = CVHONU(order=1, ny=2, nu=2, normalize=True)
        result = unit.fit(u, z, learner=learner, mode=mode, epochs=epochs)
        z_sim = unit.simulate(u_test, z_test[: unit.max_lag])
        out[name] = {
            "free_run_nrmse_real": float(nrmse(z_sim.real, z_test.real, 2)[0]),
            "free_run_nrmse_imag": float(nrmse(z_sim.imag, z_test.imag, 2)[0]),
            "seconds": result.seconds,
        }
        tests += [(None, z_sim.real, f"Re z, {name}"), (None, z_sim.imag, f"Im z, {name}")]
    if figures:
        draw(
            Path(figures) / "thesis_fig25-27_impedance.png",
            "impedance, dynamic CV-HONU",
            [
                ("training data (fig 25)", [(None, u, "T (C)")], {}),
                ("", [(None, z.real, "Re z"), (None, z.imag, "Im z")], {}),
                ("test on new steps (fig 27)", tests, {}),
            ],
        )
    return out


def table1(size: str = "full", figures: str | None = None) -> dict[str, Any]:
    """Table 1: static HONU r = 1 against static ECV-HONU r = 1 by L-M on the pendulum."""
    n = _n(size, 4000)
    u, u_test = steps(4, n, -2.0, 2.0, (20, 60)), steps(5, 2000, -2.5, 2.5, (20, 60))
    plant = "honu_gym/TorsionalPendulum-v0"
    y, y_test = record(plant, u), record(plant, u_test)
    out: dict[str, Any] = {}
    results, preds = {}, [(None, y_test, "plant")]
    for name, unit in (("HONU r=1", HONU(1, 6, 4)), ("ECV-HONU r=1", ECVHONU(1, 6, 4))):
        start = time.perf_counter()
        result = unit.fit(u, y)
        results[name] = result
        preds.append((None, np.real(unit.predict(u_test, y_test)), name))
        seconds = time.perf_counter() - start
        err = np.abs(unit.predict(u_test, y_test) - y_test)[6:]
        out[name] = {
            "mean_abs_error": float(np.mean(err)),
            "std_abs_error": float(np.std(err)),
            "seconds": seconds,
            "epochs": result.n_epochs,
        }
    if figures:
        draw(
            Path(figures) / "thesis_fig28-30_table1.png",
            "static HONU vs ECV-HONU (r = 1), L-M",
            [
                weights_panel(
                    results["ECV-HONU r=1"], title="ECV-HONU weights per epoch (fig 28), real parts"
                ),
                ("test, one step ahead (fig 29)", preds, {}),
                loss_panel(results, title="convergence (fig 30)"),
            ],
        )
    return out


def _free_ok(run: dict, bound: float) -> bool:
    return run["diverged_at"] is None and max(run["free_run_nrmse"]) <= bound


def _fails(run: dict, bound: float = 0.1) -> bool:
    return run["diverged_at"] is not None or max(run["free_run_nrmse"]) > bound


# claim text and verdict from the measured figures, per experiment
VERDICTS: dict[str, tuple[str, str, Callable[[dict], bool]]] = {
    "second_order_online": (
        "fig 9-12",
        "NGD and Adam both adapt; Adam converges in about half the time; the frozen unit "
        "follows new steps (free-run NRMSE <= 0.05)",
        lambda m: (
            all(m[k]["settle_sample"] is not None for k in ("NGD", "Adam"))
            and m["Adam"]["settle_sample"] <= 0.6 * m["NGD"]["settle_sample"]
            and all(_free_ok(m[k]["test"], 0.05) for k in ("NGD", "Adam"))
        ),
    ),
    "p_controlled_pendulum": (
        "fig 13-15",
        "the dynamic CNU follows the P-controlled pendulum on new steps (free-run NRMSE <= 0.1)",
        lambda m: _free_ok(m["test"], 0.1),
    ),
    "torsional_pendulum": (
        "fig 16-19",
        "the dynamic CNU fails in free run at large inputs (diverges or NRMSE > 0.1); the "
        "static CNU predicts one step ahead (NRMSE <= 0.01)",
        lambda m: _fails(m["dynamic_free_run"]) and m["static_one_step_nrmse"] <= 0.01,
    ),
    "manipulator": (
        "fig 20-24",
        "units fail in free run at large inputs; the static units predict one step ahead "
        "(NRMSE <= 0.01 on both joints)",
        lambda m: _fails(m["static_free_run"]) and max(m["static_one_step_nrmse"]) <= 0.01,
    ),
    "impedance": (
        "fig 25-27",
        "the dynamic CV-HONU learns the real and the imaginary part (free-run NRMSE <= 0.05)",
        lambda m: all(
            max(r["free_run_nrmse_real"], r["free_run_nrmse_imag"]) <= 0.05 for r in m.values()
        ),
    ),
    "table1": (
        "table 1",
        "the ECV-HONU trains but is less accurate and far slower than the HONU",
        lambda m: (
            m["ECV-HONU r=1"]["mean_abs_error"] > m["HONU r=1"]["mean_abs_error"]
            and m["ECV-HONU r=1"]["seconds"] > 10 * m["HONU r=1"]["seconds"]
        ),
    ),
}

EXPERIMENTS: dict[str, Callable[[str, str | None], dict]] = {
    "second_order_online": second_order_online,
    "p_controlled_pendulum": p_controlled_pendulum,
    "torsional_pendulum": torsional_pendulum,
    "manipulator": manipulator,
    "impedance": impedance,
    "table1": table1,
}


def verdict(name: str, measured: dict[str, Any]) -> dict[str, Any]:
    """The record of one experiment: thesis reference, claim, figures, holds or not."""
    thesis, claim, check = VERDICTS[name]
    try:
        holds = bool(check(measured))
    except (KeyError, TypeError):  # a diverged run leaves figures missing
        holds = False
    return {
        "experiment": name,
        "thesis": thesis,
        "claim": claim,
        "measured": measured,
        "holds": holds,
    }


def run_one(name: str, size: str = "full", figures: str | None = None) -> dict[str, Any]:
    """One experiment's verdict record (the ``thesis`` suite's task); PNGs into ``figures``."""
    if name not in EXPERIMENTS:
        raise ValueError(f"experiment must be one of {sorted(EXPERIMENTS)}, got {name!r}")
    return verdict(name, EXPERIMENTS[name](size, figures))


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
        print(
            f"{rec['thesis']:10s} {'holds' if rec['holds'] else 'does not hold':14s} "
            f"{rec['experiment']}: {rec['measured']}"
        )
    if args.out:
        import json

        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "thesis.json").write_text(json.dumps(records, indent=2, default=str))
    return records


if __name__ == "__main__":
    main()
