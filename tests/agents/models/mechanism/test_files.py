"""The mechanism's file: round trips, the former classes' files, damaged and crafted files."""

from pathlib import Path

import numpy as np
import pytest

import honu_gym
from agents import LagrangianHONU, MechanismHONU, load_model
from agents.core.archive import load_archive, save_archive

OLD = Path(__file__).parent / "old_files"


@pytest.mark.parametrize(
    "name", ["consistent_pendulum", "consistent_arm", "free_pendulum", "free_arm"]
)
def test_files_of_the_former_classes_load_and_run_as_they_did(name):
    """Written by LagrangianHONU and the inverse-dynamics MechanismHONU before the merge.

    The free runs from their heads: the free structure's to rounding (its head was fitted
    by least squares then as now); the consistent one's within the former filter's head
    error (it filtered the head; the start is now fitted to it, which an exact head makes
    exact).
    """
    model = load_model(OLD / f"{name}.honu")
    assert isinstance(model, MechanismHONU)
    assert model.structure == name.split("_")[0]
    runs = np.load(OLD / f"{name}_runs.npz")
    for h in (2, 6):
        got = model.simulate(runs["u"], runs["y_head"][:h])
        tol = 1e-9 if model.structure == "free" else 3e-4 * np.max(np.abs(runs[f"head{h}"]))
        np.testing.assert_allclose(got, runs[f"head{h}"], rtol=0, atol=tol)


@pytest.mark.parametrize("structure", ["consistent", "free"])
def test_save_and_load_round_trip(tmp_path, structure):
    rec = honu_gym.record("honu_gym/TorsionalPendulum-v0", "steps", 600, seed=0)
    unit = MechanismHONU(0.05, structure=structure, coulomb=True)
    unit.fit(rec.u, rec.y)
    loaded = MechanismHONU.load(unit.save(tmp_path / "m.honu"))
    assert repr(loaded) == repr(unit) and loaded.equation() == unit.equation()
    np.testing.assert_array_equal(
        loaded.simulate(rec.u, rec.y[:6]), unit.simulate(rec.u, rec.y[:6])
    )
    with pytest.raises(RuntimeError, match="not fitted"):
        MechanismHONU(0.01).save(tmp_path / "empty.honu")


def test_the_former_name_warns_and_builds_the_consistent_structure():
    with pytest.warns(DeprecationWarning, match="structure='consistent'"):
        unit = LagrangianHONU(0.05, coulomb=True)
    assert isinstance(unit, MechanismHONU) and unit.structure == "consistent"


def crafted(tmp_path, path, **changes):
    meta, arrays = load_archive(path)
    meta = {k: v for k, v in meta.items() if "format" not in k}
    arrays = dict(arrays)
    for key, value in changes.items():
        (arrays if key in arrays else meta)[key] = value
    return save_archive(tmp_path / "crafted.honu", meta, arrays)


def test_crafted_settings_and_arrays_are_refused(tmp_path):
    rec = honu_gym.record("honu_gym/TorsionalPendulum-v0", "steps", 600, seed=0)
    unit = MechanismHONU(0.05)
    unit.fit(rec.u, rec.y)
    path = unit.save(tmp_path / "m.honu")
    theta = unit.theta.copy()
    theta[unit.terms.slices["viscous"]] = -1.0
    cases = [
        ({"theta": theta}, "friction is negative"),
        ({"reference": "false"}, "reference must be True or False"),
        ({"lag": 0.1}, "lag is set but actuator_lag is None"),
        ({"fixed": [0]}, "fixed must be one input gain"),
        ({"n_joints": 12}, "over the limit"),
        ({"n_joints": 100}, "over the limit"),
        ({"process_noise": np.array([1e300])}, "over 1e150"),
        ({"dt": 1e300}, "dt must be a finite number in"),
    ]
    for change, match in cases:
        with pytest.raises(ValueError, match=match):
            MechanismHONU.load(crafted(tmp_path, path, **change))
