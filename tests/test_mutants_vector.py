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
    from episodes import reference_episode

    seed, kw = 600_020, {"difficulty": 0}
    env, good, terminated, info = reference_episode(seed, **kw)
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


def _same_info(got: dict, want: dict, where: str) -> None:
    """A sub-env's info (``sub_info``) against its single env's: the same keys, types and values."""
    assert set(got) == set(want), f"{where}: keys {sorted(set(got) ^ set(want))}"
    for key, w in want.items():
        g = got[key]
        if isinstance(w, dict):
            assert g == w, f"{where}: {key}"
        elif isinstance(w, np.ndarray):
            assert isinstance(g, np.ndarray) and g.dtype == w.dtype, f"{where}: {key}"
            np.testing.assert_allclose(g, w, atol=1e-9, err_msg=f"{where}: {key}")
        else:
            assert type(g) is type(w), f"{where}: {key} {type(g)} {type(w)}"
            assert g == w or abs(g - w) <= 1e-9, f"{where}: {key} {g} {w}"


def test_a_step_beside_an_autoreset_keeps_each_sub_envs_own_info_and_dtypes():
    """Sub-env 0 reaches its step limit while sub-env 1 was reset by hand, so the next step autoresets 0
    and steps 1 alone: each sub-env's info (values, types, the masks) is its single env's, the arrays
    keep the dtypes of a full step (bool success, int counts), and the observations stay float32. At
    difficulty 3 with a non-default hand noise, so that the trackers must be built with the env's."""
    kw = {"difficulty": 3, "hand_noise": 0.005}
    vec = HFMVectorEnv(num_envs=2, max_episode_steps=2, **kw)
    rng = np.random.default_rng(8)
    actions = rng.uniform(-1, 1, (3, 2, vec.single_action_space.shape[0])).astype(np.float32)
    vec.reset(seed=[21, 22])
    single0 = gym.make("hfm_env/HFM-v0", max_episode_steps=2, **kw)
    single0.reset(seed=21)
    single1 = gym.make("hfm_env/HFM-v0", **kw)

    obs, _, _, _, full = vec.step(actions[0])  # both step
    single0.step(actions[0, 0])
    vec.reset_sub_env(1, seed=23)
    single1.reset(seed=23)
    obs, _, term, trunc, _ = vec.step(actions[1])  # 0 reaches its limit, 1 steps
    _, _, _te0, tr0, _ = single0.step(actions[1, 0])
    _, _, _, _, info1 = single1.step(actions[1, 1])
    assert trunc[0] and tr0 and not term[0] and not (term[1] or trunc[1])
    _same_info(vec.sub_info(1), info1, "sub-env 1, step 2")

    obs, rewards, _, _, infos = vec.step(actions[2])  # 0 autoresets, 1 steps alone
    o0, reset0 = single0.reset()
    o1, r1, _, _, info1 = single1.step(actions[2, 1])
    assert obs.dtype == np.float32 and obs.shape == (2, *vec.single_observation_space.shape)
    np.testing.assert_allclose(obs[0], o0, atol=1e-9)
    np.testing.assert_allclose(obs[1], o1, atol=1e-9)
    assert rewards[0] == 0.0 and abs(rewards[1] - r1) <= 1e-9
    _same_info(vec.sub_info(0), reset0, "sub-env 0, autoreset")
    _same_info(vec.sub_info(1), info1, "sub-env 1, step 3")
    for key, value in infos.items():
        if key.startswith("_"):
            assert value.dtype == bool and value.shape == (2,), key
        elif key in full:
            if isinstance(value, dict):
                assert all(v.dtype == full[key][k].dtype for k, v in value.items()), key
            else:
                assert value.dtype == full[key].dtype, key
    assert infos["_reward_time"].tolist() == [False, True]  # a step key, not in a reset's info
    assert infos["_is_success"].tolist() == [True, True]  # in both
    assert infos["is_success"].dtype == bool and infos["actions_clipped"].dtype.kind == "i"
    assert all(infos["violations"][k].dtype.kind == "i" for k in info1["violations"])
    for key, value in reset0.items():  # the reset row's entries, as gymnasium's _add_info builds them
        assert infos[f"_{key}"][0], key
        if not isinstance(value, dict):
            np.testing.assert_allclose(
                np.asarray(infos[key][0], dtype=float), np.asarray(value, dtype=float), atol=1e-9
            )


def test_the_defaults_and_what_is_not_an_argument():
    vec = HFMVectorEnv()
    assert vec.num_envs == 1 and vec.core.num == 1
    assert HFMVectorEnv(num_envs=3).core.num == 3
    assert vec.metadata["render_fps"] == gym.make("hfm_env/HFM-v0").unwrapped.metadata["render_fps"]
    with pytest.raises(TypeError, match="shared_model"):
        HFMVectorEnv(num_envs=2, shared_model=None)


def test_bad_seeds_and_options_are_named_before_any_sub_env_resets():
    import torch

    vec = HFMVectorEnv(num_envs=2)
    with pytest.raises(ValueError, match=r"^seed must hold one seed per sub-env, 2; got 3: \[1, 2, 3\]$"):
        vec.reset(seed=[1, 2, 3])
    with pytest.raises(ValueError, match=r"^seed must be None, an integer in \[0, inf\) or a sequence of 2"):
        vec.reset(seed=torch.tensor([1, 2]))  # one-dimensional, but not a sequence
    with pytest.raises(ValueError, match=r"^options has unknown keys 'a', 'b'; accepted: none$"):
        vec.reset(seed=0, options={"b": 1, "a": 2})
    with pytest.raises(RuntimeError, match=r"never reset: \[0, 1\]"):
        vec.step(np.zeros((2, vec.single_action_space.shape[0]), np.float32))


def test_reset_infos_are_each_sub_envs_own_and_none_before_reset():
    """``reset``'s batched infos hold each sub-env's own reset info in its row (gymnasium's layout);
    before any reset a sub-env has no info yet."""
    vec = HFMVectorEnv(num_envs=3, difficulty=1)
    assert vec.sub_info(1) == {}
    _, infos = vec.reset(seed=[31, 32, 33])
    for i, seed in enumerate((31, 32, 33)):
        _, info = gym.make("hfm_env/HFM-v0", difficulty=1).reset(seed=seed)
        _same_info(vec.sub_info(i), info, f"sub-env {i}")
        for key, value in info.items():
            assert infos[f"_{key}"][i], key
            if isinstance(value, dict):
                assert {k: int(v[i]) for k, v in infos[key].items() if not k.startswith("_")} == value, key
            else:
                np.testing.assert_allclose(np.asarray(infos[key][i], float), np.asarray(value, float), atol=1e-12)
    assert len({float(infos["contact_error"][i]) for i in range(3)}) == 3  # three different reaches


def test_the_trackers_use_the_envs_hand_noise():
    """With a large hand noise (6 mm) the trackers' switch threshold and prior weight are the env's: over a
    difficulty-2 episode the predictions of each sub-env equal its single env's."""
    kw = {"difficulty": 2, "hand_noise": 0.006}
    vec = HFMVectorEnv(num_envs=2, **kw)
    singles = [gym.make("hfm_env/HFM-v0", **kw) for _ in range(2)]
    vec.reset(seed=[41, 42])
    for env, seed in zip(singles, (41, 42), strict=False):
        env.reset(seed=seed)
    a = np.zeros(vec.single_action_space.shape, np.float32)
    for step in range(90):
        _, _, term, trunc, infos = vec.step(np.stack([a, a]))
        for i, env in enumerate(singles):
            _, _, _te, _tr, info = env.step(a)
            np.testing.assert_allclose(
                infos["predicted_contact_point"][i], info["predicted_contact_point"], atol=1e-9, err_msg=f"{i} {step}"
            )
            assert abs(infos["predicted_contact_time"][i] - info["predicted_contact_time"]) <= 1e-9
        if (term | trunc).any():
            break


@pytest.mark.recorded  # pixel for pixel: states equal to 1e-9 could, in principle, move an edge pixel
def test_the_vector_env_renders_sub_env_0_as_its_single_env():
    """``render`` shows sub-env 0 at its current state and hand (the single env's frame, pixel for pixel,
    whatever sub-env 1 does), and refuses while sub-env 0 was never reset (even when another one was)."""
    import os

    if os.environ.get("MUJOCO_GL") not in ("egl", "osmesa"):
        pytest.skip("headless rendering needs MUJOCO_GL=egl or osmesa (set by .ci/run)")
    kw = {"difficulty": 1, "render_mode": "rgb_array", "width": 64, "height": 48}
    vec = HFMVectorEnv(num_envs=2, **kw)
    vec.reset_sub_env(1, seed=4)
    with pytest.raises(RuntimeError, match=r"^call reset\(\) before render\(\)$"):
        vec.render()
    vec.reset(seed=[3, 4])
    env = gym.make("hfm_env/HFM-v0", **kw)
    env.reset(seed=3)
    rng = np.random.default_rng(6)
    for k in range(4):
        if k == 2:
            vec.reset_sub_env(1, seed=5)  # sub-env 1's clock starts again: its time is not sub-env 0's
        a = rng.uniform(-1, 1, (2, vec.single_action_space.shape[0])).astype(np.float32)
        vec.step(a)
        env.step(a[0])
        np.testing.assert_array_equal(vec.render(), env.render())
    vec.close()
    env.close()
