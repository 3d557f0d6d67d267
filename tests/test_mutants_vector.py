"""Tests that kill mutants of hfm_env/vector.py that the other tests let survive (docs/mutation.md).

``num_envs`` is in [1, inf): a vector env of ONE sub-env must step like the single env with the
same seed and actions (the other tests use 2 or more sub-envs, where any sub-env's settings would
do for every row).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

import hfm_env  # noqa: F401  (registers the env)
from hfm_env.vector import HFMVectorEnv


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
