"""The safety shield's contract, checked independently of its own decisions (training/shield.py).

Each test targets one way the shield could fail silently while every episode still looks
fine: the keep-out of SP handled the wrong way round, a refined motion executed to another
end than the one it was verified to, the executed motion not handed to the fallback.
"""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import hfm_env  # noqa: F401  (registers the env)
from hfm_env.model import TIP_SITE
from hfm_env.settings import TF_RANGE
from planners.problem import Problem
from training.shield import SafetyShield


def _tip(u) -> np.ndarray:
    return u.data.site_xpos[u.model.site(TIP_SITE).id].copy()


def _independent_check(shield: SafetyShield, q, qd, tip, end, executed) -> bool | None:
    """Whether the motion ``executed`` commands from the true state (q, qd) verifies against a request
    built here, not by the shield: every limit, tf <= TF_RANGE[1], the keep-out unless the tip is in
    SP. None when the true state is no valid request (a start beyond a limit)."""
    u = shield.env.unwrapped
    prm = shield.planner.params
    params = u.to_params(executed)
    try:
        pb = Problem.make(
            q,
            end,
            qd0=qd,
            beta=u.beta,
            alpha=u.alpha,
            t_max=TF_RANGE[1],
            params=prm,
            keep_out=not bool(prm.panel.in_prohibited(tip)),
        )
    except ValueError:
        return None
    fam = shield.planner.family
    traj = fam.trajectory(fam.from_params(params), pb.q0, pb.qd0, pb.qc)
    return bool(u.carries(params) and shield.planner.verifier.check(traj, pb).feasible)


def test_the_request_keeps_out_of_sp_exactly_when_the_button_is_in_se():
    shield = SafetyShield.make(difficulty=1)
    shield.reset(seed=600_001)
    u = shield.env.unwrapped
    prm = shield.planner.params
    end = u.to_end(u.to_action(np.zeros(u.family.n_vars)))
    assert not prm.panel.in_prohibited(_tip(u))  # episodes start in SE
    assert shield.request(end).keep_out is True
    # put the button in SP (the arm stretched towards the user) and ask again
    rng = np.random.default_rng(0)
    for _ in range(2000):
        q = rng.uniform(prm.q_min, prm.q_max)
        u.data.qpos[:3] = q
        u.data.qvel[:3] = 0.0
        mujoco.mj_forward(u.model, u.data)
        if prm.panel.in_prohibited(_tip(u)):
            break
    else:
        pytest.skip("no configuration with the tip in SP found in 2000 draws")
    assert shield.request(end).keep_out is False


@pytest.mark.parametrize("make", ["action-end", "target-end", "free-end"])
def test_every_motion_the_shield_executes_verifies_independently(make):
    """Random actions through the shield: each executed motion (unless counted unverified) passes a
    verification built here from the true state to the end the executed action carries."""
    if make == "action-end":  # the agent acts to IK(pc), the env carries the end (hfm rollout --shield)
        shield = SafetyShield.make(difficulty=1)
    elif make == "free-end":  # the agent's actions carry their own ends
        shield = SafetyShield(gym.make("hfm_env/HFM-v0", end="action", difficulty=1))
    else:
        shield = SafetyShield(gym.make("hfm_env/HFM-v0", difficulty=1))
    u = shield.env.unwrapped
    rng = np.random.default_rng(1)
    checked = {"none": 0, "refined": 0, "fallback": 0}
    for seed in (600_010,):
        shield.reset(seed=seed)
        done = False
        while not done:
            q, qd, tip = u.data.qpos[:3].copy(), u.data.qvel[:3].copy(), _tip(u)
            target = u.to_end(np.zeros(u.action_space.shape))  # IK(pc) of this period (end="target")
            _, _, terminated, truncated, info = shield.step(rng.uniform(-1.0, 1.0, shield.action_space.shape))
            executed, kind = shield.last_executed, info["shield"]["intervention"]
            done = terminated or truncated
            if kind == "unverified":
                continue
            end = u.to_end(executed) if u.end == "action" else target
            ok = _independent_check(shield, q, qd, tip, end, executed)
            if ok is None:
                continue
            assert ok, f"seed {seed}, t = {u.t:.2f} s: the shield executed an unverified motion ({kind})"
            checked["none" if kind is None else kind] += 1
            if sum(checked.values()) >= 25 and checked["refined"] + checked["fallback"] >= 3:
                break
    assert checked["refined"] + checked["fallback"] > 0, checked  # the shield did intervene


def test_the_fallback_is_handed_the_motion_the_shield_executed_last():
    shield = SafetyShield.make(difficulty=1)
    adopted: list = []
    original = shield.fallback.adopt

    def spy(plan, elapsed=None):
        adopted.append(plan)
        return original(plan, elapsed)

    shield.fallback.adopt = spy
    shield.reset(seed=600_012)
    rng = np.random.default_rng(2)
    consulted = 0
    for _ in range(60):
        before = shield.executed_plan
        n = len(adopted)
        _, _, terminated, truncated, info = shield.step(rng.uniform(-1.0, 1.0, shield.action_space.shape))
        if info["shield"]["intervention"] in ("fallback", "unverified") and before is not None:
            consulted += 1
            assert len(adopted) > n, "the fallback was consulted without the executed motion"
            got = adopted[-1]
            assert got is not None
            np.testing.assert_array_equal(got[1], before[1])  # the executed motion's parameters
            np.testing.assert_array_equal(got[3], before[3])  # and its end
        if terminated or truncated:
            break
    if consulted == 0:
        pytest.skip("no step consulted the fallback in this episode")


def test_a_refinement_the_action_cannot_carry_is_not_executed(monkeypatch):
    """The shield executes a refined motion only if it re-verifies it as the action carries it: a
    refinement reported feasible whose parameters lie beyond the action's range goes to the fallback."""
    import dataclasses

    from hfm_env.settings import C3_MAX
    from hfm_env.trajectory import QUINTIC

    shield = SafetyShield(gym.make("hfm_env/HFM-v0", difficulty=1))
    shield.reset(seed=600_013)
    u = shield.env.unwrapped
    bad = np.ones(shield.action_space.shape, np.float32)  # far beyond the limits: it must be replaced
    bad[-1] = -1.0

    def refine(pb, guess, mode="feasibility"):
        res = shield.planner.solve(pb)  # a verified motion, then one the action cannot carry
        assert res.feasible
        c2, c3, tf = QUINTIC.split(res.params)
        return dataclasses.replace(res, params=QUINTIC.join(c2, c3 + 2 * C3_MAX, tf))

    monkeypatch.setattr(shield.planner, "refine", refine)
    _, _, _, _, info = shield.step(bad)
    assert info["shield"]["intervention"] in ("fallback", "unverified")
    assert u.carries(u.to_params(shield.last_executed))
