import gymnasium
import numpy as np
import pytest
from gymnasium import spaces

import honu_gym
from agents import (
    CNU,
    GD,
    LNU,
    NGD,
    QNU,
    RLS,
    Adam,
    HonuIdentifier,
    LearningEntropy,
    VectorHonuIdentifier,
)
from agents.maths.polynomial import col, col_one


class WhiteNoiseEnv(gymnasium.Env):
    """The next observation is fresh noise: nothing before the step can predict it."""

    observation_space = spaces.Box(-10, 10, (1,), np.float64)
    action_space = spaces.Box(-1, 1, (1,), np.float64)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self.np_random.normal(size=1), {}

    def step(self, action):
        return self.np_random.normal(size=1), 0.0, False, False, {}


def test_prediction_is_made_before_the_step_it_predicts():
    unit = LNU(ny=1, nu=1, n_inputs=1, n_outputs=1)
    unit.weights = [0.1, 0.5, 0.2]
    env = HonuIdentifier(WhiteNoiseEnv(), unit, NGD(), learning=False)
    obs, info = env.reset(seed=0)
    # the reset's info has the step's identifier keys, nothing predicted yet
    assert info["identifier"]["prediction"] is None and not info["identifier"]["ready"]
    errors = []
    for k in range(200):
        a = np.array([np.sin(k)])
        expected = unit.weights[0] @ col_one(np.array([1.0, obs[0], a[0]]), 1)
        obs, _, _, _, info = env.step(a)
        rec = info["identifier"]
        assert rec["prediction"][0] == pytest.approx(expected)
        errors.append(rec["error"][0])
        np.testing.assert_allclose(rec["error"], obs - rec["prediction"])
    assert set(rec) == set(info_at_reset := env.reset(seed=0)[1]["identifier"])
    assert info_at_reset["n_updates"] == rec["n_updates"]
    # an honest predictor cannot see the noise: its error has the noise's spread
    assert np.std(errors) > 0.8


def test_wrapper_identifies_the_torsional_pendulum_online():
    plant = gymnasium.make("honu_gym/TorsionalPendulum-v0", max_episode_steps=500)
    env = HonuIdentifier(plant, CNU(ny=2, nu=1), RLS(lam=1.0, delta=1e-6))
    u = honu_gym.random_steps(np.random.default_rng(0), 3 * 500, -1.5, 1.5, 20, 60)
    errors, naive = [], []
    for episode in range(3):  # three episodes: the history restarts, the weights carry on
        obs, _ = env.reset(seed=episode)
        for k in range(500):
            previous = obs[0]
            obs, _, _, truncated, info = env.step([u[episode * 500 + k]])
            if info["identifier"]["ready"]:
                errors.append(abs(info["identifier"]["error"][0]))
                naive.append(abs(obs[0] - previous))  # "no change" predictor
    assert truncated and info["identifier"]["n_updates"] == 3 * 499
    # by the third episode the unit predicts 20x better than "no change"
    assert np.mean(errors[-499:]) < 0.05 * np.mean(naive[-499:])


def test_wrapper_on_gymnasium_pendulum_v1():
    env = HonuIdentifier(gymnasium.make("Pendulum-v1"), CNU(ny=1, nu=1), NGD(), outputs=[2])
    env.reset(seed=1)
    for _ in range(50):
        _, _, _, _, info = env.step(env.action_space.sample())
    rec = info["identifier"]
    assert rec["ready"] and np.isfinite(rec["nrmse"]) and rec["prediction"].shape == (1,)
    assert env.unit.lags.n_in == 1 and env.unit.lags.n_out == 1


def test_obs_inputs_are_exogenous_inputs():
    plant = gymnasium.make("honu_gym/PlanarManipulator-v0", drive="joint1")
    env = HonuIdentifier(plant, LNU(ny=2, nu=1), NGD(), outputs=[1], obs_inputs=[0])
    env.reset(seed=0)
    env.step([1.0])
    assert env.unit.lags.n_in == 2 and env.unit.lags.n_out == 1


def test_frozen_learning_leaves_weights_bit_identical():
    env = HonuIdentifier(gymnasium.make("honu_gym/TorsionalPendulum-v0"), CNU(ny=2, nu=2), NGD())
    env.reset(seed=0)
    for _ in range(20):
        env.step(env.action_space.sample())
    env.learning = False
    before = env.unit.weights.copy()
    n_before = env.unit.learner.n_updates
    for _ in range(50):
        _, _, _, _, info = env.step(env.action_space.sample())
    np.testing.assert_array_equal(env.unit.weights, before)
    assert (
        info["identifier"]["n_updates"] == n_before and info["identifier"]["prediction"] is not None
    )


def test_vector_wrapper_equals_single_wrappers():
    n, steps = 3, 230  # past the 200-step limit: autoreset is exercised
    vec = gymnasium.make_vec(
        "honu_gym/TorsionalPendulum-v0",
        num_envs=n,
        vectorization_mode="vector_entry_point",
        initial_spread=0.2,
    )
    vwrap = VectorHonuIdentifier(vec, CNU(ny=2, nu=2), NGD(), shared=False)
    singles = [
        HonuIdentifier(
            gymnasium.make("honu_gym/TorsionalPendulum-v0", initial_spread=0.2),
            CNU(ny=2, nu=2),
            NGD(),
        )
        for _ in range(n)
    ]
    vwrap.reset(seed=5)
    for i, s in enumerate(singles):
        s.reset(seed=5 + i)
    rng = np.random.default_rng(0)
    ended = [False] * n
    for _ in range(steps):
        actions = rng.uniform(-3, 3, (n, 1))
        vwrap.step(actions)
        for i, s in enumerate(singles):
            if ended[i]:  # the vector spends this step on its autoreset
                s.reset()
                ended[i] = False
                continue
            _, _, te, tr, _ = s.step(actions[i])
            ended[i] = te or tr
    for i, s in enumerate(singles):
        np.testing.assert_allclose(vwrap.units[i].weights, s.unit.weights, rtol=1e-12, atol=1e-14)


def test_shared_vector_unit_learns_from_every_sub_env():
    vec = gymnasium.make_vec(
        "honu_gym/SecondOrder-v0", num_envs=4, vectorization_mode="vector_entry_point"
    )
    wrap = VectorHonuIdentifier(vec, LNU(ny=2, nu=2), RLS(delta=1e-8))
    wrap.reset(seed=0)
    rng = np.random.default_rng(1)
    for _ in range(100):
        wrap.step(rng.uniform(-1, 1, (4, 1)))
    assert wrap.units[0] is wrap.units[3]
    np.testing.assert_allclose(
        wrap.units[0].weights[0], [0, 1.305, -0.6049, 0.1628, 0.1374], atol=1e-6
    )


def test_spaces_are_checked():
    with pytest.raises(TypeError, match="requires a Box action space, got Discrete"):
        HonuIdentifier(gymnasium.make("CartPole-v1"), LNU(ny=1, nu=1), NGD())
    with pytest.raises(ValueError, match="outputs must index entries 0..0"):
        HonuIdentifier(
            gymnasium.make("honu_gym/TorsionalPendulum-v0"), LNU(1, 1), NGD(), outputs=[3]
        )
    with pytest.raises(TypeError, match="learner must be an online learner"):
        HonuIdentifier(gymnasium.make("honu_gym/TorsionalPendulum-v0"), LNU(1, 1), "NGD")
    with pytest.raises(ValueError, match="a normalize=True unit needs its scaling"):
        HonuIdentifier(
            gymnasium.make("honu_gym/TorsionalPendulum-v0"), LNU(1, 1, normalize=True), NGD()
        )


def test_learning_entropy_flags_a_change_of_the_plant():
    rng = np.random.default_rng(2)
    n, change = 6000, 3000
    u = rng.uniform(-1, 1, n)
    y = np.zeros(n)
    for k in range(n - 1):
        a = 0.8 if k < change else 0.5  # the plant changes at `change`
        y[k + 1] = a * y[k] + 0.3 * u[k] + 0.001 * rng.normal()
    unit = LNU(ny=1, nu=1, n_inputs=1, n_outputs=1)
    detector = LearningEntropy(window=200, threshold=0.3)
    learner = NGD(mu=0.3)
    learner.reset(unit.weights.shape)
    w = unit.weights
    scores = []
    for k in range(n - 1):
        c = col_one(np.array([1.0, y[k], u[k]]), 1)[None]
        w_new, _ = learner.update(w, c, np.array([y[k + 1] - w[0] @ c[0]]))
        scores.append(detector.update(w_new - w))
        w = w_new
    scores = np.array(scores)
    alarms_before = np.flatnonzero(scores[1000:change] > 0.3)
    alarms_after = np.flatnonzero(scores[change : change + 50] > 0.3)
    assert alarms_before.size <= 5 and alarms_after.size > 0 and alarms_after[0] < 20


def test_learning_entropy_arguments():
    with pytest.raises(ValueError, match="window must be an integer >= 2"):
        LearningEntropy(window=1)
    with pytest.raises(ValueError, match="threshold must be in"):
        LearningEntropy(threshold=1.5)


def test_vector_wrapper_adapts_a_mechanism_model_like_single_wrappers():
    import copy

    from agents import MechanismHONU
    from tests.agents.plants_for_tests import record

    u = honu_gym.random_steps(np.random.default_rng(3), 1500, -2.0, 2.0, 20, 60)
    fitted = MechanismHONU(0.05, mass_degree=0, gravity_degree=1, velocity_trig_degree=0)
    fitted.fit(u, record("honu_gym/TorsionalPendulum-v0", u))
    n = 2
    vec = gymnasium.make_vec(
        "honu_gym/TorsionalPendulum-v0", num_envs=n, vectorization_mode="vector_entry_point"
    )
    vwrap = VectorHonuIdentifier(vec, copy.deepcopy(fitted), RLS(lam=0.999), shared=False)
    singles = [
        HonuIdentifier(
            gymnasium.make("honu_gym/TorsionalPendulum-v0"), copy.deepcopy(fitted), RLS(lam=0.999)
        )
        for _ in range(n)
    ]
    vwrap.reset(seed=7)
    for i, s in enumerate(singles):
        s.reset(seed=7 + i)
    actions = np.repeat(honu_gym.random_steps(np.random.default_rng(4), 120, -2, 2, 20, 40), n)
    for a in actions.reshape(-1, n):
        records = vwrap.step(a[:, None])[-1]["identifier"]
        for i, s in enumerate(singles):
            info = s.step(a[i : i + 1])[-1]["identifier"]
            assert records["ready"][i] == (info["prediction"] is not None)
            if info["prediction"] is not None:
                np.testing.assert_allclose(records["prediction"][i], info["prediction"], rtol=1e-12)
    assert all(s.engine.n_updates(0) > 0 for s in singles)
    for i, s in enumerate(singles):
        np.testing.assert_allclose(vwrap.units[i].parameters, s.unit.parameters, rtol=1e-12)


def test_an_action_the_plant_rejects_leaves_the_identifier_unchanged():
    u = honu_gym.random_steps(np.random.default_rng(3), 60, -1.5, 1.5, 5, 15)

    def run(bad_at):
        env = HonuIdentifier(
            gymnasium.make("honu_gym/TorsionalPendulum-v0"), CNU(ny=2, nu=1), NGD()
        )
        env.reset(seed=0)
        predictions = []
        for k in range(60):
            if k == bad_at:
                with pytest.raises(ValueError):
                    env.step([np.nan])
            predictions.append(env.step([u[k]])[4]["identifier"]["prediction"])
        return predictions, env.unit.weights.copy()

    clean, dirty = run(None), run(20)
    assert [None if p is None else list(p) for p in clean[0]] == [
        None if p is None else list(p) for p in dirty[0]
    ]
    np.testing.assert_array_equal(clean[1], dirty[1])


def test_a_vector_identifier_is_unchanged_by_a_rejected_step():
    def run(bad):
        vec = gymnasium.make_vec("honu_gym/TorsionalPendulum-v0", num_envs=4)
        env = VectorHonuIdentifier(vec, CNU(ny=2, nu=1), NGD(), shared=False)
        env.reset(seed=0)
        for k in range(30):
            if bad and k == 10:
                with pytest.raises(ValueError):
                    env.step(np.full((4, 1), np.nan))
            env.step(np.full((4, 1), np.sin(0.3 * k)))
        return np.array([unit.weights for unit in env.units])

    np.testing.assert_array_equal(run(False), run(True))


def _vector_and_singles(n, learner, mode, unit, **plant):
    env_id = "honu_gym/TorsionalPendulum-v0"
    vec = gymnasium.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **plant)
    vwrap = VectorHonuIdentifier(vec, unit(), learner(), shared=False, mode=mode)
    singles = [
        HonuIdentifier(gymnasium.make(env_id, **plant), unit(), learner(), mode=mode)
        for _ in range(n)
    ]
    return vwrap, singles


@pytest.mark.parametrize(
    "learner",
    [lambda: GD(mu=0.02), lambda: RLS(lam=0.99), lambda: Adam(alpha=0.003), lambda: NGD(mu=0.3)],
    ids=["GD", "RLS", "Adam", "NGD"],
)
@pytest.mark.parametrize("mode", ["static", "dynamic"])
def test_batched_per_env_units_equal_single_identifiers(learner, mode):
    # the batched engine (one stack of weights) against N loop identifiers, autoresets included
    n = 3
    # a free-running CNU from zero weights may diverge, and then rounding grows with it
    unit = (lambda: CNU(ny=2, nu=2)) if mode == "static" else (lambda: LNU(ny=2, nu=2))
    vwrap, singles = _vector_and_singles(
        n, learner, mode, unit, initial_spread=0.3, max_episode_steps=40
    )
    assert vwrap.batched is not None
    vwrap.reset(seed=2)
    for i, s in enumerate(singles):
        s.reset(seed=2 + i)
    rng = np.random.default_rng(4)
    ended = [False] * n
    for _ in range(95):
        actions = rng.uniform(-3, 3, (n, 1))
        rec = vwrap.step(actions)[-1]["identifier"]
        for i, s in enumerate(singles):
            if ended[i]:
                s.reset()
                ended[i] = False
                assert not rec["ready"][i]
                continue
            _, _, te, tr, info = s.step(actions[i])
            ended[i] = te or tr
            info = info["identifier"]
            assert rec["ready"][i] == info["ready"]
            if info["ready"]:
                np.testing.assert_allclose(rec["prediction"][i], info["prediction"], rtol=1e-9)
                np.testing.assert_allclose(rec["nrmse"][i], info["nrmse"], rtol=1e-9)
                assert rec["n_updates"][i] == info["n_updates"]
    for i, s in enumerate(singles):
        np.testing.assert_allclose(vwrap.units[i].weights, s.unit.weights, rtol=1e-9, atol=1e-12)
        assert vwrap.units[i].learner.n_updates == s.unit.learner.n_updates


def test_a_shared_batched_unit_takes_the_mean_of_the_increments():
    # one step by hand: W + mean_i mu e_i phi_i / (1 + |phi_i|^2) over the sub-environments
    n, mu = 5, 0.4
    vec = gymnasium.make_vec(
        "honu_gym/TorsionalPendulum-v0",
        num_envs=n,
        vectorization_mode="vector_entry_point",
        initial_spread=0.5,
    )
    unit = QNU(ny=1, nu=1, n_inputs=1, n_outputs=1)
    unit.weights = np.random.default_rng(0).normal(size=unit.weights.shape) * 0.1
    w0 = unit.weights.copy()
    wrap = VectorHonuIdentifier(vec, unit, NGD(mu=mu), shared=True)
    obs, _ = wrap.reset(seed=1)
    actions = np.linspace(-2, 2, n)[:, None]
    obs2, *_, info = wrap.step(actions)
    x = np.column_stack([np.ones(n), obs[:, 0], actions[:, 0]])
    phi = col(x, 2)
    e = obs2[:, 0] - phi @ w0[0]
    steps = mu * e[:, None] * phi / (1 + np.sum(phi**2, axis=1))[:, None]
    np.testing.assert_allclose(unit.weights[0], w0[0] + steps.mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(info["identifier"]["error"][:, 0], e, rtol=1e-12)
    assert list(info["identifier"]["n_updates"]) == [n] * n


def test_the_loop_and_the_batched_vector_identifiers_report_alike():
    vec = lambda: gymnasium.make_vec("honu_gym/TorsionalPendulum-v0", num_envs=2)  # noqa: E731
    batched = VectorHonuIdentifier(vec(), CNU(ny=2, nu=1), NGD(), shared=False)
    looped = VectorHonuIdentifier(
        vec(), CNU(ny=2, nu=1), NGD(), shared=False, novelty=LearningEntropy(window=20)
    )
    assert batched.batched is not None and looped.batched is None
    for env in (batched, looped):
        env.reset(seed=0)
    for k in range(4):
        a = np.full((2, 1), np.sin(k))
        rb, rl = (env.step(a)[-1]["identifier"] for env in (batched, looped))
        assert set(rb) == set(rl)
        for key in rb:
            assert rb[key].shape == rl[key].shape, key
            np.testing.assert_allclose(rb[key], rl[key], rtol=1e-12, err_msg=key)


def test_batched_identifiers_of_a_normalized_unit_equal_single_identifiers():
    # a unit fitted offline with normalize=True: the batched engine scales as the loop does
    import copy

    from tests.agents.plants_for_tests import plant_steps as steps
    from tests.agents.plants_for_tests import record

    u = steps(3, 600, -2.0, 2.0, (20, 60))
    fitted = CNU(ny=2, nu=2, normalize=True)
    fitted.fit(u, record("honu_gym/TorsionalPendulum-v0", u))
    env_id = "honu_gym/TorsionalPendulum-v0"
    vec = gymnasium.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point")
    vwrap = VectorHonuIdentifier(vec, copy.deepcopy(fitted), NGD(mu=0.2), shared=False)
    singles = [
        HonuIdentifier(gymnasium.make(env_id), copy.deepcopy(fitted), NGD(mu=0.2)) for _ in range(2)
    ]
    assert vwrap.batched is not None and fitted.scaling is not None
    _step_alike(vwrap, singles, seed=4, steps=80, low=-2, high=2)


def test_batched_identifiers_with_observation_inputs_equal_single_identifiers():
    # q1 predicted from the torque and q2 (an observation entry fed as an input, eq 66)
    env_id, kwargs = "honu_gym/PlanarManipulator-v0", {"drive": "joint1", "initial_spread": 0.2}
    vec = gymnasium.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point", **kwargs)
    channels = {"outputs": [0], "obs_inputs": [1]}
    vwrap = VectorHonuIdentifier(vec, QNU(ny=2, nu=2), NGD(mu=0.3), shared=False, **channels)
    singles = [
        HonuIdentifier(gymnasium.make(env_id, **kwargs), QNU(ny=2, nu=2), NGD(mu=0.3), **channels)
        for _ in range(2)
    ]
    assert vwrap.batched is not None
    _step_alike(vwrap, singles, seed=8, steps=60, low=-3, high=3)


def _step_alike(vwrap, singles, seed, steps, low, high):
    """Step the vector and the single identifiers alike; compare every prediction."""
    vwrap.reset(seed=seed)
    for i, s in enumerate(singles):
        s.reset(seed=seed + i)
    rng = np.random.default_rng(seed + 1)
    for _ in range(steps):
        actions = rng.uniform(low, high, (len(singles), 1))
        rec = vwrap.step(actions)[-1]["identifier"]
        for i, s in enumerate(singles):
            info = s.step(actions[i])[-1]["identifier"]
            assert rec["ready"][i] == info["ready"]
            if info["ready"]:
                np.testing.assert_allclose(rec["prediction"][i], info["prediction"], rtol=1e-10)
    for i, s in enumerate(singles):
        np.testing.assert_allclose(vwrap.units[i].weights, s.unit.weights, rtol=1e-10, atol=1e-13)
        assert np.any(s.unit.weights)
