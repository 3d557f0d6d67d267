"""HFM-v0 and its reference policy with the spline family (``trajectory="spline"``)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import hfm_env  # noqa: F401
from hfm_env.batch_control import reference as period_reference
from hfm_env.trajectory import QUINTIC, QuinticSpline


@pytest.fixture
def spline_env():
    env = gym.make("hfm_env/HFM-v0", trajectory="spline", difficulty=0)
    yield env
    env.close()


def test_the_spline_env_passes_the_checker_and_documents_its_action(spline_env):
    u = spline_env.unwrapped
    check_env(u, skip_render_check=True)
    assert u.action_space.shape == (16,) and u.family.name == "spline4"
    assert "trajectory" in type(u).__doc__ and "Box(-1, 1, (16,))" in type(u).__doc__


def test_action_and_parameters_map_both_ways(spline_env, params):
    u = spline_env.unwrapped
    rng = np.random.default_rng(0)
    for _ in range(50):
        a = rng.uniform(-1.0, 1.0, 16).astype(np.float32)
        c = u.to_params(a)
        assert u.carries(c)
        np.testing.assert_allclose(u.to_action(c), a, atol=1e-6)
    c = u.to_params(np.zeros(16))
    for j in range(3):  # joint after joint: the centre of each joint's range
        np.testing.assert_allclose(c[5 * j : 5 * j + 5], (params.q_min[j] + params.q_max[j]) / 2)
    far = c.copy()
    far[7] = params.q_max[1] + 0.6  # beyond the margin of 0.5 rad
    assert not u.carries(far)
    with pytest.raises(ValueError, match="action must be 16 finite numbers"):
        spline_env.reset(seed=0)
        spline_env.step(np.zeros(7))
    with pytest.raises(ValueError, match="family must be one of"):
        gym.make("hfm_env/HFM-v0", trajectory="bezier")


def test_the_commanded_motion_is_the_splines_first_piece(spline_env):
    u = spline_env.unwrapped
    spline_env.reset(seed=3)
    a = np.random.default_rng(1).uniform(-0.3, 0.3, 16)
    c = u.to_params(a)
    q0, qd0, qc = u.data.qpos.copy(), u.data.qvel.copy(), u.q_target
    coeffs, tf = u.core._motions(np.array([0]), a[None])  # the motion a step commands (in range: not clipped)
    np.testing.assert_array_equal(tf, c[None, -1])
    q_ref, qd_ref, qdd_ref = (x[0] for x in period_reference(u.core.grid, coeffs, tf))
    traj = u.family.trajectory(u.family.from_params(c), q0, qd0, qc)
    s = u.core.grid.s
    np.testing.assert_allclose(q_ref, traj.evaluate(s), atol=1e-12)
    np.testing.assert_allclose(qd_ref, traj.evaluate(s, 1), atol=1e-10)
    np.testing.assert_allclose(qdd_ref, traj.evaluate(s, 2), atol=1e-8)


def test_the_remaining_spline_follows_the_motion():
    fam = QuinticSpline(3, 4)
    rng = np.random.default_rng(2)
    q0, qc = rng.normal(0.0, 0.3, (2, 3))
    z = fam.from_quintic(QUINTIC.guesses(q0, np.zeros(3), qc, [1.2])[0], q0, np.zeros(3), qc)
    z[:-1] += rng.normal(0.0, 0.02, 15)
    traj = fam.trajectory(z, q0, np.zeros(3), qc)
    for s in (0.02, 0.4, 0.9):
        rest = fam.remaining(fam.plan_coeffs(traj), z, s)
        again = fam.trajectory(rest, traj.evaluate(s), traj.evaluate(s, 1), qc)
        u = np.linspace(0.0, again.tf, 60)
        assert np.abs(again.evaluate(u) - traj.evaluate(s + u)).max() < 1e-2  # a warm start, rad
        first = np.linspace(0.0, 0.02, 11)  # the period an env runs of it: the running motion to O(dt^5)
        for order, tol in ((0, 1e-8), (1, 1e-6), (2, 1e-3)):
            assert np.abs(again.evaluate(first, order) - traj.evaluate(s + first, order)).max() < tol
        np.testing.assert_allclose(again.evaluate(0.0), traj.evaluate(s), atol=1e-12)  # the state at s, exactly
        np.testing.assert_allclose(again.evaluate(0.0, 1), traj.evaluate(s, 1), atol=1e-10)
    assert fam.remaining(fam.plan_coeffs(traj), z, traj.tf - 0.01) is None


def test_the_reference_policy_follows_the_envs_family(spline_env):
    from planners.reference import ReferencePolicy

    policy = ReferencePolicy.for_env(spline_env)
    assert policy.planner.family.name == "spline4" and policy.rescue.family.name == "spline4"
    obs, _ = spline_env.reset(seed=600_001)
    done, unsafe = False, 0
    while not done:
        action, _ = policy.predict(obs)
        assert action.shape == (16,)
        obs, _, terminated, truncated, info = spline_env.step(action)
        unsafe += info["unsafe_steps"]
        done = terminated or truncated
    assert info["is_success"] and unsafe == 0
    assert not any(k.endswith("-unverified") for k in policy.paths)


def test_rollout_cli_takes_the_family(capsys):
    from training.cli import main

    assert main(["rollout", "--episodes", "1", "--seed", "600001", "--difficulty", "0", "--trajectory", "spline"]) == 0
    assert "trajectory spline" in capsys.readouterr().out
    assert main(["rollout", "--policy", "random", "--episodes", "1", "--trajectory", "spline"]) == 2
    assert "acts with the quintic" in capsys.readouterr().err
