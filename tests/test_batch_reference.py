"""The batched reference policy (planners/batch_reference.py) against one ReferencePolicy per sub-env."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import hfm_env  # noqa: F401  (registers the env)
from planners.reference import ReferencePolicy
from training.policies import batch_reference_policy

N = 3


def _vec():
    return gym.make_vec("hfm_env/HFM-v0", num_envs=N, vectorization_mode="vector_entry_point", difficulty=0)


def test_batched_policy_acts_as_one_policy_per_sub_env():
    """Each sub-env's actions are those of its own policy given the same prediction, exactly, across
    an autoreset; the batched prediction equals the single-input one to 1e-12; every episode succeeds
    with no unsafe step."""
    vec = _vec()
    batch = batch_reference_policy(N, env_kwargs={"difficulty": 0})
    singles = [ReferencePolicy.for_env(gym.make("hfm_env/HFM-v0", difficulty=0)) for _ in range(N)]
    predictor = singles[0].online.predictor
    obs, _ = vec.reset(seed=40)
    unsafe, ended, success = 0, 0, 0
    for _ in range(130):  # difficulty 0 episodes last about 108 periods: each sub-env autoresets once
        actions, _ = batch.predict(obs)
        for i, pol in enumerate(singles):
            pending = pol.begin(obs[i])
            predicted = None
            if pending.query is not None:  # one row of a batch (row-independent), and the one-input path
                rows = {
                    k: np.atleast_1d(v)[None] if k not in ("t_max", "beta") else np.array([v])
                    for k, v in pending.query.items()
                }
                predicted = predictor.predict(**rows)[0]
                np.testing.assert_allclose(predicted, predictor.predict(**pending.query), rtol=0, atol=1e-12)
            np.testing.assert_array_equal(actions[i], pol.finish(pending, predicted))
        obs, _, term, trunc, info = vec.step(actions)
        unsafe += int(info["unsafe_steps"].sum())
        ended += int((term | trunc).sum())
        success += int((info["is_success"] & term).sum())
    assert unsafe == 0 and ended >= N and success == ended


def test_workers_give_the_same_actions():
    """Spread over two worker processes, the policies answer as in one process, exactly."""
    here, there = batch_reference_policy(N), batch_reference_policy(N, workers=2)
    try:
        vec = _vec()
        obs, _ = vec.reset(seed=41)
        for _ in range(30):
            a, _ = here.predict(obs)
            b, _ = there.predict(obs)
            np.testing.assert_array_equal(a, b)
            obs, *_ = vec.step(a)
    finally:
        there.close()


def test_batched_policy_checks_its_input():
    batch = batch_reference_policy(2)
    with pytest.raises(ValueError, match=r"one row per sub-env \(2\)"):
        batch.predict(np.zeros((3, 23)))
    with pytest.raises(ValueError, match="workers must be an integer"):
        batch_reference_policy(2, workers=-1)
