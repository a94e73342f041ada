"""A mechanism's file: its settings and arrays, and the two older classes' files.

One format: the settings (every constructor argument), the structure's sizes, the fixed
parameters, and the arrays ``theta``, ``noise_std``, ``process_noise``, ``angle_scale``,
``velocity_scale``. Files of the former classes load too: ``LagrangianHONU`` (the
consistent structure, the same arrays) and the inverse-dynamics ``MechanismHONU``
(``mass``, ``bias``, ``gain``: the free structure, with an observer of neutral settings).
Every setting is checked by the constructor; the sizes a file implies are bounded before
anything is built (:func:`check_sizes`), so a small file cannot hang or exhaust memory.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from agents.core.checks import check_array, check_int, check_optional_positive, check_real

MAX_PARAMETERS = 20_000  # a mechanism with more is refused (P alone: 3 GB of normal equations)
OLD_FREE = (  # the settings of the former inverse-dynamics class
    "dt",
    "mass_degree",
    "gravity_degree",
    "velocity_degree",
    "velocity_trig_degree",
    "stencil",
    "stencil_order",
    "substeps",
    "outputs",
    "spring",
    "coulomb",
    "actuator_lag",
)
ARRAYS = ("noise_std", "process_noise", "angle_scale", "velocity_scale")


def features(length: int, degree: int) -> int:
    """Terms of ``col^degree`` of a vector of ``length`` whose entry 0 is 1."""
    return 1 if degree == 0 else math.comb(length + degree - 1, degree)


def lattice_points(n: int, radius: int) -> int:
    """Integer vectors of n entries with ``|k|_1 <= radius``."""
    return sum(2**k * math.comb(n, k) * math.comb(radius, k) for k in range(min(n, radius) + 1))


def parameter_count(unit: Any, n: int, m: int) -> tuple[int, int]:
    """``(parameters, inertia parameters)`` of ``unit``'s settings for n joints, m inputs.

    Computed from the sizes alone, before any term is built.
    """
    joints = unit.mass_joint_list(n)
    degree = unit.mass_degree if joints else 0
    if unit.structure == "free":
        l_m = features(1 + 2 * len(joints), degree)
        base = 1 + 2 * n
        l_h = features(base, unit.gravity_of(n)) + features(base, unit.velocity_trig_degree) * (
            features(1 + n, unit.velocity_degree) - 1
        )
        l_h += n * (unit.spring + (unit.coulomb is not False))
        return n * n * l_m + n * l_h + n * m, n * n * l_m
    k = n * features(1 + 2 * len(joints), degree)
    inertia = k * (k + 1) // 2
    waves = (lattice_points(n, unit.gravity_of(n)) - 1) // 2
    rest = 2 * waves + n * (1 + unit.spring + (unit.coulomb is not False) + unit.offset) + n * m
    return inertia + rest, inertia


def check_sizes(unit: Any, n: int, m: int) -> None:
    """Refuse a structure over :data:`MAX_PARAMETERS` parameters, naming what sets the count."""
    total, inertia = parameter_count(unit, n, m)
    if total > MAX_PARAMETERS:
        raise ValueError(
            f"{n} joints and {m} inputs give {total} parameters, over the limit of "
            f"{MAX_PARAMETERS}: {unit.size_hint(n, m)}"
        )


def memory_estimate(unit: Any, n: int, m: int, n_samples: int) -> int:
    """Bytes a fit of ``n_samples`` samples holds at its peak, linear in the samples.

    About twenty arrays of (samples x joints x parameters) floats (the per-sample features
    of the weak form for each width and smoother pass): measured, a peak of 7.5 GiB for
    36,300 samples of 7 joints and 195 parameters (160 bytes each).
    """
    return 160 * n_samples * n * parameter_count(unit, n, m)[0]


def memory_budget() -> int:
    """What a fit may hold: 80 % of the memory available now (``/proc/meminfo``), at most 8 GiB."""
    budget = 8 * 2**30
    try:
        with open("/proc/meminfo", encoding="ascii") as handle:
            for line in handle:
                if line.startswith("MemAvailable:"):
                    budget = min(budget, int(0.8 * int(line.split()[1]) * 1024))
    except OSError:  # not Linux: the fixed budget
        pass
    return budget


def check_memory(unit: Any, n: int, m: int, n_samples: int) -> None:
    """Refuse a fit whose :func:`memory_estimate` exceeds :func:`memory_budget`, with both."""
    need, budget = memory_estimate(unit, n, m, n_samples), memory_budget()
    if need > budget:
        raise MemoryError(
            f"a fit of {n_samples} samples of {n} joints would hold about {need / 2**30:.1f} "
            f"GiB, over the {budget / 2**30:.1f} GiB available: fit fewer samples (or "
            f"recordings), or fewer parameters ({unit.size_hint(n, m)})"
        )


def meta_of(unit: Any) -> dict:
    """The file's metadata of a fitted unit."""
    meta = {"class": "MechanismHONU", **{k: getattr(unit, k) for k in unit.SETTINGS}}
    meta.update(
        n_joints=unit.n_joints,
        n_inputs=unit.n_inputs,
        fixed=[int(i) for i in unit.fixed],
        coulomb_scale=unit.coulomb_scale,
        lag=unit.lag,
    )
    return meta


def arrays_of(unit: Any) -> dict:
    """The file's arrays of a fitted unit (with the training states its steps came from)."""
    out = {"theta": unit.theta, **{k: getattr(unit, k) for k in ARRAYS}}
    if unit.probes is not None:
        out["probe_states"], out["probe_inputs"] = unit.probes
    return out


def restore(cls: type, meta: dict, arrays: dict) -> Any:
    """The unit a file describes (any of the three formats), every entry checked."""
    if meta.get("class") == "MechanismHONU" and "structure" not in meta:
        return _old_free(cls, meta, arrays)
    settings = {k: meta[k] for k in cls.SETTINGS if k in meta}
    if meta.get("class") == "LagrangianHONU":
        settings["structure"] = "consistent"
    unit = cls(**settings)
    n = check_int("n_joints", meta["n_joints"], 1, 100)
    m = check_int("n_inputs", meta["n_inputs"], 1, 1000)
    check_sizes(unit, n, m)
    unit.use_terms(unit.terms_for(n, m))
    fixed = meta["fixed"]
    fixed = [fixed] if not isinstance(fixed, list) else fixed
    unit.fixed = np.array([check_int("fixed", i, 0, unit.terms.n_parameters - 1) for i in fixed])
    _options(unit, meta)
    theta = check_array("theta", arrays["theta"], (unit.terms.n_parameters,))
    expected = unit.terms.choose_fixed(None)[0] if unit.structure == "free" else None
    if expected is not None and not np.array_equal(np.sort(unit.fixed), np.sort(expected)):
        raise ValueError(f"fixed must be the mass diagonal's constants {expected.tolist()}")
    if unit.structure == "consistent":
        gain = unit.terms.slices["gain"]
        if unit.fixed.size != 1 or not gain.start <= unit.fixed[0] < gain.stop:
            raise ValueError(f"fixed must be one input gain (index {gain.start}..{gain.stop - 1})")
    if not np.all(np.abs(theta[unit.fixed]) == 1.0):
        raise ValueError("the fixed parameters must be +-1 (the model's torque unit)")
    if not unit.terms.is_consistent(theta):
        raise ValueError("its inertia is not positive definite or a friction is negative")
    unit.theta = theta
    for name, size in zip(ARRAYS, _array_sizes(unit), strict=True):
        a = check_real(name, arrays[name])
        if a.shape != (size,) or not np.all(np.isfinite(a)) or np.any(a < 0):
            raise ValueError(f"{name} must hold {size} finite values >= 0, got shape {a.shape}")
        if np.any(a > 1e150):
            raise ValueError(f"{name} holds values over 1e150: no physical scale is that large")
        setattr(unit, name, a)
    if "probe_states" in arrays:
        states = check_real("probe_states", arrays["probe_states"])
        count = states.shape[0] if states.ndim == 2 else 0
        states = check_array("probe_states", states, (min(max(count, 1), 1000), 2 * n))
        inputs = check_array("probe_inputs", arrays["probe_inputs"], (states.shape[0], m))
        unit.probes = (states, inputs)
    return unit


def _array_sizes(unit: Any) -> tuple[int, ...]:
    return unit.n_outputs, unit.n_joints, unit.n_joints, unit.n_joints


def _options(unit: Any, meta: dict) -> None:
    """The fitted Coulomb scale and lag, each only with its option."""
    unit.coulomb_scale = check_optional_positive("coulomb_scale", meta.get("coulomb_scale"))
    unit.lag = check_optional_positive("lag", meta.get("lag"))
    if unit.coulomb is False and unit.coulomb_scale is not None:
        raise ValueError("coulomb_scale is set but coulomb is False")
    if unit.actuator_lag is None and unit.lag is not None:
        raise ValueError("lag is set but actuator_lag is None")
    for name, value in (("coulomb_scale", unit.coulomb_scale), ("lag", unit.lag)):
        if value is not None and not 1e-9 <= value <= 1e6:
            raise ValueError(f"{name} must lie in [1e-9, 1e6], got {value!r}")


def _old_free(cls: type, meta: dict, arrays: dict) -> Any:
    """A file of the former inverse-dynamics class: the free structure it was."""
    settings = {k: meta[k] for k in OLD_FREE if k in meta}
    unit = cls(structure="free", mass_joints="all", **settings)
    gain = check_real("gain", arrays["gain"])
    if gain.ndim != 2 or not (1 <= gain.shape[0] <= 100 and 1 <= gain.shape[1] <= 1000):
        raise ValueError(f"gain must be (joints, inputs), got shape {gain.shape}")
    n, m = gain.shape
    check_sizes(unit, n, m)
    unit.use_terms(unit.terms_for(n, m))
    t = unit.terms
    mass = check_array("mass", arrays["mass"], (n, n, t.l))
    bias = check_array("bias", arrays["bias"], (n, t.l_h))
    unit.fixed = t.choose_fixed(None)[0]
    _options(unit, meta)
    theta = np.concatenate([mass.ravel(), bias.ravel(), check_array("gain", gain, (n, m)).ravel()])
    theta[unit.fixed] = 1.0
    unit.theta = theta
    scale = np.ones(n)  # no observer was fitted: neutral noise, a diffuse prior
    unit.noise_std = np.full(unit.n_outputs, 1e-6)
    unit.process_noise, unit.angle_scale, unit.velocity_scale = (
        1e-3 * scale,
        np.pi * scale,
        10 * scale,
    )
    return unit
