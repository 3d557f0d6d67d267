"""Tests that kill mutants of hfm_env/vector.py that the other tests let survive (docs/mutation.md).

* ``num_envs`` is in [1, inf): a vector env of ONE sub-env must step like the single env with the
  same seed and actions (the other tests use 2 or more sub-envs, where any sub-env's settings
  would do for every row).
* Rows in different situations: a sub-env that succeeds next to one far from the contact point,
  and a sub-env holding still next to a moving one; each row must match its own single env (the
  other tests drive every row with random actions, where arrival, success and a still arm never
  occur, so a batch-wide norm or maximum would pass).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import hfm_env  # noqa: F401  (registers the env)
from hfm_env.vector import HFMVectorEnv

#: the reward's terms in ``info`` (each row's own, with its sign)
REWARD_TERMS = ("reward_time", "reward_power", "reward_safety")


def test_a_vector_env_of_one_sub_env_is_the_single_env():
    vec = HFMVectorEnv(num_envs=1, difficulty=1)
    env = gym.make("hfm_env/HFM-v0", difficulty=1)
    obs, _ = vec.reset(seed=11)
    o, _ = env.reset(seed=11)
    np.testing.assert_allclose(obs[0], o, atol=1e-9)
    rng = np.random.default_rng(3)
    for a in rng.uniform(-1, 1, (5, *env.action_space.shape)).astype(np.float32):
        vo, vr, vte, vtr, vinfo = vec.step(a[None])
        o, r, te, tr, info = env.step(a)
        np.testing.assert_allclose(vo[0], o, atol=1e-9)
        assert abs(vr[0] - r) <= 1e-9 and vte[0] == te and vtr[0] == tr
        assert vec.sub_info(0)["violations"] == info["violations"]
        assert abs(vinfo["arrival_margin"][0] - info["arrival_margin"]) <= 1e-9


def _single_run(actions, seed, **kw):
    """The single env's rewards, ends and infos for ``actions`` from ``reset(seed=seed)``."""
    env = gym.make("hfm_env/HFM-v0", **kw)
    env.reset(seed=seed)
    return [env.step(a)[1:] for a in actions]


def _compare_rows(vec_steps, singles):
    """Each sub-env's step of the vector env against its single env: reward, end, arrival, success."""
    for i, single in enumerate(singles):
        for t, ((vr, vte, vtr, vinfo), (r, te, tr, info)) in enumerate(zip(vec_steps, single, strict=True)):
            where = f"sub-env {i}, step {t}"
            assert abs(vr[i] - r) <= 1e-9 and vte[i] == te and vtr[i] == tr, where
            for key in ("arrived", "is_success"):
                assert bool(vinfo[key][i]) == bool(info[key]), f"{where}: {key}"
            assert int(vinfo["actions_clipped"][i]) == info["actions_clipped"], f"{where}: actions_clipped"
            for key in ("arrival_margin", "contact_error", "prediction_error", *REWARD_TERMS):
                assert abs(vinfo[key][i] - info[key]) <= 1e-9, f"{where}: {key}"


def test_sub_envs_in_different_situations_each_step_like_their_single_env():
    """One sub-env succeeds at contact, the other (same reach, random actions) is far from it: arrival,
    margin and success are each row's own, not the batch's."""
    from planners.reference import ReferencePolicy

    seed, kw = 600_020, {"difficulty": 0}
    env = gym.make("hfm_env/HFM-v0", **kw)
    policy = ReferencePolicy(env)
    obs, _ = env.reset(seed=seed)
    good, done = [], False
    while not done:
        a, _ = policy.predict(obs)
        good.append(a)
        obs, _, terminated, truncated, info = env.step(a)
        done = terminated or truncated
    assert terminated and info["is_success"]  # the reference policy succeeds at difficulty 0
    rng = np.random.default_rng(12)
    # random actions, half of their entries beyond [-1, 1] (clipped and counted, in this row only)
    bad = list(rng.uniform(-2, 2, (len(good), *env.action_space.shape)).astype(np.float32))
    vec = HFMVectorEnv(num_envs=2, **kw)
    vec.reset(seed=[seed, seed])
    steps = [vec.step(np.stack([g, b]))[1:] for g, b in zip(good, bad, strict=True)]
    assert steps[-1][1].all() and steps[-1][3]["is_success"].tolist() == [True, False]
    assert steps[-1][3]["actions_clipped"][0] == 0 < steps[-1][3]["actions_clipped"][1]
    _compare_rows(steps, [_single_run(good, seed, **kw), _single_run(bad, seed, **kw)])


def test_a_resting_sub_env_next_to_a_moving_one_counts_no_time():
    """With the action's own end, one sub-env holds its start (zero motion) while the other moves:
    only the moving one pays the time term, as in the single env."""
    kw = {"difficulty": 1, "end": "action"}
    probe = gym.make("hfm_env/HFM-v0", **kw).unwrapped
    probe.reset(seed=5)
    q0 = probe.data.qpos[:3].copy()
    assert not probe.data.qvel[:3].any()  # the arm starts at rest
    hold = probe.to_action(np.r_[np.zeros(6), 1.0], end=q0)  # C = 0: the quintic stays at q0
    rng = np.random.default_rng(2)
    move = rng.uniform(-1, 1, probe.action_space.shape).astype(np.float32)
    move[0] = 1.0  # exactly on the bound: not clipped
    vec = HFMVectorEnv(num_envs=2, **kw)
    vec.reset(seed=[5, 5])
    steps = [vec.step(np.stack([hold, move]))[1:] for _ in range(3)]
    assert all(s[3]["reward_time"][0] == 0.0 and s[3]["reward_time"][1] < 0.0 for s in steps)
    assert steps[-1][3]["actions_clipped"].tolist() == [0, 0]
    _compare_rows(steps, [_single_run([hold] * 3, 5, **kw), _single_run([move] * 3, 5, **kw)])


def test_a_non_finite_action_is_named_by_its_row():
    """A NaN in one row is refused with that row's index, even next to a row merely out of range."""
    vec = HFMVectorEnv(num_envs=3, difficulty=1)
    vec.reset(seed=4)
    n = vec.single_action_space.shape[0]
    actions = np.zeros((3, n), np.float32)
    actions[0, 0] = 1.5  # out of range: clipped, not refused
    actions[2, 1] = np.nan
    with pytest.raises(ValueError, match=rf"^actions\[2\] must be {n} finite numbers in \[-1, 1\]; got array"):
        vec.step(actions)


def test_a_sub_env_reset_by_hand_then_steps_normally():
    """``reset_sub_env`` resets now: the next step is a normal one (not an autoreset), as the single env's."""
    vec = HFMVectorEnv(num_envs=2, difficulty=1)
    vec.reset(seed=0)
    obs, _ = vec.reset_sub_env(1, seed=3)
    env = gym.make("hfm_env/HFM-v0", difficulty=1)
    o, _ = env.reset(seed=3)
    np.testing.assert_allclose(obs, o, atol=1e-9)
    a = np.zeros(env.action_space.shape, np.float32)
    vo, vr, _, _, _ = vec.step(np.stack([a, a]))
    o, r, _, _, _ = env.step(a)
    np.testing.assert_allclose(vo[1], o, atol=1e-9)
    assert abs(vr[1] - r) <= 1e-9 and r != 0.0
