"""The suites of ``honu-bench``: each a list of :class:`benchmarks.runner.Task`.

``size="reduced"`` shrinks every suite for tests; ``"full"`` is the benchmark.
"""

from __future__ import annotations

from itertools import product

from benchmarks import thesis
from benchmarks.names import SUITES  # noqa: F401 - the suites build() knows
from benchmarks.runner import Task
from benchmarks.scoring import CLOSED_FORM


def _unit_task(
    suite: str, unit: str, learner: str, mode: str, plant: str, seed: int, n_train: int, n_test: int
) -> Task:
    return Task(
        suite,
        f"{unit} {mode} {learner} on {plant} (seed {seed})",
        "benchmarks.scoring:score_unit",
        {
            "unit": unit,
            "learner": learner,
            "mode": mode,
            "plant": plant,
            "seed": seed,
            "n_train": n_train,
            "n_test": n_test,
        },
    )


def quick(size: str = "full", figures: str | None = None) -> list[Task]:
    """Under two minutes: LNU and CNU by L-M on two plants, two thesis checks."""
    n_train, n_test = (3000, 1500) if size == "full" else (600, 300)
    tasks = [
        _unit_task("quick", unit, "LM", mode, plant, 0, n_train, n_test)
        for unit, mode, plant in product(
            ("LNU", "CNU"), ("static", "dynamic"), ("second_order", "pendulum")
        )
    ]
    tasks.append(_unit_task("quick", "LNU", "NGD", "dynamic", "second_order", 0, n_train, n_test))
    tasks += [
        Task(
            "quick",
            f"thesis {name}",
            "benchmarks.thesis:run_one",
            {"name": name, "size": "reduced", "figures": figures},
        )
        for name in ("impedance", "table1")
    ]
    return tasks


def thesis_suite(size: str = "full", figures: str | None = None) -> list[Task]:
    """Every thesis experiment (docs/equations.md section 6), its verdict (and figure)."""
    return [
        Task(
            "thesis",
            name,
            "benchmarks.thesis:run_one",
            {"name": name, "size": size, "figures": figures},
        )
        for name in thesis.EXPERIMENTS
    ]


def units(size: str = "full") -> list[Task]:
    """Unit types x modes x learners x plants x seeds."""
    seeds = (0, 1, 2) if size == "full" else (0,)
    n_train, n_test = (3000, 1500) if size == "full" else (500, 300)
    plants = ("pendulum", "p_pendulum", "second_order", "first_order", "manipulator")
    if size != "full":
        plants = ("second_order", "pendulum")
    combos = [
        ("LNU", "LM"),
        ("QNU", "LM"),
        ("CNU", "LM"),
        ("LNU", "NGD"),
        ("LNU", "RLS"),
        ("CNU", "RLS"),
        ("LNU", "Adam"),
        ("CV-LNU", "LM"),
        ("ECV-LNU", "LM"),
    ]
    tasks = []
    for (unit, learner), plant, seed in product(combos, plants, seeds):
        modes = ("static", "dynamic") if learner == "LM" or unit == "LNU" else ("static",)
        if size != "full" and unit in ("QNU", "CNU", "ECV-LNU") and learner != "LM":
            continue
        for mode in modes:
            tasks.append(_unit_task("units", unit, learner, mode, plant, seed, n_train, n_test))
    for learner, mode in (("LM", "dynamic"), ("RLS", "static")):
        tasks.append(_unit_task("units", "CV-LNU", learner, mode, "impedance", 0, n_train, n_test))
    # the research units on the sinusoidal plants (4000 training samples): noise-free and
    # with output noise, on the whole records and on 400-sample windows (multiple shooting);
    # the angle units by static and dynamic L-M
    research = product(
        ("SIN-LNU(2,2)", "SIN-LNU(3,3)", "SIN-LNU(6,4)"),
        ("pendulum", "p_pendulum"),
        (0.0, 0.01, 0.05),
        (None, 400),
    )
    n_research = (4000, 2000) if size == "full" else (600, 300)
    angles = product(
        ("ANG-CNU(3,3)", "ANG-CNU(3,3) torque-linear"),
        ("pendulum", "p_pendulum", "manipulator"),
        (0.0, 0.01, 0.05),
        ("static", None),
    )
    # the mechanism unit (inverse dynamics, closed form) on the torque-driven plants, and
    # on the P-controlled pendulum, whose input is not a torque (outside its structure)
    mechanisms = [
        *product(("MECH",), ("pendulum", "p_pendulum", "manipulator"), (0.0, 0.01, 0.05), ("LS",)),
        *product(
            ("MECH minimal",),
            ("pendulum",),
            (0.0, 0.01, 0.05),
            CLOSED_FORM,
        ),
    ]
    for unit, plant, noise, horizon in [*research, *angles, *mechanisms]:
        if size != "full" and (unit != "SIN-LNU(2,2)" or noise or horizon is None):
            if not (unit == "MECH" and plant == "manipulator" and not noise):
                continue
        learner = horizon if horizon in CLOSED_FORM else "LM"
        mode = "static" if horizon in ("LS", "static") else "dynamic"
        horizon = None if horizon == "static" or horizon in CLOSED_FORM else horizon
        task = _unit_task("units", unit, learner, mode, plant, 0, *n_research)
        name = task.name + (f", output noise {noise:g}" if noise else "")
        name += f", windows of {horizon}" if horizon else ""
        tasks.append(
            Task("units", name, task.function, {**task.kwargs, "noise": noise, "horizon": horizon})
        )
    # sparse static fits of the angle unit: thresholded least squares, forward selection
    if size == "full":
        sparse = product(
            ("ANG-CNU(3,3)",), ("pendulum", "p_pendulum"), (0.0, 0.01), ("STLSQ", "FS")
        )
        for unit, plant, noise, learner in sparse:
            task = _unit_task("units", unit, learner, "static", plant, 0, *n_research)
            name = task.name + (f", output noise {noise:g}" if noise else "")
            tasks.append(Task("units", name, task.function, {**task.kwargs, "noise": noise}))
    # the noise recipes, worst case over 2 data seeds x 5 noise realizations (smooth inputs
    # too for the pendulum); reduced: one draw of the pendulum's
    recipes = product(("pendulum", "p_pendulum", "manipulator"), (0.01, 0.05), ("steps",))
    recipes = [*recipes, ("pendulum", 0.01, "multisine"), ("pendulum", 0.05, "multisine")]
    for plant, noise, excitation in recipes if size == "full" else [("pendulum", 0.01, "steps")]:
        kwargs = {"plant": plant, "noise": noise, "excitation": excitation}
        if size != "full":
            kwargs.update(seeds=(0,), realizations=1, n_train=1200, n_test=300)
        tasks.append(
            Task(
                "units",
                f"noise recipe on {plant}, {excitation}, output noise {noise:g} (worst case)",
                "benchmarks.realistic:noise_recipe",
                kwargs,
            )
        )
    for seed, model in product(seeds, ("CNU", "MECH")):
        if size != "full" and model == "MECH":
            continue  # its one-step observer reshoots the velocity: 15-25 ms a step here
        tasks.append(
            Task(
                "units",
                f"learning entropy on the payload switch, {model} (seed {seed})",
                "benchmarks.online:payload_novelty",
                {
                    "seed": seed,
                    "model": model,
                    "n_steps": 4000 if size == "full" else 1500,
                    "switch_time": 20.0 if size == "full" else 12.0,
                    "window": 1000 if size == "full" else 300,
                },
            )
        )
    return tasks


def consistent(size: str = "full", figures: str | None = None) -> list[Task]:
    """The consistent mechanism: noise recipes (worst case), the motor rig, costs, novelty."""
    full = size == "full"
    tasks = []
    for plant, noise in product(("pendulum", "p_pendulum", "manipulator"), (0.01, 0.05)):
        if not full and (plant != "pendulum" or noise != 0.01):
            continue
        kwargs = {"plant": plant, "noise": noise, "figures": figures}
        if not full:
            kwargs.update(seeds=(0,), realizations=1, n_train=1200, n_test=400)
        tasks.append(
            Task(
                "consistent",
                f"MechanismHONU noise recipe on {plant}, output noise {noise:g} (worst case)",
                "benchmarks.consistent:noise_recipe",
                kwargs,
            )
        )
    rig = {"figures": figures}
    if not full:
        rig.update(seeds=(0,), realizations=1, n_train=1200, n_test=400)
    tasks.append(
        Task("consistent", "MechanismHONU on the motor rig", "benchmarks.consistent:motor_rig", rig)
    )
    tasks.append(
        Task(
            "consistent",
            "MechanismHONU against a subspace model on the PD-controlled arm",
            "benchmarks.consistent:closed_loop_arm",
            {} if full else {"seeds": (0,), "n_train": 1500, "n_test": 500},
        )
    )
    tasks.append(
        Task(
            "consistent",
            "MechanismHONU costs against the plants' steps",
            "benchmarks.consistent:costs",
            {} if full else {"n_samples": 300, "repeats": 1},
        )
    )
    for seed in (0, 1, 2) if full else ():
        tasks.append(
            Task(
                "consistent",
                f"learning entropy on the payload switch, LAG (seed {seed})",
                "benchmarks.online:payload_novelty",
                {"seed": seed, "model": "LAG"},
            )
        )
    return tasks


def selection(size: str = "full") -> list[Task]:
    """agents.select against the best candidate in hindsight, per plant and noise; its time."""
    if size != "full":
        return [
            Task(
                "selection",
                "select on the 1 %-noisy pendulum (reduced)",
                "benchmarks.selection:plant_case",
                {"plant": "pendulum", "noise": 0.01, "n_train": 1200, "n_test": 400},
            )
        ]
    # three noise draws of every noisy case (the worst is reported), one of the clean ones
    tasks = [
        Task(
            "selection",
            f"select on {plant}, output noise {noise:g}, draw {draw}, against hindsight",
            "benchmarks.selection:plant_case",
            {"plant": plant, "noise": noise, "draw": draw},
        )
        for plant, noise in product(("pendulum", "p_pendulum", "manipulator"), (0.0, 0.01, 0.05))
        for draw in ((0, 1, 2) if noise else (0,))
    ]
    tasks.append(
        Task("selection", "select on the motor rig", "benchmarks.selection:motor_case", {})
    )
    tasks += [
        Task(
            "selection",
            f"select's time for 20,000 samples, {jobs} worker(s)",
            "benchmarks.selection:timing",
            {"n_jobs": jobs},
        )
        for jobs in (1, 2)
    ]
    return tasks


def speed(size: str = "full") -> list[Task]:
    """Micro-benchmarks with their anchors, and cost against size (log-log exponents)."""
    if size != "full":
        return [
            Task(
                "speed",
                "fit time vs samples",
                "benchmarks.speed:fit_time_vs_samples",
                {"sizes": (500, 2000, 8000)},
            ),
            Task(
                "speed",
                "update cost vs weights",
                "benchmarks.speed:update_cost_vs_weights",
                {"lengths": (10, 35, 120)},
            ),
            Task(
                "speed",
                "free run vs horizon",
                "benchmarks.speed:free_run_vs_horizon",
                {"horizons": (200, 800)},
            ),
        ]
    return [
        Task("speed", "anchors", "benchmarks.speed:anchors", {}),
        Task("speed", "features vs samples", "benchmarks.speed:features_vs_samples", {}),
        Task("speed", "fit time vs samples", "benchmarks.speed:fit_time_vs_samples", {}),
        Task("speed", "fit time vs order", "benchmarks.speed:fit_time_vs_order", {}),
        Task("speed", "update cost vs weights", "benchmarks.speed:update_cost_vs_weights", {}),
        Task("speed", "free run vs horizon", "benchmarks.speed:free_run_vs_horizon", {}),
        Task("speed", "identifier wrapper cost", "benchmarks.online:wrapper_cost", {}),
        Task(
            "speed",
            "per-step paths against the user's loops",
            "benchmarks.step_speed:per_step_table",
            {},
        ),
        Task(
            "speed",
            "vector identifier cost vs N",
            "benchmarks.step_speed:vector_cost_vs_envs",
            {},
        ),
    ]


def peers(size: str = "full") -> list[Task]:
    """SysIdentPy FROLS, PySINDy and padasip on the plants' splits, beside our units."""
    n_train, n_test = (3000, 1500) if size == "full" else (600, 300)
    plants = ("pendulum", "p_pendulum", "second_order") if size == "full" else ("second_order",)
    runs = [
        ("SysIdentPy FROLS poly-2", "benchmarks.peers:sysidentpy_frols", {"degree": 2}),
        (
            "SysIdentPy FROLS Fourier",
            "benchmarks.peers:sysidentpy_frols",
            {"basis": "fourier", "degree": 1, "n_terms": 15},
        ),
        ("PySINDy poly-2 + Fourier", "benchmarks.peers:pysindy_discrete", {}),
        ("padasip NLMS on CNU features", "benchmarks.peers:padasip_nlms", {}),
    ]
    pairs = list(product(runs, plants))
    if size == "full":  # the one multi-output peer here, on the arm (joint 1 driven)
        pairs.append((runs[2], "manipulator"))
    return [
        Task(
            "peers",
            f"{label} on {plant}",
            func,
            {**kw, "plant": plant, "seed": 0, "n_train": n_train, "n_test": n_test},
        )
        for (label, func, kw), plant in pairs
    ]


def data(size: str = "full", figures: str | None = None) -> list[Task]:
    """The measured benchmarks (see :mod:`benchmarks.datasets`)."""
    from benchmarks import datasets

    return datasets.tasks(size, figures)


def rl(size: str = "full") -> list[Task]:
    """The one call on the model against SB3 on the plant; the one call on three plants."""
    # the plant-trained SAC: 15,000 real steps, evaluated after every 3,000
    versus = {"real_steps": 1000, "agent_steps": 15000, "checkpoints": 5}
    calls = {"real_steps": 1000}
    if size != "full":
        versus = {"real_steps": 500, "agent_steps": 300, "checkpoints": 1, "algo": "PPO"}
        versus.update(n_episodes=2, n_envs=32, model_steps=3200)
        calls = {"real_steps": 500, "n_envs": 32, "model_steps": 3200}
        calls.update(n_episodes=2)
    seeds = (0, 1, 2, 3, 4) if size == "full" else (0,)
    tasks = [
        Task(
            "rl",
            f"one call on the model vs SAC on the plant (seed {seed})",
            "benchmarks.rl:model_vs_plant",
            {**versus, "seed": seed},
        )
        for seed in seeds
    ]
    # (plant, noise, models fitted: 4 is an ensemble the agent trains across)
    cases = [("pendulum", 0.01, 1), ("motor", 0.0, 1), ("motor", 0.01, 1), ("Pendulum-v1", 0.0, 1)]
    cases += [("pendulum", 0.01, 4), ("motor", 0.01, 4), ("Pendulum-v1", 0.0, 4)]
    if size != "full":
        cases = [("motor", 0.0, 1), ("motor", 0.01, 2)]
    for plant, noise, ensemble in cases:
        across = f", an ensemble of {ensemble}" if ensemble > 1 else ""
        tasks += [
            Task(
                "rl",
                f"one call on the {plant}, {100 * noise:.0f} % noise{across} (seed {seed})",
                "benchmarks.rl:one_call",
                {**calls, "plant": plant, "noise": noise, "seed": seed, "ensemble": ensemble},
            )
            for seed in seeds
        ]
    return tasks


def robot(size: str = "full") -> list[Task]:
    """The 7-joint robot plant: known kinematics, unknown kinematics, a subspace peer."""
    sizes = (
        {"seeds": (0, 1), "n_fast": 12000, "n_log": 6000, "n_test": 3630}
        if size == "full"
        else {"seeds": (0,), "n_fast": 1500, "n_log": 600, "n_test": 300, "horizons": (5,)}
    )
    return [
        Task(
            "robot",
            "the robot plant: RigidChain, MechanismHONU, subspace",
            "benchmarks.robot:robot_arm",
            sizes,
        )
    ]


BUILDERS = {
    "quick": quick,
    "thesis": thesis_suite,
    "units": units,
    "consistent": consistent,
    "selection": selection,
    "speed": speed,
    "peers": peers,
    "data": data,
    "rl": rl,
    "robot": robot,
}


def build(suite: str, size: str = "full", figures: str | None = None) -> list[Task]:
    """The tasks of ``suite``; experiments that draw figures write them into ``figures``."""
    if suite not in BUILDERS:
        raise ValueError(f"suite must be one of {SUITES}, got {suite!r}")
    if suite in ("quick", "thesis", "consistent", "data"):
        return BUILDERS[suite](size, figures)
    return BUILDERS[suite](size)
