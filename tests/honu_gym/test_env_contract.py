"""Contract tests over every registered environment."""

import pickle
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import honu_gym

RENDERABLE = {
    "honu_gym/TorsionalPendulum-v0",
    "honu_gym/PControlledPendulum-v0",
    "honu_gym/PlanarManipulator-v0",
}


def _rollout(env, seed, n=30):
    obs, info = env.reset(seed=seed)
    env.action_space.seed(seed)
    out = [obs]
    for _ in range(n):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        out.append(np.append(obs, reward))
    return out


@pytest.mark.parametrize("env_id", honu_gym.ENV_IDS)
def test_gymnasium_check_env_without_warnings(env_id):
    env = gymnasium.make(env_id, normalize_actions=True).unwrapped
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    assert [str(w.message) for w in caught] == []


@pytest.mark.parametrize("env_id", honu_gym.ENV_IDS)
def test_physical_units_warn_only_about_action_normalization(env_id):
    env = gymnasium.make(env_id).unwrapped
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    assert all("symmetric and normalized" in str(w.message) for w in caught)


@pytest.mark.parametrize("env_id", honu_gym.ENV_IDS)
def test_sb3_check_env(env_id):
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    env = gymnasium.make(env_id, normalize_actions=True)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_checker.check_env(env, warn=True)
    assert [str(w.message) for w in caught] == []


@pytest.mark.parametrize("env_id", honu_gym.ENV_IDS)
def test_both_make_spellings(env_id):
    short = gymnasium.make(env_id)
    module_prefixed = gymnasium.make(f"honu_gym:{env_id}")
    assert type(short.unwrapped) is type(module_prefixed.unwrapped)
    assert short.spec.max_episode_steps > 0


@pytest.mark.parametrize("env_id", honu_gym.ENV_IDS)
def test_seeded_determinism_of_two_instances(env_id):
    kwargs = {"noise_std": 0.01, "observe": "state"}
    a = _rollout(gymnasium.make(env_id, **kwargs), seed=3)
    b = _rollout(gymnasium.make(env_id, **kwargs), seed=3)
    c = _rollout(gymnasium.make(env_id, **kwargs), seed=4)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert any(not np.array_equal(x, y) for x, y in zip(a, c, strict=True))


@pytest.mark.parametrize("env_id", honu_gym.ENV_IDS)
def test_pickling_round_trip_continues_identically(env_id):
    env = gymnasium.make(env_id, noise_std=0.01)
    env.reset(seed=0)
    env.step(env.action_space.sample())
    clone = pickle.loads(pickle.dumps(env))
    action = env.action_space.sample()
    np.testing.assert_array_equal(env.step(action)[0], clone.step(action)[0])


@pytest.mark.parametrize("env_id", honu_gym.ENV_IDS)
def test_info_keys_equal_after_reset_and_step(env_id):
    env = gymnasium.make(env_id)
    _, info_reset = env.reset(seed=0)
    _, _, _, _, info_step = env.step(env.action_space.sample())
    assert set(info_reset) == set(info_step) >= {"state", "time"}
    assert info_step["time"] == pytest.approx(env.unwrapped.plant.dt)


@pytest.mark.parametrize("env_id", honu_gym.ENV_IDS)
def test_time_limit_from_registration(env_id):
    env = gymnasium.make(env_id)
    env.reset(seed=0)
    limit = env.spec.max_episode_steps
    action = np.zeros(env.action_space.shape)
    for k in range(limit):
        _, _, terminated, truncated, _ = env.step(action)
        assert not terminated
        assert truncated == (k == limit - 1)


@pytest.mark.parametrize("env_id", honu_gym.ENV_IDS)
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_action_raises_and_keeps_state(env_id, bad):
    env = gymnasium.make(env_id)
    env.reset(seed=0)
    env.step(env.action_space.sample())
    before = env.unwrapped.state
    action = np.full(env.action_space.shape, bad)
    with pytest.raises(ValueError, match="action must be finite"):
        env.step(action)
    np.testing.assert_array_equal(env.unwrapped.state, before)


@pytest.mark.parametrize("env_id", honu_gym.ENV_IDS)
def test_wrongly_shaped_action_raises(env_id):
    env = gymnasium.make(env_id)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action must have shape"):
        env.step(np.zeros(env.action_space.shape[0] + 1))
    with pytest.raises(ValueError, match="action must be real numbers"):
        env.step("left")


@pytest.mark.parametrize("env_id", honu_gym.ENV_IDS)
def test_out_of_range_actions_are_clipped(env_id):
    env = gymnasium.make(env_id)
    high = env.action_space.high
    env.reset(seed=0)
    a = env.step(high * 5)[0]
    env.reset(seed=0)
    b = env.step(high)[0]
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("env_id", honu_gym.ENV_IDS)
def test_normalized_actions_map_onto_physical_limits(env_id):
    phys = gymnasium.make(env_id)
    norm = gymnasium.make(env_id, normalize_actions=True)
    assert norm.action_space.dtype == np.float32
    np.testing.assert_array_equal(norm.action_space.low, -1)
    phys.reset(seed=0)
    norm.reset(seed=0)
    np.testing.assert_allclose(
        phys.step(phys.action_space.high)[0], norm.step(np.ones(norm.action_space.shape))[0]
    )
    np.testing.assert_allclose(
        phys.step(phys.action_space.low)[0], norm.step(-np.ones(norm.action_space.shape))[0]
    )


def test_unknown_physical_parameter_is_named():
    with pytest.raises(ValueError, match=r"unknown argument\(s\) \['mass'\]"):
        gymnasium.make("honu_gym/TorsionalPendulum-v0", mass=1.0)


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="observe must be one of"):
        gymnasium.make("honu_gym/FirstOrder-v0", observe="everything")
    with pytest.raises(ValueError, match="noise_std must be finite and >= 0"):
        gymnasium.make("honu_gym/FirstOrder-v0", noise_std=-1.0)
    with pytest.raises(ValueError, match="m must be a finite number > 0"):
        gymnasium.make("honu_gym/TorsionalPendulum-v0", m=-1.0)
    with pytest.raises(ValueError, match="integrator must be one of"):
        gymnasium.make("honu_gym/TorsionalPendulum-v0", integrator="rk45")
    with pytest.raises(ValueError, match="substeps must be a positive integer"):
        gymnasium.make("honu_gym/TorsionalPendulum-v0", substeps=0)
    with pytest.raises(ValueError, match="drive must be one of"):
        gymnasium.make("honu_gym/PlanarManipulator-v0", drive="joint2")
    with pytest.raises(ValueError, match="render_mode must be None or one of"):
        gymnasium.make("honu_gym/FirstOrder-v0", render_mode="rgb_array")


def test_bad_reset_options_are_named():
    env = gymnasium.make("honu_gym/PlanarManipulator-v0")
    with pytest.raises(ValueError, match=r"unknown reset option\(s\) \['goal'\]"):
        env.reset(options={"goal": [0, 0]})
    with pytest.raises(ValueError, match="options\\['state'\\] must be 4 finite numbers"):
        env.reset(options={"state": [0, 0]})
    with pytest.raises(ValueError, match="target must be two finite joint angles"):
        env.reset(options={"target": [0, np.nan]})
    with pytest.raises(ValueError, match="reference must be 2 finite number"):
        gymnasium.make("honu_gym/Impedance-v0").reset(options={"reference": 1.0})


def test_step_before_reset_raises():
    env = honu_gym.TorsionalPendulumEnv()
    with pytest.raises(RuntimeError, match="call reset\\(\\) before step"):
        env.step([0.0])


def test_measurement_noise_has_requested_std_and_spares_the_state():
    env = gymnasium.make("honu_gym/SecondOrder-v0", noise_std=0.5)
    env.reset(seed=0)
    errors = []
    for _ in range(4000):
        obs, _, _, truncated, info = env.step([0.0])
        errors.append(obs[0] - env.unwrapped.plant.output(info["state"][None])[0, 0])
    assert np.std(errors) == pytest.approx(0.5, rel=0.05)
    np.testing.assert_array_equal(env.unwrapped.state, np.zeros(2))


@pytest.mark.parametrize("env_id", sorted(RENDERABLE))
def test_rgb_array_rendering_headless(env_id):
    env = gymnasium.make(env_id, render_mode="rgb_array")
    env.reset(seed=0)
    frame_down = env.render()
    env.unwrapped.reset(options={"state": np.r_[np.pi / 2, np.zeros(env.unwrapped.state.size - 1)]})
    frame_side = env.render()
    assert frame_down.dtype == np.uint8 and frame_down.ndim == 3 and frame_down.shape[2] == 3
    assert not np.array_equal(frame_down, frame_side)


def test_human_rendering_headless():
    env = gymnasium.make("honu_gym/TorsionalPendulum-v0", render_mode="human")
    env.reset(seed=0)
    env.step([1.0])
    env.close()


@pytest.mark.parametrize(
    "env_id, bad",
    [
        ("honu_gym/PControlledPendulum-v0", {"reference": np.nan}),
        ("honu_gym/PlanarManipulator-v0", {"target": [0, np.nan]}),
        ("honu_gym/TorsionalPendulum-v0", {"state": [1e300, 0.0]}),
    ],
)
def test_a_rejected_reset_changes_nothing(env_id, bad):
    def episode_starts(fail):
        env = gymnasium.make(env_id, noise_std=0.01)  # the observation draws from np_random
        first = env.reset(seed=0)[0]
        if fail:
            with pytest.raises(ValueError):
                env.reset(options=bad)
        return first, env.reset()[0], env.step(env.action_space.low)[0]

    for a, b in zip(episode_starts(False), episode_starts(True), strict=True):
        np.testing.assert_array_equal(a, b)


def test_reset_options_of_the_wrong_type_are_named():
    env = gymnasium.make("honu_gym/PControlledPendulum-v0")
    for options, match in [
        ("abc", "reset options must be a dict"),
        ([1, 2], "reset options must be a dict"),
        ({"state": "abc"}, r"options\['state'\] must be 2 finite numbers"),
        ({"reference": "abc"}, r"options\['reference'\] must be a number"),
    ]:
        with pytest.raises(ValueError, match=match):
            env.reset(options=options)
    vec = gymnasium.make_vec("honu_gym/TorsionalPendulum-v0", num_envs=2)
    for seed in (1.5, "abc", [1, "x"]):
        with pytest.raises(ValueError, match="seed must be an int, None or a list of 2"):
            vec.reset(seed=seed)


@pytest.mark.parametrize("env_id", honu_gym.ENV_IDS)
def test_a_state_outside_the_envelope_is_refused(env_id):
    env = gymnasium.make(env_id)
    nx = len(env.unwrapped.plant.state_names)
    with pytest.raises(ValueError, match="outside the plant's envelope"):
        env.reset(options={"state": [1e300] * nx})


@pytest.mark.parametrize("action", [["1.5"], np.array([1.0 + 1.0j]), [None]])
def test_strings_complex_and_objects_are_not_actions(action):
    env = gymnasium.make("honu_gym/TorsionalPendulum-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action must be real numbers"):
        env.step(action)


def test_fuzzed_reset_options_give_a_valid_start_or_a_value_error():
    hypothesis = pytest.importorskip("hypothesis")
    st = hypothesis.strategies
    values = st.one_of(
        st.none(),
        st.floats(allow_nan=True, allow_infinity=True),
        st.integers(-(10**6), 10**6),
        st.text(max_size=3),
        st.lists(st.floats(-1e3, 1e3), max_size=5),
        st.lists(st.text(max_size=2), max_size=3),
    )
    keys = st.sampled_from(["state", "reference", "target", "goal"])
    options = st.one_of(st.dictionaries(keys, values, max_size=3), values)
    envs = {eid: gymnasium.make(eid) for eid in honu_gym.ENV_IDS}

    @hypothesis.settings(max_examples=80, deadline=None)
    @hypothesis.given(st.sampled_from(sorted(envs)), options)
    def check(env_id, opts):
        env = envs[env_id]
        try:
            obs, _ = env.reset(seed=0, options=opts)
        except ValueError:
            return
        assert env.observation_space.contains(obs)

    check()


def test_angle_observations_name_the_entries_measured_in_radians():
    import gymnasium

    cases = {
        ("honu_gym/TorsionalPendulum-v0", "state"): (0,),
        ("honu_gym/PlanarManipulator-v0", "output"): (0, 1),
        ("honu_gym/PlanarManipulator-v0", "state"): (0, 1),  # q1, q2; not their rates
        ("honu_gym/MotorPendulum-v0", "state"): (0,),  # theta; not omega, not the current
        ("honu_gym/Impedance-v0", "output"): (),
    }
    for (env_id, observe), angles in cases.items():
        assert gymnasium.make(env_id, observe=observe).unwrapped.angle_observations == angles
