"""The native vector HFM-v0 (hfm_env/vector.py) against single envs, and Gymnasium's vector semantics."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import hfm_env  # noqa: F401  (registers the env)
from hfm_env.vector import HFMVectorEnv

N = 3


def _vec(**kw):
    return gym.make_vec("hfm_env/HFM-v0", num_envs=N, vectorization_mode="vector_entry_point", **kw)


@pytest.mark.parametrize("family", ["quintic", "spline"])
def test_each_sub_env_is_a_single_env_with_the_same_seed_and_actions(family):
    """Same seeds, same actions: observations, rewards and ends equal to 1e-9, across an autoreset."""
    vec = _vec(difficulty=1, trajectory=family)
    assert isinstance(vec.unwrapped, HFMVectorEnv)
    obs, _ = vec.reset(seed=7)
    rng = np.random.default_rng(1)
    steps = 130  # episodes last about 107 periods at difficulty 1: every sub-env autoresets once
    actions = rng.uniform(-1, 1, (steps, *vec.action_space.shape)).astype(np.float32)
    rec = [vec.step(a) for a in actions]
    for i in range(N):
        env = gym.make("hfm_env/HFM-v0", difficulty=1, trajectory=family)
        o, _ = env.reset(seed=7 + i)
        np.testing.assert_allclose(o, obs[i], atol=1e-9)
        reset_next, ended = False, 0
        for t, a in enumerate(actions):
            vo, vr, vte, vtr, _ = rec[t]
            if reset_next:  # the vector env resets this sub-env now and ignores its action
                o, _ = env.reset()
                assert vr[i] == 0.0 and not vte[i] and not vtr[i]
                reset_next = False
            else:
                o, r, te, tr, _ = env.step(a[i])
                assert abs(vr[i] - r) <= 1e-9 and vte[i] == te and vtr[i] == tr
                reset_next = te or tr
                ended += reset_next
            np.testing.assert_allclose(vo[i], o, atol=1e-9)
        assert ended >= 1


def test_vector_infos_truncation_and_seeds():
    vec = HFMVectorEnv(num_envs=2, max_episode_steps=5)
    obs, info = vec.reset(seed=[3, 4])
    assert obs.shape == (2, 23) and vec.observation_space.contains(obs.astype(np.float32))
    assert info["_is_success"].tolist() == [True, True] and info["is_success"].shape == (2,)
    for _ in range(5):
        _, _, te, tr, info = vec.step(vec.action_space.sample())
        assert not te.any()
    assert tr.all()  # the 5th period truncates
    assert info["violations"]["v_ee"].shape == (2,)  # nested dicts: arrays per key
    _, r, te, tr, _ = vec.step(vec.action_space.sample())  # the autoreset step
    assert (r == 0).all() and not te.any() and not tr.any()
    with pytest.raises(ValueError, match="num_envs must be an integer"):
        HFMVectorEnv(num_envs=0)
    with pytest.raises(ValueError, match="one row per sub-env"):
        vec.step(np.zeros((3, 7), np.float32))


def test_gymnasium_vector_checks_and_sb3():
    from gymnasium.utils.env_checker import data_equivalence
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecEnv

    from training.sb3_vec_env import SB3VecEnv

    a, b = _vec(), _vec()
    assert data_equivalence(a.reset(seed=11), b.reset(seed=11))  # reproducible from a seed
    venv = SB3VecEnv(_vec(difficulty=0))
    assert isinstance(venv, VecEnv) and venv.num_envs == N
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, seed=0, device="cpu", verbose=0)
    model.learn(total_timesteps=2 * 64 * N)  # SB3 trains on the vector env directly
    action, _ = model.predict(venv.reset(), deterministic=True)
    assert action.shape == (N, 7)


def test_train_rl_on_the_native_vector_env(tmp_path, capsys):
    """``hfm train-rl --vec native``: SB3 trains on the native vector env (a few hundred steps)."""
    from training.cli import main
    from training.agent_io import load_agent

    out = tmp_path / "native.zip"
    args = ["train-rl", "--vec", "native", "--n-envs", "2", "--timesteps", "256", "--eval-freq", "128"]
    assert main([*args, "--eval-episodes", "1", "--out", str(out)]) == 0
    agent = load_agent(out)
    assert agent.num_timesteps >= 256 and agent.n_envs == 2
    assert main([*args, "--shield", "--out", str(tmp_path / "x.zip")]) == 2
    assert "without the shield" in capsys.readouterr().err
