"""The reference policy drives HFM-v0 to a successful contact on an easy seed."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import hfm_env  # noqa: F401  (registers the env)
import planners
from planners.optimal import OptimalPlanner

#: whole episodes, whose stage counts change with the last bits: run again under another numeric setting (.ci/run)
pytestmark = pytest.mark.recorded


#: the violation counts every env step reports (at least these; all 0 on a safe episode)
SAFETY = {"v_ee", "torque", "joint_limit", "prohibited", "joint_speed", "joint_acceleration"}


def _check_safe(totals: dict) -> None:
    assert SAFETY <= set(totals) and not any(totals.values()), totals


def test_reference_policy_succeeds_on_an_easy_seed(check_stage_paths):
    env = gym.make("hfm_env/HFM-v0", difficulty=0)
    policy = planners.ReferencePolicy.for_env(env, planner=OptimalPlanner())  # a fresh solver: reproducible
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
    _check_safe(totals)
    assert len(policy.latencies) == periods
    assert np.median(policy.latencies) < 50.0
    check_stage_paths(policy.paths, periods)
    env.close()


def _episode(difficulty: int, seed: int) -> tuple[dict, dict, dict, int]:
    env = gym.make("hfm_env/HFM-v0", difficulty=difficulty)
    policy = planners.ReferencePolicy.for_env(env, planner=OptimalPlanner())
    obs, _ = env.reset(seed=seed)
    totals = {}
    done, periods = False, 0
    while not done:
        action, _ = policy.predict(obs, deterministic=True)
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        periods += 1
        for k, v in info["violations"].items():
            totals[k] = totals.get(k, 0) + v
    env.close()
    return info, totals, policy.paths, periods


def test_seed_200014_stays_out_of_sp(check_stage_paths):
    """Issue 10: every executed plan was verified, yet the button spent 117 simulation steps
    in SP. The policy tested "d <= 0" to keep the keep-out constraint on, the verifier allowed
    1 mm and the env counted from 1 cm: once the button touched the plane (d = +0.002 mm) the
    constraint was dropped and the next plans went 12 mm into SP. Now the three share
    ``PanelArea.in_prohibited`` (1 mm)."""
    info, totals, paths, periods = _episode(1, 200014)
    assert info["is_success"]
    _check_safe(totals)
    check_stage_paths(paths, periods)


def test_env_and_planner_share_one_definition_of_sp():
    from hfm_env.model import SP_TOLERANCE
    from hfm_env.batch_control import KINDS, violations
    from planners.verify import SP_TOL

    env = gym.make("hfm_env/HFM-v0").unwrapped
    panel = env.params.panel
    inside = panel.center + 0.999 * SP_TOLERANCE * panel.normal
    outside = panel.center + 1.001 * SP_TOLERANCE * panel.normal
    prm, z = env.params, np.zeros((1, 2, 3))
    tips = np.stack([inside, outside])[None]
    counts, _ = violations(  # the env's counting, with its core's range and SP level
        z,
        z,
        tips,
        z.astype(bool),
        prm.v_max_ee,
        env.core.q_lo,
        env.core.q_hi,
        panel.normal,
        env.core.sp_level,
        z,
        z,
        prm.qd_max,
        prm.qdd_max,
    )
    assert dict(zip(KINDS, counts[0], strict=True))["prohibited"] == 1 and SP_TOL == SP_TOLERANCE
    assert not panel.in_prohibited(inside) and panel.in_prohibited(outside)
