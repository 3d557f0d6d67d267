"""``hfm bench reach``'s bound is an upper bound on success: no policy arrives before it.

Development episodes only (seeds 600000-600199 of :data:`training.seeds.FORMER_HELD_OUT_EPISODES`).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import hfm_env  # noqa: F401  (registers the env)
from hfm_env.kinematics import forward_kinematics, inverse_kinematics
from hfm_env.model import default_params
from planners.optimal import OptimalPlanner
from planners.problem import PlannerConfig, Problem, min_time_bound
from planners.reference import ReferencePolicy
from training.bench.reach import LIMIT_SCALE, T_MAX, arrival_time_bound, ball_out_of_box, episode_bound, travel
from training.seeds import FORMER_HELD_OUT_EPISODES

#: difficulty 3: 600018 (issue 21's episode: the policy succeeds where one verified quintic is
#: late), 600011 (a success) and six more; difficulty 2: six (the policy succeeds on most)
POLICY_SEEDS = {3: [600018, 600011, *range(600000, 600006)], 2: list(range(600040, 600046))}


def _policy_episode(difficulty: int, seed: int) -> dict:
    """One reference-policy episode: the bound, the outcome, the arrival time and the joint peaks."""
    env = gym.make("hfm_env/HFM-v0", difficulty=difficulty)
    u = env.unwrapped
    peak = {"v": 0.0, "a": 0.0}
    core = u.core
    step = core.step

    def watched(rows, actions):  # the joint speeds of every simulation step of the period
        qd0 = core.state[0, 4:7].copy()
        out = step(rows, actions)
        qvel = np.vstack([qd0, core._states[0, :, 4:7]])  # the rollout's states after each step (qvel: 4-6)
        peak["v"] = max(peak["v"], float(np.max(np.abs(qvel[:-1]) / u.params.qd_max)))
        acc = np.diff(qvel, axis=0) / u.model.opt.timestep
        peak["a"] = max(peak["a"], float(np.max(np.abs(acc) / u.params.qdd_max)))
        return out

    core.step = watched
    policy = ReferencePolicy.for_env(env)
    obs, _ = env.reset(seed=seed)
    policy.reset()
    q0, pc, tc = u.data.qpos[:3].copy(), u.reach.contact_point.copy(), u.reach.contact_time
    bound, deadline = episode_bound(u)
    done = False
    while not done:
        action, _ = policy.predict(obs, deterministic=True)
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
    env.close()
    arrival = tc - info["arrival_margin"] if info["arrived"] else None
    return {
        "seed": seed,
        "success": bool(info["is_success"]),
        "arrival": arrival,
        "bound": bound,
        "deadline": deadline,
        "q0": q0,
        "pc": pc,
        "tolerance": u.tolerance,
        "peak": peak,
    }


@pytest.fixture(scope="module")
def episodes():
    assert all(s in FORMER_HELD_OUT_EPISODES for seeds in POLICY_SEEDS.values() for s in seeds)
    return [_policy_episode(d, s) for d, seeds in POLICY_SEEDS.items() for s in seeds]


def _violations(episodes, bound_of) -> list[int]:
    """Seeds where a candidate bound is beaten: a success it calls late, or an arrival before it."""
    bad = []
    for e in episodes:
        b = bound_of(e)
        if (e["success"] and b > e["deadline"] + 1e-9) or (e["arrival"] is not None and e["arrival"] < b - 1e-9):
            bad.append(e["seed"])
    return bad


def test_the_policy_never_beats_the_bound(episodes):
    """Per episode: the bound says possible whenever the policy succeeds, and no arrival precedes it."""
    assert sum(e["success"] for e in episodes) >= 3, "too few successes to test the bound"
    assert sum(e["arrival"] is not None for e in episodes) >= 6
    assert _violations(episodes, lambda e: e["bound"]) == []
    # the bound's premise: the executed motion stays within LIMIT_SCALE x the joint limits
    assert max(e["peak"]["v"] for e in episodes) <= LIMIT_SCALE
    assert max(e["peak"]["a"] for e in episodes) <= LIMIT_SCALE
    issue = next(e for e in episodes if e["seed"] == 600018)
    assert issue["bound"] <= issue["deadline"]  # the bound allows issue 21's success


def test_the_check_catches_too_tight_bounds(episodes):
    """The same check fails on the superseded "bound" (one verified quintic from rest to rest at IK(pc),
    beaten by the policy on 600018 at difficulty 3) and on a bound with halved limits."""
    prm = default_params()
    quintic = OptimalPlanner(config=PlannerConfig(tf_min=0.1, family="quintic"))

    def one_quintic(e):  # the former row: one verified quintic from rest to rest at IK(pc)
        qc = inverse_kinematics(e["pc"], prm, q_ref=e["q0"])
        res = quintic.solve(Problem.make(e["q0"], qc, beta=1.0, t_max=T_MAX, keep_out=True, params=prm))
        return res.tf if res.feasible else np.inf

    def halved(e):
        return arrival_time_bound(e["q0"], e["pc"], e["tolerance"], prm, limit_scale=0.5, t_max=4.0)

    assert _violations(episodes, one_quintic)
    assert _violations(episodes, halved)


@pytest.mark.parametrize("seed0", [600100])
def test_the_bound_is_below_every_rest_to_rest_motion(seed0):
    """On 20 more episodes: below the bang-bang time and the verified quintic to IK(pc) at rest."""
    env = gym.make("hfm_env/HFM-v0", difficulty=3).unwrapped
    prm = env.params
    planner = OptimalPlanner(config=PlannerConfig(tf_min=0.1, family="quintic"), n_starts=1)
    for seed in range(seed0, seed0 + 20):
        env.reset(seed=seed)
        bound, _ = episode_bound(env)
        q0 = env.data.qpos[:3].copy()
        qc = inverse_kinematics(env.reach.contact_point, prm, q_ref=q0)
        assert bound <= min_time_bound(q0, qc, np.zeros(3), prm.qd_max, prm.qdd_max) + 1e-9
        res = planner.solve(Problem.make(q0, qc, beta=1.0, t_max=T_MAX, keep_out=True, params=prm))
        if res.feasible:
            assert bound <= res.tf + 1e-9
    env.close()


def test_the_branch_and_bound_proves_only_what_holds():
    """Out of reach is proved only when no sampled configuration of the box is within the tolerance."""
    prm = default_params()
    rng = np.random.default_rng(0)
    for _ in range(20):
        q0 = rng.uniform(prm.q_min, prm.q_max)
        half = travel(rng.uniform(0.05, 0.6), prm.qd_max, prm.qdd_max)
        target = forward_kinematics(q0 + rng.uniform(-1, 1, 3) * 2 * half, prm)
        samples = q0 + rng.uniform(-1, 1, (20_000, 3)) * half
        near = np.linalg.norm(forward_kinematics(samples, prm) - target, axis=1).min()
        if ball_out_of_box(q0 - half, q0 + half, target, 0.01, prm):
            assert near > 0.01
        if near <= 0.01:
            assert not ball_out_of_box(q0 - half, q0 + half, target, 0.01, prm)
    # the start within the tolerance: no time needed
    q0 = np.zeros(3)
    assert arrival_time_bound(q0, forward_kinematics(q0, prm), 0.01, prm) == 0.0
