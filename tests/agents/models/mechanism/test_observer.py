"""The mechanism's observer: the filter, free runs from a head, predictions, the stream."""

import numpy as np
import pytest

import honu_gym
from agents import RLS, MechanismHONU
from agents.models.mechanism import kernel, observer
from tests.agents.plants_for_tests import steps

DT = 0.05


def record(u, **kwargs):
    return honu_gym.record("honu_gym/TorsionalPendulum-v0", np.asarray(u, float), **kwargs).y


@pytest.fixture(scope="module", params=["consistent", "free"])
def clean_pendulum(request):
    u = steps(np.random.default_rng(6), 3000, -2, 2, (20, 60))
    unit = MechanismHONU(
        DT, structure=request.param, mass_degree=0, gravity_degree=1, velocity_trig_degree=0
    )
    unit.fit(u, record(u)[:, 0])
    return unit


def test_the_initial_state_from_a_noisy_head_beats_two_samples(clean_pendulum):
    unit, wins, errors = clean_pendulum, 0, {2: [], 12: []}
    for seed in range(20):
        u = steps(np.random.default_rng(100 + seed), 60, -2, 2, (5, 15))
        truth = record(u, observe="state")  # [q, q'] of the plant
        noisy = truth[:, 0] + 0.02 * np.random.default_rng(seed).normal(size=60)
        for h in errors:  # the state at sample 11, from the last h samples up to it
            x, _ = observer.head_state(unit, u[12 - h : 11, None], noisy[12 - h : 12, None])
            errors[h].append(np.hypot(x[0] - truth[11, 0], DT * (x[1] - truth[11, 1])))
        wins += errors[12][-1] < errors[2][-1]
    assert wins >= 16 and np.mean(errors[12]) < 0.5 * np.mean(errors[2])


def test_the_free_run_reads_only_its_head_and_is_exact_from_an_exact_one(clean_pendulum):
    u = steps(np.random.default_rng(7), 400, -2, 2, (20, 60))
    y = record(u)[:, 0]
    changed = y.copy()
    changed[20:] += 1e6  # later measurements must not move the run or its divergence limit
    run = clean_pendulum.simulate(u, y[:20])
    np.testing.assert_array_equal(run, clean_pendulum.simulate(u, changed[:20]))
    assert np.max(np.abs(run - y)) < 1e-5
    two = clean_pendulum.simulate(u, y[:2])  # two exact samples fix the state
    assert np.max(np.abs(two - y)) < 1e-5


def test_predictions_ahead_run_from_filtered_states(clean_pendulum):
    u = steps(np.random.default_rng(8), 300, -2, 2, (20, 60))
    y = record(u)[:, 0]
    one = clean_pendulum.predict(u, y)
    assert np.max(np.abs(one - y)[2:]) < 1e-5
    # a horizon as long as the record is the free run from the head
    np.testing.assert_allclose(
        clean_pendulum.predict(u, y, steps_ahead=298), clean_pendulum.simulate(u, y[:2]), atol=1e-12
    )
    ten = clean_pendulum.predict(u, y, steps_ahead=10)
    assert np.all(np.isfinite(ten)) and np.max(np.abs(ten - y)) < 1e-4


@pytest.mark.parametrize("structure", ["consistent", "free"])
def test_the_stream_is_the_batch_filter_pass(structure):
    rec = honu_gym.record("honu_gym/TorsionalPendulum-v0", "multisine", 800, seed=1, noise_std=0.01)
    unit = MechanismHONU(DT, structure=structure)
    unit.fit(rec.u, rec.y)
    x_post = observer.filter_record(unit, rec.u, rec.y)[0]
    state = unit.start(rec.y[:1])
    np.testing.assert_allclose(state.x, x_post[0], rtol=1e-12)
    for k in range(200):
        unit.step(state, rec.u[k])
        unit.observe(state, rec.y[k + 1])
        np.testing.assert_allclose(state.x, x_post[k + 1], rtol=1e-9, atol=1e-12)
    rows = np.array([state.x, x_post[5]])
    nxt, out = unit.step_rows(rows, rec.u[:2])
    for b in range(2):  # the batched step is the stream's, row for row
        s = unit.start(rec.y[:1])
        s.x = rows[b].copy()
        np.testing.assert_allclose(unit.step(s, rec.u[b]), out[b], rtol=1e-13)


@pytest.mark.parametrize("structure", ["consistent", "free"])
def test_the_balance_of_the_exact_states_holds_and_rls_adapts(structure):
    rec = honu_gym.record("honu_gym/TorsionalPendulum-v0", "steps", 3000, seed=3)
    unit = MechanismHONU(DT, structure=structure, substeps=4)
    unit.fit(rec.u, rec.y)
    rows = np.array(
        [unit.balance_rows(rec.state[k], rec.state[k + 1], rec.u[k]) for k in range(100, 200)]
    )
    assert np.max(np.abs(rows @ unit.theta)) < 1e-2 * np.max(np.abs(rows[..., unit.fixed]))
    truth = unit.theta.copy()

    def residual():  # the balance of the exact states under the unit's parameters
        return float(np.sqrt(np.mean((rows @ unit.theta) ** 2)))

    theta = truth.copy()
    theta[unit.free_mask] *= 1.1  # 10 % off: RLS on the measured balance brings it back
    unit.set_theta(theta)
    off = residual()
    learner = RLS(lam=0.999)
    learner.reset(unit.parameters.shape, float)
    state, used = unit.start(rec.y[:2], rec.u[:1]), 0
    for k in range(2, 2900):
        unit.step(state, rec.u[k - 1])
        row = unit.adaptation(state, rec.y[k])
        assert row is None or k >= unit.stencil - 1  # a full stencil of measurements first
        if row is not None:
            used += 1
            w, accepted = learner.update(unit.parameters, *row)
            if accepted:
                unit.parameters = w
        unit.observe(state, rec.y[k])
    assert used > 0.6 * 2900  # every window but those across an input step (held 20-60)
    # measured: 0.081 (consistent), 0.20 (free: collinear terms share the correction)
    assert residual() < (0.15 if structure == "consistent" else 0.3) * off


def test_the_observer_is_the_kalman_filter_on_a_mass_spring_damper():
    """A linear model (constant mass, spring, damper): the EKF is the textbook Kalman filter."""
    unit = MechanismHONU(0.05, gravity_degree=0, spring=True, substeps=4)
    unit.use_terms(unit.terms_for(1, 1))
    t = unit.terms
    unit.fixed = np.array([t.slices["gain"].start])
    theta = np.zeros(t.n_parameters)
    theta[t.slices["inertia"]], theta[t.slices["spring"]] = 0.5, 4.0
    theta[t.slices["viscous"]], theta[t.slices["gain"]] = 0.3, 1.0
    unit.set_theta(theta)
    unit.noise_std, unit.process_noise = np.array([0.01]), np.array([0.5])
    unit.angle_scale, unit.velocity_scale = np.array([1.0]), np.array([2.0])
    rng = np.random.default_rng(0)
    u = rng.uniform(-1, 1, (300, 1))
    z = np.cumsum(rng.normal(size=(300, 1)), axis=0) * 0.01
    x_post = observer.filter_record(unit, u, z)[0]
    # the discrete model measured from the step itself: x+ = F x + G u (it is linear)
    buffers = kernel.stepper(1, 2, unit.kernel_model())

    def step(s, v):
        return kernel.step(
            np.array(s, float), np.array([v]), unit.kernel_model(), 1, 0.0125, 4, buffers
        )

    g = step([0.0, 0.0], 1.0)
    f = np.column_stack([step([1.0, 0.0], 0.0), step([0.0, 1.0], 0.0)])
    q, h = observer.process_covariance(unit), np.array([[1.0, 0.0]])
    r = np.array([[1e-4]])
    x, p = observer.initial(unit, z[0], u[0])
    xs = []
    for k in range(300):
        if k:
            x, p = f @ xs[-1] + g * u[k - 1, 0], f @ p @ f.T + q
        gain = p @ h.T / (h @ p @ h.T + r)
        x = x + (gain @ (z[k] - h @ x)).ravel()
        p = (np.eye(2) - gain @ h) @ p
        xs.append(x)
    np.testing.assert_allclose(x_post, np.array(xs), rtol=1e-8, atol=1e-10)
