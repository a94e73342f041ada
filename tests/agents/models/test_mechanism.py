import gymnasium
import numpy as np
import pytest

import honu_gym  # noqa: F401 - registers the plants
from agents.models.mechanism import MechanismHONU
from honu_gym.manipulator import manipulator_dynamics
from tests.agents.plants_for_tests import steps


def record(u, env_id="honu_gym/PlanarManipulator-v0", **kwargs):
    env = gymnasium.make(env_id, max_episode_steps=None, **kwargs)
    obs, _ = env.reset(seed=0)
    y = [obs]
    for k in range(len(u) - 1):
        y.append(env.step(np.atleast_1d(u[k]))[0])
    return np.array(y)


@pytest.fixture(scope="module")
def arm():
    u = steps(np.random.default_rng(2), 3000, -3, 3, (20, 60))
    u_test = steps(np.random.default_rng(102), 1500, -4, 4, (20, 60))
    y, y_test = record(u, drive="joint1"), record(u_test, drive="joint1")
    unit = MechanismHONU(0.01)
    unit.fit(u, y)
    return unit, (u, y), (u_test, y_test)


def test_the_arm_s_accelerations_match_its_equations_beyond_the_training_range(arm):
    # the weights themselves are not unique for a free joint (its equation, homogeneous,
    # may be added to the driven joint's); the accelerations they imply are
    unit = arm[0]
    env = gymnasium.make("honu_gym/PlanarManipulator-v0", drive="joint1")
    plant = env.unwrapped.plant
    rng = np.random.default_rng(3)
    x = np.column_stack([rng.uniform(-np.pi, np.pi, (500, 2)), rng.uniform(-4, 4, (500, 2))])
    tau = rng.uniform(-5, 5, (500, 1))
    truth = manipulator_dynamics(
        np.zeros(500), x, np.column_stack([tau, np.zeros(500)]), (plant.params, plant.payload)
    )[:, 2:]
    got = unit.accelerations(x[:, :2], x[:, 2:], tau)
    np.testing.assert_allclose(got, truth, rtol=1e-3, atol=1e-3 * np.max(np.abs(truth)))


def test_the_arm_runs_free_at_larger_torques_than_it_was_trained_on(arm):
    unit, _, (u_test, y_test) = arm
    y = arm[1][1]
    outside = (y_test > y.max(axis=0)) | (y_test < y.min(axis=0))
    assert outside.any(axis=1).mean() > 0.2  # the test swings beyond the training angles
    sim = unit.simulate(u_test, y_test[:2])
    assert np.max(np.abs(sim - y_test)) < 1e-4  # measured 1.6e-5 rad
    np.testing.assert_allclose(sim[:2], y_test[:2], atol=1e-12)  # the head: its fitted run


def test_the_compiled_free_run_is_advance_sample_by_sample(arm):
    unit, _, (u_test, y_test) = arm
    q, v = y_test[10], np.array([0.3, -0.2])
    u = np.reshape(u_test, (-1, 1))
    run = unit.free_run(q, v, u[10:400], limit=1e6)
    for k in range(390):
        q, v = unit.advance(q, v, u[10 + k])
        np.testing.assert_array_equal(run[k], q)
    assert np.isnan(unit.free_run(q, 1e3 * np.ones(2), u[:50], limit=10.0)[-1]).all()


@pytest.mark.parametrize("options", [{}, {"spring": True, "coulomb": 0.5}])
def test_the_compiled_step_equals_the_numpy_rk4_of_the_accelerations(arm, options):
    """The compiled free run (values only) against RK4 on ``accelerations`` in numpy.

    Two joints (the mass matrix inverted), and the spring and Coulomb terms: each branch
    of the compiled stage, on random states and torques.
    """
    unit = arm[0]
    if options:  # the arm's fit with a spring and a Coulomb term of a given scale
        unit = MechanismHONU(0.01, **options)
        unit.fit(*arm[1])
    rng = np.random.default_rng(4)
    q, v = rng.uniform(-np.pi, np.pi, (50, 2)), rng.uniform(-3, 3, (50, 2))
    u = rng.uniform(-4, 4, (50, 1))
    q1, v1 = unit.advance(q, v, u)
    per_state = tuple(np.repeat(w[None], 50, axis=0) for w in (unit.mass, unit.bias, unit.gain))
    q_ref, v_ref = unit.advance(q, v, u, weights=per_state)
    np.testing.assert_allclose(q1, q_ref, rtol=1e-11, atol=1e-12)
    np.testing.assert_allclose(v1, v_ref, rtol=1e-11, atol=1e-11)


def test_predictions_ahead_run_from_measured_states(arm):
    unit, _, (u_test, y_test) = arm
    u_test, y_test = u_test[:300], y_test[:300]
    one = unit.predict(u_test, y_test)
    assert np.max(np.abs(one - y_test)) < 1e-8  # measured 7e-10
    # a horizon as long as the record is the free run from the first two samples
    np.testing.assert_allclose(
        unit.predict(u_test, y_test, steps_ahead=298), unit.simulate(u_test, y_test[:2]), atol=1e-12
    )
    ten = unit.predict(u_test, y_test, steps_ahead=10)
    assert np.all(np.isfinite(ten)) and np.max(np.abs(ten - y_test)) < 1e-6


def test_the_pendulum_over_the_top():
    rng = np.random.default_rng(1)
    u, u_test = steps(rng, 3000, -2.0, 2.0, (20, 60)), steps(rng, 1500, -2.5, 2.5, (20, 60))
    env = "honu_gym/TorsionalPendulum-v0"
    y, y_test = record(u, env)[:, 0], record(u_test, env)[:, 0]
    assert np.ptp(y_test) > 2 * np.pi > np.ptp(y)  # it turns over only in the test
    unit = MechanismHONU(0.05)
    unit.fit(u, y)
    # 0.2 theta'' + 0.6 theta' + 2.18 sin(theta) = u, scaled by J = 4/3 m l^2
    j = 4 / 3 / 3 * (2 / 3) ** 2
    assert unit.gain[0, 0] == pytest.approx(1 / j, rel=1e-5)
    assert unit.bias[0, 1] == pytest.approx(9.81 / 3 * (2 / 3) / j, rel=1e-5)  # sin(theta)
    assert np.max(np.abs(unit.simulate(u_test, y_test) - y_test)) < 1e-5


def test_bad_arguments_and_short_records_are_refused():
    for kwargs, match in [
        ({"dt": 0.0}, "dt must be a finite number > 0"),
        ({"dt": 0.1, "stencil": 8}, "stencil must be odd"),
        ({"dt": 0.1, "stencil": 7, "stencil_order": 7}, "stencil_order must be below"),
        ({"dt": 0.1, "mass_degree": -1}, "mass_degree must be an integer >= 0"),
    ]:
        with pytest.raises(ValueError, match=match):
            MechanismHONU(**kwargs)
    unit = MechanismHONU(0.1)
    with pytest.raises(RuntimeError, match="not fitted"):
        unit.simulate(np.zeros(10), np.zeros(10))
    rng = np.random.default_rng(2)
    u = steps(rng, 200, -1, 1, (5, 10))  # inputs held shorter than the stencil
    with pytest.raises(ValueError, match="hold the inputs for more samples"):
        unit.fit(u, np.sin(np.arange(200) * 0.1))
    with pytest.raises(ValueError, match="steps_ahead must be a positive integer"):
        unit.predict(u, u, steps_ahead=0)


@pytest.fixture(scope="module")
def noisy_pendulum():
    u = steps(np.random.default_rng(4), 3000, -2.0, 2.0, (20, 60))
    y = record(u, "honu_gym/TorsionalPendulum-v0")[:, 0]
    rng = np.random.default_rng(5)
    return u, y, y + 0.05 * np.std(y) * rng.normal(size=y.shape)


def test_refining_on_the_free_run_removes_the_noise_bias_of_the_differences(noisy_pendulum):
    u, y, noisy = noisy_pendulum
    # 0.2 theta'' + 0.6 theta' + 2.18 sin(theta) = u, divided by J: [1, sin, cos], [q', q'^2]
    j = 4 / 3 / 3 * (2 / 3) ** 2
    truth = {"gain": 1 / j, "sin": 9.81 / 3 * (2 / 3) / j, "friction": 0.6 / j}

    def errors(unit):
        got = {"gain": unit.gain[0, 0], "sin": unit.bias[0, 1], "friction": unit.bias[0, 3]}
        return {k: abs(got[k] / truth[k] - 1) for k in truth}

    unit = MechanismHONU(
        0.05, mass_degree=0, gravity_degree=1, velocity_trig_degree=0, stencil=21, stencil_order=6
    )
    unit.fit(u, noisy)
    before = errors(unit)
    result = unit.refine(u, noisy, horizon=200)
    after = errors(unit)
    assert result.status == "converged" and result.loss[-1] < result.loss[0]
    assert max(after.values()) < 0.01 < max(before.values())
    # the free-run error on the training record falls to the noise, not below it
    rms = np.sqrt(result.loss[-1])
    assert 0.9 * 0.05 * np.std(y) < rms < 1.1 * 0.05 * np.std(y)


def test_refine_keeps_weights_that_diverge_and_checks_its_arguments(noisy_pendulum):
    u, y, _ = noisy_pendulum
    unit = MechanismHONU(0.05, mass_degree=0, gravity_degree=1, velocity_trig_degree=0)
    with pytest.raises(RuntimeError, match="not fitted"):
        unit.refine(u, y)
    unit.fit(u, y)
    unit.bias[0, 3] = -50.0  # negative friction: the free run blows up
    kept = unit.bias.copy()
    result = unit.refine(u, y, horizon=500)
    assert result.status == "diverged" and "weights unchanged" in result.message
    np.testing.assert_array_equal(unit.bias, kept)
    with pytest.raises(ValueError, match="no recording holds a window of 5000 samples"):
        unit.refine(u, y, horizon=5000)


def test_save_and_load_round_trip(arm, tmp_path):
    unit, _, (u_test, y_test) = arm
    path = unit.save(tmp_path / "arm.honu")
    loaded = MechanismHONU.load(path)
    assert loaded.stencil == unit.stencil and loaded.dt == unit.dt
    np.testing.assert_array_equal(loaded.simulate(u_test, y_test), unit.simulate(u_test, y_test))
    with pytest.raises(RuntimeError, match="nothing to save"):
        MechanismHONU(0.01).save(tmp_path / "empty.honu")
    from agents import LNU

    other = LNU(2, 2, n_inputs=1, n_outputs=1).save(tmp_path / "lnu.honu")
    with pytest.raises(ValueError, match="not a MechanismHONU"):
        MechanismHONU.load(other)


@pytest.mark.parametrize(
    "options",
    [
        {},
        {"coulomb": 0.3, "spring": True},
        {
            "mass_degree": 0,
            "gravity_degree": 1,
            "velocity_trig_degree": 0,
            "velocity_degree": 3,
            "substeps": 2,
        },
    ],
)
@pytest.mark.parametrize("plant", ["pendulum", "manipulator"])
def test_the_refinement_s_tangent_jacobian_equals_forward_differences(plant, options):
    # the compiled run's exact Jacobian against forward differences of numpy runs. (Not
    # mass or trig degree 2: sin^2 + cos^2 = 1 makes those fits degenerate, a mass matrix
    # near zero, where any two summation orders part.)
    from agents.models.mechanism_windows import window_problem
    from tests.agents.plants_for_tests import plant_record

    u, y = plant_record(plant, 0, 700)
    unit = MechanismHONU(0.05, stencil=21, stencil_order=6, **options)
    y2, u2 = y.reshape(len(y), -1), u.reshape(len(u), -1)
    unit.fit(u2, y2)
    problem = window_problem(unit, [(u2, y2)], horizon=200)  # 3 windows
    theta = np.concatenate([unit.pack_weights(), problem.starts0])
    loss, a, b = problem.normal_equations_at(theta)
    loss_fd, a_fd, b_fd = problem.finite_difference_normal_equations(theta)
    assert loss == pytest.approx(loss_fd, rel=1e-9)
    assert problem.loss(theta) == pytest.approx(loss, rel=1e-12)
    np.testing.assert_allclose(a, a_fd, rtol=0, atol=2e-3 * np.max(np.abs(a_fd)))
    np.testing.assert_allclose(b, b_fd, rtol=0, atol=2e-3 * np.max(np.abs(b_fd)))


def test_a_fit_whose_free_run_diverges_on_its_training_data_says_so():
    """The noisy arm (5 %): the unconstrained inverse dynamics amplifies its own data."""
    from agents import LagrangianHONU

    rec = honu_gym.record(
        "honu_gym/PlanarManipulator-v0", "steps", 2000, seed=0, amplitude=0.3, drive="joint1"
    )
    noise = np.random.default_rng(0).normal(size=rec.y.shape)
    y = rec.y + 0.05 * np.std(rec.y, axis=0) * noise
    result = MechanismHONU(0.01, substeps=1).fit(rec.u, y)
    assert result.status == "diverged"
    assert "free run diverges on training record 0 at sample" in result.message
    consistent = LagrangianHONU(0.01).fit(rec.u, y)
    assert consistent.status == "converged"
