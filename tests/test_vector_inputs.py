"""The native vector HFM-v0's arguments: each bad one refused with a clear error before any state changes.

Constructor (``num_envs``, ``max_episode_steps``, ``nthread``, ``render_mode``), ``reset`` (``seed``,
``options``), ``reset_sub_env``, ``step`` and ``render`` before a reset, pickling and deepcopy.
"""

from __future__ import annotations

import copy
import os
import pickle

import gymnasium as gym
import numpy as np
import pytest

import hfm_env  # noqa: F401  (registers the env)
from hfm_env.hfm_v0 import HFMEnv
from hfm_env.vector import MAX_NTHREAD, HFMVectorEnv

N = 3


def _vec(num_envs=N, **kw):
    return gym.make_vec("hfm_env/HFM-v0", num_envs=num_envs, vectorization_mode="vector_entry_point", **kw)


def _snapshot(vec) -> list[np.ndarray]:
    """Everything a reset changes: the arrays of the vector env and each sub-env's random stream."""
    u = vec.unwrapped
    c = u.core
    arrays = [c.state, c.t, c.p2, u._steps, c.hand_obs, c.contact_point, u._ready, u._autoreset]
    streams = [np.array(None if r is None else r.bit_generator.state["state"]["state"], dtype=object) for r in c.rngs]
    return [a.copy() for a in arrays] + streams


def _assert_same(a: list[np.ndarray], b: list[np.ndarray]) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)


# ------------------------------------------------------------------ reset(seed=...)
@pytest.mark.parametrize(
    ("seed", "message"),
    [
        ([100, -1, 102], r"seed\[1\] must be None or an integer in \[0, inf\); got -1"),
        ([100, 101, 1.5], r"seed\[2\] must be None or an integer in \[0, inf\); got 1.5"),
        ([True, 101, 102], r"seed\[0\] must be None or an integer in \[0, inf\); got True"),
        (np.array([1.0, 2.0, 3.0]), r"seed\[0\] must be None or an integer in \[0, inf\); got np.float64\(1.0\)"),
        (np.array([1, 2, -3]), r"seed\[2\] must be None or an integer in \[0, inf\); got np.int64\(-3\)"),
        ([1, 2], r"seed must hold one seed per sub-env, 3; got 2"),
        (np.arange(4), r"seed must hold one seed per sub-env, 3; got 4"),
        (np.zeros((3, 1), int), r"seed must be None, an integer in \[0, inf\) or a sequence of 3"),
        (1.5, r"seed must be None, an integer in \[0, inf\) or a sequence of 3 .*got 1.5"),
        ("abc", r"seed must be None, an integer in \[0, inf\) or a sequence of 3 .*got 'abc'"),
        ({1: 2}, r"seed must be None, an integer in \[0, inf\) or a sequence of 3"),
        (-1, r"seed must be None or an integer in \[0, inf\); got -1"),
        (np.int64(-5), r"seed must be None or an integer in \[0, inf\); got np.int64\(-5\)"),
        (True, r"seed must be None or an integer in \[0, inf\); got True"),
    ],
)
def test_a_bad_seed_is_refused_before_any_sub_env_resets(seed, message):
    """A refused reset changes nothing: the next step is the one the env would have taken without it."""
    vec, twin = _vec(), _vec()
    actions = np.random.default_rng(3).uniform(-1, 1, (6, N, 7)).astype(np.float32)
    for v in (vec, twin):
        v.reset(seed=10)
        for a in actions[:5]:
            v.step(a)
    before = _snapshot(vec)
    with pytest.raises(ValueError, match=message):
        vec.reset(seed=seed)
    _assert_same(_snapshot(vec), before)
    o1, r1, *_ = vec.step(actions[5])
    o2, r2, *_ = twin.step(actions[5])
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(r1, r2)


@pytest.mark.parametrize(
    "seed",
    [5, np.int64(5), np.uint16(5), [5, 6, 7], (5, 6, 7), np.array([5, 6, 7]), np.array([5, 6, 7], np.int32)],
)
def test_integer_seeds_of_any_integer_type_seed_the_same_episodes(seed):
    ref, _ = _vec().reset(seed=5)  # sub-env i gets 5 + i
    obs, _ = _vec().reset(seed=seed)
    np.testing.assert_array_equal(obs, ref)


def test_none_in_a_seed_list_leaves_that_sub_env_unseeded():
    a, _ = _vec().reset(seed=[5, None, 7])
    b, _ = _vec().reset(seed=[5, 6, 7])
    np.testing.assert_array_equal(a[[0, 2]], b[[0, 2]])
    obs, _ = _vec().reset(seed=None)
    assert obs.shape == (N, 23)


# ------------------------------------------------------------------ reset(options=...)
@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"x": 1}, r"options has unknown keys 'x'; accepted: none"),
        ({"reset_mask": np.ones(N, bool)}, r"options has unknown keys 'reset_mask'"),
        ("fast", r"options must be a dict or None; got 'fast'"),
        ([("x", 1)], r"options must be a dict or None"),
    ],
)
def test_bad_options_are_refused_before_any_sub_env_resets_as_the_single_env_refuses_them(options, message):
    vec = _vec()
    vec.reset(seed=1)
    vec.step(np.zeros((N, 7), np.float32))
    before = _snapshot(vec)
    with pytest.raises(ValueError, match=message):
        vec.reset(seed=2, options=options)
    _assert_same(_snapshot(vec), before)
    with pytest.raises(ValueError, match=message):  # the single env refuses the same options
        HFMEnv().reset(seed=2, options=options)


def test_empty_options_are_accepted():
    a, _ = _vec().reset(seed=4, options={})
    b, _ = _vec().reset(seed=4)
    np.testing.assert_array_equal(a, b)


# ------------------------------------------------------------------ step and render before reset
def test_step_and_render_before_reset_raise_a_clear_error():
    vec = _vec(render_mode="rgb_array", width=32, height=24)
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\)"):
        vec.step(np.zeros((N, 7), np.float32))
    with pytest.raises(RuntimeError, match=r"call reset\(\) before render\(\)"):
        vec.render()
    with pytest.raises(ValueError, match="seed"):  # a refused first reset leaves the env unreset
        vec.reset(seed=-1)
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\)"):
        vec.step(np.zeros((N, 7), np.float32))
    vec.unwrapped.reset_sub_env(0, seed=3)  # one sub-env reset: the others still are not
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\) \(sub-envs never reset: \[1, 2\]\)"):
        vec.step(np.zeros((N, 7), np.float32))
    vec.reset(seed=3)
    vec.step(np.zeros((N, 7), np.float32))  # now it steps
    assert _vec().render() is None  # no render mode: nothing, as the single env


def test_render_once_sub_env_0_is_reset():
    if os.environ.get("MUJOCO_GL") not in ("egl", "osmesa"):
        pytest.skip("headless rendering needs MUJOCO_GL=egl or osmesa (set by .ci/run)")
    vec = _vec(render_mode="rgb_array", width=32, height=24)
    vec.unwrapped.reset_sub_env(0, seed=3)
    assert vec.render().shape == (24, 32, 3)  # sub-env 0 is reset: it renders, the others need not be
    vec.reset(seed=3)
    vec.step(np.zeros((N, 7), np.float32))
    assert vec.render().shape == (24, 32, 3)
    vec.close()


def test_reset_sub_env_checks_its_index_and_seed():
    u = _vec().unwrapped
    u.reset(seed=0)
    for i in (-1, N, 1.0, True, "0"):
        with pytest.raises(ValueError, match=rf"i must be an integer in \[0, {N - 1}\]; got"):
            u.reset_sub_env(i)
    for seed in (-1, 2.5, True, "7"):
        with pytest.raises(ValueError, match=r"seed must be None or an integer in \[0, inf\); got"):
            u.reset_sub_env(1, seed=seed)
    a, _ = u.reset_sub_env(np.int64(1), seed=np.int64(9))
    b, _ = HFMEnv().reset(seed=9)
    np.testing.assert_allclose(a, b, atol=1e-9)


# ------------------------------------------------------------------ constructor
@pytest.mark.parametrize("num_envs", [np.int64(2), np.int32(2), 2])
def test_num_envs_accepts_numpy_integers(num_envs):
    vec = _vec(num_envs=num_envs)
    assert vec.num_envs == 2 and type(vec.num_envs) is int
    obs, _ = vec.reset(seed=0)
    assert obs.shape == (2, 23) and vec.action_space.shape == (2, 7)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"num_envs": True}, r"num_envs must be an integer in \[1, inf\); got True"),
        ({"num_envs": 0}, r"num_envs must be an integer in \[1, inf\); got 0"),
        ({"num_envs": -2}, r"num_envs must be an integer in \[1, inf\); got -2"),
        ({"num_envs": 2.0}, r"num_envs must be an integer in \[1, inf\); got 2.0"),
        ({"num_envs": "2"}, r"num_envs must be an integer in \[1, inf\); got '2'"),
        ({"num_envs": 2, "nthread": -1}, rf"nthread must be an integer in \[0, {MAX_NTHREAD}\]; got -1"),
        ({"num_envs": 2, "nthread": MAX_NTHREAD + 1}, rf"nthread must be an integer in \[0, {MAX_NTHREAD}\]"),
        ({"num_envs": 2, "nthread": True}, r"nthread must be an integer in \[0, \d+\]; got True"),
        ({"num_envs": 2, "nthread": 1.5}, r"nthread must be an integer in \[0, \d+\]; got 1.5"),
        ({"num_envs": 2, "max_episode_steps": 0}, r"max_episode_steps must be an integer in \[1, inf\); got 0"),
        ({"num_envs": 2, "max_episode_steps": False}, r"max_episode_steps must be an integer in \[1, inf\)"),
        (
            {"num_envs": 2, "render_mode": "human"},
            r"render_mode must be one of \['rgb_array'\] or None; got 'human'",
        ),
        ({"num_envs": 2, "render_mode": "rgb"}, r"render_mode must be one of \['rgb_array'\] or None; got 'rgb'"),
    ],
)
def test_bad_constructor_arguments_raise_value_error_naming_value_and_range(kwargs, message):
    with pytest.raises(ValueError, match=message):
        HFMVectorEnv(**kwargs)


def test_constructor_checks_also_hold_through_make_vec():
    with pytest.raises(ValueError, match=r"num_envs must be an integer in \[1, inf\); got True"):
        _vec(num_envs=True)
    with pytest.raises(ValueError, match=r"render_mode must be one of \['rgb_array'\] or None; got 'human'"):
        _vec(render_mode="human")
    with pytest.raises(ValueError, match=r"nthread must be an integer in \[0, \d+\]; got -1"):
        _vec(nthread=-1)


def test_threads_give_the_same_episodes():
    actions = np.random.default_rng(5).uniform(-1, 1, (4, N, 7)).astype(np.float32)
    runs = []
    for nthread in (0, np.int64(2)):
        vec = _vec(nthread=nthread)
        vec.reset(seed=8)
        runs.append([vec.step(a)[:2] for a in actions])
    for (o0, r0), (o2, r2) in zip(*runs, strict=True):
        np.testing.assert_array_equal(o0, o2)
        np.testing.assert_array_equal(r0, r2)


# ------------------------------------------------------------------ pickling and deepcopy
def _episode(vec, actions):
    obs, _ = vec.reset(seed=21)
    out = [obs]
    for a in actions:
        o, r, te, tr, _ = vec.step(a)
        out += [o, r, te, tr]
    return out


@pytest.mark.parametrize("clone", [lambda v: pickle.loads(pickle.dumps(v)), copy.deepcopy])
def test_a_pickled_or_deep_copied_vector_env_runs_the_same_episodes(clone):
    vec = _vec(difficulty=2, trajectory="spline", max_episode_steps=7)
    vec.reset(seed=1)
    vec.step(np.zeros((N, 16), np.float32))  # mid-episode: the copy is built afresh from the arguments
    other = clone(vec)
    u, w = vec.unwrapped, other.unwrapped
    assert isinstance(w, HFMVectorEnv) and w is not u
    assert (w.num_envs, w.max_episode_steps, w.core.difficulty, w.core.family.name) == (N, 7, 2, "spline4")
    assert w.spec == u.spec and w.spec.id == "hfm_env/HFM-v0"
    assert w.core.model is not u.core.model  # its own model
    actions = np.random.default_rng(9).uniform(-1, 1, (9, N, 16)).astype(np.float32)  # across a truncation
    a, b = _episode(vec, actions), _episode(other, actions)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    before = u.core.state.copy()
    other.step(actions[0])  # the copy is independent of the original
    np.testing.assert_array_equal(u.core.state, before)


def test_an_unreset_copy_still_refuses_to_step():
    other = copy.deepcopy(_vec())
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\)"):
        other.step(np.zeros((N, 7), np.float32))
