"""The mechanism unit on any input: the weak form, its terms, and the head's initial state."""

import numpy as np
import pytest

import honu_gym
from agents.models.mechanism import MechanismHONU
from agents.models.mechanism_stream import head_fit
from honu_gym.excitation import multisine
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


def constants(unit):
    """J, m g l and fd of a fitted ``q'' + b1 + b2 sin q + b3 cos q + b4 q' = g u``."""
    j = 1 / unit.gain[0, 0]
    return j, unit.bias[0, 1] * j, unit.bias[0, 3] * j


def true_structure(**kwargs):
    return MechanismHONU(
        DT, mass_degree=0, gravity_degree=1, velocity_degree=1, velocity_trig_degree=0, **kwargs
    )


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_weak_form_recovers_the_pendulum_from_a_multisine_with_5_percent_noise(seed):
    u = smooth_torque(seed)
    y = record(u)[:, 0]
    noisy = y + 0.05 * np.std(y) * np.random.default_rng(seed + 50).normal(size=y.shape)
    unit = true_structure(stencil=21, stencil_order=3)
    result = unit.fit(u, noisy, estimator="weak")
    assert "weak form" in result.message
    np.testing.assert_allclose(constants(unit), (J, MGL, FD), rtol=0.01)  # measured <= 0.3 %


def test_central_differences_need_held_inputs_and_the_weak_form_does_not():
    u = smooth_torque(3, 1500)
    y = record(u)[:, 0]
    with pytest.raises(ValueError, match="only 0 samples lie inside held inputs"):
        true_structure().fit(u, y, estimator="differences")
    unit = true_structure()
    unit.fit(u, y)  # "auto": the inputs are not held steps, so the weak form
    assert "weak form" in unit.result.message
    np.testing.assert_allclose(constants(unit), (J, MGL, FD), rtol=1e-4)


def test_on_noisy_held_steps_the_weak_form_beats_central_differences():
    errors = {"weak": [], "differences": []}
    for seed in range(3):
        u = steps(np.random.default_rng(seed), 4000, -2, 2, (20, 60))
        y = record(u)[:, 0]
        noisy = y + 0.05 * np.std(y) * np.random.default_rng(seed + 9).normal(size=y.shape)
        for estimator in errors:
            unit = true_structure(stencil=21, stencil_order=3)
            unit.fit(u, noisy, estimator=estimator)
            errors[estimator].append(np.max(np.abs(np.array(constants(unit)) / (J, MGL, FD) - 1)))
    assert max(errors["weak"]) < 0.02  # measured 0.3-1.0 %
    assert max(errors["weak"]) < min(errors["differences"]), errors


def test_the_spring_term_identifies_the_p_controlled_pendulum():
    # J q'' + fd q' + mgl sin q = kp (r - q): the reference drives it, kp q is the spring
    u = np.clip(multisine(np.random.default_rng(4), 3000, DT, 0.5, amplitude=0.6), -3, 3)
    y = record(u, "honu_gym/PControlledPendulum-v0")[:, 0]
    unit = MechanismHONU(
        DT, mass_degree=0, gravity_degree=1, velocity_degree=1, velocity_trig_degree=0, spring=True
    )
    unit.fit(u, y)
    kp = 2.0
    assert unit.gain[0, 0] == pytest.approx(kp / J, rel=1e-4)
    assert unit.bias[0, -1] == pytest.approx(kp / J, rel=1e-4)  # the spring q
    assert "q1" in unit.equation().split(")")[-2]
    assert np.max(np.abs(unit.simulate(u, y[:10]) - y)) < 1e-3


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


def test_coulomb_friction_and_an_actuator_lag_are_fitted_and_saved(tmp_path):
    u = smooth_torque(5, 3000)
    y = simulate_plant(u, tau_lag=0.1, coulomb=0.3)
    plain = true_structure()
    plain.fit(u, y)
    unit = true_structure(coulomb=True, actuator_lag="fit")
    unit.fit(u, y)
    assert "Coulomb scale" in unit.result.message and "actuator lag" in unit.result.message
    assert unit.lag == pytest.approx(0.1, rel=0.6)  # a grid of dt x 2^k
    err = [np.sqrt(np.mean((m.simulate(u, y[:10]) - y) ** 2)) for m in (plain, unit)]
    assert err[1] < 0.5 * err[0]
    back = MechanismHONU.load(unit.save(tmp_path / "m.npz"))
    assert (back.lag, back.coulomb_scale) == (unit.lag, unit.coulomb_scale)
    np.testing.assert_allclose(back.simulate(u, y[:10]), unit.simulate(u, y[:10]))


@pytest.fixture(scope="module")
def clean_pendulum():
    u = steps(np.random.default_rng(6), 3000, -2, 2, (20, 60))
    unit = MechanismHONU(DT, mass_degree=0, gravity_degree=1, velocity_trig_degree=0)
    unit.fit(u, record(u)[:, 0])
    return unit


def test_the_initial_state_from_a_noisy_head_beats_two_samples(clean_pendulum):
    unit, wins, errors = clean_pendulum, 0, {2: [], 12: []}
    for seed in range(20):
        u = steps(np.random.default_rng(100 + seed), 60, -2, 2, (5, 15))
        truth = record(u, observe="state")  # [q, q'] of the plant
        noisy = truth[:, 0] + 0.02 * np.random.default_rng(seed).normal(size=60)
        for h in errors:  # the state at sample 11, from the last h samples up to it
            q, v, _ = head_fit(unit, u[None, 12 - h : 11, None], noisy[None, 12 - h : 12, None])
            errors[h].append(np.hypot(q[0, 0] - truth[11, 0], DT * (v[0, 0] - truth[11, 1])))
        wins += errors[12][-1] < errors[2][-1]
    assert wins >= 16 and np.mean(errors[12]) < 0.5 * np.mean(errors[2])


def test_the_free_run_reads_only_its_head(clean_pendulum):
    u = steps(np.random.default_rng(7), 400, -2, 2, (20, 60))
    y = record(u)[:, 0]
    changed = y.copy()
    changed[20:] += 1e6  # later measurements must not move the run or its divergence limit
    np.testing.assert_array_equal(
        clean_pendulum.simulate(u, y[:20]), clean_pendulum.simulate(u, changed[:20])
    )
    assert np.max(np.abs(clean_pendulum.simulate(u, y[:20]) - y)) < 1e-5


def test_a_sparse_weak_fit_finds_the_pendulum_s_terms_and_refine_keeps_them():
    u = smooth_torque(8, 3000)
    y = record(u)[:, 0]
    noisy = y + 0.01 * np.std(y) * np.random.default_rng(8).normal(size=y.shape)
    unit = MechanismHONU(
        DT, mass_degree=0, gravity_degree=1, velocity_trig_degree=0, stencil=21, stencil_order=3
    )
    unit.fit(u, noisy, estimator="weak", sparsity=0.003)
    _, names = unit.term_name_lists(1)
    kept = [n for n, k in zip(names, unit.support[0, :-1], strict=True) if k]
    assert kept == ["sin(q1)", "q1'"] and unit.support[0, -1]  # and the gain
    unit.refine(u, noisy, horizon=500)
    assert np.count_nonzero(unit.parameters) == 3
    np.testing.assert_allclose(constants(unit), (J, MGL, FD), rtol=0.01)
