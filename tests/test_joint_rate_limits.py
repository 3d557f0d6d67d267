"""Joint speed and acceleration are counted like every other limit, and plans start from the true state.

The env counts the simulated arm's joint speed (at each simulation step's start) and acceleration
(over each step) in ``info["violations"]``, in ``info["unsafe_steps"]``, in the reward's safety term
and in ``hfm rollout --json``; the vector env counts them as the single envs do. The reference policy
and the shield verify the motion the env executes, from the arm's true state: a start above the
speed limit gets a motion that brings the joint straight back (``Problem.make(overrun=True)`` and
the verifier's overrun rule), never a motion verified from a clipped speed.

Seeds are development seeds (``training.seeds``): 779004 and 781000-781024 reproduce the overruns of
the hardening issue (difficulty 2 / 3, spline); the tests assert properties of every period, which
hold whether or not a given machine's arithmetic makes that seed overrun.
"""

from __future__ import annotations

import json

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import hfm_env  # noqa: F401  (registers the env)
from hfm_env.hfm_v0 import PENALTY, HFMEnv
from hfm_env.kinematics import tip_velocity
from hfm_env.model import default_params
from hfm_env.batch_control import KINDS
from hfm_env.settings import TF_RANGE
from hfm_env.trajectory import PolynomialTrajectory
from planners.problem import OVERRUN_MAX, Problem, min_time_bound
from planners.verify import Verifier, overrun_speed_violation

PRM = default_params()
P = np.polynomial.polynomial
#: a verifier for motions rebuilt from float32 actions: 1e-6 relative (the actions' rounding), not 1e-9
LOOSE = Verifier(tol=1e-6)
#: the shoulder accelerating at 15 rad/s^2 (c2 = 7.5), tf = 3 s: it passes qd_max after 0.116 s
FAST = np.array([0, 0, 1, 0, 0, 0, 1], np.float32)
#: the shoulder driven into its lower stop: the stop brakes it far beyond qdd_max
INTO_STOP = np.array([0, 0, -1, 0, 0, 0, 1], np.float32)


def _sim_speeds_and_accelerations(u: HFMEnv, qvel0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The last period's simulated joint speeds at each step's start and accelerations over each step,
    read from MuJoCo's raw state buffers (the core's rollout states: qvel in columns 4-6 of
    ``mjSTATE_FULLPHYSICS``); ``qvel0``: the joint speeds at the period's start (rad/s)."""
    qvel = np.vstack([qvel0, u.core._states[0, :, 4:7]])
    return qvel[:-1], np.diff(qvel, axis=0) / u.model.opt.timestep


def _qvel(u: HFMEnv) -> np.ndarray:
    """The arm's joint speeds now (rad/s): the core's explicit state."""
    return u.core.state[0, 4:7].copy()


def _executed(u: HFMEnv, action: np.ndarray, q: np.ndarray, qd: np.ndarray) -> tuple[PolynomialTrajectory, np.ndarray]:
    """The motion the env builds for ``action`` from (q, qd), and its end (rad)."""
    a = np.asarray(action, dtype=float)
    fam = u.family
    end = u.to_end(a)
    return fam.trajectory(fam.from_params(u.to_params(a)), q, qd, end), end


# ------------------------------------------------------------------ the env counts them
def test_a_scripted_speed_overrun_is_counted_in_info_unsafe_steps_and_reward():
    env = HFMEnv(difficulty=0)
    obs, _ = env.reset(seed=0)
    st = env.observation_structure
    seen_over = False
    for _ in range(12):
        start_over = bool(np.any(np.abs(env.data.qvel) > PRM.qd_max))
        qvel0 = _qvel(env)
        obs, _, _, _, info = env.step(FAST)
        qd, qdd = _sim_speeds_and_accelerations(env, qvel0)
        want_speed = int(np.any(np.abs(qd) > PRM.qd_max, axis=1).sum())
        want_acc = int(np.any(np.abs(qdd) > PRM.qdd_max, axis=1).sum())
        v = info["violations"]
        assert set(v) == set(KINDS) == set(PENALTY)
        assert (v["joint_speed"], v["joint_acceleration"]) == (want_speed, want_acc)
        assert info["unsafe_steps"] >= max(v.values())
        assert info["reward_safety"] == pytest.approx(-sum(PENALTY[k] * n for k, n in v.items()) / env.frame_skip)
        if start_over:  # the period's first step starts from the overrunning state: counted
            assert v["joint_speed"] >= 1
        seen_over |= v["joint_speed"] > 0
    assert seen_over and np.abs(obs[st["qd"]]).max() > PRM.qd_max.max()  # it did overrun, and it was counted


def test_a_joint_stop_counts_the_acceleration_it_causes():
    env = HFMEnv(difficulty=0)
    env.reset(seed=0)
    total = dict.fromkeys(KINDS, 0)
    for _ in range(8):
        qvel0 = _qvel(env)
        _, _, _, _, info = env.step(INTO_STOP)
        _, qdd = _sim_speeds_and_accelerations(env, qvel0)
        assert info["violations"]["joint_acceleration"] == int(np.any(np.abs(qdd) > PRM.qdd_max, axis=1).sum())
        for k, n in info["violations"].items():
            total[k] += n
    assert total["joint_limit"] > 0 and total["joint_acceleration"] > 0


def test_the_vector_env_counts_joint_speed_and_acceleration_as_single_envs():
    vec = gym.make_vec("hfm_env/HFM-v0", num_envs=2, vectorization_mode="vector_entry_point", difficulty=0)
    vec.reset(seed=0)
    singles = [HFMEnv(difficulty=0) for _ in range(2)]
    for i, e in enumerate(singles):
        e.reset(seed=i)
    totals = dict.fromkeys(KINDS, 0)
    for _ in range(12):
        actions = np.stack([INTO_STOP, FAST])  # sub-env 0 (seed 0) reaches the shoulder's stop in period 6
        _, vr, _, _, vinfo = vec.step(actions)
        for i, e in enumerate(singles):
            _, r, _, _, info = e.step(actions[i])
            for k in KINDS:
                assert vinfo["violations"][k][i] == info["violations"][k], k
                totals[k] += info["violations"][k]
            assert vinfo["unsafe_steps"][i] == info["unsafe_steps"]
            assert vr[i] == pytest.approx(r, abs=1e-9)
    assert totals["joint_speed"] > 0 and totals["joint_acceleration"] > 0
    vec.close()


class _Scripted:
    """A rollout policy that always answers one action."""

    name = "scripted"

    def __init__(self, action: np.ndarray) -> None:
        self.action, self.latencies = action, []

    def reset(self) -> None:
        """Nothing to forget."""

    def predict(self, obs, state=None, deterministic=True):
        self.latencies.append(0.0)
        return self.action, state


def test_rollout_counts_joint_speed_and_acceleration():
    from training.rollout import RolloutConfig, rollout

    out = rollout(RolloutConfig(_Scripted(FAST), episodes=1, seed=779_004, difficulty=0, quiet=True))
    env = gym.make("hfm_env/HFM-v0", difficulty=0)
    env.reset(seed=779_004)
    want, done = dict.fromkeys(KINDS, 0), False
    while not done:
        _, _, term, trunc, info = env.step(FAST)
        done = term or trunc
        for k, n in info["violations"].items():
            want[k] += n
    assert set(out["violations"]) == set(KINDS)
    assert out["violations"] == {k: float(n) for k, n in want.items()}
    assert out["violations"]["joint_speed"] > 0 and out["unsafe_steps"] >= out["violations"]["joint_speed"]


def test_rollout_json_has_the_joint_speed_and_acceleration_fields(capsys):
    from training.cli import main
    from training.rollout import RolloutConfig, rollout

    assert main(["rollout", "--policy", "random", "--episodes", "1", "--seed", "781000", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    ref = rollout(RolloutConfig("random", episodes=1, seed=781_000, quiet=True))
    assert {"joint_speed", "joint_acceleration"} <= set(doc["violations"])
    assert doc["violations"] == ref["violations"]
    assert doc["violations"]["joint_speed"] > 0  # random actions overrun the joints' speeds


# ------------------------------------------------------------------ the overrun rule of the verifier
def _one_joint(speed: list[float], tf: float) -> PolynomialTrajectory:
    """A one-piece motion whose joint 0 has the speed polynomial ``speed`` (ascending, rad/s); joints 1-2 rest."""
    coeffs = np.zeros((1, 3, 6))
    coeffs[0, 0, 1 : 1 + len(speed)] = np.asarray(speed) / np.arange(1, len(speed) + 1)
    return PolynomialTrajectory(np.array([0.0, tf]), coeffs)


def test_the_overrun_rule_accepts_a_monotone_return_and_nothing_else():
    lim = float(PRM.qd_max[0])
    v0 = lim + 0.01
    # falling straight from v0 to 0 at tf = 1 s: within the rule
    assert overrun_speed_violation(_one_joint([v0, -v0], 1.0), 0, lim)[0] <= 0.0
    # rising first (qdd(0) > 0): violated by the rise
    viol, t = overrun_speed_violation(_one_joint([v0, 0.5, -(v0 + 0.5)], 1.0), 0, lim)
    assert viol > 0 and 0 < t < 1
    # falling, rising again while above the limit (but below v0), then falling: the rebound is violated
    # speed v0 - 0.06 t + 0.3 t^2 - 0.4 t^3: a dip at t = 0.14 s, a peak at 0.36 s (still above the limit)
    rebound = _one_joint([v0, -0.06, 0.3, -0.4], 0.6)
    tt = np.linspace(0, 0.6, 6001)
    sp = P.polyval(tt, [v0, -0.06, 0.3, -0.4])
    above = sp > lim
    k = int(np.argmin(above))  # first time back at the limit
    rise = float((sp[:k] - np.minimum.accumulate(sp[:k])).max())
    assert rise > 1e-4 and np.all(sp[:k] <= v0 + 1e-12)  # never above the start: a plain max would pass it
    assert overrun_speed_violation(rebound, 0, lim)[0] == pytest.approx(rise, rel=1e-3)
    # back within, then over the limit again later: the usual violation from then on
    again = _one_joint([v0, -0.5, 0.0, 1.0], 1.0)
    tt = np.linspace(0, 1, 10001)
    worst = (np.abs(P.polyval(tt, [v0, -0.5, 0.0, 1.0])) - lim)[tt > 0.1].max()
    assert worst > 0 and overrun_speed_violation(again, 0, lim)[0] == pytest.approx(worst, rel=1e-4)


def test_the_verifier_applies_the_overrun_rule_only_to_the_joint_that_starts_over():
    q0 = np.array([0.0, -0.6, -1.2])
    qd0 = np.array([PRM.qd_max[0] + 0.003, 0.2, -0.1])
    qc = q0 + np.array([0.3, 0.05, -0.05])
    with pytest.raises(ValueError, match=r"qd0\[0\] = 1.74833 rad/s is outside the allowed range \[-1.74533"):
        Problem.make(q0, qc, qd0=qd0)  # strict by default
    with pytest.raises(ValueError, match=r"outside the allowed range \[-3.49066, 3.49066\]"):
        Problem.make(q0, qc, qd0=[OVERRUN_MAX * PRM.qd_max[0] * 1.01, 0, 0], overrun=True)
    pb = Problem.make(q0, qc, qd0=qd0, overrun=True, t_max=1.0)
    assert pb.overrun and pb.replace(t_max=2.0).overrun and pb.as_dict()["overrun"] is True
    from hfm_env.trajectory import QUINTIC

    ver = Verifier()
    for c2, ok in ((-2.0, True), (0.5, False)):  # decelerating at once / first accelerating
        c = np.array([c2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.4])
        traj = QUINTIC.trajectory(QUINTIC.from_params(c), q0, qd0, qc)
        assert ver.check(traj, pb).feasible is ok
    # joint 1 starts within its limit: the strict rule still holds for it
    far = qc + np.array([0.0, 0.85, 0.0])  # joint 2 must cover 0.9 rad in 0.4 s: far above its speed limit
    traj = QUINTIC.trajectory(QUINTIC.from_params(np.array([-2.0, 0, 0, 0, 0, 0, 0.4])), q0, qd0, far)
    pb = pb.replace(qc=far)
    over1 = np.abs(traj.evaluate(np.linspace(0, 0.4, 40001), 1)[:, 1]).max() - PRM.qd_max[1]
    assert over1 > 0.1
    assert ver.check(traj, pb).violations["qd"] == pytest.approx(over1, rel=1e-6)


def test_min_time_bound_from_an_overrun_start_is_the_brake_coast_brake_time():
    vmax, amax, d = 1.0, 2.0, 3.0
    v0 = 1.5  # towards the goal, above vmax: brake to vmax (0.25 s, 0.3125 m), coast, brake (0.5 s, 0.25 m)
    want = 0.25 + (d - 0.3125 - 0.25) / vmax + 0.5
    assert min_time_bound([0.0], [d], [v0], [vmax], [amax]) == pytest.approx(want, rel=1e-12)
    # continuous at v0 = vmax
    a = min_time_bound([0.0], [d], [vmax], [vmax], [amax])
    b = min_time_bound([0.0], [d], [vmax * (1 + 1e-9)], [vmax], [amax])
    assert a == pytest.approx(b, rel=1e-8)


# ------------------------------------------------------------------ the policy and the shield plan from the true state
def _overrunning_state(env: HFMEnv, seed: int, over: float = 0.003) -> np.ndarray:
    """Reset, then set the joint whose overrun moves the tip least to ``over`` rad/s above qd_max; the state."""
    env.reset(seed=seed)
    q = env.data.qpos.copy()
    best = None
    for j in range(3):
        for sign in (1.0, -1.0):
            qd = np.zeros(3)
            qd[j] = sign * (PRM.qd_max[j] + over)
            v = float(np.linalg.norm(tip_velocity(q, qd, PRM)))
            if v < PRM.v_max_ee and (best is None or v < best[0]):
                best = (v, qd)
    assert best is not None
    env.core.state[0, 4:7] = best[1]  # the core's explicit state; then its view ``data`` (the shield reads it)
    mujoco.mj_setState(env.model, env.data, env.core.state[0], env.core.state_spec)
    env.data.mocap_pos[env.core.mocap] = env.core.hand_position(0)
    mujoco.mj_forward(env.model, env.data)
    return best[1]


def _falls_back_at_once(traj: PolynomialTrajectory, qd0: np.ndarray) -> bool:
    """Sampled: every joint that starts above qd_max falls monotonically to it, then stays within it;
    the other joints stay within theirs."""
    t = np.linspace(0.0, traj.tf, 20001)
    qd = traj.evaluate(t, 1)
    for j in range(3):
        s = np.sign(qd0[j]) * qd[:, j]
        if abs(qd0[j]) > PRM.qd_max[j]:
            k = int(np.argmin(s > PRM.qd_max[j]))
            if k == 0 or np.any(np.diff(s[: k + 1]) > 1e-12):
                return False
            s = s[k:]
        if np.abs(s).max() > PRM.qd_max[j] * (1 + 1e-6):
            return False
    return True


@pytest.mark.parametrize("seed", [781_000, 781_001])
def test_the_reference_policy_plans_from_an_overrunning_speed_as_it_is(seed):
    from planners.reference import ReferencePolicy

    env = HFMEnv(difficulty=1)
    pol = ReferencePolicy.for_env(env)
    env.reset(seed=seed)
    qd0 = _overrunning_state(env, seed)
    q0 = env.data.qpos.copy()
    obs = env._get_obs()
    before = dict(pol.paths)
    action, _ = pol.predict(obs)
    assert np.array_equal(pol.last_problem.qd0, obs[env.observation_structure["qd"]].astype(float))  # not clipped
    assert pol.last_problem.overrun
    path = next(k for k, v in pol.paths.items() if v != before.get(k, 0))
    assert not path.endswith("-unverified") and path != "invalid-state"
    traj, end = _executed(env, action, q0, qd0)
    pb = Problem.make(q0, end, qd0=qd0, t_max=TF_RANGE[1], overrun=True, keep_out=pol.last_problem.keep_out)
    assert LOOSE.check(traj, pb).feasible
    assert _falls_back_at_once(traj, qd0)
    _, _, _, _, info = env.step(action)
    assert info["violations"]["joint_speed"] >= 1  # the overrunning start is counted


def test_the_shield_verifies_from_the_true_speed_and_passes_only_a_motion_that_falls_back():
    from training.shield import SafetyShield

    shield = SafetyShield.make(difficulty=1)
    shield.reset(seed=781_002)
    u = shield.env.unwrapped
    qd0 = _overrunning_state(u, 781_002)
    shield._obs = u._get_obs()
    q0 = u.data.qpos.copy()
    pb = shield.request(u.to_end(u.to_action(np.zeros(u.family.n_vars))))
    assert pb is not None and pb.overrun and np.array_equal(pb.qd0, qd0)  # the true speed, not clipped
    # an action that keeps accelerating the overrunning joint is refused and replaced
    j = int(np.argmax(np.abs(qd0)))
    a = np.zeros(7, np.float32)
    a[2 * j] = np.sign(qd0[j]) * 1.0  # c2 = 7.5 rad/s^2 the way it already overruns
    executed, kind = shield.shielded(a)
    assert kind is not None
    traj, _ = _executed(u, executed, q0, qd0)
    assert _falls_back_at_once(traj, qd0) or kind == "unverified"


# ------------------------------------------------------------------ the repro scenarios, every period checked
def _check_episode(env, pol, seed: int) -> dict[str, int]:
    """Run one reference-policy episode; for every period whose path is verified, the motion the env
    executed, rebuilt from the true state, passes the verifier (overrun rule included) and, sampled,
    brings an overrunning joint straight back. Also: the env's counts are the raw state's."""
    u = env.unwrapped
    obs, _ = env.reset(seed=seed)
    pol.reset()
    done, total, overruns = False, dict.fromkeys(KINDS, 0), 0
    while not done:
        q0, qd0 = u.data.qpos.copy(), u.data.qvel.copy()
        qvel0 = _qvel(u)
        before = dict(pol.paths)
        action, _ = pol.predict(obs)
        path = next(k for k, v in pol.paths.items() if v != before.get(k, 0))
        traj, end = _executed(u, action, q0, qd0)
        obs, _, term, trunc, info = env.step(action)
        done = term or trunc
        if not (path.endswith("-unverified") or path == "invalid-state"):
            pb = Problem.make(q0, end, qd0=qd0, t_max=TF_RANGE[1], overrun=True, keep_out=pol.last_problem.keep_out)
            ver = LOOSE.check(traj, pb)
            assert ver.violations["qd"] <= 1e-6 * PRM.qd_max.max(), (seed, u.t, path, ver.violations)
            assert ver.violations["qdd"] <= 1e-6 * PRM.qdd_max.max(), (seed, u.t, path, ver.violations)
            assert _falls_back_at_once(traj, qd0), (seed, u.t, path)
        overruns += int(np.any(np.abs(qd0) > PRM.qd_max))
        qd, qdd = _sim_speeds_and_accelerations(u, qvel0)
        assert info["violations"]["joint_speed"] == int(np.any(np.abs(qd) > PRM.qd_max, axis=1).sum())
        assert info["violations"]["joint_acceleration"] == int(np.any(np.abs(qdd) > PRM.qdd_max, axis=1).sum())
        for k, n in info["violations"].items():
            total[k] += n
    return {**total, "overrun_starts": overruns, "success": int(info["is_success"])}


def test_difficulty_2_spline_seed_779004_plans_every_period_from_the_true_speed():
    from planners.reference import ReferencePolicy

    env = gym.make("hfm_env/HFM-v0", difficulty=2, trajectory="spline")
    res = _check_episode(env, ReferencePolicy.for_env(env), 779_004)
    assert res["success"] == 1
    # what the servo's tracking error leaves: a few steps above the limits, not most of them
    assert res["joint_speed"] + res["joint_acceleration"] <= 20


@pytest.mark.parametrize("seeds", [(781_000, 781_001, 781_002)])
def test_difficulty_3_spline_free_end_plans_every_period_from_the_true_speed(seeds):
    from planners.reference import ReferencePolicy

    env = gym.make("hfm_env/HFM-v0", difficulty=3, trajectory="spline", end="action")
    pol = ReferencePolicy.for_env(env)
    for seed in seeds:
        res = _check_episode(env, pol, seed)
        assert res["joint_speed"] + res["joint_acceleration"] <= 20, (seed, res)
