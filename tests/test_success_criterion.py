"""HFM-v0's success criterion, each of its three conditions, in the single env and the vector env.

A contact succeeds when the button is within ``success_tolerance`` of the true contact point,
slower than ``REST_SPEED`` and arrived at least ``t_s`` before contact (hfm_env/hfm_v0.py,
Episode End). The reference policy's episodes satisfy all three with room to spare, so a
criterion that ignored one of them would go unnoticed; here one recorded successful episode is
replayed (the same actions give the same physics) with each threshold set just either side of
the value the episode reached: the contact must succeed on one side and fail on the other.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import hfm_env  # noqa: F401  (registers the env)
import hfm_env.core as core
from episodes import reference_episode

SEED = 600_020
KW = {"difficulty": 0}


@pytest.fixture(scope="module")
def episode():
    """A successful reference episode: its actions, and the margin, tip speed and error at contact."""
    env, actions, terminated, info = reference_episode(SEED, **KW)
    u = env.unwrapped
    assert terminated and info["is_success"], "the reference policy should succeed at difficulty 0"
    adr = u.model.sensor("button_linvel").adr[0]  # MuJoCo's velocity sensor (``data`` is the core's synced view)
    speed = float(np.linalg.norm(u.data.sensordata[adr : adr + 3]))
    assert speed == pytest.approx(float(np.linalg.norm(u.core.tip_v[0])), abs=1e-12)  # the speed success reads
    return actions, info["arrival_margin"], speed, info["contact_error"]


def _single(actions, **kwargs) -> bool:
    env = gym.make("hfm_env/HFM-v0", **KW, **kwargs)
    env.reset(seed=SEED)
    for a in actions:
        _, _, terminated, _, info = env.step(a)
    assert terminated
    return bool(info["is_success"])


def _vector(actions, **kwargs) -> bool:
    env = gym.make_vec("hfm_env/HFM-v0", num_envs=2, vectorization_mode="vector_entry_point", **KW, **kwargs)
    env.reset(seed=[SEED, SEED])
    for a in actions:
        _, _, terminated, _, info = env.step(np.stack([a, a]))
    assert terminated.all()
    return bool(info["is_success"][0]) and bool(info["is_success"][1])


@pytest.mark.parametrize("run", [_single, _vector], ids=["single", "vector"])
def test_the_arrival_margin_counts(episode, run):
    actions, margin, _, _ = episode
    assert margin > 0.05
    assert run(actions, t_s=margin - 0.03)
    assert not run(actions, t_s=margin + 0.03)


@pytest.mark.parametrize("run", [_single, _vector], ids=["single", "vector"])
def test_the_tolerance_counts(episode, run):
    actions, _, _, error = episode
    # no arrival margin asked (t_s = 0): a tolerance just above the error at contact arrives at the
    # latest at contact and succeeds; one below it never arrives
    assert run(actions, success_tolerance=error + 1e-4, t_s=0.0)
    assert not run(actions, success_tolerance=error * 0.5, t_s=0.0)


@pytest.mark.parametrize("run", [_single, _vector], ids=["single", "vector"])
def test_the_rest_speed_counts(episode, run, monkeypatch):
    actions, _, speed, _ = episode
    assert speed < core.REST_SPEED  # the episode came to rest
    assert run(actions)
    # a rest speed just below the button's speed at contact: the same contact is 'moving'
    # (one criterion for the single and the vector env: ``hfm_env.core.is_success``)
    monkeypatch.setattr(core, "REST_SPEED", speed * 0.5)
    assert not run(actions)
