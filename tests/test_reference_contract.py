"""The reference policy's stage contract (planners/reference.py): the order of its stages, and the
limits the ``continue`` stage's request carries.

The stages are tried in the order refine, refine-late, global solve, continue; the first
verified answer wins, and the slow-motion stage ``keep`` answers only when none did. The
``continue`` stage (an env with ``end="action"``) goes on to the stored plan's end with every
limit, the keep-out of SP included.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import hfm_env  # noqa: F401  (registers the env)
from planners.reference import ReferencePolicy

STAGES = ("_stage_refine", "_stage_refine_late", "_stage_global", "_stage_continue")


@pytest.fixture(scope="module")
def policy_mid_episode():
    """A reference policy a few periods into an ``end="action"`` episode (it has a plan in progress)."""
    env = gym.make("hfm_env/HFM-v0", end="action", difficulty=1)
    policy = ReferencePolicy.for_env(env)
    obs, _ = env.reset(seed=600_030)
    for _ in range(5):
        a, _ = policy.predict(obs)
        obs, *_ = env.step(a)
    return policy, obs


@pytest.mark.parametrize("answering", [*range(len(STAGES)), None])
def test_stages_are_tried_in_order_and_the_first_answer_wins(policy_mid_episode, answering, monkeypatch):
    policy, _ = policy_mid_episode
    calls: list[str] = []

    def stage(name: str, index: int):
        def run(req):
            calls.append(name)
            return ("answer" if index == answering else None), name

        return run

    for i, name in enumerate(STAGES):
        monkeypatch.setattr(policy, name, stage(name, i))
    monkeypatch.setattr(policy, "_stage_keep", lambda req: (calls.append("_stage_keep") or "kept", "keep"))
    answer, path = policy._first_answer(object())
    if answering is None:
        assert calls == [*STAGES, "_stage_keep"] and answer == "kept"
    else:
        assert calls == list(STAGES[: answering + 1])
        assert answer == "answer" and path == STAGES[answering]


def test_the_continue_request_keeps_every_limit_and_the_keep_out(policy_mid_episode, monkeypatch):
    policy, obs = policy_mid_episode
    pending = policy.begin(obs)
    predicted = policy.online.predictor.predict(**pending.query)
    req = policy._request(pending, predicted)
    assert req.inp.plan is not None and req.inp.keep_out  # a plan in progress, the button in SE
    seen = []
    real_verify, real_refine, real_solve = policy.planner.verify, policy._refine, policy.rescue.solve

    def verify(pb, traj):
        seen.append(pb)
        return real_verify(pb, traj)

    def refine(pb, guess):
        seen.append(pb)
        return real_refine(pb, guess)

    def solve(pb, **kw):
        seen.append(pb)
        return real_solve(pb, **kw)

    monkeypatch.setattr(policy.planner, "verify", verify)
    monkeypatch.setattr(policy, "_refine", refine)
    monkeypatch.setattr(policy.rescue, "solve", solve)
    policy._stage_continue(req)
    assert seen, "the continue stage checked nothing"
    end = np.asarray(req.inp.plan[3], dtype=float)
    for pb in seen:
        assert pb.keep_out is True
        np.testing.assert_allclose(pb.qc, end)  # the stored plan's end
        np.testing.assert_allclose(pb.q0, req.inp.q)
        np.testing.assert_allclose(pb.qd0, req.inp.qd)
        assert pb.params is policy.planner.params  # the robot's limits, not other ones
