"""Models print one short line: their class, the settings that differ, their size."""

import numpy as np

from agents import MechanismHONU, TankCascadeHONU


def test_models_print_their_non_default_settings_and_size_on_one_line():
    assert (
        repr(MechanismHONU(0.05, coulomb=True))
        == "MechanismHONU(dt=0.05, coulomb=True; not fitted)"
    )
    assert repr(TankCascadeHONU(4.0)) == "TankCascadeHONU(dt=4.0; not fitted)"
    assert repr(MechanismHONU(0.01)) == "MechanismHONU(dt=0.01; not fitted)"
    u = np.repeat(np.random.default_rng(0).uniform(-2, 2, 60), 30)[:1500, None]
    y, s = np.zeros(1500), np.zeros(2)
    for k in range(1499):  # 0.2 q'' + 0.5 q' + 2 sin q = u, explicit Euler on 20 substeps
        for _ in range(20):
            s = s + 0.0025 * np.array([s[1], (u[k, 0] - 2 * np.sin(s[0]) - 0.5 * s[1]) / 0.2])
        y[k + 1] = s[0]
    unit = MechanismHONU(0.05)
    unit.fit(u, y)
    text = repr(unit)
    assert text == f"MechanismHONU(dt=0.05; 1 joint(s), 1 input(s), {unit.n_parameters} parameters)"
