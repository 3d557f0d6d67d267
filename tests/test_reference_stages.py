"""The reference policy's stages, each forced on purpose.

A scripted planner (the real one, with chosen calls made to fail) and stub predictors
force each stage; hand-made observations place the arm near or far from the predicted
contact point. Each test asserts the stage that answers (``paths``: names and counts), the
requests the policy made (deadline, weight) and that what it executes is verified. Where a real
solve's answer lies on a bound (a least-power plan's tf at 3 s can come out 1 ulp above it, which
the action cannot carry), either stage that answers the same request is accepted; the tests marked
``recorded`` run again under another numeric setting in ``.ci/run``.
"""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import hfm_env  # noqa: F401  (registers the env)
import planners.reference as reference
from hfm_env.action_map import params_from_action, representable
from hfm_env.kinematics import forward_kinematics, inverse_kinematics, jacobian
from hfm_env.model import default_params
from hfm_env.batch_control import reference as period_reference
from planners.optimal import OptimalPlanner, PlanResult, Status
from planners.reference import Pending, Answer, Phase, ReferencePolicy

PRM = default_params()
PANEL = PRM.panel
#: what a failing stub "plans": far beyond every limit, and reported unverified
GARBAGE = np.r_[np.full(6, 7.0), 0.1]
#: the action-range repairs the policy counts besides the stage that answers
REPAIRS = ("stretched", "not-representable", "clipped-verified")


class Scripted:
    """The real planner, with the calls that ``fail(kind, problem)`` selects made to fail
    (an unverified result carrying a dangerous plan). Records every refine / solve request."""

    def __init__(self, real, fail=None):
        self.real, self.fail, self.calls = real, fail or (lambda kind, pb: False), []

    def __getattr__(self, name):
        return getattr(self.real, name)

    def _bad(self, pb):
        return PlanResult(Status.INFEASIBLE, False, pb, params=GARBAGE.copy(), reason="scripted failure")

    def refine(self, pb, guess, mode="feasibility"):
        self.calls.append(("refine", round(pb.t_max, 4), pb.beta, mode))
        if self.fail("refine", pb):
            return self._bad(pb)
        return self.real.refine(pb, guess, mode=mode)

    def solve(self, pb, starts=None):
        self.calls.append(("solve", round(pb.t_max, 4), pb.beta, starts))
        if self.fail("solve", pb):
            return self._bad(pb)
        return self.real.solve(pb, starts=starts)


class NaNPredictor:
    fitted, name = True, "nan"

    def predict(self, q0, qc, qd0=None, t_max=None, beta=None):
        return np.full(7, np.nan)


def _policy(fail=None, rescue_fail=None, difficulty=0, predictor=None, **kw):
    env = gym.make("hfm_env/HFM-v0", difficulty=difficulty, **kw)
    policy = ReferencePolicy.for_env(env, planner=Scripted(OptimalPlanner(), fail), predictor=predictor)
    policy.rescue = Scripted(policy.rescue, rescue_fail or fail)
    return env, policy


def _c(policy, action):
    return params_from_action(action)


def _verified(policy, pb, c):
    return representable(c) and policy.planner.verify(pb, policy.planner.family.from_params(c)).feasible


def _obs(policy, pc, dist, qd=None, ttc=1.5, elapsed=0.5, side=-1.0):
    """An observation with the button ``dist`` (m) from ``pc`` along the panel normal."""
    st = policy.task.layout
    q = inverse_kinematics(pc + side * dist * PANEL.normal, PRM)
    obs = np.zeros(23)
    obs[st["q"]], obs[st["qd"]] = q, np.zeros(3) if qd is None else qd
    obs[st["tip"]], obs[st["pc"]] = forward_kinematics(q, PRM), pc
    obs[st["hand"]] = pc + 0.1 * PANEL.normal
    obs[st["time_to_contact"]], obs[st["q_target"]], obs[st["elapsed"]] = ttc, inverse_kinematics(pc, PRM), elapsed
    return obs


PC = PANEL.center + 0.05 * PANEL.u_axis


def _late(policy):
    return policy.last_problem.replace(beta=1.0, t_max=3.0)


# ------------------------------------------------------------------ the main stages
def test_refine_stage_executes_the_verified_refinement():
    env, policy = _policy()
    obs, _ = env.reset(seed=1)
    action, _ = policy.predict(obs)
    assert policy.paths == {"refine": 1}
    pb = policy.last_problem
    st = env.unwrapped.observation_structure
    assert pb.t_max == pytest.approx(float(obs[st["time_to_contact"]][0]) - 0.1 - 0.1, abs=1e-12)
    assert pb.beta == 0.5 and pb.keep_out is True
    assert policy.planner.calls == [("refine", round(pb.t_max, 4), 0.5, "full")] and policy.rescue.calls == []
    assert _verified(policy, pb, _c(policy, action))
    assert len(policy.latencies) == 1 and policy.latencies[0] > 0


def test_refine_late_when_the_deadline_fails():
    env, policy = _policy(fail=lambda kind, pb: kind == "refine" and pb.t_max < 3.0)
    obs, _ = env.reset(seed=1)
    action, _ = policy.predict(obs)
    pb = policy.last_problem
    assert policy.paths == {"refine-late": 1}
    assert policy.planner.calls == [("refine", round(pb.t_max, 4), 0.5, "full"), ("refine", 3.0, 1.0, "full")]
    c = _c(policy, action)
    assert _verified(policy, _late(policy), c) and not np.allclose(c, GARBAGE, atol=1e-3)


def test_global_fallback_when_every_refinement_fails():
    env, policy = _policy(fail=lambda kind, pb: kind == "refine")
    obs, _ = env.reset(seed=1)
    action, _ = policy.predict(obs)
    assert policy.paths == {"fallback-global": 1}
    assert policy.rescue.calls == [("solve", 3.0, 1.0, reference.RESCUE_STARTS)]
    assert _verified(policy, _late(policy), _c(policy, action))


@pytest.mark.recorded
def test_gentle_global_fallback_when_the_earliest_arrival_fails():
    env, policy = _policy(
        fail=lambda kind, pb: kind == "refine", rescue_fail=lambda kind, pb: kind == "solve" and pb.beta == 1.0
    )
    obs, _ = env.reset(seed=1)
    action, _ = policy.predict(obs)
    assert policy.paths == {"fallback-global": 1}
    assert policy.rescue.calls == [("solve", 3.0, 1.0, 4), ("solve", 3.0, 0.0, 4)]
    assert _verified(policy, _late(policy).replace(beta=0.0), _c(policy, action))


def test_an_unverified_plan_is_never_executed():
    """Every planner call fails with a dangerous plan: the first slow motion that verifies."""
    fails = {"on": False}
    env, policy = _policy(fail=lambda kind, pb: fails["on"])
    obs, _ = env.reset(seed=1)
    first, _ = policy.predict(obs)
    obs, *_ = env.step(first)
    fails["on"] = True
    shifted = policy._shifted(0.02)
    action, _ = policy.predict(obs)
    assert policy.paths == {"refine": 1, "fallback-verified": 1}
    assert [k for k, *_ in policy.rescue.calls] == ["solve", "solve"]
    late = _late(policy)
    c = _c(policy, action)
    # the first candidate that verifies is executed: the previous plan continued (with the moved
    # prediction as its end), else the slow motions, shortest first
    slows = [np.r_[np.zeros(6), tf] for tf in reference.SLOW_DURATIONS]
    flags = [_verified(policy, late, x) for x in (shifted, *slows)]
    assert any(flags)
    chosen = (shifted, *slows)[flags.index(True)]
    np.testing.assert_allclose(c, chosen, atol=1e-6)
    if flags[0]:
        assert policy._plan is not None  # the continued plan is kept
    else:
        assert policy._plan is None  # a slow motion replaces the stored plan


def _following(policy, obs, s):
    """``obs`` moved on by ``s`` along the stored plan (the arm tracked it exactly)."""
    st = policy.task.layout
    coeffs, _, t0, _ = policy._plan
    poly = np.polynomial.polynomial
    q = np.array([poly.polyval(s, coeffs[j]) for j in range(3)])
    qd = np.array([poly.polyval(s, poly.polyder(coeffs[j])) for j in range(3)])
    out = obs.copy()
    out[st["q"]], out[st["qd"]], out[st["tip"]] = q, qd, forward_kinematics(q, PRM)
    out[st["elapsed"]] = t0 + s
    out[st["time_to_contact"]] -= s
    return out


def test_fallback_continues_the_verified_previous_plan():
    fails = {"on": False}
    env, policy = _policy(fail=lambda kind, pb: fails["on"])
    env.reset(seed=1)
    obs = _obs(policy, PC, 0.1, ttc=1.5)
    policy.predict(obs)
    coeffs, c_first, t0, _ = policy._plan
    fails["on"] = True
    s = 0.02
    action, _ = policy.predict(_following(policy, obs, s))
    assert policy.paths == {"refine": 1, "fallback-verified": 1}
    c = _c(policy, action)
    # the first plan continued: its (qdd / 2, jerk / 6) one period later, tf shortened by T
    poly = np.polynomial.polynomial
    expected = np.empty(7)
    for j in range(3):
        expected[2 * j] = poly.polyval(s, poly.polyder(coeffs[j], 2)) / 2
        expected[2 * j + 1] = poly.polyval(s, poly.polyder(coeffs[j], 3)) / 6
    expected[6] = c_first[6] - s
    np.testing.assert_allclose(c, expected, rtol=1e-5, atol=1e-5)
    assert _verified(policy, _late(policy), c)
    assert policy._plan is not None and policy._plan[2] == t0  # kept: the answer continues it


def test_slow_motion_fallback_is_verified_or_reported():
    """Nothing to continue, every solve fails: the shortest slow motion that verifies."""
    env, policy = _policy(fail=lambda kind, pb: True)
    env.reset(seed=1)
    action, _ = policy.predict(_obs(policy, PC, 0.004))
    assert policy.paths == {"fallback-verified": 1}
    c = _c(policy, action)
    np.testing.assert_allclose(c, np.r_[np.zeros(6), 0.5], atol=1e-6)
    assert _verified(policy, _late(policy), c) and policy._plan is None
    # far from the target, with the plan crossing SP: none verifies; recorded as such
    env, policy = _policy(fail=lambda kind, pb: True)
    obs, _ = env.reset(seed=1)
    action, _ = policy.predict(obs)
    assert policy.paths == {"fallback-unverified": 1}
    np.testing.assert_allclose(_c(policy, action), np.r_[np.zeros(6), 0.5], atol=1e-6)
    assert policy._plan is None
    obs, *_ = env.step(action)
    policy.predict(obs)
    assert policy.paths == {"fallback-unverified": 2}
    assert not any(_verified(policy, _late(policy), np.r_[np.zeros(6), tf]) for tf in reference.SLOW_DURATIONS)


def test_nan_predictor_goes_straight_to_the_global_solve():
    env, policy = _policy(predictor=NaNPredictor())
    obs, _ = env.reset(seed=1)
    action, _ = policy.predict(obs)
    assert policy.paths == {"fallback-global": 1}
    assert policy.planner.calls == [] and policy.rescue.calls == [("solve", 3.0, 1.0, 4)]
    assert _verified(policy, _late(policy), _c(policy, action))


def test_invalid_state_keeps_a_slow_motion():
    """Joint speeds whose tip speed exceeds Vs: the request is invalid, nothing is solved."""
    env, policy = _policy()
    env.reset(seed=1)
    st = policy.task.layout
    q = np.array([0.0, 0.3, -0.3])  # the arm nearly stretched
    signs = [np.array([a, b, c]) for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)]
    qd = max((PRM.qd_max * sg for sg in signs), key=lambda v: np.linalg.norm(jacobian(q, PRM) @ v))
    assert np.linalg.norm(jacobian(q, PRM) @ qd) > PRM.v_max_ee
    obs = _obs(policy, PC, 0.1)
    obs[st["q"]], obs[st["qd"]], obs[st["tip"]] = q, qd, forward_kinematics(q, PRM)
    action, _ = policy.predict(obs)
    assert policy.paths == {"invalid-state-unverified": 1} and policy.last_problem is None
    assert policy.planner.calls == []
    np.testing.assert_allclose(_c(policy, action), np.r_[np.zeros(6), 0.5], atol=1e-6)


# ------------------------------------------------------------------ deadlines and settling
def _first_call(policy, obs):
    policy.planner.calls.clear()
    policy.predict(obs)
    return policy.planner.calls[0]


@pytest.mark.recorded
def test_deadline_is_clipped_and_a_hopeless_one_is_skipped():
    env, policy = _policy(fail=lambda kind, pb: kind == "refine")
    env.reset(seed=1)
    policy.predict(_obs(policy, PC, 0.1, ttc=5.0))
    # t_max clipped to 3 s: no separate late refinement
    assert policy.planner.calls == [("refine", 3.0, 0.5, "full")] and policy.paths == {"fallback-global": 1}
    env, policy = _policy()
    env.reset(seed=1)
    policy.predict(_obs(policy, PC, 0.1, ttc=0.15))
    # t_max = 0.1 s, below the bang-bang bound: only the late (earliest arrival) refinement (which of it
    # and the global solve of the same request then answers is the solvers' business, not asserted)
    assert policy.planner.calls[0] == ("refine", 3.0, 1.0, "full")
    assert all(call[1:3] == (3.0, 1.0) for call in policy.planner.calls)
    assert all(call[1] == 3.0 for call in policy.rescue.calls)
    answered = {k: v for k, v in policy.paths.items() if k not in REPAIRS}
    assert answered in ({"refine-late": 1}, {"fallback-global": 1}), policy.paths
    assert policy.last_problem.t_max == 0.1


def test_a_late_running_plan_skips_the_deadline():
    env, policy = _policy()
    env.reset(seed=1)
    policy.predict(_obs(policy, PC, 0.1, ttc=2.0, elapsed=0.5))
    tf = policy._plan[1][6]
    assert tf > 0.8
    # the next deadline is shorter than what remains of the running plan
    call = _first_call(policy, _obs(policy, PC, 0.1, ttc=tf - 0.05, elapsed=0.52))
    assert call == ("refine", 3.0, 1.0, "full")
    assert policy.paths == {"refine": 1, "refine-late": 1}


def test_settling_hysteresis_and_target_switch():
    env, policy = _policy()
    env.reset(seed=1)
    assert _first_call(policy, _obs(policy, PC, 0.007, elapsed=0.5)) == ("refine", 1.3, 0.5, "full")
    assert not policy._settled
    assert _first_call(policy, _obs(policy, PC, 0.004, elapsed=0.52)) == ("refine", 1.3, 0.5, "full")
    assert not policy._settled  # the plan towards pc is still running
    policy.reset()
    assert _first_call(policy, _obs(policy, PC, 0.004, elapsed=0.54)) == ("refine", 0.3, 0.0, "full")
    assert policy._settled  # arrived: least power, receding horizon SETTLE_TIME
    policy._plan = None
    assert _first_call(policy, _obs(policy, PC, 0.007, elapsed=0.56)) == ("refine", 0.3, 0.0, "full")
    assert policy._settled  # hysteresis: up to twice SETTLE_RADIUS
    policy._plan = None
    assert _first_call(policy, _obs(policy, PC, 0.0101, elapsed=0.58)) == ("refine", 1.3, 0.5, "full")
    assert not policy._settled  # the target moved away (a switch)


@pytest.mark.parametrize(
    ("ttc", "dist", "speed", "settled"),
    [
        (0.49, 0.0099, 0.0, True),  # the deadline is nearly over, near and at rest
        (0.51, 0.0099, 0.0, False),
        (0.49, 0.0101, 0.0, False),
        (0.49, 0.0099, 0.04, True),
        (0.49, 0.0099, 0.06, False),  # still moving fast: it would overshoot
    ],
)
def test_ending_settles_only_near_and_at_rest(ttc, dist, speed, settled):
    env, policy = _policy()
    env.reset(seed=1)
    q = inverse_kinematics(PC - dist * PANEL.normal, PRM)
    qd = np.linalg.pinv(jacobian(q, PRM)) @ (speed * PANEL.u_axis)
    call = _first_call(policy, _obs(policy, PC, dist, qd=qd, ttc=ttc))
    expected = ("refine", 0.3, 0.0, "full") if settled else ("refine", round(max(ttc - 0.2, 0.1), 4), 0.5, "full")
    assert call == expected and policy._settled is settled


def test_keep_out_is_dropped_only_inside_sp():
    env, policy = _policy()
    env.reset(seed=1)
    policy.predict(_obs(policy, PC, 0.0005, side=1.0))  # within the 1 mm tolerance
    assert policy.last_problem.keep_out is True
    policy.reset()
    policy.predict(_obs(policy, PC, 0.005, side=1.0))
    assert policy.last_problem.keep_out is False


# ------------------------------------------------------------------ pieces
def test_better_guess_prefers_the_smaller_violation_and_keeps_ties():
    env, policy = _policy()
    obs, _ = env.reset(seed=1)
    policy.predict(obs)
    pb = policy.last_problem
    good = policy._plan[1].copy()
    assert policy._better_guess(pb, None, np.full(7, np.nan), GARBAGE, good) is not None
    np.testing.assert_array_equal(policy._better_guess(pb, GARBAGE, good), good)
    np.testing.assert_array_equal(policy._better_guess(pb, good, GARBAGE), good)
    assert policy._better_guess(pb, None, np.full(7, np.nan)) is None
    long = good.copy()
    long[6] = 9.0
    out = policy._better_guess(pb, long)
    assert out[6] == pytest.approx(pb.t_max) and long[6] == 9.0  # tf clipped, the input untouched
    short = good.copy()
    short[6] = 0.01
    assert policy._better_guess(pb, short)[6] == 0.1
    twin = good.copy()
    assert policy._better_guess(pb, good, twin) is not twin  # a tie keeps the first (a copy)
    np.testing.assert_array_equal(policy._better_guess(pb, good, twin), good)


def test_shifted_plan_and_its_end():
    env, policy = _policy()
    obs, _ = env.reset(seed=1)
    policy.predict(obs)
    coeffs, c, t0, _ = policy._plan
    poly = np.polynomial.polynomial
    for s in (0.0, 0.3):
        out = policy._shifted(t0 + s)
        for j in range(3):
            assert out[2 * j] == pytest.approx(poly.polyval(s, poly.polyder(coeffs[j], 2)) / 2, abs=1e-9)
            assert out[2 * j + 1] == pytest.approx(poly.polyval(s, poly.polyder(coeffs[j], 3)) / 6, abs=1e-9)
        assert out[6] == pytest.approx(c[6] - s, abs=1e-12)
    assert policy._shifted(t0 + c[6] - 0.06) is not None
    assert policy._shifted(t0 + c[6] - 0.04) is None
    policy.reset()
    assert policy._shifted(t0) is None


def _fake(res, params):
    return PlanResult(res.status, True, res.problem, res.trajectory, params, method="fake")


def _tilted_obs(policy):
    """Starting 5 cm above the target on the panel: the largest c3 of the plan is negative."""
    st = policy.task.layout
    obs = _obs(policy, PC, 0.05)
    q = inverse_kinematics(PC - 0.05 * PANEL.normal + 0.05 * PANEL.v_axis, PRM)
    obs[st["q"]], obs[st["tip"]] = q, forward_kinematics(q, PRM)
    return obs


@pytest.mark.parametrize("tilted", [False, True])
def test_within_action_clips_a_verified_plan(monkeypatch, tilted):
    """c3 beyond the action: clipped back onto a verified plan (the clip bound made that plan's)."""
    env, policy = _policy()
    obs, _ = env.reset(seed=1)
    policy.predict(_tilted_obs(policy) if tilted else obs)
    res = policy.planner.refine(policy.last_problem, policy._plan[1], mode="full")
    assert res.feasible
    j = int(np.argmax(np.abs(res.params[1:6:2])))
    sign = np.sign(res.params[1 + 2 * j])
    assert sign == (-1.0 if tilted else 1.0)
    half = policy.task.action_map.half.copy()  # the action's c3 bound made that plan's
    half[1 + 2 * j] = float(abs(res.params[1 + 2 * j]))
    monkeypatch.setattr(policy.task.action_map, "half", half)
    bad = res.params.copy()
    bad[1 + 2 * j] = sign * 150.0
    for count in (1, 2):
        out = policy._executable(_fake(res, bad))
        assert policy.paths == {"refine": 1, "clipped-verified": count}
        assert out.feasible and out.method == "fake" and out.status == res.status
        np.testing.assert_allclose(out.params, res.params, rtol=1e-9, atol=1e-9)
        assert out.lam_g.shape == (0,) and out.lam_x.shape == (0,) and out.iterations == 0
        assert out.timing_ms == {}
        assert bad[1 + 2 * j] == sign * 150.0  # the input is not modified


def test_invalid_state_continues_the_running_plan_unverified():
    env, policy = _policy()
    env.reset(seed=1)
    obs = _obs(policy, PC, 0.1, ttc=1.5)
    policy.predict(obs)
    t0 = policy._plan[2]
    st = policy.task.layout
    for k in (1, 2):
        bad = _following(policy, obs, 0.02 * k)
        bad[st["q_target"]] = PRM.q_max + 0.1  # outside the joint range: the request is invalid
        shifted = policy._shifted(t0 + 0.02 * k)
        action, _ = policy.predict(bad)
        assert policy.paths == {"refine": 1, "invalid-state-unverified": k}
        np.testing.assert_allclose(_c(policy, action), shifted, rtol=1e-5, atol=1e-5)
        assert policy._plan is not None and policy._plan[2] == t0  # continued, so kept


def test_within_action_stretches_or_gives_up():
    env, policy = _policy()
    obs, _ = env.reset(seed=1)
    policy.predict(obs)
    pb = policy.last_problem
    res = policy.planner.refine(pb, policy._plan[1], mode="full")
    bad = res.params.copy()
    bad[1] = 150.0  # clipped to 100: far from the plan, fails verification; stretched 1.3x: c3 = 68
    out = policy._executable(_fake(res, bad))
    assert policy.paths == {"refine": 1, "stretched": 1}
    assert out.feasible and representable(out.params)
    assert ("refine", round(pb.t_max, 4), 0.5, "feasibility") == policy.planner.calls[-1]
    # too long to stretch within t_max: given up
    bad[6] = pb.t_max / 1.2
    assert policy._executable(_fake(res, bad)) is None
    assert policy.paths == {"refine": 1, "stretched": 1, "not-representable": 1}
    # representable and verified: untouched
    assert policy._executable(res) is res


# ------------------------------------------------------------------ episodes
def _run(seed, periods, difficulty=1):
    env, policy = _policy(difficulty=difficulty)
    obs, _ = env.reset(seed=seed)
    actions = []
    for _ in range(periods):
        action, _ = policy.predict(obs)
        actions.append(action)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    return np.array(actions), dict(policy.paths)


def test_same_seed_same_actions():
    a1, p1 = _run(5, 25)
    a2, p2 = _run(5, 25)
    assert a1.shape == (25, 7)
    np.testing.assert_array_equal(a1, a2)
    assert p1 == p2 and sum(p1.values()) >= 25


def test_reset_on_a_new_episode_forgets_the_plan():
    env, policy = _policy(fail=lambda kind, pb: policy.paths.get("refine", 0) > 0)
    env.reset(seed=1)
    obs = _obs(policy, PC, 0.004, elapsed=0.5)
    policy.predict(_obs(policy, PC, 0.05, elapsed=0.48))
    assert policy._plan is not None
    # elapsed went back: a new episode, the old plan is not continued (slow motion instead)
    action, _ = policy.predict(_obs(policy, PC, 0.004, elapsed=0.1))
    np.testing.assert_allclose(_c(policy, action), np.r_[np.zeros(6), 0.5], atol=1e-6)
    env2, policy2 = _policy(fail=lambda kind, pb: policy2.paths.get("refine", 0) > 0)
    env2.reset(seed=1)
    policy2.predict(_obs(policy2, PC, 0.05, elapsed=0.48))
    action, _ = policy2.predict(obs, episode_start=np.array([True]))
    np.testing.assert_allclose(_c(policy2, action), np.r_[np.zeros(6), 0.5], atol=1e-6)
    action, _ = policy2.predict(obs, episode_start=np.array([False]))
    assert policy2.paths["fallback-verified"] == 2


@pytest.mark.recorded
def test_target_switch_episode(check_stage_paths):
    """Difficulty 2, seed 1: the predicted contact point jumps 0.31 m in period 64; the policy
    re-plans to the new target (every executed plan verified) and succeeds."""
    env = gym.make("hfm_env/HFM-v0", difficulty=2)
    policy = ReferencePolicy.for_env(env, planner=OptimalPlanner())
    obs, _ = env.reset(seed=1)
    st = env.unwrapped.observation_structure
    pcs, done = [], False
    while not done:
        action, _ = policy.predict(obs)
        pcs.append(obs[st["pc"]].astype(float))
        np.testing.assert_allclose(policy.last_problem.qc, obs[st["q_target"]], atol=1e-12)
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
    jumps = np.linalg.norm(np.diff(pcs, axis=0), axis=1)
    assert int(np.argmax(jumps)) == 63 and jumps.max() == pytest.approx(0.31, abs=0.005)
    assert terminated and info["is_success"]
    check_stage_paths(policy.paths, len(pcs))
    assert policy.paths.get("refine-late", 0) >= 1  # the switch leaves a deadline that cannot be met


def test_default_planners_and_predictor():
    from planners.problem import PlannerConfig
    from planners.predictors.regression import make_predictor

    env = gym.make("hfm_env/HFM-v0")
    policy = ReferencePolicy.for_env(env, method="lwr")
    assert policy.planner.config.max_iter == reference.ONLINE_MAX_ITER == 20
    assert policy.planner.config.tf_min == 0.1
    assert policy.rescue.config == policy.planner.config.replace(max_iter=PlannerConfig().max_iter)
    assert policy.rescue.params is policy.planner.params
    assert policy.online.predictor.name == make_predictor("lwr").name != make_predictor("knn").name
    assert policy.mode == "full" and ReferencePolicy.for_env(
        env, planner=policy.planner, refine="feasibility"
    ).mode == ("feasibility")


def test_database_and_regression_settings_reach_the_predictor():
    from planners.online import DEFAULT_DB

    env = gym.make("hfm_env/HFM-v0")
    policy = ReferencePolicy.for_env(env, db=DEFAULT_DB.with_name("db_20x5.npz"), method="knn", k=2)
    assert policy.last_problem is None and policy.paths == {} and policy.latencies == []
    assert policy.online.domain.source == "db_20x5.npz" and policy.online.predictor.db.shape == (20, 5)
    assert policy.online.predictor.k == 2
    lwr = ReferencePolicy.for_env(env, method="lwr", lam=0.3)
    assert lwr.online.predictor.lam == 0.3 and lwr.online.domain.source == "db_100x25.npz"


def test_observation_precision_does_not_change_the_action():
    """float32 observations (as the env returns them) are planned in float64: same action as a float64 copy."""
    env, policy = _policy()
    obs32, _ = env.reset(seed=3)
    assert obs32.dtype == np.float32
    a32, _ = policy.predict(obs32)
    policy.reset()
    a64, _ = policy.predict(obs32.astype(np.float64))
    np.testing.assert_array_equal(a32, a64)


def _settled_obs(policy):
    """After a reset: the button 4 mm from pc, at rest, no plan running (the policy settles)."""
    policy.reset()
    return _obs(policy, PC, 0.004, elapsed=0.54)


@pytest.mark.recorded
def test_settled_late_request_keeps_least_power():
    """Settled, the deadline refinement fails: the late request is the least-power one (beta 0,
    tf up to 3 s), and what is executed is verified against it. Its refinement answers, or, when
    the action cannot carry that plan (its tf meets the 3 s bound to the SQP's tolerance: 3 s + 1 ulp
    on some machines), the global solve of the same least-power request does."""
    _, policy = _policy(fail=lambda kind, pb: kind == "refine" and pb.t_max < 3.0)
    action, _ = policy.predict(_settled_obs(policy))
    assert policy._settled
    assert policy.planner.calls[:2] == [("refine", 0.3, 0.0, "full"), ("refine", 3.0, 0.0, "full")]
    assert all(beta == 0.0 for _, _, beta, _ in policy.planner.calls + policy.rescue.calls)
    answered = {k: v for k, v in policy.paths.items() if k not in REPAIRS}
    if answered == {"fallback-global": 1}:  # the late plan was not representable: the same request, solved
        assert "not-representable" in policy.paths
        assert policy.rescue.calls == [("solve", 3.0, 0.0, reference.RESCUE_STARTS)]
    else:
        assert answered == {"refine-late": 1} and policy.rescue.calls == []
    late = policy.last_problem.replace(t_max=3.0)
    assert late.beta == 0.0 and _verified(policy, late, _c(policy, action))


def test_settled_global_fallback_is_not_repeated():
    """Settled, every solve fails: one least-power global solve, no 'gentle' repeat of the same request."""
    _, policy = _policy(fail=lambda kind, pb: True)
    policy.predict(_settled_obs(policy))
    assert policy.rescue.calls == [("solve", 3.0, 0.0, reference.RESCUE_STARTS)]


class Recording:
    """A predictor without a database that records what it is asked (and predicts nothing)."""

    fitted, name = True, "recording"

    def __init__(self):
        self.asked = []

    def predict(self, q0, qc, qd0=None, t_max=None, beta=None):
        self.asked.append((np.array(q0), np.array(qc), None if qd0 is None else np.array(qd0), t_max))
        return np.full(7, np.nan)


def test_request_starts_from_the_true_state_and_reaches_the_predictor_whole():
    """The request starts from the measured state as it is (the env builds the motion from it): a speed
    above its limit is not clipped; an angle outside its range makes no valid request (nothing asked)."""
    rec = Recording()
    env, policy = _policy(predictor=rec, alpha=5.0)  # no database: any objective
    env.reset(seed=1)
    st = env.unwrapped.observation_structure
    obs = _obs(policy, PC, 0.05, ttc=1.0)
    obs[st["qd"]] = [PRM.qd_max[0] * 1.05, -PRM.qd_max[1] * 0.5, 0.1]  # joint 1 overran its limit
    policy.predict(obs)
    pb = policy.last_problem
    np.testing.assert_array_equal(pb.q0, obs[st["q"]])
    np.testing.assert_array_equal(pb.qd0, obs[st["qd"]])
    assert pb.overrun and pb.alpha == 5.0 and pb.t_max == pytest.approx(0.8, abs=1e-12)
    ((q0, qc, qd0, t_max),) = rec.asked
    np.testing.assert_array_equal(q0, pb.q0)
    np.testing.assert_array_equal(qd0, pb.qd0)
    np.testing.assert_array_equal(qc, pb.qc)
    assert t_max == pb.t_max
    outside = obs.copy()
    outside[st["q"]] = [PRM.q_max[0] + 0.2, PRM.q_min[1] - 0.2, -1.0]
    policy.predict(outside)
    assert policy.last_problem is None and len(rec.asked) == 1


def test_new_episode_detection(monkeypatch):
    """A reset when time goes back or SB3 flags an episode start, and only then."""
    env, policy = _policy()
    obs, _ = env.reset(seed=1)
    st = env.unwrapped.observation_structure
    resets = []
    real = policy.reset
    monkeypatch.setattr(policy, "reset", lambda: (resets.append(1), real())[1])

    def at(t, **kw):
        o = obs.copy()
        o[st["elapsed"]] = t
        policy.predict(o, **kw)
        return len(resets)

    assert at(0.10) == 1  # the first call: no elapsed time seen yet (inf), so it starts an episode
    resets.clear()
    assert at(0.12) == 0
    assert at(0.12) == 0  # the same instant again: not a new episode
    assert at(0.14, episode_start=np.array([False])) == 0
    assert at(0.16, episode_start=None) == 0
    assert at(0.18, episode_start=np.array([True])) == 1
    assert at(0.10) == 2  # time went back


def test_latency_is_the_predict_wall_time_in_ms(monkeypatch):
    ticks = iter([10.0, 10.0025])
    env, policy = _policy()
    obs, _ = env.reset(seed=1)

    class Clock:
        @staticmethod
        def perf_counter():
            return next(ticks)

    monkeypatch.setattr(reference, "time", Clock)
    policy.predict(obs)
    assert policy.latencies == [pytest.approx(2.5, abs=1e-9)]


def test_refinement_mode_is_checked():
    env = gym.make("hfm_env/HFM-v0")
    with pytest.raises(ValueError, match=r"refine must be one of \['feasibility', 'full'\]; got 'none'"):
        ReferencePolicy.for_env(env, refine="none")


# ------------------------------------------------------------------ each stage on its own
def _request(policy, obs, phase=Phase.APPROACH):
    """The policy's reading and request for ``obs`` in ``phase``, without running a stage."""
    st = policy.task.layout
    inp = policy._read(obs, st, float(obs[st["elapsed"]][0]))
    pb = policy._deadline_problem(inp, phase)
    query = None if pb is None else {"q0": pb.q0, "qc": pb.qc, "qd0": pb.qd0, "t_max": pb.t_max, "beta": pb.beta}
    predicted = None if query is None else policy.online.predictor.predict(**query)
    return policy._request(Pending(inp, phase, pb, query), predicted)


def _state(policy):
    return policy._phase, policy._plan, dict(policy.paths), policy.last_problem


def test_read_changes_nothing_and_keeps_the_measured_state():
    env, policy = _policy()
    env.reset(seed=1)
    obs = _obs(policy, PC, 0.004, ttc=1.0, elapsed=0.3)
    st = policy.task.layout
    obs[st["q"]][0] = PRM.q_max[0] + 0.2
    before = _state(policy)
    inp = policy._read(obs, st, 0.3)
    assert _state(policy) == before
    assert inp.q[0] == PRM.q_max[0] + 0.2 and inp.t_max == pytest.approx(0.8, abs=1e-12) and inp.ttc == 1.0
    assert inp.shifted is None and inp.plan is None and inp.elapsed == 0.3 and inp.keep_out is True
    assert inp.dist == pytest.approx(np.linalg.norm(obs[st["tip"]] - PC)) and inp.at_rest is True


def test_next_phase_transitions():
    """The settle rule on constructed readings: arrival, ending, hysteresis and a switch."""
    env, policy = _policy()
    env.reset(seed=1)
    st = policy.task.layout
    base = policy._read(_obs(policy, PC, 0.05, ttc=1.5), st, 0.5)
    running = np.r_[np.zeros(6), 2 * policy.task.period + 0.01]  # a plan still running for 2+ periods
    ending = np.r_[np.zeros(6), 2 * policy.task.period - 0.01]

    def nxt(phase, **kw):
        return policy._next_phase(phase, dataclasses.replace(base, **kw))

    both = (Phase.APPROACH, Phase.SETTLED)
    # beyond 2 SETTLE_RADIUS: approaching, whatever the phase was (a target switch)
    assert [nxt(p, dist=0.0101) for p in both] == [Phase.APPROACH, Phase.APPROACH]
    # within SETTLE_RADIUS with no plan (or one about to end): arrived
    assert [nxt(p, dist=0.0049) for p in both] == [Phase.SETTLED, Phase.SETTLED]
    assert nxt(Phase.APPROACH, dist=0.0049, shifted=ending) is Phase.SETTLED
    # ... but not while the plan towards pc is still running: unchanged
    assert [nxt(p, dist=0.0049, shifted=running) for p in both] == list(both)
    # between SETTLE_RADIUS and twice it: hysteresis
    assert [nxt(p, dist=0.007) for p in both] == list(both)
    # the deadline nearly over (ttc - Ts - TIME_MARGIN < SETTLE_TIME), near and at rest: settled
    assert nxt(Phase.APPROACH, dist=0.0099, ttc=0.49, shifted=running) is Phase.SETTLED
    assert nxt(Phase.APPROACH, dist=0.0099, ttc=0.49, at_rest=False) is Phase.APPROACH
    assert nxt(Phase.APPROACH, dist=0.0099, ttc=0.51) is Phase.APPROACH
    assert policy._phase is Phase.APPROACH and policy._settled is False  # nothing changed


def test_request_in_each_phase():
    env, policy = _policy()
    env.reset(seed=1)
    obs = _obs(policy, PC, 0.05, ttc=1.0)
    req = _request(policy, obs)
    assert (req.phase, req.t_max, req.beta, req.reachable) == (Phase.APPROACH, pytest.approx(0.8), 0.5, True)
    assert req.problem.t_max == req.t_max and req.problem.beta == 0.5 and req.guess is not None
    assert (req.late.t_max, req.late.beta) == (3.0, 1.0)
    np.testing.assert_array_equal(req.late.q0, req.problem.q0)
    req = _request(policy, obs, Phase.SETTLED)
    assert (req.t_max, req.beta, req.problem.t_max, req.problem.beta) == (0.3, 0.0, 0.3, 0.0)
    assert (req.late.t_max, req.late.beta) == (3.0, 0.0)
    st = policy.task.layout
    obs[st["q_target"]] = PRM.q_max + 0.1  # not a valid request
    req = _request(policy, obs)
    assert (req.problem, req.late, req.guess, req.reachable) == (None, None, None, False)
    assert policy.planner.calls == [] and policy.last_problem is None and policy.paths == {}


def test_stage_refine_is_skipped_for_an_unreachable_deadline():
    env, policy = _policy()
    env.reset(seed=1)
    req = _request(policy, _obs(policy, PC, 0.1, ttc=0.15))  # t_max = 0.1 s, below the bang-bang bound
    assert req.t_max == 0.1 and not req.reachable
    assert policy._stage_refine(req) == (None, "refine") and policy.planner.calls == []


def test_stage_refine_answers_a_verified_plan_and_changes_nothing():
    env, policy = _policy()
    env.reset(seed=1)
    req = _request(policy, _obs(policy, PC, 0.1, ttc=1.5, elapsed=0.5))
    before = _state(policy)
    answer, path = policy._stage_refine(req)
    assert path == "refine" and _state(policy) == before
    assert policy.planner.calls == [("refine", 1.3, 0.5, "full")]
    assert answer.result.feasible and answer.params is answer.result.params
    assert _verified(policy, req.problem, answer.params)
    coeffs, c, t0, end = answer.plan
    assert t0 == 0.5 and c is not answer.params
    np.testing.assert_array_equal(end, req.problem.qc)  # where the plan goes: the request's IK(pc)
    np.testing.assert_array_equal(c, answer.params)
    np.testing.assert_array_equal(coeffs, answer.result.trajectory.coeffs[0])


def test_stage_refine_late_is_skipped_at_the_longest_deadline_and_answers_otherwise():
    env, policy = _policy()
    obs, _ = env.reset(seed=1)
    req = _request(policy, _obs(policy, PC, 0.1, ttc=5.0))  # t_max clipped to 3 s: nothing later to ask
    assert policy._stage_refine_late(req) == (None, "refine-late") and policy.planner.calls == []
    req = _request(policy, obs)
    assert req.t_max < 3.0
    answer, path = policy._stage_refine_late(req)
    assert path == "refine-late" and policy.planner.calls == [("refine", 3.0, 1.0, "full")]
    assert _verified(policy, req.late, answer.params) and policy.paths == {}


@pytest.mark.recorded
def test_stage_global_tries_the_gentle_variant_only_when_it_differs():
    fail = lambda kind, pb: kind == "solve" and pb.beta == 1.0  # noqa: E731
    env, policy = _policy(rescue_fail=fail)
    env.reset(seed=1)
    obs = _obs(policy, PC, 0.05)
    req = _request(policy, obs)
    answer, path = policy._stage_global(req)
    assert path == "fallback-global" and policy.rescue.calls == [("solve", 3.0, 1.0, 4), ("solve", 3.0, 0.0, 4)]
    assert _verified(policy, req.late.replace(beta=0.0), answer.params) and policy.paths == {}
    policy.rescue.calls.clear()
    policy.rescue.fail = lambda kind, pb: True
    assert policy._stage_global(_request(policy, obs, Phase.SETTLED)) == (None, "fallback-global")
    assert policy.rescue.calls == [("solve", 3.0, 0.0, 4)]  # settled: the late request already is gentle


def test_stage_keep_returns_a_verified_slow_motion_or_the_running_plan():
    env, policy = _policy()
    env.reset(seed=1)
    req = _request(policy, _obs(policy, PC, 0.004))
    before = _state(policy)
    answer, path = policy._stage_keep(req)
    assert path == "fallback-verified" and answer.plan is None and answer.result is None
    np.testing.assert_array_equal(answer.params, np.r_[np.zeros(6), 0.5])
    assert _verified(policy, req.late, answer.params) and _state(policy) == before
    # a running plan that still verifies is continued (and stays stored)
    obs = _obs(policy, PC, 0.1, ttc=1.5)
    policy.predict(obs)
    req = _request(policy, _following(policy, obs, 0.02))
    answer, path = policy._stage_keep(req)
    assert path == "fallback-verified" and answer.params is req.inp.shifted and answer.plan is policy._plan
    # no valid request: nothing to verify against
    bad = _following(policy, obs, 0.02)
    bad[policy.task.layout["q_target"]] = PRM.q_max + 0.1
    answer, path = policy._stage_keep(_request(policy, bad))
    assert path == "invalid-state-unverified" and answer.plan is policy._plan
    assert policy.paths == {"refine": 1}


def test_driver_stops_at_the_first_answer_and_records_its_path(monkeypatch):
    env, policy = _policy()
    env.reset(seed=1)
    tried = []
    plan = (np.zeros((3, 6)), np.r_[np.zeros(6), 0.06], 0.5, np.zeros(3))  # ended by the next period
    answer = Answer(np.r_[np.zeros(6), 1.0], plan)

    def stage(name, out):
        return lambda req: (tried.append((name, req.phase)), (out, name))[1]

    monkeypatch.setattr(policy, "_stage_refine", stage("refine", None))
    monkeypatch.setattr(policy, "_stage_refine_late", stage("refine-late", answer))
    monkeypatch.setattr(policy, "_stage_global", stage("fallback-global", None))
    monkeypatch.setattr(policy, "_stage_keep", stage("fallback-x", None))
    obs = _obs(policy, PC, 0.05, ttc=1.0)
    action, _ = policy.predict(obs)
    assert tried == [("refine", Phase.APPROACH), ("refine-late", Phase.APPROACH)]
    assert policy.paths == {"refine-late": 1} and policy._plan is plan
    assert policy.last_problem.t_max == pytest.approx(0.8, abs=1e-12)
    np.testing.assert_allclose(_c(policy, action), answer.params, atol=1e-6)
    # no stage answers: the keep stage's answer, its path counted, the phase moved by the driver
    tried.clear()
    kept = Answer(np.r_[np.zeros(6), 0.5], None)
    monkeypatch.setattr(policy, "_stage_refine_late", stage("refine-late", None))
    monkeypatch.setattr(policy, "_stage_keep", stage("fallback-verified", kept))
    policy.predict(_obs(policy, PC, 0.004, elapsed=0.52))
    assert [name for name, _ in tried] == ["refine", "refine-late", "fallback-global", "fallback-verified"]
    assert {phase for _, phase in tried} == {Phase.SETTLED} and policy._settled
    assert policy.paths == {"refine-late": 1, "fallback-verified": 1} and policy._plan is None


# ------------------------------------------------------------------ a free end (HFMEnv(end="action"))
def test_free_end_action_maps_and_ends_the_motion_there():
    from gymnasium.utils.env_checker import check_env

    for family, n in (("quintic", 7), ("spline", 16)):
        env = gym.make("hfm_env/HFM-v0", trajectory=family, end="action")
        u = env.unwrapped
        assert env.action_space.shape == (n + 3,)
        check_env(u, skip_render_check=True)
        u.reset(seed=2)
        end = u.data.qpos[:3] + np.array([0.05, -0.04, 0.03])
        params = u.family.to_params(u.family.slow(u.data.qpos[:3], np.zeros(3), end, 0.3))
        a = u.to_action(params, end=end)
        assert a.shape == (n + 3,) and a.dtype == np.float32
        np.testing.assert_allclose(u.to_end(a), end, atol=1e-6)  # float32 of [-1, 1]
        np.testing.assert_allclose(u.to_params(a), params, atol=1e-5)
        q0, qd0 = u.data.qpos[:3].copy(), u.data.qvel[:3].copy()
        to_end = u.family.trajectory(u.family.from_params(u.to_params(a)), q0, qd0, u.to_end(a))
        to_target = u.family.trajectory(u.family.from_params(u.to_params(a)), q0, qd0, u.q_target)
        c = u.to_params(a)  # what step does first: the first piece of the motion to the action's end
        first = u.family.first_piece(c[None], q0[None], qd0[None], u.to_end(a)[None])
        q_ref = period_reference(u.core.grid, first, c[None, -1])[0][0]  # the motion to ``end``, not to IK(pc)
        s = u.core.grid.s
        np.testing.assert_allclose(q_ref, to_end.evaluate(s), atol=1e-12)
        if family == "quintic":  # (a spline's end moves only its last pieces: the first one is the same)
            assert np.abs(q_ref - to_target.evaluate(s)).max() > 1e-9
        u.step(a)
        np.testing.assert_allclose(u.to_end(u.to_action(params)), u.q_target, atol=1e-6)  # default: IK(pc)
    with pytest.raises(ValueError, match="end must be one of"):
        gym.make("hfm_env/HFM-v0", end="free")


def test_continue_stage_goes_on_to_the_plans_end_when_no_motion_reaches_the_new_target():
    """The target moved and every request to it fails (scripted): with a free end the policy continues
    to where its verified plan was going, verified; the env's default end has no such stage."""
    new_target = {"qc": None}

    def fail(kind, pb):  # every request to the new IK(pc) fails
        return new_target["qc"] is not None and np.allclose(pb.qc, new_target["qc"])

    env, policy = _policy(fail=fail, end="action")
    obs, _ = env.reset(seed=1)
    first, _ = policy.predict(obs)
    assert policy.paths == {"refine": 1}
    plan_end = policy._plan[3].copy()
    obs, *_ = env.step(first)
    st = env.unwrapped.observation_structure
    moved = obs.copy()
    moved[st["pc"]] = obs[st["pc"]] + 0.05 * PANEL.u_axis
    moved[st["q_target"]] = inverse_kinematics(moved[st["pc"]].astype(float), PRM)
    new_target["qc"] = moved[st["q_target"]].astype(float)
    action, _ = policy.predict(moved)
    assert policy.paths == {"refine": 1, "continue": 1}
    u = env.unwrapped
    np.testing.assert_allclose(u.to_end(action), plan_end, atol=1e-6)  # the motion goes where the plan went
    q, qd = moved[st["q"]].astype(float), moved[st["qd"]].astype(float)
    pb = reference.Problem.make(q, plan_end, qd0=qd, beta=0.0, t_max=3.0, keep_out=True)
    c = u.to_params(action)
    assert u.carries(c) and policy.planner.verify(pb, policy.planner.family.from_params(c)).feasible
    # with the env's default end the same situation has no verified motion to offer: the keep stage
    env2, policy2 = _policy(fail=fail)
    obs2, _ = env2.reset(seed=1)
    obs2, *_ = env2.step(policy2.predict(obs2)[0])
    policy2.predict(moved)
    assert "continue" not in policy2.paths and sum(policy2.paths.values()) == 2


def test_a_verified_plan_a_rounding_step_beyond_the_action_range_is_kept():
    """The SQP meets tf's bound to its tolerance: a verified least-power plan with tf one ulp above
    TF_RANGE[1] = 3 s is snapped into the action's range and re-verified, not dropped."""
    from hfm_env.settings import TF_RANGE
    from hfm_env.trajectory import QUINTIC
    from planners.problem import Problem

    env = gym.make("hfm_env/HFM-v0", difficulty=1)
    env.reset(seed=600_040)
    policy = ReferencePolicy.for_env(env)
    u = env.unwrapped
    pb = Problem.make(
        q0=[-0.3, -0.2, -1.7], qc=[0.3, 0.2, -1.0], beta=0.0, t_max=TF_RANGE[1], params=policy.planner.params
    )
    res = policy.planner.solve(pb)
    assert res.feasible
    c2, c3, _ = QUINTIC.split(res.params)
    over = dataclasses.replace(res, params=QUINTIC.join(c2, c3, np.nextafter(TF_RANGE[1], 4.0)))
    assert not u.carries(over.params)
    kept = policy._executable(over)
    assert kept is not None and kept.feasible and u.carries(kept.params)
    assert QUINTIC.split(kept.params)[2] == TF_RANGE[1]
