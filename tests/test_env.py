"""HFM-v0 against Gymnasium's and stable-baselines3's checkers, and its own promises."""

from __future__ import annotations

import pickle
import re
import warnings

import gymnasium as gym
import numpy as np
import pytest

import hfm_env
from hfm_env.hfm_v0 import OBS_DIM, HFMEnv

#: warnings the checkers may raise, with why they are acceptable
ALLOWED = [
    # the action space is symmetric and normalised, as SB3 asks; gymnasium's checker
    # still notes that the observation bounds are wide for some entries
]


@pytest.mark.parametrize("env_id", hfm_env.ENV_IDS)
def test_gymnasium_and_sb3_checkers(env_id):
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    env = gym.make(env_id).unwrapped
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check(env, skip_render_check=True)
        sb3_check(env, warn=True)
    bad = [w for w in caught if not any(re.search(p, str(w.message)) for p in ALLOWED)]
    assert not bad, [str(w.message) for w in bad]
    env.close()
    env.close()  # twice is safe


def test_vector_envs_step():
    for mode in ("sync", "async"):
        envs = gym.make_vec("hfm_env/HFM-v0", num_envs=4, vectorization_mode=mode)
        obs, _ = envs.reset(seed=3)
        assert obs.shape == (4, OBS_DIM)
        for _ in range(3):
            obs, reward, _, _, _ = envs.step(envs.action_space.sample())
        assert obs.shape == (4, OBS_DIM) and reward.shape == (4,)
        envs.close()


def test_same_seed_same_episode():
    def run(seed):
        env = gym.make("hfm_env/HFM-v0")
        env.action_space.seed(seed)
        obs, _ = env.reset(seed=seed)
        out = [obs]
        for _ in range(30):
            obs, r, term, trunc, _ = env.step(env.action_space.sample())
            out.append(np.r_[obs, r])
            if term or trunc:
                break
        return np.concatenate(out)

    np.testing.assert_array_equal(run(11), run(11))
    assert not np.array_equal(run(11), run(12))


def test_observation_layout_matches_docstring():
    env = HFMEnv()
    doc = HFMEnv.__doc__
    rows = re.findall(
        r"\| (\d+)(?:-(\d+))? \| ([^|]+) \| ([^|]+) \|", doc.split("## Observation Space")[1].split("##")[0]
    )
    assert rows, "the docstring has an observation table"
    structure = env.observation_structure
    covered = np.zeros(OBS_DIM, dtype=int)
    for sl in structure.values():
        covered[sl] += 1
    assert np.all(covered == 1)  # the named slices tile the vector
    starts = sorted(sl.start for sl in structure.values())
    doc_starts = sorted(int(a) for a, _, _, _ in rows)
    assert starts == doc_starts
    for a, b, _, _ in rows:
        lo, hi = int(a), int(b or a)
        match = [sl for sl in structure.values() if sl.start == lo]
        assert match and match[0].stop == hi + 1
    obs, _ = env.reset(seed=0)
    np.testing.assert_allclose(obs[structure["q"]], env.data.qpos, atol=1e-6)
    np.testing.assert_allclose(obs[structure["tip"]], env.data.site_xpos[env._site], atol=1e-6)


def test_random_actions_never_crash_and_bad_actions_raise():
    env = gym.make("hfm_env/HFM-v0")
    env.reset(seed=5)
    rng = np.random.default_rng(0)
    for _ in range(200):
        obs, r, term, trunc, info = env.step(rng.uniform(-3, 3, 7).astype(np.float32))
        assert np.isfinite(r) and env.observation_space.contains(obs)
        if term or trunc:
            env.reset()
    assert info["actions_clipped"] > 0
    with pytest.raises(ValueError, match="7 finite numbers"):
        env.step(np.full(7, np.nan))
    with pytest.raises(ValueError, match="7 finite numbers"):
        env.step(np.zeros(6))


def test_action_mapping_round_trip():
    c = np.array([1.0, -2.0, 0.5, 3.0, -0.25, 10.0, 1.2])
    np.testing.assert_allclose(HFMEnv.params_from_action(HFMEnv.action_from_params(c)), c, rtol=1e-6)


def test_pickles_and_bad_arguments():
    env = HFMEnv(difficulty=0)
    clone = pickle.loads(pickle.dumps(env))
    assert clone.difficulty == 0
    with pytest.raises(ValueError, match="period must be a positive multiple"):
        HFMEnv(period=0.0215)
    with pytest.raises(ValueError, match="timestep must be in"):
        HFMEnv(timestep=0.005)
    with pytest.raises(ValueError, match="difficulty must be one of"):
        HFMEnv(difficulty=7)


def test_rgb_array_frame():
    import os

    if os.environ.get("MUJOCO_GL") not in ("egl", "osmesa"):
        pytest.skip("headless rendering needs MUJOCO_GL=egl or osmesa (set by .ci/run)")
    env = gym.make("hfm_env/HFM-v0", render_mode="rgb_array", width=96, height=64)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (64, 96, 3) and frame.dtype == np.uint8
    assert frame.std() > 0  # not a blank image
    env.close()
    env.close()


def test_controller_tracks_the_commanded_quintic():
    """Each period the arm follows the quintic that the action defines, computed here
    independently (c4, c5 from the end conditions by a linear solve), to 1e-4 rad."""
    env = HFMEnv()
    env.reset(seed=4)
    rng = np.random.default_rng(0)
    errors = []
    for k in range(60):
        q0, qd0 = env.data.qpos.copy(), env.data.qvel.copy()  # the float64 state
        qc = env._q_target.copy()
        action = np.r_[rng.uniform(-0.05, 0.05, 6), -0.3 if k < 30 else 0.2].astype(np.float32)
        c = env.params_from_action(action)
        tf, T = c[6], env.period
        a = np.array([[tf**4, tf**5], [4 * tf**3, 5 * tf**4]])
        q_T = np.empty(3)
        for j in range(3):
            c2, c3 = c[2 * j], c[2 * j + 1]
            rhs = [qc[j] - q0[j] - qd0[j] * tf - c2 * tf**2 - c3 * tf**3, -qd0[j] - 2 * c2 * tf - 3 * c3 * tf**2]
            c4, c5 = np.linalg.solve(a, rhs)
            q_T[j] = np.polynomial.polynomial.polyval(T, [q0[j], qd0[j], c2, c3, c4, c5])
        _, _, terminated, truncated, info = env.step(action)
        errors.append(np.abs(env.data.qpos - q_T).max())
        assert info["violations"]["torque"] == 0
        if terminated or truncated:
            break
    assert max(errors) < 1e-4, max(errors)
    env.close()


def test_reference_fast_path_equals_the_general_one():
    env = HFMEnv()
    env.reset(seed=0)
    coeffs = np.random.default_rng(1).normal(size=(6, 3))
    for tf in (1.0, 0.013):  # precomputed powers; then a plan ending inside the period
        env._plan = (coeffs, tf)
        q, qd, qdd = env._reference()
        s = np.minimum(env._s, tf)
        poly = np.polynomial.polynomial
        held = (env._s >= tf)[:, None]
        np.testing.assert_allclose(q, poly.polyval(s, coeffs).T, atol=1e-12)
        np.testing.assert_allclose(qd, np.where(held, 0, poly.polyval(s, poly.polyder(coeffs)).T), atol=1e-12)
        np.testing.assert_allclose(qdd, np.where(held, 0, poly.polyval(s, poly.polyder(coeffs, 2)).T), atol=1e-10)


def test_representable_matches_the_action_ranges():
    ok = HFMEnv.params_from_action(np.array([1, -1, 0.5, 0.2, -1, 1, -1.0]))
    assert HFMEnv.representable(ok)
    np.testing.assert_allclose(HFMEnv.params_from_action(HFMEnv.action_from_params(ok)), ok, atol=1e-5)
    for i, bad in ((1, 1.01 * 100.0), (0, 7.6), (6, 0.09), (6, 3.2)):
        c = ok.copy()
        c[i] = bad
        assert not HFMEnv.representable(c)
