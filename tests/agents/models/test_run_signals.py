"""Both mechanism structures check their run's signals up front, with the same errors."""

from pathlib import Path

import numpy as np
import pytest

from agents import MechanismHONU


def pendulum(n=900):
    u = np.repeat(np.random.default_rng(0).uniform(-2, 2, n // 30 + 1), 30)[:n]
    y, s = np.zeros(n), np.zeros(2)
    for k in range(n - 1):  # 0.2 q'' + 0.5 q' + 2 sin q = u, explicit Euler on 20 substeps
        for _ in range(20):
            s = s + 0.0025 * np.array([s[1], (u[k] - 2 * np.sin(s[0]) - 0.5 * s[1]) / 0.2])
        y[k + 1] = s[0]
    return u, y


def free(**options):
    return MechanismHONU(
        0.05, structure="free", mass_degree=0, gravity_degree=1, velocity_trig_degree=0, **options
    )


@pytest.fixture(scope="module", params=["consistent", "free"])
def fitted(request):
    u, y = pendulum()
    model = MechanismHONU(0.05) if request.param == "consistent" else free()
    model.fit(u, y)
    return model, u, y


def test_bad_signals_are_refused_before_any_run(fitted):
    model, u, y = fitted
    with pytest.raises(ValueError, match="simulate: u must be finite; sample 5 is not"):
        model.simulate(np.where(np.arange(len(u)) == 5, np.nan, u), y[:6])
    with pytest.raises(ValueError, match="u has 2 input column"):
        model.simulate(np.column_stack([u, u]), y[:6])
    with pytest.raises(ValueError, match="y has 2 output column"):
        model.simulate(u, np.column_stack([y, y])[:6])
    with pytest.raises(ValueError, match="predict needs y for every sample of u"):
        model.predict(u, y[:100])
    with pytest.raises(ValueError, match="must hold real numbers, got complex"):
        model.simulate(u + 0j, y[:6])
    with pytest.raises(ValueError, match="must hold real numbers"):
        model.simulate(u.astype(str), y[:6])
    with pytest.raises(ValueError, match="u is empty"):
        model.simulate(np.zeros(0), y[:6])
    with pytest.raises(ValueError, match="transposed"):
        model.simulate(np.tile(u[:1], (1, 5)), y[:6])  # one sample of five "inputs"
    run = model.simulate(u, y[:6])  # the good call still runs, the same length
    assert run.shape == u.shape and np.all(np.isfinite(run))


def test_a_nan_never_stays_in_the_stream_state(fitted):
    model, u, y = fitted
    u2, y2 = u.reshape(-1, 1), y.reshape(-1, 1)
    m = model.max_lag
    state = model.start(y2[:m], u2[: m - 1])
    for k in range(m, 200):
        if k == 50:
            with pytest.raises(ValueError, match="step: the input must be 1 finite value"):
                model.step(state, [np.nan])
        prediction = model.step(state, u2[k - 1])
        if k == 80:
            model.observe(state, [np.nan])  # a lost sample: skipped
        else:
            model.observe(state, y2[k])
    assert prediction is not None and np.all(np.isfinite(prediction))
    assert abs(prediction[0] - y2[199, 0]) < 0.05  # still tracking the plant


def test_a_diverged_stream_state_recovers_at_the_next_good_measurement(fitted):
    model, u, y = fitted
    u2, y2 = u.reshape(-1, 1), y.reshape(-1, 1)
    m = model.max_lag
    state = model.start(y2[:m], u2[: m - 1])
    for k in range(m, 60):
        model.step(state, u2[k - 1])
        model.observe(state, y2[k])
    state.x = np.full_like(state.x, np.nan)  # as a divergence leaves it
    outs = []
    for k in range(60, 120):
        outs.append(model.step(state, u2[k - 1]))
        model.observe(state, y2[k])
    assert outs[-1] is not None and abs(outs[-1][0] - y2[119, 0]) < 0.05


@pytest.mark.parametrize("cls", ["consistent", "free"])
def test_degenerate_fits_teach_instead_of_reporting_converged(cls):
    u, y = pendulum()

    def fit(u, y):
        if cls == "consistent":
            return MechanismHONU(0.05).fit(u, y)
        return free().fit(u, y, estimator="weak")

    with pytest.raises(ValueError, match="the input never changes.*does not excite"):
        fit(np.zeros_like(u), y)
    with pytest.raises(ValueError, match="too few equations for the"):
        fit(u[:45], y[:45])
    with pytest.raises(ValueError, match="y holds values up to 2e\\+200.*rescale"):
        fit(u, y * 1e200)


def test_crafted_mechanism_and_tank_files_never_reach_compiled_code(tmp_path):
    from agents import TankCascadeHONU
    from agents.core.archive import load_archive, save_archive

    # a file of the former inverse-dynamics class: mass (1, 1, 1), bias (1, 4), gain (1, 1)
    meta, arrays = load_archive(Path(__file__).parent / "mechanism/old_files/free_pendulum.honu")
    meta = {k: v for k, v in meta.items() if "format" not in k}
    for key, bad in (("mass", np.zeros((1, 1, 3))), ("bias", np.zeros((1, 1)))):
        save_archive(tmp_path / "bad.honu", meta, {**arrays, key: bad})
        with pytest.raises(ValueError, match=f"damaged unit file: {key} must have shape"):
            MechanismHONU.load(tmp_path / "bad.honu")
    save_archive(tmp_path / "nan.honu", meta, {**arrays, "gain": np.full((1, 1), np.nan)})
    with pytest.raises(ValueError, match="gain must be finite"):
        MechanismHONU.load(tmp_path / "nan.honu")
    tank = TankCascadeHONU(4.0)
    tank.set_weights([[0.1, 0.2, -0.3, 0.0], [0.0, 0.3, -0.3, 0.0]], [0.0])
    meta, arrays = load_archive(tank.save(tmp_path / "t.honu"))
    for key in ("weights", "spill"):
        save_archive(tmp_path / "bad.honu", meta, {**arrays, key: np.zeros(0)})
        with pytest.raises(ValueError, match=f"damaged unit file: {key} must have shape"):
            TankCascadeHONU.load(tmp_path / "bad.honu")


def test_absurd_counts_in_a_file_are_refused_at_load(tmp_path):
    from agents import TankCascadeHONU
    from agents.core.archive import load_archive, save_archive

    tank = TankCascadeHONU(4.0)
    tank.set_weights([[0.1, 0.2, -0.3, 0.0], [0.0, 0.3, -0.3, 0.0]], [0.0])
    meta, arrays = load_archive(tank.save(tmp_path / "t.honu"))
    for key, value in (("substeps", 10**9), ("n_tanks", 10**7), ("n_init", 10**9)):
        save_archive(tmp_path / "bad.honu", {**meta, key: value}, arrays)
        with pytest.raises(ValueError, match=f"damaged unit file: {key} must be an integer <="):
            TankCascadeHONU.load(tmp_path / "bad.honu")
    u, y = pendulum()
    unit = MechanismHONU(0.05)
    unit.fit(u, y)
    meta, arrays = load_archive(unit.save(tmp_path / "l.honu"))
    save_archive(tmp_path / "bad.honu", {**meta, "substeps": 10**9}, arrays)
    with pytest.raises(ValueError, match="substeps must be an integer <= 10000"):
        MechanismHONU.load(tmp_path / "bad.honu")
