"""Native vectorized plants equal single plants seeded alike."""

import gymnasium
import numpy as np
import pytest

import honu_gym


@pytest.mark.parametrize("env_id", honu_gym.ENV_IDS)
def test_vector_entry_point_equals_single_envs(env_id):
    n, steps, seed = 4, 25, 7
    kwargs = (
        {"noise_std": 0.01, "initial_spread": 0.1}
        if "Pend" in env_id or "Manip" in env_id
        else {"noise_std": 0.01}
    )
    vec = gymnasium.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)
    singles = [gymnasium.make(env_id, **kwargs) for _ in range(n)]
    obs_v, info_v = vec.reset(seed=seed)
    obs_s = np.stack([env.reset(seed=seed + i)[0] for i, env in enumerate(singles)])
    np.testing.assert_array_equal(obs_v, obs_s)  # bit-identical, not merely close
    rng = np.random.default_rng(0)
    for _ in range(steps):
        actions = rng.uniform(
            vec.single_action_space.low,
            vec.single_action_space.high,
            (n, vec.single_action_space.shape[0]),
        )
        obs_v, rew_v, term_v, trunc_v, info_v = vec.step(actions)
        results = [env.step(a) for env, a in zip(singles, actions, strict=True)]
        np.testing.assert_array_equal(obs_v, np.stack([r[0] for r in results]))
        np.testing.assert_array_equal(rew_v, [r[1] for r in results])
        np.testing.assert_array_equal(info_v["state"], np.stack([r[4]["state"] for r in results]))


@pytest.mark.parametrize(
    "kwargs",
    [
        {"initial_spread": 0.2, "noise_std": 0.01},  # a generator per plant from the start
        {"noise_std": 0.01},  # a fixed start: generators made when the noise needs them
        {},  # no generator at all: the reset and autoresets are broadcasts
    ],
)
def test_vector_autoreset_next_step_matches_sync_vector_env(kwargs):
    env_id = "honu_gym/TorsionalPendulum-v0"
    kwargs = {**kwargs, "max_episode_steps": 5}
    vec = gymnasium.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point", **kwargs)
    sync = gymnasium.make_vec(env_id, num_envs=3, vectorization_mode="sync", **kwargs)
    np.testing.assert_allclose(vec.reset(seed=1)[0], sync.reset(seed=1)[0], rtol=1e-13)
    for k in range(13):
        a = np.full((3, 1), np.sin(k))
        out_v, out_s = vec.step(a), sync.step(a)
        for x, y in zip(out_v[:4], out_s[:4], strict=True):
            np.testing.assert_allclose(x, y, rtol=1e-13, atol=1e-13)
    vec.reset()  # seed None: the generators go on
    sync.reset()
    for k in range(3):
        a = np.full((3, 1), np.cos(k))
        np.testing.assert_allclose(vec.step(a)[0], sync.step(a)[0], rtol=1e-13, atol=1e-13)
    assert vec.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.NEXT_STEP


def test_vector_rejects_bad_arguments():
    with pytest.raises(ValueError, match="num_envs must be a positive integer"):
        gymnasium.make_vec(
            "honu_gym/FirstOrder-v0", num_envs=0, vectorization_mode="vector_entry_point"
        )
    vec = gymnasium.make_vec(
        "honu_gym/FirstOrder-v0", num_envs=2, vectorization_mode="vector_entry_point"
    )
    vec.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must have shape \(2, 1\)"):
        vec.step(np.zeros((3, 1)))
    with pytest.raises(ValueError, match="seed list must have 2 entries"):
        vec.reset(seed=[1, 2, 3])


def test_vector_rendering_gives_one_frame_per_plant():
    vec = gymnasium.make_vec(
        "honu_gym/PlanarManipulator-v0",
        num_envs=2,
        vectorization_mode="vector_entry_point",
        render_mode="rgb_array",
    )
    vec.reset(seed=0)
    frames = vec.render()
    assert len(frames) == 2 and frames[0].dtype == np.uint8


@pytest.mark.parametrize("integrator, substeps", [("rk4", 1), ("euler", 3)])
@pytest.mark.parametrize(
    "env_id",
    [
        "honu_gym/TorsionalPendulum-v0",
        "honu_gym/PControlledPendulum-v0",
        "honu_gym/MotorPendulum-v0",
    ],
)
def test_one_pendulum_on_floats_equals_the_batch_to_the_bit(env_id, integrator, substeps):
    # one plant steps on Python floats, a batch on arrays: the same bits, swings over the top
    kwargs = {"integrator": integrator, "substeps": substeps, "initial_spread": 3.0}
    if "Motor" in env_id:  # its 2 ms electrical lag needs steps of a few ms to stay stable
        kwargs["substeps"] = 10 * substeps
    vec = gymnasium.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point", **kwargs)
    singles = [gymnasium.make(env_id, **kwargs) for _ in range(3)]
    vec.reset(seed=3)
    for i, env in enumerate(singles):
        env.reset(seed=3 + i)
    rng = np.random.default_rng(1)
    for _ in range(60):
        actions = rng.uniform(vec.single_action_space.low, vec.single_action_space.high, (3, 1))
        obs_v, rew_v, *_ = vec.step(actions)
        results = [env.step(a) for env, a in zip(singles, actions, strict=True)]
        np.testing.assert_array_equal(obs_v, np.stack([r[0] for r in results]))
        np.testing.assert_array_equal(rew_v, [r[1] for r in results])
