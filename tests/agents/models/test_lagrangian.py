"""The consistent mechanism: its compiled dynamics, consistency, observer and fit."""

import numpy as np
import pytest

import honu_gym
from agents import LagrangianHONU
from agents.models import lagrangian_fit as fitting
from agents.models import lagrangian_kernel as kernel
from agents.models import lagrangian_observer as observer
from agents.models.lagrangian_terms import LagrangianTerms
from honu_gym.manipulator import manipulator_dynamics


def arm_unit(**options):
    """A 2-joint unit with its terms built for one input (no fit)."""
    unit = LagrangianHONU(0.01, **options)
    unit.use_terms(unit.terms_for(2, 1))
    unit.fixed = unit.terms.slices["gain"].start
    unit.noise_std, unit.process_noise = np.full(2, 1e-3), np.full(2, 1e-2)
    unit.angle_scale, unit.velocity_scale = np.ones(2), np.ones(2)
    return unit


def true_arm_theta(terms):
    """The SPEC's arm (m = 1 kg, l = 0.5 m, uniform rods, friction 0.1) in the unit's terms."""
    p = np.zeros((6, 6))
    p[0, 0], p[0, 2], p[0, 3], p[2, 3], p[3, 3] = 5 / 12, 0.125, 1 / 12, 0.125, 1 / 12
    p = p + np.triu(p, 1).T
    theta = np.zeros(terms.n_parameters)
    theta[terms.slices["inertia"]] = terms.vech(p)
    _, chi = terms.feature_names()
    theta[terms.slices["potential"].start + chi.index("cos(q1)")] = -9.81 * 0.75
    theta[terms.slices["potential"].start + chi.index("cos(q1+q2)")] = -9.81 * 0.25
    theta[terms.slices["viscous"]] = 0.1
    theta[terms.slices["gain"]] = [1.0, 0.0]
    return theta


@pytest.fixture(scope="module")
def arm_record():
    rec = honu_gym.record(
        "honu_gym/PlanarManipulator-v0", "steps", 600, seed=0, amplitude=0.3, drive="joint1"
    )
    plant = honu_gym.PlanarManipulator(drive="joint1")
    torques = np.column_stack([rec.u[:, 0], np.zeros(len(rec.u))])
    acc = manipulator_dynamics(
        np.zeros(len(rec.u)), rec.state, torques, (plant.params, plant.payload)
    )[:, 2:]
    return rec, acc


def test_terms_hold_the_arm_exactly(arm_record):
    rec, acc = arm_record
    terms = LagrangianTerms(2, 1, mass_joints=(1,), mass_degree=1, gravity_degree=2)
    theta = true_arm_theta(terms)
    q, v = rec.state[:, :2], rec.state[:, 2:]
    np.testing.assert_allclose(terms.rows(q, v, acc, rec.u) @ theta, 0.0, atol=1e-12)
    energy = honu_gym.manipulator_energy(rec.state, honu_gym.ManipulatorParams())
    np.testing.assert_allclose(terms.energy(theta, q, v), energy, rtol=1e-12, atol=1e-12)


def test_the_compiled_step_is_the_plants_rk4_and_its_jacobian_is_exact(arm_record):
    rec, acc = arm_record
    unit = arm_unit(substeps=4)
    unit.set_theta(true_arm_theta(unit.terms))
    model = unit.kernel_model(true_arm_theta(unit.terms))  # as written, not projected
    work = kernel.workspace(2, model, np.float64)
    a = np.empty(2)
    for k in range(0, 600, 37):
        kernel.accelerations(rec.state[k, :2], rec.state[k, 2:], rec.u[k], model, a, work)
        np.testing.assert_allclose(a, acc[k], rtol=1e-10, atol=1e-10)
    buffers = kernel.stepper(2, 4, model)
    jac, lin = np.empty((4, 4)), np.empty((4, 4))
    s = rec.state[100]
    nxt = kernel.step_jacobian(s, rec.u[100], model, 2, 0.0025, 4, jac, buffers)
    np.testing.assert_allclose(nxt, rec.state[101], rtol=1e-12, atol=1e-12)  # the same RK4
    central = np.empty((4, 4))
    for j in range(4):
        e = np.zeros(4)
        e[j] = 1e-6
        hi = kernel.step(s + e, rec.u[100], model, 2, 0.0025, 4, buffers)
        lo = kernel.step(s - e, rec.u[100], model, 2, 0.0025, 4, buffers)
        central[:, j] = (hi - lo) / 2e-6
    np.testing.assert_allclose(jac, central, rtol=1e-6, atol=1e-8)
    kernel.linearized_step(s, rec.u[100], model, 2, 0.0025, 4, lin, buffers)
    # linearized at the sample's start: close (the arm moves at 45 rad/s here), not exact
    np.testing.assert_allclose(lin, jac, rtol=0, atol=0.05)


def test_the_complex_step_jacobian_stays_finite_where_coulomb_friction_saturates():
    # numba's complex tanh is NaN beyond |x| ~ 355: a stiff Coulomb scale met that
    unit = LagrangianHONU(0.05, coulomb=0.002)
    unit.use_terms(unit.terms_for(1, 1))
    theta = np.zeros(unit.terms.n_parameters)
    t = unit.terms.slices
    theta[t["inertia"]], theta[t["viscous"]], theta[t["coulomb"]], theta[t["gain"]] = (
        0.2,
        0.5,
        0.3,
        1,
    )
    unit.fixed = t["gain"].start
    unit.set_theta(theta)
    model = unit.kernel_model(theta)
    buffers = kernel.stepper(1, 400, model)
    jac = np.empty((2, 2))
    s = np.array([0.3, 2.0])  # v / scale = 1000
    kernel.step_jacobian(s, np.array([0.1]), model, 1, 0.05 / 400, 400, jac, buffers)
    central = np.empty((2, 2))
    for j in range(2):
        e = np.zeros(2)
        e[j] = 1e-7
        hi = kernel.step(s + e, np.array([0.1]), model, 1, 0.05 / 400, 400, buffers)
        lo = kernel.step(s - e, np.array([0.1]), model, 1, 0.05 / 400, 400, buffers)
        central[:, j] = (hi - lo) / 2e-7
    assert np.all(np.isfinite(jac))
    np.testing.assert_allclose(jac, central, rtol=1e-5, atol=1e-7)


def random_consistent(terms, rng):
    """theta of a random consistent model: P = L L^T, friction and springs >= 0."""
    theta = np.zeros(terms.n_parameters)
    lower = np.tril(rng.normal(size=(terms.k, terms.k))) * 0.3
    lower[np.diag_indices(terms.k)] = np.abs(lower.diagonal()) + 0.05
    theta[terms.slices["inertia"]] = terms.vech(lower @ lower.T)
    theta[terms.slices["potential"]] = rng.normal(size=terms.size("potential"))
    for block in ("spring", "viscous", "coulomb"):
        theta[terms.slices[block]] = np.abs(rng.normal(size=terms.size(block))) * 0.3
    theta[terms.slices["gain"]] = rng.normal(size=terms.size("gain"))
    return theta


def test_passivity_energy_never_increases_and_bounded_inputs_stay_bounded():
    """1000 random consistent models: unforced energy falls, forced runs stay finite."""
    rng = np.random.default_rng(0)
    unit = arm_unit(substeps=4, spring=True, coulomb=0.2)
    terms = unit.terms
    increases, blown = [], 0
    for _ in range(1000):
        unit.set_theta(random_consistent(terms, rng))
        s0 = np.concatenate([rng.uniform(-3, 3, 2), rng.uniform(-3, 3, 2)])[None]
        runs = observer.runs_from(unit, s0, np.zeros((1, 200, 1)), 1e9)[0]
        states = np.vstack([s0, runs])
        energy = terms.energy(unit.theta, states[:, :2], states[:, 2:])
        increases.append(np.max(np.diff(energy)) / (1.0 + np.max(np.abs(energy))))
        forced = observer.runs_from(unit, s0, rng.uniform(-1, 1, (1, 1000, 1)), 1e9)[0]
        blown += not np.all(np.isfinite(forced))
    assert max(increases) < 1e-6  # the RK4 step's own error, never a gain of energy
    assert blown == 0


def test_a_fit_is_consistent_and_recovers_the_clean_arm(arm_record):
    rec = honu_gym.record(
        "honu_gym/PlanarManipulator-v0", "steps", 3000, seed=2, amplitude=0.3, drive="joint1"
    )
    unit = LagrangianHONU(0.01)
    result = unit.fit(rec.u, rec.y, sparsity=0.01)
    assert result.status == "converged"
    assert fitting.is_consistent(unit.terms, unit.theta)
    truth = true_arm_theta(unit.terms)
    q = np.random.default_rng(1).uniform(-np.pi, np.pi, (50, 2))
    np.testing.assert_allclose(unit.mass_matrix(q), unit.terms.mass(truth, q), rtol=0, atol=2e-3)
    pot = unit.terms.block(unit.theta, "potential")
    np.testing.assert_allclose(pot, unit.terms.block(truth, "potential"), atol=0.02)
    np.testing.assert_allclose(unit.terms.block(unit.theta, "viscous"), 0.1, rtol=0.02)


@pytest.mark.slow
def test_parameter_recovery_on_the_noisy_arm():
    """1 % output noise: the physical constants within 2 % (the refined fit)."""
    rec = honu_gym.record(
        "honu_gym/PlanarManipulator-v0", "steps", 4000, seed=0, amplitude=0.3, drive="joint1"
    )
    rng = np.random.default_rng(7)
    y = rec.y + 0.01 * np.std(rec.y, axis=0) * rng.normal(size=rec.y.shape)
    unit = LagrangianHONU(0.01)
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


def test_the_stream_is_the_batch_filter_pass():
    rec = honu_gym.record("honu_gym/TorsionalPendulum-v0", "multisine", 800, seed=1, noise_std=0.01)
    unit = LagrangianHONU(0.05)
    unit.fit(rec.u, rec.y)
    x_post = observer.filter_record(unit, rec.u, rec.y)[0]
    state = unit.start(rec.y[:1])
    np.testing.assert_allclose(state.x, x_post[0], rtol=1e-12)
    for k in range(200):
        unit.step(state, rec.u[k])
        unit.observe(state, rec.y[k + 1])
        np.testing.assert_allclose(state.x, x_post[k + 1], rtol=1e-9, atol=1e-12)


def test_adaptation_row_is_the_momentum_balance_and_rls_adapts(arm_record):
    rec = honu_gym.record("honu_gym/TorsionalPendulum-v0", "steps", 1500, seed=3)
    unit = LagrangianHONU(0.05, substeps=4)
    unit.fit(rec.u, rec.y)
    # the balance of the exact states: every row times the parameters is ~0
    rows = np.array(
        [unit.balance_rows(rec.state[k], rec.state[k + 1], rec.u[k]) for k in range(100, 200)]
    )
    assert np.max(np.abs(rows @ unit.theta)) < 1e-2 * np.max(np.abs(rows[..., unit.fixed]))
    arm = arm_unit(coulomb=0.3, spring=True, offset=True)
    arm.set_theta(random_consistent(arm.terms, np.random.default_rng(4)))
    s0, s1 = np.array([0.3, -1.0, 2.0, 0.5]), np.array([0.32, -0.99, 1.9, 0.6])
    np.testing.assert_allclose(
        arm.balance_rows(s0, s1, np.array([0.7])),
        arm.balance_rows_reference(s0, s1, np.array([0.7])),
        rtol=1e-12,
        atol=1e-14,
    )


def test_bad_settings_and_files_raise(tmp_path):
    with pytest.raises(ValueError, match="outputs must be one of"):
        LagrangianHONU(0.01, outputs="velocity")
    with pytest.raises(ValueError, match="coulomb must be one of"):
        LagrangianHONU(0.01, coulomb="yes")
    with pytest.raises(RuntimeError, match="not fitted"):
        LagrangianHONU(0.01).simulate(np.zeros(10), np.zeros(2))
    rec = honu_gym.record("honu_gym/TorsionalPendulum-v0", "steps", 400, seed=0)
    unit = LagrangianHONU(0.05)
    with pytest.raises(ValueError, match="at least 43 samples"):
        unit.fit(rec.u[:30] + np.linspace(0, 1, 30)[:, None], rec.y[:30])  # a varying input
    unit.fit(rec.u, rec.y)
    with pytest.raises(ValueError, match="predict needs y for every sample"):
        unit.predict(rec.u, rec.y[:10])
    path = unit.save(tmp_path / "unit.honu")
    assert LagrangianHONU.load(path).equation() == unit.equation()
    from agents.core.archive import load_archive, save_archive

    meta, arrays = load_archive(path)
    arrays["theta"] = arrays["theta"].copy()
    arrays["theta"][unit.terms.slices["viscous"]] = -1.0
    save_archive(
        tmp_path / "bad.honu", {k: v for k, v in meta.items() if "format" not in k}, arrays
    )
    with pytest.raises(ValueError, match="damaged unit file.*friction is negative"):
        LagrangianHONU.load(tmp_path / "bad.honu")


def test_reference_inputs_are_a_p_loop_whose_spring_is_its_gain():
    """The P-controlled pendulum (kp 2): J/kp, m g l/kp and fd/kp, with no spring to split."""
    rec = honu_gym.record("honu_gym/PControlledPendulum-v0", "steps", 3000, seed=0, amplitude=0.3)
    unit = LagrangianHONU(0.05, reference=True, substeps=4)
    unit.fit(rec.u, rec.y)
    t, p = unit.terms, honu_gym.PendulumParams()
    assert t.block(unit.theta, "spring").size == 0
    assert t.block(unit.theta, "inertia")[0] == pytest.approx(p.J / 2.0, rel=1e-3)
    assert t.block(unit.theta, "potential")[0] == pytest.approx(-p.mgl / 2.0, rel=1e-3)
    assert t.block(unit.theta, "viscous")[0] == pytest.approx(p.fd / 2.0, rel=1e-3)
    assert "1 (u1 - q1)" in unit.equation()
    with pytest.raises(ValueError, match="one angle per joint: 2 joints, 1 inputs"):
        LagrangianTerms(2, 1, reference=True)


def test_the_observer_is_the_kalman_filter_on_a_mass_spring_damper():
    """A linear model (constant mass, spring, damper): the EKF is the textbook Kalman filter."""
    unit = LagrangianHONU(0.05, gravity_degree=0, spring=True, substeps=4)
    unit.use_terms(unit.terms_for(1, 1))
    unit.fixed = unit.terms.slices["gain"].start
    theta = np.zeros(unit.terms.n_parameters)
    t = unit.terms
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
