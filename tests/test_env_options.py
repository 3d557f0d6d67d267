"""HFM-v0's ``reset(options=...)``: unknown keys are an error, not silently ignored."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

import hfm_env  # noqa: F401  (registers HFM-v0)


@pytest.fixture(scope="module")
def env():
    e = gymnasium.make("hfm_env/HFM-v0")
    yield e
    e.close()


@pytest.mark.parametrize("options", [None, {}])
def test_reset_accepts_no_options(env, options):
    obs, info = env.reset(seed=3, options=options)
    ref, _ = env.reset(seed=3)
    np.testing.assert_array_equal(obs, ref)
    assert isinstance(info, dict)


@pytest.mark.parametrize("options", [{"no_such_option": 1}, {"difficulty": 2, "seed": 0}, {1: "x"}])
def test_reset_rejects_unknown_option_keys(env, options):
    with pytest.raises(ValueError, match=r"options has unknown keys .*; accepted: none") as info:
        env.reset(seed=0, options=options)
    for key in options:
        assert repr(key) in str(info.value)


@pytest.mark.parametrize("options", [["no_such_option"], "x", 1])
def test_reset_rejects_options_that_are_not_a_dict(env, options):
    with pytest.raises(ValueError, match=r"options must be a dict or None"):
        env.reset(seed=0, options=options)


def test_env_is_usable_after_a_rejected_reset(env):
    env.reset(seed=0)
    with pytest.raises(ValueError):
        env.reset(options={"bad": True})
    obs, *_ = env.step(np.zeros(7, np.float32))
    assert np.all(np.isfinite(obs))
