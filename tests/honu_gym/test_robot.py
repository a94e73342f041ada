"""The MuJoCo robot plant and the known-kinematics chain against MuJoCo's own dynamics."""

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")
pytest.importorskip("pybullet_data")
pin = pytest.importorskip("pinocchio")

import gymnasium  # noqa: E402
from gymnasium.utils.env_checker import check_env  # noqa: E402

import honu_gym  # noqa: E402, F401
from agents import RigidChain, load_model  # noqa: E402
from honu_gym.robot import RobotArmEnv, record_robot, robot_description, robot_log  # noqa: E402

N = 7


def _truth(chain, armature=0.05, damping=2.0, coulomb=0.0):
    theta = chain.true_parameters()
    theta[10 * N : 11 * N], theta[11 * N : 12 * N], theta[12 * N :] = armature, damping, coulomb
    return theta


def test_check_env_both_controls():
    for control in ("position", "torque"):
        env = gymnasium.make("honu_gym/RobotArm-v0", control=control).unwrapped
        check_env(env, skip_render_check=True)


def test_energy_conserved_without_friction_and_lost_with_it():
    env = RobotArmEnv(control="torque", damping=0, frictionloss=0, armature=0, timestep=0.001)
    env.model.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    env.model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_LIMIT
    env.reset(seed=0, options={"state": np.r_[np.full(N, 0.3), np.zeros(N)]})
    e0 = env.energy()
    energies = [env.step(np.zeros(N)) and env.energy() for _ in range(100)]
    assert max(abs(np.array(energies) - e0)) < 1e-4 * abs(e0) + 1e-4
    damped = RobotArmEnv(control="torque")
    damped.reset(seed=0, options={"state": np.r_[np.full(N, 0.3), np.zeros(N)]})
    lost = [damped.energy()] + [damped.step(np.zeros(N)) and damped.energy() for _ in range(100)]
    assert np.all(np.diff(lost) <= 1e-9) and lost[-1] < lost[0] - 1.0


def test_controller_tracks_and_logs_its_torque():
    rec = record_robot(600, seed=3, noise_std=1e-3)
    assert rec.u.shape == (600, N) and rec.y.shape == (600, N) and rec.state.shape == (600, 2 * N)
    assert 0.5e-3 < np.std(rec.y - rec.state[:, :N]) < 2e-3  # the encoder noise
    env = RobotArmEnv()
    env.reset(seed=0, options={"state": np.r_[rec.state[0, :N], np.zeros(N)]})
    for _ in range(5):  # the logged torque is the controller's own, step by step
        _, _, _, _, info = env.step(rec.state[0, :N] + 0.05)
        assert np.all(np.abs(info["torque"]) <= env.effort)
    log = robot_log(rec, cutoff=2.0, rate=10.0)
    assert log.dt == pytest.approx(0.1) and log.u.shape == (60, N)
    with pytest.raises(ValueError, match="rate must divide"):
        robot_log(rec, rate=30.0)


def test_regressor_times_true_parameters_is_mujocos_inverse_dynamics():
    env = RobotArmEnv(frictionloss=0.0)  # dry friction is a constraint force: left out here
    chain = RigidChain(robot_description(), env.dt)
    theta, rng = _truth(chain), np.random.default_rng(1)
    for _ in range(5):
        q, v, a = rng.uniform(-1.5, 1.5, N), rng.normal(size=N), rng.normal(size=N)
        env.data.qpos[:], env.data.qvel[:], env.data.qacc[:] = q, v, a
        mujoco.mj_inverse(env.model, env.data)
        np.testing.assert_allclose(
            chain.regressor(q, v, a) @ theta, env.data.qfrc_inverse, atol=1e-8
        )


def test_base_parameters_give_mujocos_mass_matrix_and_bias():
    env = RobotArmEnv(frictionloss=0.0)
    chain = RigidChain(robot_description(), env.dt)
    assert chain.n_full == 13 * N and chain.n_parameters < chain.n_full
    chain.beta = chain.base_of(_truth(chain))
    rng = np.random.default_rng(2)
    for _ in range(5):
        q, v = rng.uniform(-1.5, 1.5, N), rng.normal(size=N)
        env.data.qpos[:], env.data.qvel[:] = q, v
        mujoco.mj_forward(env.model, env.data)
        full = np.zeros((N, N))
        mujoco.mj_fullM(env.model, env.data, full)
        np.testing.assert_allclose(chain.mass_matrix(q), full, atol=1e-9)
        passive = env.data.qfrc_bias - env.data.qfrc_passive  # MuJoCo's damping is -d q'
        np.testing.assert_allclose(chain.bias(q, v), passive, atol=1e-8)


def test_fit_recovers_base_parameters_from_exact_inverse_dynamics(tmp_path):
    """Torques from the chain's own dynamics (no dry friction): recovery to rounding."""
    chain = RigidChain(robot_description(), 0.01, window=7)
    truth = chain.base_of(_truth(chain, coulomb=0.5))
    chain.beta = truth
    rng = np.random.default_rng(4)
    t = np.arange(3000) * 0.01
    freqs = rng.uniform(0.2, 1.0, (3, N))
    q = sum(
        0.4 * np.sin(2 * np.pi * f * t[:, None] + p)
        for f, p in zip(freqs, rng.uniform(0, 6, (3, N)), strict=True)
    )
    v, a = np.gradient(q, 0.01, axis=0), np.gradient(np.gradient(q, 0.01, axis=0), 0.01, axis=0)
    # the torque held over sample k is the inverse dynamics at its midpoint
    mid = [(x[:-1] + x[1:]) / 2 for x in (q, v, a)]
    tau = np.array(
        [chain.regressor(*(m[k] for m in mid))[:, chain.independent] @ truth for k in range(2999)]
    )
    tau = np.vstack([tau, tau[-1]])
    fitted = RigidChain(robot_description(), 0.01, window=7)
    result = fitted.fit(tau, q)
    assert result.status == "converged"
    scale = np.linalg.norm(truth)
    assert np.linalg.norm(fitted.beta - truth) / scale < 0.02
    path = fitted.save(tmp_path / "chain.honu")
    loaded = load_model(path)
    np.testing.assert_array_equal(loaded.beta, fitted.beta)
    np.testing.assert_allclose(loaded.mass_matrix(q[0]), fitted.mass_matrix(q[0]))


def test_interrupted_fit_keeps_the_blocks_so_far(monkeypatch):
    rec = record_robot(1000, seed=0)
    chain = RigidChain(robot_description(), rec.dt)
    calls = {"n": 0}
    original = chain.regressor

    def interrupting(q, v, a):
        calls["n"] += 1
        if calls["n"] == 250:
            raise KeyboardInterrupt
        return original(q, v, a)

    monkeypatch.setattr(chain, "regressor", interrupting)
    monkeypatch.setattr("agents.models.chain.BLOCK", 100)
    with pytest.warns(UserWarning, match="not positive definite"):  # 100 samples: a poor M
        result = chain.fit(rec.u, rec.y)
    assert "not positive definite" in result.message
    assert result.status == "interrupted" and "stopped by the user" in result.message
    assert np.all(np.isfinite(chain.beta))
