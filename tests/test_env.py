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
from hfm_env.batch_control import reference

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
    clipped, episodes = 0, 0
    for _ in range(200):
        action = rng.uniform(-3, 3, 7).astype(np.float32)
        obs, r, term, trunc, info = env.step(action)
        clipped += int(np.abs(action).max() > 1.0)
        assert np.isfinite(r) and env.observation_space.contains(obs)
        assert info["actions_clipped"] == clipped  # counted per episode
        if term or trunc:
            env.reset()
            clipped, episodes = 0, episodes + 1
    assert info["actions_clipped"] == 94 and episodes == 1
    env.reset(seed=5)
    _, _, _, _, info = env.step(np.full(7, 0.5, np.float32))
    assert info["actions_clipped"] == 0
    _, _, _, _, info = env.step(np.r_[np.zeros(6), 1.0 + 1e-6].astype(np.float32))
    assert info["actions_clipped"] == 1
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
    renderer = env.unwrapped._renderer
    env.step(np.zeros(7, np.float32))
    assert env.render().shape == (64, 96, 3) and env.unwrapped._renderer is renderer  # built once
    assert not np.array_equal(env.render(), np.zeros_like(frame))
    env.close()
    assert env.unwrapped._renderer is None
    assert HFMEnv().render() is None  # no render mode: nothing
    env.close()
    # the vector env renders sub-env 0 as that single env renders itself (same seed, same actions)
    vec = gym.make_vec(
        "hfm_env/HFM-v0",
        num_envs=2,
        vectorization_mode="vector_entry_point",
        render_mode="rgb_array",
        width=96,
        height=64,
    )
    one = gym.make("hfm_env/HFM-v0", render_mode="rgb_array", width=96, height=64)
    vec.reset(seed=5)
    one.reset(seed=5)
    action = np.full((2, 7), 0.3, np.float32)
    vec.step(action)
    one.step(action[0])
    np.testing.assert_array_equal(vec.render(), one.render())
    vec.close()
    one.close()


def test_controller_tracks_the_commanded_quintic():
    """Each period the arm follows the quintic that the action defines, computed here
    independently (c4, c5 from the end conditions by a linear solve), to 1e-4 rad."""
    env = HFMEnv()
    env.reset(seed=4)
    rng = np.random.default_rng(0)
    errors = []
    for k in range(60):
        q0, qd0 = env.data.qpos.copy(), env.data.qvel.copy()  # the float64 state
        qc = env.q_target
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
        q, qd, qdd = (x[0] for x in reference(env.core.grid, coeffs[None], np.array([tf])))
        s = np.minimum(env.core.grid.s, tf)
        poly = np.polynomial.polynomial
        held = (env.core.grid.s >= tf)[:, None]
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


def test_action_mapping_exact_values():
    lo = HFMEnv.params_from_action(-np.ones(7))
    hi = HFMEnv.params_from_action(np.ones(7))
    mid = HFMEnv.params_from_action(np.zeros(7))
    np.testing.assert_allclose(lo, [-7.5, -100, -7.5, -100, -7.5, -100, 0.1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(hi, [7.5, 100, 7.5, 100, 7.5, 100, 3.0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(mid, [0, 0, 0, 0, 0, 0, 1.55], rtol=0, atol=1e-12)
    a = HFMEnv.action_from_params(np.array([3.75, -50.0, -7.5, 100.0, 0.0, 25.0, 0.1]))
    assert a.dtype == np.float32
    np.testing.assert_allclose(a, [0.5, -0.5, -1, 1, 0, 0.25, -1], rtol=0, atol=1e-7)
    beyond = HFMEnv.action_from_params(np.array([15.0, -200.0, 0.0, 0.0, 0.0, 0.0, 6.0]))
    np.testing.assert_array_equal(beyond, np.array([1, -1, 0, 0, 0, 0, 1], np.float32))
    edge = np.array([7.5, -100.0, -7.5, 100.0, 0.0, 0.0, 0.1])
    assert HFMEnv.representable(edge) and HFMEnv.representable(np.r_[edge[:6], 3.0])
    for i, bad in ((2, -7.5001), (3, 100.001), (5, -100.001), (4, 7.5001)):
        c = edge.copy()
        c[i] = bad
        assert not HFMEnv.representable(c)


def test_observation_bounds_are_the_documented_ones():
    env = HFMEnv()
    prm = env.params
    low, high = env.observation_space.low, env.observation_space.high
    st = env.observation_structure
    f32 = np.float32
    np.testing.assert_array_equal(low[st["q"]], (prm.q_min - 0.5).astype(f32))
    np.testing.assert_array_equal(high[st["q"]], (prm.q_max + 0.5).astype(f32))
    np.testing.assert_array_equal(high[st["qd"]], (3 * prm.qd_max).astype(f32))
    np.testing.assert_array_equal(low[st["qd"]], (-3 * prm.qd_max).astype(f32))
    for name, lo, hi in (("hand_velocity", -5, 5), ("time_to_contact", -1, 5), ("elapsed", 0, 10)):
        assert np.all(low[st[name]] == lo) and np.all(high[st[name]] == hi), name
    np.testing.assert_array_equal(low[st["q_target"]], prm.q_min.astype(f32))
    np.testing.assert_array_equal(high[st["q_target"]], prm.q_max.astype(f32))
    for name in ("tip", "hand", "pc"):
        assert np.all(low[st[name]] == -2) and np.all(high[st[name]] == 2), name
    assert env.action_space.shape == (7,) and np.all(env.action_space.low == -1) and np.all(env.action_space.high == 1)
    assert env.metadata["render_fps"] == 50 and HFMEnv(period=0.04).metadata["render_fps"] == 25
    assert env.frame_skip == 10 and HFMEnv(timestep=0.001).frame_skip == 20


def test_reset_observation_and_info():
    env = HFMEnv(difficulty=0)
    obs, info = env.reset(seed=2)
    st = env.observation_structure
    assert obs.dtype == np.float32 and obs.shape == (OBS_DIM,)
    np.testing.assert_array_equal(obs[st["qd"]], 0)
    assert obs[st["elapsed"]][0] == 0 and obs[st["time_to_contact"]][0] == pytest.approx(
        env.predicted_contact[1], abs=1e-6
    )
    np.testing.assert_allclose(obs[st["pc"]], env.predicted_contact[0], atol=1e-6)
    np.testing.assert_allclose(obs[st["q_target"]], env.q_target, atol=1e-6)
    np.testing.assert_array_equal(obs[st["hand_velocity"]], 0)
    assert info["violations"] == dict.fromkeys(
        ("v_ee", "torque", "joint_limit", "prohibited", "joint_speed", "joint_acceleration"), 0
    )
    assert info["arrived"] is False and info["arrival_margin"] == 0.0 and info["is_success"] is False
    assert info["actions_clipped"] == 0
    assert info["contact_error"] == pytest.approx(
        np.linalg.norm(env.data.site_xpos[env._site] - env.reach.contact_point)
    )
    assert info["prediction_error"] == pytest.approx(np.linalg.norm(env.predicted_contact[0] - env.reach.contact_point))
    np.testing.assert_array_equal(info["predicted_contact_point"], env.predicted_contact[0])
    assert info["predicted_contact_time"] == env.predicted_contact[1]
    obs, *_ = env.step(np.zeros(7, np.float32))
    assert obs[st["elapsed"]][0] == pytest.approx(0.02, abs=1e-7)

    assert np.all(np.isfinite(obs))


def test_bad_calls_raise_with_their_messages():
    env = HFMEnv()
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\)"):
        env.step(np.zeros(7))
    with pytest.raises(ValueError, match=r"beta must be in \[0, 1\]"):
        HFMEnv(beta=1.5)
    with pytest.raises(ValueError, match="render_mode must be one of"):
        HFMEnv(render_mode="svg")
    with pytest.raises(ValueError, match="period must be a positive multiple"):
        HFMEnv(period=-0.02)
    with pytest.raises(ValueError, match="timestep must be in"):
        HFMEnv(timestep=0.0)
    HFMEnv(timestep=0.002, period=0.002, beta=0.0)
    HFMEnv(beta=1.0, difficulty=2)
    with pytest.raises(ValueError, match="options must be a dict or None"):
        env.reset(seed=0, options=[1])
    with pytest.raises(ValueError, match=r"options has unknown keys 'x'; accepted: none"):
        env.reset(seed=0, options={"x": 1})
    env.reset(seed=0, options={})
    with pytest.raises(ValueError, match="7 finite numbers"):
        env.step(np.zeros((7, 2)))
    with pytest.raises(ValueError, match="7 finite numbers"):
        env.step("abc")
    with pytest.raises(ValueError, match="7 finite numbers"):
        env.step(np.r_[np.zeros(6), np.inf])
