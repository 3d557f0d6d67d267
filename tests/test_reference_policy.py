"""The reference policy drives HFM-v0 to a successful contact on an easy seed."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

import hfm_env  # noqa: F401  (registers the env)
import planners
from planners.optimal import OptimalPlanner


def test_reference_policy_succeeds_on_an_easy_seed():
    env = gym.make("hfm_env/HFM-v0", difficulty=0)
    policy = planners.ReferencePolicy(env, planner=OptimalPlanner())  # a fresh solver: reproducible
    obs, _ = env.reset(seed=1)
    done, periods, totals = False, 0, {}
    while not done:
        action, state = policy.predict(obs, deterministic=True)
        assert state is None and action.dtype == np.float32 and env.action_space.contains(action)
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        periods += 1
        for k, v in info["violations"].items():
            totals[k] = totals.get(k, 0) + v
    assert terminated and not truncated and info["is_success"], info
    assert info["contact_error"] < 0.01
    assert totals == {"v_ee": 0, "torque": 0, "joint_limit": 0, "prohibited": 0}, totals
    assert periods == 107 and len(policy.latencies) == periods
    assert np.median(policy.latencies) < 50.0
    # the stages of this seed's episode (every executed plan verified; golden counts of this seed)
    assert policy.paths == {
        "refine": 92,
        "stretched": 9,
        "not-representable": 31,
        "fallback-global": 13,
        "refine-late": 2,
        "clipped-verified": 1,
    }, policy.paths
    env.close()


def _episode(difficulty: int, seed: int) -> tuple[dict, dict, dict]:
    env = gym.make("hfm_env/HFM-v0", difficulty=difficulty)
    policy = planners.ReferencePolicy(env, planner=OptimalPlanner())
    obs, _ = env.reset(seed=seed)
    totals = {}
    done = False
    while not done:
        action, _ = policy.predict(obs, deterministic=True)
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        for k, v in info["violations"].items():
            totals[k] = totals.get(k, 0) + v
    env.close()
    return info, totals, policy.paths


def test_seed_200014_stays_out_of_sp():
    """Issue 10: every executed plan was verified, yet the button spent 117 simulation steps
    in SP. The policy tested "d <= 0" to keep the keep-out constraint on, the verifier allowed
    1 mm and the env counted from 1 cm: once the button touched the plane (d = +0.002 mm) the
    constraint was dropped and the next plans went 12 mm into SP. Now the three share
    ``PanelArea.in_prohibited`` (1 mm)."""
    info, totals, paths = _episode(1, 200014)
    assert info["is_success"]
    assert totals == {"v_ee": 0, "torque": 0, "joint_limit": 0, "prohibited": 0}, totals
    assert not any("unverified" in p for p in paths), paths
    assert paths == {"refine": 125, "not-representable": 12, "fallback-global": 4, "stretched": 16}, paths


def test_env_and_planner_share_one_definition_of_sp():
    from hfm_env.model import SP_TOLERANCE
    from planners.verify import SP_TOL

    env = gym.make("hfm_env/HFM-v0").unwrapped
    panel = env.params.panel
    inside = panel.center + 0.999 * SP_TOLERANCE * panel.normal
    outside = panel.center + 1.001 * SP_TOLERANCE * panel.normal
    counts = env._safety(np.zeros((2, 3)), np.zeros((2, 3)), np.stack([inside, outside]), np.zeros((2, 3), bool))
    assert counts["prohibited"] == 1 and SP_TOL == SP_TOLERANCE
    assert not panel.in_prohibited(inside) and panel.in_prohibited(outside)
