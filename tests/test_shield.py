"""The safety shield (training/shield.py): unsafe actions are replaced by verified motions."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import hfm_env  # noqa: F401  (registers the env)
from planners.reference import ReferencePolicy
from training.shield import INTERVENTIONS, SafetyShield


def _executed_is_verified(shield: SafetyShield, state: tuple[np.ndarray, np.ndarray, np.ndarray], executed) -> bool:
    """Re-check, independently of the shield's decision, the motion it executed from ``state``."""
    u = shield.env.unwrapped
    q, qd, end = state
    pb = shield.request(end)
    assert pb is not None and np.allclose(pb.q0, q) and np.allclose(pb.qd0, qd)
    params = u.to_params(executed)
    return (
        u.carries(params)
        and shield.planner.verifier.check(
            shield.planner.family.trajectory(shield.planner.family.from_params(params), pb.q0, pb.qd0, pb.qc), pb
        ).feasible
    )


@pytest.mark.parametrize("family", ["quintic", "spline"])
def test_the_shield_replaces_an_unsafe_action_by_a_verified_motion(family):
    env = SafetyShield(gym.make("hfm_env/HFM-v0", trajectory=family))
    _, info = env.reset(seed=4)
    # (the shield may count more than its interventions, e.g. non-finite actions: all 0 after a reset)
    assert info["shield"]["intervention"] is None and set(INTERVENTIONS) <= set(info["shield"])
    assert not any(v for k, v in info["shield"].items() if k != "intervention"), info["shield"]
    u = env.unwrapped
    bad = np.ones(env.action_space.shape, np.float32)  # far beyond the limits
    bad[-1] = -1.0  # in the shortest time
    q, qd = u.data.qpos[:3].copy(), u.data.qvel[:3].copy()
    pb = env.request(u.to_end(bad))
    assert not env.verified(pb, u.to_params(bad))  # the agent's motion breaks a limit
    _, _, _, _, info = env.step(bad)
    kind = info["shield"]["intervention"]
    assert kind in ("refined", "fallback") and info["shield"][kind] == 1
    assert not np.allclose(env.last_executed, bad)
    env2 = SafetyShield(gym.make("hfm_env/HFM-v0", trajectory=family))
    env2.reset(seed=4)
    assert _executed_is_verified(env2, (q, qd, u.to_end(bad)), env.last_executed)
    assert {"v_ee", "torque", "joint_limit", "prohibited"} <= set(info["violations"])
    assert not any(info["violations"].values()), info["violations"]


def test_a_verified_action_passes_unchanged_and_an_episode_stays_safe():
    env = SafetyShield(gym.make("hfm_env/HFM-v0", difficulty=1))
    obs, _ = env.reset(seed=2)
    ref = ReferencePolicy.for_env(env)
    action, _ = ref.predict(obs)
    assert len(ref.paths) >= 1 and not any(k.endswith("-unverified") for k in ref.paths)  # a verified plan
    _, _, _, _, info = env.step(action)
    assert info["shield"]["intervention"] is None
    np.testing.assert_array_equal(env.last_executed, action)
    rng = np.random.default_rng(0)
    unsafe, done = 0, False
    while not done:  # random actions, shielded: nothing unverified is executed
        obs, _, terminated, truncated, info = env.step(rng.uniform(-1, 1, env.action_space.shape))
        unsafe += info["unsafe_steps"]
        done = terminated or truncated
        assert info["shield"]["unverified"] == 0
    assert unsafe == 0 and info["shield"]["refined"] + info["shield"]["fallback"] > 0


@pytest.mark.filterwarnings("ignore:.*different from the unwrapped version")
def test_the_shield_passes_the_checkers():
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = SafetyShield(gym.make("hfm_env/HFM-v0"))
    check_env(env.unwrapped, skip_render_check=True)
    check_env(env, skip_render_check=True)
    sb3_check_env(env, warn=True)


def test_rollout_through_the_shield_reports_its_interventions(capsys):
    import json

    from hfm_checkpoints import path as checkpoint

    from training.cli import main

    args = ["rollout", "--policy", "sb3", "--model", str(checkpoint("ppo_hfm.zip")), "--episodes", "1", "--seed", "3"]
    assert main([*args, "--shield", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert set(INTERVENTIONS) <= set(doc["interventions"]) and doc["episodes"] == 1
    assert doc["interventions"]["unverified"] == 0.0
    assert doc["unsafe_steps"] == 0.0  # the agent alone breaks limits on this seed; shielded it does not
    assert main([*args, "--json"]) == 0
    alone = json.loads(capsys.readouterr().out)
    assert alone["interventions"] is None and alone["unsafe_steps"] > 0


def test_sb3_trains_through_the_shield(tiny_ppo):
    from training.agent_io import load_agent

    res = tiny_ppo("a.zip", n_envs=2, shield=True)
    agent = load_agent(res["out"])
    env = SafetyShield(gym.make("hfm_env/HFM-v0"))
    obs, _ = env.reset(seed=0)
    action, _ = agent.predict(obs, deterministic=True)
    _, _, _, _, info = env.step(action)
    assert env.action_space.contains(action) and "shield" in info
    assert res["evaluations"] and res["evaluations"][0]["timesteps"] > 0


def test_the_intervention_penalty_costs_each_replaced_action(tmp_path, tiny_ppo):
    from training.shield import InterventionPenalty
    from training.train_rl import TrainRLConfig, train_rl

    env = InterventionPenalty(SafetyShield(gym.make("hfm_env/HFM-v0")), 0.25)
    bare = SafetyShield(gym.make("hfm_env/HFM-v0"))
    env.reset(seed=3)
    bare.reset(seed=3)
    kinds = set()
    for action in (np.ones(7, np.float32), np.zeros(7, np.float32), -np.ones(7, np.float32)):
        _, r, _, _, info = env.step(action)
        _, r0, _, _, info0 = bare.step(action)
        kind = info["shield"]["intervention"]
        assert kind == info0["shield"]["intervention"]
        assert info["intervention_penalty"] == (0.0 if kind is None else 0.25)
        assert r == pytest.approx(r0 - info["intervention_penalty"])
        kinds.add(kind)
    assert kinds - {None}  # at least one of these actions was replaced
    with pytest.raises(ValueError, match="needs a SafetyShield"):
        unshielded = InterventionPenalty(gym.make("hfm_env/HFM-v0"), 1.0)
        unshielded.reset(seed=0)
        unshielded.step(np.zeros(7, np.float32))
    with pytest.raises(ValueError, match="needs shield"):
        train_rl(TrainRLConfig("ppo", timesteps=8, out=tmp_path / "a.zip", intervention_penalty=1.0, progress=False))
    res = tiny_ppo(
        "p.zip", timesteps=128, bc_episodes=1, demos=tmp_path / "demos.npz", shield=True, intervention_penalty=0.1
    )
    # after behaviour cloning the cloned policy is evaluated at 0 steps; the demonstrations are cached
    assert res["evaluations"][0]["timesteps"] == 0 and (tmp_path / "demos.npz").is_file()


@pytest.mark.recorded
def test_the_shipped_agent_on_seed_600109_has_no_unverified_period():
    """Seed 600109 under the shipped shielded SAC agent: in period 96 the agent's action and its
    refinement once failed, and the reference fallback, which had not proposed the motion in progress,
    found no verified motion (period 97 then executed an unverified one: 9 steps in SP). Handed the
    executed motion, the fallback continues it verified: no unverified period, no unsafe step, success.
    (Which periods need the fallback depends on the machine's last bits; the dead end itself is built
    on purpose in :func:`test_the_fallback_continues_the_executed_motion`.)"""
    from hfm_checkpoints import path as checkpoint
    from training.policies import SB3Policy

    agent = SB3Policy(checkpoint("sac_hfm_shielded.zip"))
    for env in (SafetyShield(gym.make("hfm_env/HFM-v0")), SafetyShield.make()):
        obs, _ = env.reset(seed=600109)
        kinds, unsafe, done = [], 0, False
        while not done:
            obs, _, terminated, truncated, info = env.step(agent.predict(obs)[0])
            kinds.append(info["shield"]["intervention"])
            unsafe += info["unsafe_steps"]
            done = terminated or truncated
        assert "unverified" not in kinds and unsafe == 0 and info["is_success"], (kinds, unsafe)


class _NoSolutions:
    """A planner whose refinements and global solves all fail (an unverified result carrying a
    motion far beyond every limit); its verifier is the real one."""

    def __init__(self, real):
        self.real = real

    def __getattr__(self, name):
        return getattr(self.real, name)

    def _bad(self, pb):
        from planners.optimal import PlanResult, Status

        return PlanResult(Status.INFEASIBLE, False, pb, params=np.r_[np.full(6, 7.0), 0.1], reason="no solution")

    def refine(self, pb, guess, mode="feasibility"):
        return self._bad(pb)

    def refine_as_quintic(self, pb, guess, mode="feasibility"):
        return self._bad(pb)

    def solve(self, pb, starts=None):
        return self._bad(pb)


def _dead_end_shield(env):
    """A shield over ``env`` whose planner finds nothing: its refinement of an action and every stage of
    its fallback that solves fail, so the fallback has only its stored plan and slow motions to offer."""
    shield = SafetyShield(env)
    shield.planner = _NoSolutions(shield.planner)
    shield.fallback = ReferencePolicy.for_env(env, planner=shield.planner)
    shield.fallback.rescue = _NoSolutions(shield.fallback.rescue)
    return shield


#: the seeds searched for a dead-end period (difficulty 0; seeds 2, 4 and 5 give one here, in every one
#: of the 8 periods after the first motion started, so not on a knife's edge of the arithmetic)
_DEAD_END_SEEDS = range(12)


def _after_one_motion(make_env, seed):
    """A dead-end shield after one period of a verified motion (the reference policy's, executed
    unchanged), and the observation of the next period."""
    shield = _dead_end_shield(make_env())
    obs, _ = shield.reset(seed=seed)
    action, _ = ReferencePolicy.for_env(shield.env).predict(obs)
    obs, _, _, _, info = shield.step(action)
    assert info["shield"]["intervention"] is None and shield.executed_plan is not None
    return shield, obs


def _fallback_path(shield, obs, hand_over):
    """The fallback's path for ``obs`` from the shield's state, with or without the executed motion
    (a fresh fallback: the shield is not changed)."""
    fb = ReferencePolicy.for_env(shield.env, planner=shield.planner)
    fb.rescue = _NoSolutions(fb.rescue)
    if hand_over:
        fb.adopt(shield.executed_plan, shield._elapsed())
    fb.predict(obs)
    (path,) = fb.paths
    return path


@pytest.mark.recorded
@pytest.mark.parametrize("end", ["target", "action"])
def test_the_fallback_continues_the_executed_motion(monkeypatch, end):
    """A dead-end period, built on purpose: one period into a verified motion, the agent asks for a
    motion beyond every limit and no refinement or global solve succeeds. Without the executed motion
    the fallback has no verified answer (its slow motions break a limit from this moving state); handed
    the motion, it continues it verified. The period is searched over seeds, each checked from the
    state itself, so it holds on any machine that has one."""

    def make_env():
        return gym.make("hfm_env/HFM-v0", difficulty=0, end=end)

    for seed in _DEAD_END_SEEDS:
        shield, obs = _after_one_motion(make_env, seed)
        without, with_plan = _fallback_path(shield, obs, False), _fallback_path(shield, obs, True)
        if without.endswith("-unverified") and not with_plan.endswith("-unverified"):
            break
    else:
        pytest.skip(f"no dead-end period after one motion on seeds {list(_DEAD_END_SEEDS)} on this machine")
    u = shield.env.unwrapped
    bad = np.ones(u.action_space.shape, np.float32)  # far beyond every limit
    q, qd = u.data.qpos[:3].copy(), u.data.qvel[:3].copy()
    assert not shield.verified(shield.request(u.to_end(bad)), u.to_params(bad))
    _, _, _, _, info = shield.step(bad)
    assert info["shield"]["intervention"] == "fallback" and info["shield"]["unverified"] == 0
    assert info["unsafe_steps"] == 0 and shield.fallback.paths == {with_plan: 1}  # the executed motion, continued
    executed = shield.last_executed
    again, _ = _after_one_motion(make_env, seed)  # the same state, re-checked independently of the shield
    assert _executed_is_verified(again, (q, qd, u.to_end(executed)), executed)
    # the same period without the hand-over: the fallback has nothing verified to offer
    monkeypatch.setattr(SafetyShield, "_hand_over", lambda self: None)
    shield, _ = _after_one_motion(make_env, seed)
    _, _, _, _, info = shield.step(bad)
    assert info["shield"]["intervention"] == "unverified" and info["shield"]["unverified"] == 1


def test_make_shows_the_agent_the_papers_action():
    env = SafetyShield.make(difficulty=0)
    assert env.action_space.shape == (7,) and env.unwrapped.action_space.shape == (10,)
    env.reset(seed=3)
    u = env.unwrapped
    action = np.zeros(7, np.float32)
    action[6] = 0.2
    target = u.q_target  # IK(pc) of this period (a copy)
    env.step(action)
    np.testing.assert_allclose(u.to_end(env.last_executed), target, atol=1e-5)  # the motion ended there
    with pytest.raises(ValueError, match="agent_end 'target' needs an env with end='action'"):
        SafetyShield(gym.make("hfm_env/HFM-v0"), agent_end="target")
    with pytest.raises(ValueError, match="sets end='action' itself"):
        SafetyShield.make(end="target")


def test_dagger_iteration_through_the_cli(tmp_path, capsys):
    """``hfm train-rl --dagger-iterations 1 --dagger-episodes 1``: the clone of one reference episode,
    one agent episode through the shield labelled by the reference policy, aggregated and re-cloned."""
    from training.cli import main
    from training.agent_io import load_agent
    from training.train_rl import TrainRLConfig, train_rl

    out = tmp_path / "d.zip"
    args = ["train-rl", "--algo", "sac", "--shield", "--n-envs", "1", "--bc-episodes", "1", "--bc-epochs", "1"]
    args += ["--timesteps", "0", "--dagger-iterations", "1", "--dagger-episodes", "1", "--eval-episodes", "1"]
    assert main([*args, "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "| DAgger iteration |" in text and "(kept)" in text
    rows = [line.split("|")[1:-1] for line in text.splitlines() if line.startswith("| 0") or line.startswith("| 1")]
    assert len(rows) == 2 and int(rows[1][1]) > int(rows[0][1])  # the aggregate grew by the labelled episode
    agent = load_agent(out)
    env = SafetyShield.make(difficulty=1)
    obs, _ = env.reset(seed=0)
    assert env.action_space.contains(agent.predict(obs, deterministic=True)[0])
    with pytest.raises(ValueError, match="needs bc_episodes"):
        train_rl(
            TrainRLConfig("sac", timesteps=0, out=tmp_path / "e.zip", dagger_iterations=1, shield=True, progress=False)
        )
    with pytest.raises(ValueError, match="needs bc_episodes"):
        train_rl(
            TrainRLConfig(
                "sac", timesteps=0, out=tmp_path / "e.zip", dagger_iterations=1, bc_episodes=1, progress=False
            )
        )
    with pytest.raises(ValueError, match="dagger_iterations must be"):
        train_rl(TrainRLConfig("sac", timesteps=0, out=tmp_path / "e.zip", dagger_iterations=-1, progress=False))
