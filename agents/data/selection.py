"""A model that chooses itself: fit the documented candidates, keep the best on validation.

:func:`select` splits the last part of every recording off for validation, fits every
candidate for the kind of data on the rest, runs each free on the validation parts (from
their first ``head`` samples) and returns the one whose worst-channel free-run NRMSE is
lowest. A candidate whose fit fails or whose free run diverges (or leaves ten times the
validation data's range) is listed with the reason and never wins.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from agents.core.checks import check_choice, check_int
from agents.models.mechanism import MechanismHONU
from agents.units.honu import HONU
from agents.units.regressors import as_recordings
from agents.units.sinusoidal import SinusoidalHONU

# the noise-robust mechanism settings: a wide, low-order velocity fit for the weak form
SMOOTH = {"stencil": 21, "stencil_order": 3}


MINIMAL = {"mass_degree": 0, "gravity_degree": 1, "velocity_trig_degree": 0}  # one joint


def _mechanism(**options: Any) -> Callable:
    """A mechanism candidate: the noise-robust settings, least squares then refine."""

    def make(dt, n_in, n_out):
        return MechanismHONU(dt, **SMOOTH, **options), {"mode": "dynamic", "horizon": 1000}

    return make


MECHANISMS = {
    "MECH minimal": _mechanism(**MINIMAL),
    "MECH minimal, Coulomb": _mechanism(**MINIMAL, coulomb=True),
    "MECH minimal, actuator lag": _mechanism(**MINIMAL, actuator_lag="fit"),
    "MECH full": _mechanism(),
}


def _honu(order: int, ny: int, nu: int, mode: str):
    def make(dt, n_in, n_out):
        return HONU(order, ny, nu, n_inputs=n_in, n_outputs=n_out, normalize=True), {"mode": mode}

    return make


def _angles(order: int, ny: int, nu: int):
    def make(dt, n_in, n_out):
        unit = SinusoidalHONU(order, ny, nu, n_inputs=n_in, n_outputs=n_out, angle_outputs=True)
        return unit, {"mode": "static"}

    return make


GENERIC = {
    "LNU(4,4) static": _honu(1, 4, 4, "static"),
    "LNU(4,4) dynamic": _honu(1, 4, 4, "dynamic"),
    "QNU(3,3) static": _honu(2, 3, 3, "static"),
    "CNU(2,2) static": _honu(3, 2, 2, "static"),
}

# kind of data -> {name: factory(dt, n_inputs, n_outputs) -> (model, fit options)}
CANDIDATES: dict[str, dict[str, Callable]] = {
    # a torque (or a voltage through a motor) drives a mechanism whose angles are measured
    "mechanism": {**MECHANISMS, "ANG-CNU(3,3) static": _angles(3, 3, 3)},
    # a controller closes the loop on the angle; the input is its reference
    "closed_loop": {
        **MECHANISMS,
        "MECH minimal, spring": _mechanism(**MINIMAL, spring=True),
        "MECH minimal, spring, Coulomb": _mechanism(**MINIMAL, spring=True, coulomb=True),
        "ANG-CNU(3,3) static": _angles(3, 3, 3),
        **GENERIC,
    },
    "generic": GENERIC,
}


@dataclass
class Selection:
    """What :func:`select` chose: the model fitted on the training parts, and every candidate.

    ``table`` rows: ``name``, ``nrmse`` (worst channel's validation free-run NRMSE, inf
    if it diverged or failed), ``diverged_at`` (validation sample), ``fit_seconds``,
    ``error`` (why a fit failed).
    """

    name: str
    model: Any
    table: list[dict[str, Any]] = field(default_factory=list)

    def __str__(self) -> str:
        lines = [f"{'candidate':34s} {'validation NRMSE':>17s} {'fit s':>7s}  note"]
        for row in sorted(self.table, key=lambda r: r["nrmse"]):
            mark = " <- chosen" if row["name"] == self.name else ""
            note = row["error"] or (
                f"diverged at {row['diverged_at']}" if row["diverged_at"] is not None else ""
            )
            lines.append(
                f"{row['name']:34s} {row['nrmse']:17.4g} {row['fit_seconds']:7.2f}  {note}{mark}"
            )
        return "\n".join(lines)


def select(
    u: Any,
    y: Any,
    dt: float,
    kind: str = "generic",
    validation: float = 0.25,
    head: int = 10,
    candidates: list[str] | None = None,
    progress: bool = False,
) -> Selection:
    """Fit the candidates for ``kind`` and return the best by validation free run.

    Parameters
    ----------
    u, y : arrays (N, ...) or lists of them
        Inputs and measured outputs (angles in rad for the mechanism kinds).
    dt : float
        Sampling period (s).
    kind : {"mechanism", "closed_loop", "generic"}
        ``"mechanism"``: a torque or voltage drives it; ``"closed_loop"``: a controller
        closes the loop and the input is its reference; ``"generic"``: any plant
        (:data:`CANDIDATES` lists each kind's candidates).
    validation : float
        Fraction at the end of every recording held out for validation.
    head : int
        Validation samples that start each free run (its initial state is estimated
        from them) and are not scored.
    candidates : list of str, optional
        A subset of the kind's candidate names.
    progress : bool
        Print one line per candidate as it finishes.

    Returns
    -------
    Selection
        ``model`` is the winner as fitted on the training parts.
    """
    check_choice("kind", kind, tuple(CANDIDATES))
    if not 0.05 <= validation <= 0.5:
        raise ValueError(f"validation must be a fraction in [0.05, 0.5], got {validation!r}")
    head = check_int("head", head, 2)
    pool = CANDIDATES[kind]
    names = list(pool) if candidates is None else list(candidates)
    unknown = [n for n in names if n not in pool]
    if unknown:
        raise ValueError(f"unknown candidates {unknown} for kind {kind!r}; known: {list(pool)}")
    recs = as_recordings(u, y)
    train, valid = [], []
    for ui, yi in recs:
        cut = int(round(len(ui) * (1 - validation)))
        if len(ui) - cut < 2 * head:
            raise ValueError(
                f"a recording of {len(ui)} samples leaves {len(ui) - cut} for validation; "
                f"need at least {2 * head}: record longer or raise validation"
            )
        train.append((ui[:cut], yi[:cut]))
        valid.append((ui[cut:], yi[cut:]))
    n_in, n_out = recs[0][0].shape[1], recs[0][1].shape[1]
    rows, best = [], None
    for name in names:
        row = {"name": name, "nrmse": np.inf, "diverged_at": None, "fit_seconds": 0.0, "error": ""}
        start = time.perf_counter()
        try:
            model, options = pool[name](dt, n_in, n_out)
            if "horizon" in options:  # windows no longer than the shortest training part
                shortest = min(len(a) for a, _ in train)
                options["horizon"] = max(10, min(options["horizon"], shortest // 2))
            model.fit([a for a, _ in train], [b for _, b in train], **options)
            row["nrmse"], row["diverged_at"] = _validate(model, valid, head)
        except (ValueError, RuntimeError, np.linalg.LinAlgError, FloatingPointError) as exc:
            row["error"] = f"{type(exc).__name__}: {exc}"
        row["fit_seconds"] = time.perf_counter() - start
        rows.append(row)
        if np.isfinite(row["nrmse"]) and (best is None or row["nrmse"] < best[0]):
            best = (row["nrmse"], name, model)
        if progress:
            print(f"select: {name}: {row['nrmse']:.4g} ({row['fit_seconds']:.1f} s)", flush=True)
    if best is None:
        raise RuntimeError(
            "every candidate failed or diverged on validation:\n" + str(Selection("", None, rows))
        )
    return Selection(best[1], best[2], rows)


def _validate(model: Any, valid: list, head: int) -> tuple[float, int | None]:
    """Worst-channel free-run NRMSE over the validation parts, and a divergence sample."""
    worst = 0.0
    for ui, yi in valid:
        start = max(head, getattr(model, "max_lag", 0))
        with np.errstate(all="ignore"):
            sim = np.asarray(model.simulate(ui, yi[:start]), dtype=float).reshape(yi.shape)
        err, ref = sim[start:] - yi[start:], yi[start:]
        span = np.ptp(ref, axis=0)
        bad = ~np.isfinite(err).all(axis=1) | np.any(np.abs(err) > 10 * span + 1e-12, axis=1)
        if bad.any():
            return np.inf, int(start + np.argmax(bad))
        scale = np.std(ref, axis=0)
        worst = max(
            worst, float(np.max(np.sqrt(np.mean(err**2, axis=0)) / np.where(scale > 0, scale, 1.0)))
        )
    return worst, None
