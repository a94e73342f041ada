"""One contract for every identification model (agents.core.protocol).

Each model is fitted on data of a known plant, then checked against independent
computations: the step API against ``simulate`` and ``predict``, a long-horizon
``predict`` against ``simulate``, the file round trip, and the wrappers built on it
(HonuIdentifier's honest predictions, HonuModel-v0's free run).
"""

import gymnasium
import numpy as np
import pytest
from gymnasium import spaces

import honu_gym
from agents import (
    CNU,
    CVHONU,
    LNU,
    NGD,
    RLS,
    FitResult,
    HonuIdentifier,
    MechanismHONU,
    SinusoidalHONU,
    TankCascadeHONU,
)
from agents.core.protocol import MEMBERS, is_linear
from agents.data.saved import load_model
from agents.online.model_env import ModelEnv
from tests.agents.plants_for_tests import record, simulate_eq49, steps


def eq49(seed, n):
    u = steps(np.random.default_rng(seed), n)
    return u, simulate_eq49(u)


def complex_eq49(seed, n):
    """A complex linear plant: y+ = (0.9+0.2j) y + (0.3-0.1j) u, complex inputs."""
    rng = np.random.default_rng(seed)
    u = steps(rng, n) + 1j * steps(rng, n)
    y = np.zeros(n, complex)
    for k in range(n - 1):
        y[k + 1] = (0.9 + 0.2j) * y[k] + (0.3 - 0.1j) * u[k]
    return u, y


def pendulum(seed, n):
    u = honu_gym.random_steps(np.random.default_rng(seed), n, -1.5, 1.5, 20, 60)
    return u, record("honu_gym/TorsionalPendulum-v0", u, seed=seed)


TANK_TRUTH = ([[0.0, 0.06, -0.05, 0.0], [0.0, 0.05, -0.04, 0.0]], [0.5])


def tanks(seed, n):
    u = np.repeat(np.random.default_rng(seed).uniform(0.5, 2.5, n // 15 + 1), 15)[:n]
    truth = TankCascadeHONU(dt=2.0, n_tanks=2, capacity=8.0)
    truth.set_weights(*TANK_TRUTH)
    return u, truth.simulate(u, levels=[3.0, 2.0])


# name: (make the model, data, one-step NRMSE bound on the test record, real-valued?)
CASES = {
    "LNU": (lambda: LNU(2, 2), eq49, 1e-8, True),
    "CNU": (lambda: CNU(2, 2), eq49, 1e-6, True),
    "CVHONU": (lambda: CVHONU(1, 1, 1), complex_eq49, 1e-8, False),
    "SinusoidalHONU": (
        lambda: SinusoidalHONU(3, ny=3, nu=3, angle_outputs=True, input_degree=1),
        pendulum,
        1e-3,
        True,
    ),
    "MechanismHONU free": (
        lambda: MechanismHONU(
            0.05, structure="free", mass_degree=0, gravity_degree=1, velocity_trig_degree=0
        ),
        pendulum,
        1e-4,
        True,
    ),
    "MechanismHONU": (lambda: MechanismHONU(0.05, substeps=4), pendulum, 1e-4, True),
    "TankCascadeHONU": (
        lambda: TankCascadeHONU(dt=2.0, n_tanks=2, capacity=8.0, starts=(0.4,)),
        tanks,
        1e-6,
        True,
    ),
}


def nrmse(pred, y, m):
    err, ref = (pred - y)[m:], y[m:]
    return float(np.sqrt(np.mean(np.abs(err) ** 2)) / np.std(ref))


@pytest.fixture(scope="module", params=sorted(CASES))
def fitted(request):
    make, data, bound, real = CASES[request.param]
    u, y = data(0, 1500)
    model = make()
    result = model.fit(u=u, y=y, learner=None)  # every member called by keyword
    u_test, y_test = data(1, 300)
    return request.param, model, result, (u_test, y_test), bound, real


def test_every_model_has_the_protocol(fitted):
    _, model, result, _, _, _ = fitted
    assert [m for m in MEMBERS if not hasattr(type(model), m)] == []
    assert isinstance(result, FitResult) and model.result is result
    assert isinstance(model.n_parameters, int) and model.n_parameters > 0
    assert isinstance(model.equation(), str) and model.equation()


def test_fit_predicts_held_out_data(fitted):
    _, model, _, (u, y), bound, _ = fitted
    assert nrmse(model.predict(u=u, y=y), y, model.max_lag) < bound
    five = model.predict(u=u, y=y, steps_ahead=5)
    assert np.all(np.isfinite(five)) and five.shape == np.shape(y)


def test_step_api_is_the_free_run(fitted):
    _, model, _, (u, y), _, _ = fitted
    m = max(model.max_lag, 2)
    sim = model.simulate(u=u, y_head=y[:m])
    state = model.start(y_head=y[:m], u_head=u[: m - 1])
    stepped = [np.ravel(model.step(state=state, u=u[k])) for k in range(m - 1, len(u) - 1)]
    np.testing.assert_allclose(np.concatenate(stepped), np.ravel(sim[m:]), rtol=1e-9, atol=1e-12)


def test_long_prediction_is_the_free_run_and_one_step_is_step_then_observe(fitted):
    _, model, _, (u, y), _, _ = fitted
    u, y = u[:120], y[:120]
    head = y[: max(model.max_lag, 2)]  # the samples a long prediction has at its origin
    np.testing.assert_allclose(
        model.predict(u, y, steps_ahead=len(u)), model.simulate(u, head), rtol=1e-9, atol=1e-12
    )
    state = model.start(y_head=y[:1])
    one = []
    for k in range(len(u) - 1):
        p = model.step(state=state, u=u[k])
        model.observe(state=state, y=y[k + 1])
        one.append(np.nan if p is None else np.ravel(p)[0])
    ref = model.predict(u, y)
    start = 2 * model.max_lag + 1  # the tank's observer starts from its head's levels
    np.testing.assert_allclose(np.array(one)[start - 1 :], ref[start:], rtol=1e-6, atol=1e-8)


def test_save_and_load_round_trip(fitted, tmp_path):
    _, model, _, (u, y), _, _ = fitted
    path = model.save(path=tmp_path / "model.honu")
    loaded = load_model(path)
    assert type(loaded) is type(model)
    np.testing.assert_array_equal(loaded.simulate(u=u, y_head=y), model.simulate(u=u, y_head=y))
    assert loaded.equation() == model.equation()
    again = type(model).load(path=path)  # the class's own loader reads the same file
    np.testing.assert_array_equal(again.simulate(u=u, y_head=y), model.simulate(u=u, y_head=y))
    n_in, n_out = np.shape(u.reshape(len(u), -1))[1], np.shape(y.reshape(len(y), -1))[1]
    loaded.prepare_stream(n_inputs=n_in, n_outputs=n_out, source="the test")


class Replay(gymnasium.Env):
    """A plant that replays a recorded output: y[k+1] after the action u[k]."""

    def __init__(self, u, y):
        self.u, self.y = np.asarray(u, float).reshape(len(u), -1), np.asarray(y, float)
        self.y = self.y.reshape(len(y), -1)
        big = 1e3 * (1 + np.max(np.abs(self.y)))
        self.observation_space = spaces.Box(-big, big, (self.y.shape[1],), np.float64)
        self.action_space = spaces.Box(-big, big, (self.u.shape[1],), np.float64)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.k = 0
        return self.y[0].copy(), {}

    def step(self, action):
        self.k += 1
        return self.y[self.k].copy(), 0.0, False, self.k >= len(self.y) - 1, {}


def test_identifier_predicts_as_the_model_and_adapts_linear_models(fitted):
    name, model, _, (u, y), _, real = fitted
    if not real:
        pytest.skip("the wrappers see real Box observations; complex units take complex data")
    frozen = HonuIdentifier(Replay(u, y), model, None)
    frozen.reset(seed=0)
    predictions = []
    for k in range(len(u) - 1):
        info = frozen.step(np.atleast_1d(u[k]))[-1]["identifier"]
        predictions.append(np.nan if info["prediction"] is None else info["prediction"][0])
    ref = model.predict(u, y)
    start = 2 * model.max_lag + 1
    np.testing.assert_allclose(
        np.array(predictions)[start - 1 :], ref[start:], rtol=1e-6, atol=1e-8
    )
    if not is_linear(model):
        with pytest.raises(TypeError, match="not linear in its parameters"):
            HonuIdentifier(Replay(u, y), model, NGD())
        return
    import copy

    adapting = HonuIdentifier(Replay(u, y), copy.deepcopy(model), RLS(lam=0.999))
    adapting.reset(seed=0)
    for k in range(len(u) - 1):
        info = adapting.step(np.atleast_1d(u[k]))[-1]["identifier"]
    assert info["n_updates"] > 0 and np.all(np.isfinite(adapting.unit.parameters))


def test_model_env_runs_the_free_run(fitted):
    _, model, _, (u, y), _, real = fitted
    if not real:
        pytest.skip("the model environment has real Box observations")
    env = ModelEnv(model, Replay(u, y), reward_fn=lambda o, a, n, t: -float(np.sum(n**2)))
    obs, _ = env.reset(seed=0)
    m = model.max_lag
    actions = np.asarray(u[:50], float).reshape(50, -1)
    seen = [env.step(a)[0] for a in actions]
    u_full = np.vstack([np.zeros((m - 1, actions.shape[1])), actions, actions[-1:]])
    head = np.repeat(np.asarray(obs, float).reshape(1, -1), m, axis=0)
    y_head = head[:, 0] if np.ndim(y) == 1 else head
    ref = model.simulate(u_full[:, 0] if np.ndim(u) == 1 else u_full, y_head)
    np.testing.assert_allclose(np.ravel(seen), np.ravel(ref[m : m + 50]), rtol=1e-9, atol=1e-9)
    assert gymnasium.make(
        "agents/HonuModel-v0", unit=model, plant=Replay(u, y), reward_fn=env.reward_fn
    )


def test_fit_episodes_trains_any_model(fitted, tmp_path):
    import copy

    from agents.data.offline import fit_episodes
    from agents.data.recording import RolloutRecorder

    _, model, _, _, bound, real = fitted
    if not real:
        pytest.skip("recorded episodes hold real Box observations")
    make, data = CASES[fitted[0]][:2]
    for seed in range(3):
        u, y = data(10 + seed, 400)
        env = RolloutRecorder(Replay(u, y), tmp_path, info_keys=())
        env.reset(seed=seed)
        for k in range(len(u) - 1):
            env.step(np.atleast_1d(u[k]))
        env.close()
    from agents.data.offline import _validation_nrmse, episode_signals
    from agents.data.recording import read_episodes

    fresh = make()
    result = fit_episodes(fresh, tmp_path, max_epochs=4, patience=2, progress=False)
    best = result.validation_nrmse[result.best_epoch]
    assert best == min(result.validation_nrmse) and np.isfinite(best) and result.best_epoch >= 1
    # the model keeps the best epoch's state: its validation score, measured anew, is that
    episodes = read_episodes(tmp_path)
    val = [episode_signals(episodes[i]) for i in result.validation_episodes]
    assert _validation_nrmse(fresh, val) == pytest.approx(best, rel=1e-9)
    # a fitted model is scored before its first epoch (epoch 0), not taken as untrained
    again = fit_episodes(copy.deepcopy(model), tmp_path, max_epochs=2, patience=1, progress=False)
    assert np.isfinite(again.validation_nrmse[0])


def test_empty_heads_and_inputs_are_named(fitted):
    _, model, _, (u, y), _, _ = fitted
    with pytest.raises(ValueError, match="y_head is empty"):
        model.start(y_head=np.zeros((0, np.shape(y.reshape(len(y), -1))[1])))
    with pytest.raises(ValueError, match="empty|at least"):
        model.simulate(u=u[:50], y_head=y[:0])
