"""The candidates model selection tries, generated from each model's documented options.

A :class:`Candidate` is a model class, its constructor options, the options of its cheap
screening fit and, where the model has one, of its refinement. :func:`candidates_for` builds
them for a kind of data as the product of each family's option grid (:data:`FAMILIES`),
so a new option of a model becomes a candidate by adding it to one grid:

- ``CONS``: the mechanism's consistent structure (:class:`agents.MechanismHONU`),
  Coulomb friction x actuator lag x offset torque (x sparsity for several joints); for a
  closed loop a spring or the P loop's ``reference`` structure x Coulomb. Screened by
  its weak form on every fold at once (:meth:`agents.MechanismHONU.screen`), refined
  by output error.
- ``MECH``: the mechanism's free structure (``structure="free"``), estimator x
  Coulomb x actuator lag (a spring x Coulomb for a closed loop; x sparsity for several
  joints), the minimal structure for one joint, screened static (raced at one weak-form
  width), refined by output error.
- ``ANG``: the angle-output sinusoidal HONU; ``LNU``/``QNU``/``CNU``: generic HONUs
  (the LNU refined as a dynamic, recurrent unit).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from itertools import product
from typing import Any, Callable

import agents.models.mechanism.files as files
from agents.models.mechanism import MechanismHONU
from agents.units.honu import HONU
from agents.units.sinusoidal import SinusoidalHONU

KINDS = ("mechanism", "closed_loop", "generic")

# the noise-robust settings of the inverse-dynamics unit: a wide, low-order velocity fit
SMOOTH = {"stencil": 21, "stencil_order": 3}
MINIMAL = {"mass_degree": 0, "gravity_degree": 1, "velocity_trig_degree": 0}  # one joint
# the free mechanism's fold fits: its observer's process noise, relative to the records'
# accelerations, not searched (it only starts the validation's free runs; ranked the
# same as searched on the pendulum's race). Fit options the refit leaves out:
FOLD_PROCESS_NOISE = 1e-2
FOLD_ONLY = ("process_noise",)


@dataclass(frozen=True)
class Candidate:
    """One model to try: ``build(dt, n_inputs, n_outputs)`` and its fit options.

    ``screen``: the cheap fit's options (static); ``refine``: the refinement's options
    (None: the screen's fit is final); ``race``: the options of the race's first rung
    (None: the screen's); ``kind``: the kind of data it is meant for.
    """

    name: str
    kind: str
    make: Callable[..., Any]
    options: dict[str, Any] = field(default_factory=dict)
    screen: dict[str, Any] = field(default_factory=dict)
    refine: dict[str, Any] | None = None
    smoothed: bool = False  # its fit reuses the recordings' shared smoothed kinematics
    screen_folds: bool = False  # its screen fits every fold at once (``model.screen``)
    race: dict[str, Any] | None = None

    @property
    def first_rung(self) -> dict[str, Any]:
        """The options of its fit on the race's subsample: ``race``, or the screen's."""
        return self.screen if self.race is None else self.race

    @property
    def n_options(self) -> int:
        """How many documented options it switches on (the words after its family)."""
        return len(self.name.split(" ", 1)[1].split(", ")) if " " in self.name else 0

    def build(self, dt: float, n_inputs: int, n_outputs: int, outputs: str) -> Any:
        """A fresh, unfitted model."""
        return self.make(dt, n_inputs, n_outputs, outputs, **self.options)

    def inapplicable(
        self, dt: float, n_inputs: int, n_outputs: int, outputs: str, n_samples: int
    ) -> str:
        """Why this candidate cannot fit data of this shape ("" if it can), before any fit.

        A reference structure needs one reference per joint; a mechanism needs more weak-form
        equations than weights (about one per joint every 10 samples) and a memory estimate
        within the budget (:func:`agents.models.mechanism.files.check_memory`).
        """
        model = self.build(dt, n_inputs, n_outputs, outputs)
        if not isinstance(model, MechanismHONU):
            return ""
        n = n_outputs // (2 if outputs == "state" else 1)
        if model.reference and n_inputs != n:
            return f"reference inputs are one angle per joint: {n} joints, {n_inputs} inputs"
        weights = files.parameter_count(model, n, n_inputs)[0]
        equations = n_samples * n // 10
        if weights >= equations:
            return f"{weights} weights for about {equations} weak-form equations"
        try:
            files.check_memory(model, n, n_inputs, n_samples)
        except MemoryError as exc:
            return str(exc).split(":")[0]
        return ""


def _mechanism(dt, n_in, n_out, outputs, **options):
    return MechanismHONU(dt, outputs=outputs, **options)


def _angles(dt, n_in, n_out, outputs, order, lags):
    return SinusoidalHONU(
        order, lags, lags, n_inputs=n_in, n_outputs=n_out, angle_outputs=outputs == "angles"
    )


def _honu(dt, n_in, n_out, outputs, order, ny, nu):
    return HONU(order, ny, nu, n_inputs=n_in, n_outputs=n_out, normalize=True)


def _label(options: dict[str, Any]) -> str:
    words = []
    for key, value in options.items():
        if value in (False, None, 0, 0.0, "auto"):
            continue
        name = key.replace("actuator_lag", "actuator lag").replace("coulomb", "Coulomb")
        words.append(name if value is True or value == "fit" else f"{name} {value}")
    return ", ".join(words)


def _grid(grid: dict[str, tuple]) -> list[dict[str, Any]]:
    keys = list(grid)
    return [dict(zip(keys, values, strict=True)) for values in product(*grid.values())]


def _family(
    prefix,
    kind,
    make,
    model_grid,
    fit_grid,
    screen,
    refine,
    smoothed,
    at_once=False,
    race=None,
    fixed=None,
):
    """The product of the option grids; ``fixed``: constructor options every member shares."""
    out = []
    for model_options, fit_options in product(_grid(model_grid), _grid(fit_grid)):
        label = _label({**model_options, **fit_options})
        out.append(
            Candidate(
                name=f"{prefix} {label}" if label else prefix,
                kind=kind,
                make=make,
                options={**(fixed or {}), **model_options},
                screen={**screen, **fit_options},
                refine=None if refine is None else {**fit_options, **refine},
                smoothed=smoothed,
                screen_folds=at_once,
                race=None if race is None else {**race, **fit_options},
            )
        )
    return out


def candidates_for(kind: str, n_joints: int, outputs: str = "angles") -> list[Candidate]:
    """Every candidate for ``kind`` (``"mechanism"``, ``"closed_loop"``, ``"generic"``).

    ``n_joints``: the measured angles (with ``outputs="state"`` half the columns).
    """
    several = n_joints > 1
    sparsity = {"sparsity": (0.0, 0.01)} if several else {}
    if kind == "generic":
        return [
            Candidate(
                "LNU(4,4)",
                kind,
                _honu,
                {"order": 1, "ny": 4, "nu": 4},
                {"mode": "static"},
                refine={"mode": "dynamic"},
            ),
            Candidate(
                "QNU(3,3) static", kind, _honu, {"order": 2, "ny": 3, "nu": 3}, {"mode": "static"}
            ),
            Candidate(
                "CNU(2,2) static", kind, _honu, {"order": 3, "ny": 2, "nu": 2}, {"mode": "static"}
            ),
        ]
    if kind == "closed_loop":  # the input is a reference: no actuator behind it
        cons_grid = {"spring": (True,), "coulomb": (False, True)}
        loop_grid = {"reference": (True,), "coulomb": (False, True)}
        mech_grid = {"spring": (True,), "coulomb": (False, True)}
    else:
        cons_grid = {
            "coulomb": (False, True),
            "actuator_lag": (None, "fit"),
            "offset": (False, True),
        }
        loop_grid = None
        mech_grid = {"coulomb": (False, True), "actuator_lag": (None, "fit")}
    horizon = 400 if several else 100
    cons = []
    for grid in (cons_grid, loop_grid):
        if grid is not None:
            cons += _family(
                "CONS",
                kind,
                _mechanism,
                grid,
                sparsity,
                screen={},
                refine={"mode": "dynamic", "horizon": horizon},
                smoothed=True,
                at_once=True,
            )
    free = {"structure": "free", **SMOOTH, **(MINIMAL if n_joints == 1 else {})}
    mech = _family(
        "MECH",
        kind,
        _mechanism,
        mech_grid,
        {"estimator": ("weak", "differences"), **sparsity},
        # the fold fits start their free runs at a fixed process noise (the search was 90 %
        # of a static fit); the refit on all the data searches it (:data:`FOLD_ONLY`)
        screen={"mode": "static", "process_noise": FOLD_PROCESS_NOISE},
        refine={"mode": "dynamic", "horizon": 1000},
        smoothed=False,
        # the race ranks at one weak-form width (the narrowest: the most equations on a
        # subsample)
        race={"mode": "static", "width": 41, "process_noise": FOLD_PROCESS_NOISE},
        fixed=free,
    )
    angle = [
        Candidate("ANG-CNU(3,3) static", kind, _angles, {"order": 3, "lags": 3}, {"mode": "static"})
    ]
    return cons + mech + angle
