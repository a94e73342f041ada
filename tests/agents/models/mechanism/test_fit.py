"""The mechanism's fit on both structures: recovery of known constants, noise, options."""

import numpy as np
import pytest

import honu_gym
from agents import MechanismHONU
from honu_gym.excitation import multisine
from tests.agents.models.mechanism.test_kernel import true_arm_theta
from tests.agents.plants_for_tests import steps

DT = 0.05
J = 4 / 3 / 3 * (2 / 3) ** 2  # the pendulum's inertia, gravity torque and damping
MGL = 9.81 / 3 * (2 / 3)
FD = 0.6


def record(u, env_id="honu_gym/TorsionalPendulum-v0", **kwargs):
    """The plant's outputs (N, p) under ``u``, from reset(seed=0) (the data recipe)."""
    return honu_gym.record(env_id, np.asarray(u, float), **kwargs).y


def smooth_torque(seed, n=4000):
    """A multisine up to 1 Hz: no two samples hold the same torque."""
    return np.clip(multisine(np.random.default_rng(seed), n, DT, 1.0, amplitude=1.2), -3, 3)


def free_pendulum(**kwargs):
    """The free structure of ``q'' + b1 + b2 sin q + b3 cos q + b4 q' = g u``."""
    return MechanismHONU(
        DT,
        structure="free",
        mass_degree=0,
        gravity_degree=1,
        velocity_degree=1,
        velocity_trig_degree=0,
        **kwargs,
    )


def constants(unit):
    """J, m g l and fd of either structure's fitted pendulum."""
    t = unit.terms
    if unit.structure == "free":
        _, bias, gain = t.arrays(unit.theta)
        j = 1 / gain[0, 0]
        return j, bias[0, 1] * j, bias[0, 3] * j
    scale = t.block(unit.theta, "gain")[0, 0]
    pot = t.block(unit.theta, "potential")
    return (
        t.block(unit.theta, "inertia")[0] / scale,
        -pot[t.feature_names()[1].index("cos(q1)")] / scale,
        t.block(unit.theta, "viscous")[0] / scale,
    )


@pytest.mark.slow
def test_the_free_pendulum_over_the_top_is_exact():
    rng = np.random.default_rng(1)
    u, u_test = steps(rng, 3000, -2.0, 2.0, (20, 60)), steps(rng, 1500, -2.5, 2.5, (20, 60))
    y, y_test = record(u)[:, 0], record(u_test)[:, 0]
    assert np.ptp(y_test) > 2 * np.pi > np.ptp(y)  # it turns over only in the test
    unit = MechanismHONU(0.05, structure="free")
    result = unit.fit(u, y)
    assert "central differences" in result.learners[0]
    _, bias, gain = unit.terms.arrays(unit.theta)
    assert gain[0, 0] == pytest.approx(1 / J, rel=1e-5)
    assert bias[0, 1] == pytest.approx(MGL / J, rel=1e-5)  # sin(theta)
    assert np.max(np.abs(unit.simulate(u_test, y_test[:6]) - y_test)) < 1e-5


@pytest.mark.parametrize("structure", ["consistent", "free"])
def test_the_weak_form_recovers_the_pendulum_from_a_noisy_multisine(structure):
    for seed in range(2):
        u = smooth_torque(seed)
        y = record(u)[:, 0]
        noisy = y + 0.05 * np.std(y) * np.random.default_rng(seed + 50).normal(size=y.shape)
        unit = free_pendulum() if structure == "free" else MechanismHONU(DT, structure=structure)
        result = unit.fit(u, noisy, estimator="weak")
        assert "weak-form" in result.learners[0]
        np.testing.assert_allclose(constants(unit), (J, MGL, FD), rtol=0.02)


def test_central_differences_need_held_inputs_and_the_weak_form_does_not():
    u = smooth_torque(3, 1500)
    y = record(u)[:, 0]
    with pytest.raises(ValueError, match="only 0 samples lie inside held inputs"):
        free_pendulum().fit(u, y, estimator="differences")
    unit = free_pendulum()
    unit.fit(u, y)  # "auto": the inputs are not held steps, so the weak form
    assert "weak-form" in unit.result.learners[0]
    np.testing.assert_allclose(constants(unit), (J, MGL, FD), rtol=1e-3)


@pytest.mark.slow
def test_on_noisy_held_steps_the_weak_form_beats_central_differences():
    errors = {"weak": [], "differences": []}
    for seed in range(3):
        u = steps(np.random.default_rng(seed), 4000, -2, 2, (20, 60))
        y = record(u)[:, 0]
        noisy = y + 0.05 * np.std(y) * np.random.default_rng(seed + 9).normal(size=y.shape)
        for estimator in errors:
            unit = free_pendulum(stencil=21, stencil_order=3)
            unit.fit(u, noisy, estimator=estimator)
            errors[estimator].append(np.max(np.abs(np.array(constants(unit)) / (J, MGL, FD) - 1)))
    assert max(errors["weak"]) < 0.02
    assert max(errors["weak"]) < min(errors["differences"]), errors


def test_the_consistent_fit_recovers_the_clean_arm():
    rec = honu_gym.record(
        "honu_gym/PlanarManipulator-v0", "steps", 3000, seed=2, amplitude=0.3, drive="joint1"
    )
    unit = MechanismHONU(0.01)
    result = unit.fit(rec.u, rec.y, sparsity=0.01)
    assert result.status == "converged"
    assert unit.terms.is_consistent(unit.theta)
    truth = true_arm_theta(unit.terms)
    q = np.random.default_rng(1).uniform(-np.pi, np.pi, (50, 2))
    np.testing.assert_allclose(unit.mass_matrix(q), unit.terms.mass(truth, q), rtol=0, atol=2e-3)
    pot = unit.terms.block(unit.theta, "potential")
    np.testing.assert_allclose(pot, unit.terms.block(truth, "potential"), atol=0.02)
    np.testing.assert_allclose(unit.terms.block(unit.theta, "viscous"), 0.1, rtol=0.02)


@pytest.mark.slow
@pytest.mark.slow
def test_parameter_recovery_on_the_noisy_arm():
    """1 % output noise: the physical constants within 2 % (the refined fit)."""
    rec = honu_gym.record(
        "honu_gym/PlanarManipulator-v0", "steps", 4000, seed=0, amplitude=0.3, drive="joint1"
    )
    rng = np.random.default_rng(7)
    y = rec.y + 0.01 * np.std(rec.y, axis=0) * rng.normal(size=rec.y.shape)
    unit = MechanismHONU(0.01)
    unit.fit(rec.u, y, sparsity=0.01, mode="dynamic")
    truth = true_arm_theta(unit.terms)
    _, chi = unit.terms.feature_names()
    pot, ref = unit.terms.block(unit.theta, "potential"), unit.terms.block(truth, "potential")
    for name in ("cos(q1)", "cos(q1+q2)"):
        assert pot[chi.index(name)] == pytest.approx(ref[chi.index(name)], rel=0.02)
    np.testing.assert_allclose(unit.terms.block(unit.theta, "viscous"), 0.1, rtol=0.02)
    for q2 in (0.0, 1.0, 2.0):
        q = np.array([[0.0, q2]])
        m, m_true = unit.mass_matrix(q)[0], unit.terms.mass(truth, q)[0]
        np.testing.assert_allclose(m[[0, 0, 1], [0, 1, 1]], m_true[[0, 0, 1], [0, 1, 1]], rtol=0.02)


@pytest.mark.parametrize("structure", ["consistent", "free"])
def test_a_p_loop_is_identified_with_its_spring_as_its_gain(structure):
    """The P-controlled pendulum (kp 2): J/kp, m g l/kp and fd/kp, no separate spring."""
    rec = honu_gym.record("honu_gym/PControlledPendulum-v0", "steps", 3000, seed=0, amplitude=0.3)
    options = {"substeps": 4, "reference": True}
    unit = MechanismHONU(0.05, **options) if structure == "consistent" else free_pendulum(**options)
    unit.fit(rec.u, rec.y)
    kp = 2.0  # the loop's torque kp (u - q): the constants in its unit
    np.testing.assert_allclose(constants(unit), np.array([J, MGL, FD]) / kp, rtol=1e-3)
    assert "(u1 - q1)" in unit.equation()
    with pytest.raises(ValueError, match="one angle per joint: 2 joints, 1 inputs"):
        MechanismHONU(0.05, reference=True).terms_for(2, 1)


def simulate_plant(u, tau_lag, coulomb):
    """``J q'' + fd q' + c tanh(q' / 0.05) + mgl sin q = x``, ``tau x' = u - x`` (RK4)."""

    def f(s, uk):
        q, v, x = s
        acc = (x - FD * v - coulomb * np.tanh(v / 0.05) - MGL * np.sin(q)) / J
        return np.array([v, acc, (uk - x) / tau_lag])

    s, out, h = np.array([0.0, 0.0, u[0]]), [0.0], DT / 20
    for k in range(len(u) - 1):
        for _ in range(20):
            k1 = f(s, u[k])
            k2 = f(s + h / 2 * k1, u[k])
            k3 = f(s + h / 2 * k2, u[k])
            s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + f(s + h * k3, u[k]))
        out.append(s[0])
    return np.array(out)


@pytest.mark.parametrize("structure", ["consistent", "free"])
@pytest.mark.slow
def test_coulomb_friction_and_an_actuator_lag_are_fitted_and_saved(tmp_path, structure):
    u = smooth_torque(5, 3000)
    y = simulate_plant(u, tau_lag=0.1, coulomb=0.3)
    make = free_pendulum if structure == "free" else lambda **kw: MechanismHONU(DT, **kw)
    plain = make()
    plain.fit(u, y)
    unit = make(coulomb=True, actuator_lag="fit")
    unit.fit(u, y)
    assert unit.lag == pytest.approx(0.1, rel=0.5)  # a grid of dt x 2^k
    assert unit.coulomb_scale == pytest.approx(0.05, rel=0.7)
    err = [np.sqrt(np.mean((m.simulate(u, y[:10]) - y) ** 2)) for m in (plain, unit)]
    assert err[1] < 0.5 * err[0]
    back = MechanismHONU.load(unit.save(tmp_path / "m.npz"))
    assert (back.lag, back.coulomb_scale) == (unit.lag, unit.coulomb_scale)
    np.testing.assert_allclose(back.simulate(u, y[:10]), unit.simulate(u, y[:10]))


def test_a_sparse_weak_fit_finds_the_pendulum_s_terms_and_refine_keeps_them():
    u = smooth_torque(8, 3000)
    y = record(u)[:, 0]
    noisy = y + 0.01 * np.std(y) * np.random.default_rng(8).normal(size=y.shape)
    unit = MechanismHONU(
        DT, structure="free", mass_degree=0, gravity_degree=1, velocity_trig_degree=0
    )
    unit.fit(u, noisy, estimator="weak", sparsity=0.003)
    _, bias, _ = unit.terms.arrays(unit.theta)
    names = unit.terms.feature_names()[1]
    assert [n for n, b in zip(names, bias[0], strict=True) if b != 0] == ["sin(q1)", "q1'"]
    unit.refine(u, noisy, horizon=500)
    assert np.count_nonzero(unit.parameters) == 3
    np.testing.assert_allclose(constants(unit), (J, MGL, FD), rtol=0.01)


@pytest.fixture(scope="module")
def noisy_pendulum():
    u = steps(np.random.default_rng(4), 3000, -2.0, 2.0, (20, 60))
    y = record(u)[:, 0]
    rng = np.random.default_rng(5)
    return u, y, y + 0.05 * np.std(y) * rng.normal(size=y.shape)


@pytest.mark.parametrize("structure", ["consistent", "free"])
@pytest.mark.slow
def test_refining_on_the_free_run_finds_the_output_error_optimum(noisy_pendulum, structure):
    """The constants after the refinement: those of the former classes' refinements.

    Before the merge the inverse-dynamics class's refinement (its own tangent Jacobian)
    gave J, m g l, fd = 0.19708, 2.1759, 0.60068 and the consistent class's 0.19720,
    2.1773, 0.60071 on this record (true 0.19753, 2.1800, 0.6); one refinement now.
    """
    u, y, noisy = noisy_pendulum
    before = {"free": (0.19708, 2.1759, 0.60068), "consistent": (0.19720, 2.1773, 0.60071)}
    unit = free_pendulum(stencil=21, stencil_order=6) if structure == "free" else MechanismHONU(DT)
    unit.fit(u, noisy)
    static = np.array(constants(unit))
    result = unit.refine(u, noisy, horizon=200)
    assert result.status == "converged" and result.loss[-1] < result.loss[0]
    np.testing.assert_allclose(constants(unit), before[structure], rtol=2e-3)
    assert np.max(np.abs(np.array(constants(unit)) / (J, MGL, FD) - 1)) < 0.01
    assert not np.allclose(static, constants(unit), rtol=1e-6)  # it moved


@pytest.mark.slow
def test_refine_keeps_weights_that_diverge_and_checks_its_arguments(noisy_pendulum):
    u, y, _ = noisy_pendulum
    unit = free_pendulum()
    with pytest.raises(RuntimeError, match="not fitted"):
        unit.refine(u, y)
    unit.fit(u, y)
    theta = unit.theta.copy()
    theta[unit.terms.index("bias", 0, 3)] = -50.0  # negative friction: the free run blows up
    unit.set_theta(theta)
    result = unit.refine(u, y, horizon=500)
    assert result.status == "diverged"
    assert unit.theta[unit.terms.index("bias", 0, 3)] == -50.0
    with pytest.raises(ValueError, match="no record holds a window of 5000 samples"):
        unit.refine(u, y, horizon=5000)


def test_a_free_fit_that_diverges_on_its_data_says_so_and_the_consistent_one_does_not():
    """The noisy arm (5 %): the unconstrained inverse dynamics amplifies its own data."""
    rec = honu_gym.record(
        "honu_gym/PlanarManipulator-v0", "steps", 2000, seed=0, amplitude=0.3, drive="joint1"
    )
    noise = np.random.default_rng(0).normal(size=rec.y.shape)
    y = rec.y + 0.05 * np.std(rec.y, axis=0) * noise
    result = MechanismHONU(0.01, structure="free", substeps=1).fit(rec.u, y)
    assert result.status == "diverged"
    assert "free run diverges on training record 0 at sample" in result.message
    assert "structure='consistent'" in result.message
    assert MechanismHONU(0.01).fit(rec.u, y).status == "converged"


def test_bad_settings_and_short_records_are_refused():
    for kwargs, match in [
        ({"dt": 0.0}, "dt must be a finite number"),
        ({"dt": 0.1, "stencil": 8}, "stencil must be odd"),
        ({"dt": 0.1, "stencil": 7, "stencil_order": 7}, "stencil_order must be an integer <= 6"),
        ({"dt": 0.1, "mass_degree": -1}, "mass_degree must be an integer >= 0"),
        ({"dt": 0.1, "structure": "rigid"}, "structure must be one of"),
        ({"dt": 0.1, "outputs": "velocity"}, "outputs must be one of"),
        ({"dt": 0.1, "coulomb": "yes"}, "coulomb must be one of"),
        ({"dt": 0.1, "spring": "false"}, "spring must be True or False"),
        ({"dt": 0.1, "structure": "free", "offset": True}, "has it already"),
    ]:
        with pytest.raises(ValueError, match=match):
            MechanismHONU(**kwargs)
    unit = MechanismHONU(0.05)
    with pytest.raises(RuntimeError, match="not fitted"):
        unit.simulate(np.zeros(10), np.zeros(10))
    rec = honu_gym.record("honu_gym/TorsionalPendulum-v0", "steps", 400, seed=0)
    with pytest.raises(ValueError, match="at least 43 samples"):
        unit.fit(rec.u[:30] + np.linspace(0, 1, 30)[:, None], rec.y[:30])
    unit.fit(rec.u, rec.y)
    with pytest.raises(ValueError, match="predict needs y for every sample"):
        unit.predict(rec.u, rec.y[:10])
    with pytest.raises(ValueError, match="steps_ahead must be a positive integer"):
        unit.predict(rec.u, rec.y, steps_ahead=0)


def test_a_fit_predicted_over_memory_refuses_before_allocating(monkeypatch):
    import agents.models.mechanism.files as files

    rng = np.random.default_rng(0)
    u, y = rng.normal(size=(4000, 3)), rng.normal(size=(4000, 3))
    monkeypatch.setattr(files, "memory_budget", lambda: 10 * 2**20)  # 10 MiB
    built = []
    monkeypatch.setattr(MechanismHONU, "use_terms", lambda self, t: built.append(t))
    with pytest.raises(MemoryError, match=r"GiB.*mass_degree=1 over"):
        MechanismHONU(0.01).fit(u, y)
    assert built == []  # refused before any term was built
    assert files.memory_estimate(MechanismHONU(0.01), 3, 3, 8000) == 2 * files.memory_estimate(
        MechanismHONU(0.01), 3, 3, 4000
    )  # linear in the samples


@pytest.mark.parametrize("structure", ["consistent", "free"])
def test_a_given_process_noise_is_taken_relative_to_the_smoothed_accelerations(structure):
    from agents.models.mechanism import observer

    u = smooth_torque(3, 1500)
    y = record(u, noise_std=0.003)
    searched = (free_pendulum() if structure == "free" else MechanismHONU(DT)).fit(u, y)
    unit = free_pendulum() if structure == "free" else MechanismHONU(DT)
    unit.fit(u, y, width=81, process_noise=0.02)
    accel = observer.kinematic(y, DT, "angles")[2]  # the model-free smoother's q''
    np.testing.assert_allclose(unit.process_noise, 0.02 * (np.sqrt(np.mean(accel**2)) + 1e-9))
    # the fit stays good: the noise only weights the smoother passes and starts the runs
    assert searched.status == unit.result.status == "converged"
    assert np.max(np.abs(unit.simulate(u, y[:10]) - y)) < 0.05 * np.ptp(y)
    for bad in (0.0, -1.0, np.inf, "1e-2"):
        with pytest.raises(ValueError, match="process_noise"):
            unit.fit(u, y, process_noise=bad)
