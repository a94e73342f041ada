"""Physics against independent truth: conservation laws, solve_ivp, python-control."""

import control
import gymnasium
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import honu_gym
from honu_gym import (
    ManipulatorParams,
    PayloadSchedule,
    PendulumParams,
    manipulator_dynamics,
    manipulator_energy,
    pendulum_dynamics,
    pendulum_energy,
)


def _run(env, actions, state=None):
    env.reset(seed=0, options=None if state is None else {"state": state})
    return np.array([env.step(a)[4]["state"] for a in actions])


def test_frictionless_pendulum_conserves_energy():
    env = honu_gym.TorsionalPendulumEnv(fd=0.0)
    x0 = np.array([2.5, 0.0])  # a large swing
    states = _run(env, np.zeros((200, 1)), x0)  # 10 s
    e0 = pendulum_energy(x0[None], env.plant.params)[0]
    drift = np.abs(pendulum_energy(states, env.plant.params) - e0) / e0
    assert drift.max() < 1e-6


@pytest.mark.parametrize(
    "x0, substeps",
    [([1.0, -0.5, 0.0, 1.0], 4), ([2.0, -1.0, 0.0, 3.0], 8)],  # swinging; violent, 35 rad/s
)
def test_frictionless_manipulator_conserves_energy(x0, substeps):
    env = honu_gym.PlanarManipulatorEnv(friction1=0.0, friction2=0.0, substeps=substeps)
    x0 = np.array(x0)
    states = _run(env, np.zeros((1000, 2)), x0)  # 10 s, chaotic double pendulum
    p = env.plant.params
    e0 = manipulator_energy(x0[None], p)[0]
    scale = abs(e0) + p.g * (0.5 * p.m1 * p.l1 + p.m2 * p.l1 + 0.5 * p.m2 * p.l2)
    drift = np.abs(manipulator_energy(states, p) - e0) / scale
    assert drift.max() < 1e-6


def test_manipulator_with_gearbox_and_payload_conserves_energy():
    payload = PayloadSchedule(mass=0.4)
    env = honu_gym.PlanarManipulatorEnv(
        friction1=0.0, friction2=0.0, eta1=5.0, Im1=0.01, eta2=3.0, Im2=0.02, payload=payload
    )
    x0 = np.array([1.0, 1.0, 2.0, -1.0])
    states = _run(env, np.zeros((500, 2)), x0)
    p = env.plant.params
    e = manipulator_energy(states, p, 0.4)
    e0 = manipulator_energy(x0[None], p, 0.4)[0]
    assert np.max(np.abs(e - e0)) / abs(e0) < 1e-6


def test_manipulator_equations_match_the_spec_matrices():
    # an independent transcription of SPEC section 5 (no payload, no gearbox)
    p = ManipulatorParams(m1=1.3, m2=0.7, l1=0.6, l2=0.4)
    q1, q2, dq1, dq2, tau1, tau2 = 0.3, -1.1, 0.7, -0.4, 1.5, -0.5
    c2, s2 = np.cos(q2), np.sin(q2)
    m11 = 0.25 * p.m1 * p.l1**2 + p.m2 * p.l1**2 + p.m2 * p.l1 * p.l2 * c2 + p.I1 + p.I2
    m11 += 0.25 * p.m2 * p.l2**2
    m12 = p.I2 + 0.25 * p.m2 * p.l2 * (2 * p.l1 * c2 + p.l2)
    m22 = 0.25 * p.m2 * p.l2**2 + p.I2
    v = np.array(
        [
            [-p.m2 * p.l1 * p.l2 * s2 * dq2, -0.5 * p.m2 * p.l1 * p.l2 * s2 * dq2],
            [0.5 * p.m2 * p.l1 * p.l2 * s2 * dq1, 0.0],
        ]
    )
    g = np.array(
        [
            p.g * (0.5 * p.m1 * p.l1 + p.m2 * p.l1) * np.sin(q1)
            + 0.5 * p.g * p.m2 * p.l2 * np.sin(q1 + q2),
            0.5 * p.g * p.m2 * p.l2 * np.sin(q1 + q2),
        ]
    )
    dq = np.array([dq1, dq2])
    friction = np.array([p.friction1, p.friction2]) * dq
    rhs = np.array([tau1, tau2]) - v @ dq - g - friction
    expected = np.linalg.solve(np.array([[m11, m12], [m12, m22]]), rhs)
    x = np.array([[q1, q2, dq1, dq2]])
    got = manipulator_dynamics(np.zeros(1), x, np.array([[tau1, tau2]]), (p, PayloadSchedule()))
    np.testing.assert_allclose(got[0, 2:], expected, rtol=1e-12)


DYNAMICS = {
    "honu_gym/TorsionalPendulum-v0": (pendulum_dynamics, lambda pl: pl.params),
    "honu_gym/PControlledPendulum-v0": (
        honu_gym.pendulum.p_controlled_dynamics,
        lambda pl: (pl.params, pl.kp),
    ),
    "honu_gym/PlanarManipulator-v0": (manipulator_dynamics, lambda pl: (pl.params, pl.payload)),
    "honu_gym/MotorPendulum-v0": (honu_gym.motor_pendulum_dynamics, lambda pl: pl.params),
}


@pytest.mark.parametrize(
    "env_id, x0",
    [
        ("honu_gym/TorsionalPendulum-v0", [0.5, -1.0]),
        ("honu_gym/PControlledPendulum-v0", [0.5, -1.0]),
        ("honu_gym/PlanarManipulator-v0", [0.5, -1.0, 2.0, 0.0]),
        ("honu_gym/MotorPendulum-v0", [0.5, -1.0, 0.2]),
    ],
)
def test_rk4_matches_solve_ivp_with_zero_order_hold(env_id, x0):
    # fine steps: compare the model (the motor's electrical lag of 2 ms needs finer ones)
    env = gymnasium.make(env_id, substeps=128 if "Motor" in env_id else 16).unwrapped
    plant = env.plant
    dynamics, params_of = DYNAMICS[env_id]
    rng = np.random.default_rng(1)
    actions = rng.uniform(plant.action_low, plant.action_high, (60, plant.action_low.size))
    states = _run(env, actions, np.array(x0))
    x = np.array(x0, dtype=float)
    for k, u in enumerate(actions):

        def f(t, s, u=u):
            return dynamics(np.array([t]), s[None], u[None], params_of(plant))[0]

        sol = solve_ivp(f, (k * plant.dt, (k + 1) * plant.dt), x, rtol=1e-12, atol=1e-12)
        x = sol.y[:, -1]
        np.testing.assert_allclose(states[k], x, rtol=1e-8, atol=1e-8)


def test_euler_option_is_thesis_eq_11():
    env = honu_gym.TorsionalPendulumEnv(integrator="euler", substeps=1)
    env.reset(options={"state": [0.3, 0.2]})
    x = np.array([0.3, 0.2])
    p = env.plant.params
    for u in [1.0, -0.5, 2.0]:
        env.step([u])
        x = x + 0.05 * np.array([x[1], (u - p.m * p.g * p.l * np.sin(x[0]) - p.fd * x[1]) / p.J])
    np.testing.assert_allclose(env.unwrapped.state, x, rtol=1e-14)


def test_small_angle_pendulum_matches_linearized_control_model():
    p = PendulumParams()
    # theta'' = (u - m g l theta - fd theta') / J
    lin = control.ss([[0, 1], [-p.m * p.g * p.l / p.J, -p.fd / p.J]], [[0], [1 / p.J]], [[1, 0]], 0)
    lin_d = control.c2d(lin, 0.05, method="zoh")
    u = 0.005 * np.sin(np.arange(200) * 0.1)
    resp = control.forced_response(lin_d, U=u, X0=[0, 0])
    env = honu_gym.TorsionalPendulumEnv()
    states = _run(env, u[:, None])
    # sampled outputs: y_{k+1} from the env against the discrete model's y_{k+1}
    # the neglected cubic term of sin(theta), |theta|^3 / 6 at |theta| < 3e-3: about 5e-9
    assert np.max(np.abs(states[:, 0])) < 3e-3
    np.testing.assert_allclose(states[:-1, 0], resp.outputs[1:], atol=1e-8)


def test_second_order_equals_eq_49():
    rng = np.random.default_rng(0)
    u = rng.uniform(-2, 2, 300)
    env = honu_gym.SecondOrderEnv()
    env.reset(seed=0)
    y_env = np.array([env.step([uk])[0][0] for uk in u])
    y = np.zeros(len(u) + 1)
    for k in range(len(u)):
        y_km1 = y[k - 1] if k >= 1 else 0.0
        u_km1 = u[k - 1] if k >= 1 else 0.0
        y[k + 1] = 1.305 * y[k] - 0.6049 * y_km1 + 0.1628 * u[k] + 0.1374 * u_km1
    np.testing.assert_allclose(y_env, y[1:], rtol=1e-12, atol=1e-12)


def test_first_order_step_response_is_exact():
    env = honu_gym.FirstOrderEnv(K=2.0, tau=0.5)
    env.reset(seed=0)
    y = np.array([env.step([1.5])[0][0] for _ in range(50)])
    t = 0.1 * np.arange(1, 51)
    np.testing.assert_allclose(y, 3.0 * (1 - np.exp(-t / 0.5)), rtol=1e-12)


def test_impedance_matches_control_forced_response_of_continuous_lags():
    env = honu_gym.ImpedanceEnv()
    rng = np.random.default_rng(2)
    temps = np.repeat(rng.uniform(0, 100, 30), 20)  # 600 s of steps
    env.reset(seed=0)
    z = np.array([env.step([T])[0] for T in temps])
    p = env.plant.params
    offsets = [p.z_nom.real, p.z_nom.imag]
    # independent truth 1: forced_response of the continuous lags on a fine grid; it
    # interpolates the input linearly between samples, so each jump is smeared over 1/fine s
    fine = 100
    t = np.arange(len(temps) * fine + 1) / fine
    u = np.r_[np.repeat(temps - 20.0, fine), temps[-1] - 20.0]
    for col, (k, tau) in enumerate([(p.k1, p.tau1), (p.k2, p.tau2)]):
        resp = control.forced_response(control.tf([p.alpha * k], [tau, 1]), T=t, U=u)
        np.testing.assert_allclose(z[:, col], offsets[col] + resp.outputs[fine::fine], atol=3e-4)
        # independent truth 2: the closed-form ZOH step of a first-order lag
        y, a = 0.0, np.exp(-1.0 / tau)
        exact = []
        for T in temps:
            y = a * y + (1 - a) * p.alpha * k * (T - 20.0)
            exact.append(offsets[col] + y)
        np.testing.assert_allclose(z[:, col], exact, rtol=1e-12)


def test_impedance_steady_state_is_eq_39():
    env = honu_gym.ImpedanceEnv()
    env.reset(seed=0)
    for _ in range(3000):
        obs = env.step([70.0])[0]
    z = complex(obs[0], obs[1])
    expected = 10 + 2j + 0.004 * 50 * (10 + 5j)
    assert abs(z - expected) < 1e-6


def test_payload_change_is_visible_in_the_dynamics():
    payload = PayloadSchedule(mass=0.0, mass_after=1.0, switch_time=0.5)
    env = honu_gym.PlanarManipulatorEnv(payload=payload, drive="joint1")
    ref = honu_gym.PlanarManipulatorEnv(drive="joint1")
    env.reset(seed=0)
    ref.reset(seed=0)
    masses, gaps = [], []
    for _ in range(100):
        obs, _, _, _, info = env.step([3.0])
        obs_ref = ref.step([3.0])[0]
        masses.append(info["payload_mass"])
        gaps.append(np.max(np.abs(obs - obs_ref)))
    masses, gaps = np.array(masses), np.array(gaps)
    assert masses[48] == 0.0 and masses[50] == 1.0
    assert np.max(gaps[:49]) == 0.0  # identical before the switch
    assert gaps[-1] > 1e-2  # a heavier tip: the arm lags


def test_payload_drift_schedule():
    payload = PayloadSchedule(mass=0.2, drift=0.1)
    np.testing.assert_allclose(payload.at(np.array([0.0, 1.0, 2.0])), [0.2, 0.3, 0.4])
    with pytest.raises(ValueError, match="payload mass must be a finite number >= 0"):
        PayloadSchedule(mass=-1)
    with pytest.raises(TypeError, match="payload must be a PayloadSchedule"):
        honu_gym.PlanarManipulatorEnv(payload=0.5)


def test_motor_rig_loses_energy_only_in_its_resistance():
    """Unforced, no friction: d/dt (J w^2/2 + m g r (1 - cos theta) + L i^2/2) = -R i^2."""
    p = honu_gym.MotorPendulumParams(b=0.0, Fc=0.0, offset=0.0)
    h = 5e-5  # fine steps: the balance holds to the trapezoid's accuracy (h^2)
    plant = honu_gym.MotorPendulum(params=p, dt=h, substeps=1)

    def energy(x):
        th, w, i = x[0]
        return 0.5 * p.J * w**2 + p.m * p.g * p.r * (1 - np.cos(th)) + 0.5 * p.L * i**2

    x = np.array([[1.0, 3.0, 0.5]])
    e0, lost, previous = energy(x), 0.0, energy(x)
    for _ in range(20000):  # 1 s
        i0 = x[0, 2]
        x = plant.transition(np.zeros(1), x, np.zeros((1, 1)))
        lost += 0.5 * h * p.R * (i0**2 + x[0, 2] ** 2)  # the trapezoid of R i^2
        assert energy(x) <= previous + 1e-12
        previous = energy(x)
    assert energy(x) < 0.9 * e0  # it did lose energy
    assert energy(x) + lost == pytest.approx(e0, rel=2e-5)


def test_motor_encoder_measures_whole_counts():
    env = gymnasium.make("honu_gym/MotorPendulum-v0", counts=100)
    obs, _ = env.reset(seed=0, options={"state": [0.123, 0.0, 0.0]})
    assert obs[0] == pytest.approx(2 * np.pi / 100 * round(0.123 / (2 * np.pi / 100)))
    exact = gymnasium.make("honu_gym/MotorPendulum-v0", counts=0)
    assert exact.reset(seed=0, options={"state": [0.123, 0.0, 0.0]})[0][0] == 0.123
    with pytest.raises(ValueError, match="counts must be an integer >= 0"):
        gymnasium.make("honu_gym/MotorPendulum-v0", counts=-1)


def test_the_motor_rig_refuses_a_step_its_integrator_cannot_carry():
    import gymnasium
    import pytest

    for options, rate in (
        (dict(dt=10.0), "the electrical R/L"),
        (dict(L=1e-9), r"the electrical R/L = 4e\+09"),
    ):
        with pytest.raises(ValueError, match=f"too long a step for {rate}"):
            gymnasium.make("honu_gym/MotorPendulum-v0", **options)
    # the same settings with enough substeps are taken
    gymnasium.make("honu_gym/MotorPendulum-v0", dt=0.1, substeps=40)
