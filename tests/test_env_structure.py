"""The pieces of HFMEnv.step: action validation, period simulation, power, reward and observation."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from hfm_env.hfm_v0 import OBS_DIM, OBS_LAYOUT, PENALTY, SUCCESS_REWARD, HFMEnv
from hfm_env.batch_control import reference, results


@pytest.fixture
def env():
    env = HFMEnv(difficulty=1)
    env.reset(seed=7)
    yield env
    env.close()


# ------------------------------------------------------------------ _get_rew
@pytest.mark.parametrize("moving", [True, False])
@pytest.mark.parametrize(("terminated", "success"), [(False, False), (False, True), (True, True), (True, False)])
def test_get_rew_is_the_documented_sum_of_its_terms(moving, terminated, success):
    env = HFMEnv(beta=0.3, alpha=7.0)
    counts = np.array([[3, 0, 1, 10, 0, 0]])  # KINDS: v_ee, torque, joint_limit, prohibited, ...
    d_p = 0.25
    rewards, terms = env.core._get_rew(
        *map(np.array, ([moving], [d_p])), counts, np.array([terminated]), np.array([success])
    )
    reward, reward_info = float(rewards[0]), {k: float(v[0]) for k, v in terms.items()}
    # by hand: beta alpha T_moving, (1 - beta) dP, w_k = 10 times the share of the 10 steps
    time_term = 0.3 * 7.0 * 0.02 if moving else 0.0
    power_term = 0.7 * 0.25
    safety = 10.0 * (3 + 0 + 1 + 10) / 10
    bonus = (50.0 if success else -50.0) if terminated else 0.0
    assert list(reward_info) == ["reward_time", "reward_power", "reward_safety"]
    assert reward_info["reward_time"] == pytest.approx(-time_term, rel=1e-15, abs=0)
    assert reward_info["reward_power"] == pytest.approx(-power_term, rel=1e-15)
    assert reward_info["reward_safety"] == pytest.approx(-safety, rel=1e-15)
    assert type(reward) is float
    assert reward == pytest.approx(-time_term - power_term - safety + bonus, rel=1e-14)
    assert SUCCESS_REWARD == 50.0 and set(PENALTY.values()) == {10.0}


def test_get_rew_of_a_safe_idle_period_is_zero():
    env = HFMEnv()
    no = np.zeros(1, bool)
    reward, reward_info = env.core._get_rew(no, np.zeros(1), np.zeros((1, len(PENALTY)), int), no, no)
    assert reward[0] == 0.0 and all(v[0] == 0.0 for v in reward_info.values())


def test_step_reports_get_rew_terms(env):
    _, reward, terminated, _, info = env.step(np.full(7, 0.3, np.float32))
    assert not terminated
    terms = info["reward_time"] + info["reward_power"] + info["reward_safety"]
    assert reward == terms
    assert list(info)[:3] == ["reward_time", "reward_power", "reward_safety"]


# ------------------------------------------------------------------ _get_obs
def _layout(env) -> np.ndarray:
    """The documented layout, assembled from the env's state."""
    parts = {
        "q": env.core.state[0, 1:4],  # the core's explicit state (``env.data`` is its synced view)
        "qd": env.core.state[0, 4:7],
        "tip": env.data.site_xpos[env._site],  # MuJoCo's site (the core computes it by FK)
        "hand": env.core.hand_obs[0],
        "hand_velocity": env.core.hand_vel[0],
        "pc": env.predicted_contact[0],
        "time_to_contact": [env.predicted_contact[1] - env.t],
        "q_target": env.q_target,
        "elapsed": [env.t],
    }
    want = np.full(OBS_DIM, np.nan)
    for name, (sl, _unit) in OBS_LAYOUT.items():
        want[sl] = parts[name]
    assert not np.isnan(want).any()
    return want


def test_get_obs_is_the_documented_layout(env):
    rng = np.random.default_rng(1)
    for _ in range(5):
        obs, *_ = env.step(rng.uniform(-1, 1, 7))
        again = env._get_obs()
        np.testing.assert_array_equal(obs, again)  # step returns _get_obs of the new state
        np.testing.assert_array_equal(env.data.qpos, env.core.state[0, 1:4])  # ``data`` is synced to the state
        np.testing.assert_array_equal(env.data.qvel, env.core.state[0, 4:7])
        assert obs.dtype == np.float32 and obs.shape == (OBS_DIM,)
        assert env.observation_space.contains(obs)
        np.testing.assert_array_equal(obs, _layout(env).astype(np.float32))  # inside the bounds: unclipped


def test_get_obs_is_clipped_into_the_observation_space(env):
    st, space = env.observation_structure, env.observation_space
    env.core.state[0, 4:7] = [100.0, -100.0, 0.5]  # a scripted state: the core's arrays
    env.core.t[0] = 50.0  # elapsed above 10 s, time to contact below -1 s
    obs = env._get_obs()
    assert space.contains(obs)
    want = np.clip(_layout(env), space.low.astype(float), space.high.astype(float)).astype(np.float32)
    np.testing.assert_array_equal(obs, want)
    qd_hi, qd_lo = space.high[st["qd"]], space.low[st["qd"]]
    assert obs[st["qd"]][0] == qd_hi[0] and obs[st["qd"]][1] == qd_lo[1] and obs[st["qd"]][2] == np.float32(0.5)
    assert obs[st["elapsed"]][0] == 10.0 and obs[st["time_to_contact"]][0] == -1.0


# ------------------------------------------------ _check_action, core._motions
_ROW = np.array([0])


@pytest.mark.parametrize(
    "bad",
    [
        np.r_[np.zeros(6), np.nan],
        np.full(7, np.nan, np.float32),
        np.r_[np.zeros(6), -np.inf],
        np.zeros(6),
        np.zeros(8),
        np.zeros((7, 2)),
        [],
        "abc",
        [0.0, "x", 0, 0, 0, 0, 0],
    ],
)
def test_action_params_rejects_bad_actions_naming_them(env, bad):
    with pytest.raises(ValueError, match=r"action must be 7 finite numbers in \[-1, 1\]; got " + re.escape(repr(bad))):
        env._check_action(bad)
    with pytest.raises(ValueError, match=re.escape(repr(bad))):
        env.step(bad)
    assert env.core.clipped[0] == 0  # a rejected action is not counted


def _first_piece(env, c):
    """The first-piece coefficients (1, 6, 3) of the paper's C from the arm's state to IK(pc)."""
    core = env.core
    return env.family.first_piece(c[None], core.state[:1, 1:4], core.state[:1, 4:7], core.q_target[:1])


def test_action_params_maps_in_range_actions_without_clipping(env):
    a = np.array([1.0, -1.0, 0.5, -0.25, 0.0, 0.75, -1.0], np.float32)
    c = HFMEnv.params_from_action(a.astype(float))
    np.testing.assert_array_equal(env.to_params(env._check_action(a))[0], c)
    coeffs, tf = env.core._motions(_ROW, env._check_action(a))
    np.testing.assert_array_equal(tf, c[None, -1])
    np.testing.assert_array_equal(coeffs, _first_piece(env, c))
    flat = env.core._motions(_ROW, env._check_action(a.reshape(1, 7)))  # flattened
    np.testing.assert_array_equal(env._check_action(a.reshape(1, 7)), env._check_action(a))
    np.testing.assert_array_equal(flat[0], coeffs)
    np.testing.assert_array_equal(flat[1], tf)
    assert env.core.clipped[0] == 0


def test_action_params_clips_and_counts_in_info(env):
    big = np.array([2.0, -3.0, 0.5, 0.0, 1.5, -1.0, 9.0])
    c = HFMEnv.params_from_action(np.clip(big, -1, 1))
    coeffs, tf = env.core._motions(_ROW, env._check_action(big))
    np.testing.assert_array_equal(tf, c[None, -1])
    np.testing.assert_array_equal(coeffs, _first_piece(env, c))
    assert env.core.clipped[0] == 1
    env.reset(seed=7)
    counts = []
    for a in (big, np.zeros(7), np.r_[np.zeros(6), -1.0 - 1e-9], np.ones(7), big):
        *_, info = env.step(a)
        counts.append(info["actions_clipped"])
    assert counts == [1, 1, 2, 2, 3]
    _, info = env.reset(seed=7)
    assert info["actions_clipped"] == 0


# ------------------------------------------------- the period, the power
def _period_arrays(env, state0):
    """The last period's per-step arrays (each (n, 3)) from the core's rollout buffers and ``period.results``
    (``state0``: the arm's state at the period's start, (1, nstate))."""
    core, nu = env.core, env.core.model.nu // 3
    ctrl_all = core._ctrl[:1]  # -Kp, -Kd (held), the force
    kp, kd, ctrl = -ctrl_all[:, 0, :nu], -ctrl_all[:, 0, nu : 2 * nu], ctrl_all[:, :, 2 * nu :]
    vel, pos = core.model.sensor("button_linvel").adr[0], core.model.sensor("button_pos").adr[0]
    qs, _qds, saturated, power = results(state0, core._states[:1], ctrl, kp, kd, env.params.tau_max)
    vs, tips = core._sensors[0, :, vel : vel + 3], core._sensors[0, :, pos : pos + 3]
    return qs[0], vs, tips, saturated[0], power[0]


def _step_keeping_the_start(env, action):
    """``env.step(action)``'s result and the arm's state at the period's start (for :func:`_period_arrays`)."""
    state0 = env.core.state[:1].copy()
    return env.step(action), state0


def test_simulate_period_advances_one_period_and_returns_per_step_arrays(env):
    n, dt = env.frame_skip, env.model.opt.timestep
    q0, t0 = env.data.qpos.copy(), env.t
    a = np.full(7, 0.5)
    coeffs, tf = env.core._motions(_ROW, env._check_action(a))  # what the step runs (in range: nothing counted)
    q_ref, qd_ref, _qdd_ref = (x[0] for x in reference(env.core.grid, coeffs, tf))
    _, state0 = _step_keeping_the_start(env, a)
    qs, vs, tips, saturated, power = _period_arrays(env, state0)
    assert env.t == t0 + dt * n
    assert env.core.state[0, 0] == pytest.approx(env.t, abs=1e-12)  # MuJoCo's time, the state's first entry
    for x in (qs, vs, tips, saturated, power):
        assert x.shape == (n, 3)
    assert saturated.dtype == bool
    np.testing.assert_array_equal(qs[0], q0)  # each row: the state at the step's start
    assert not np.array_equal(env.data.qpos, q0)
    # it tracks the reference, up to semi-implicit Euler's position bias: q_{i+1} = q_i + h qd_{i+1}
    # runs ahead by h / 2 of the period's change of speed
    bias = 0.5 * dt * np.abs(qd_ref[n] - qd_ref[0])
    assert np.all(np.abs(env.data.qpos - q_ref[n]) <= bias + 2e-5)
    assert np.all(np.isfinite(power)) and np.abs(power).max() > 0


def test_add_power_accumulates_p_and_returns_its_increase(env):
    dt = env.model.opt.timestep
    assert env.core.p2[0] == 0.0
    (*_, info), state0 = _step_keeping_the_start(env, np.full(7, 0.5))
    p1 = _period_arrays(env, state0)[4]
    d1 = -info["reward_power"] / (1 - env.beta)  # the step's dP
    assert d1 == pytest.approx(math.sqrt(np.sum(p1**2) * dt), rel=1e-12)
    (*_, info), state0 = _step_keeping_the_start(env, np.full(7, -0.3))
    p2 = _period_arrays(env, state0)[4]
    d2 = -info["reward_power"] / (1 - env.beta)
    assert np.abs(p1).max() > 0 and np.abs(p2).max() > 0
    total = math.sqrt((np.sum(p1**2) + np.sum(p2**2)) * dt)
    assert d1 + d2 == pytest.approx(total, rel=1e-12)  # the episode's sum of dP is its P
    assert env.core.p2[0] == pytest.approx(total**2, rel=1e-12)
