"""Tests that kill mutants of training/shield.py that the other shield tests let survive (docs/mutation.md).

Each test asserts a property of the shield's contract against an independent reference (a
stand-in env or fallback whose answers the test sets itself), not a recorded number:

* ``InterventionPenalty`` charges exactly the penalty on a replaced action and nothing on an
  unchanged one, refuses a negative or non-finite penalty (0 is allowed) and names what is missing
  without a shield below it;
* ``SafetyShield.make`` names the argument it sets itself and passes the others on;
* ``verified`` needs a valid request and parameters the action carries unclipped;
* a shield built again from its spec keeps its agent end; the agent's space is float32;
* the request carries the env's beta, alpha and tf bound, and accepts a start above a speed limit;
* the shield classifies the fallback's answer by the path the fallback counted for it: a path
  ending in ``-unverified`` is ``"unverified"``, any other (or none) is ``"fallback"``.
"""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import hfm_env  # noqa: F401  (registers the env)
from hfm_env.settings import TF_RANGE
from training.shield import INTERVENTIONS, NONFINITE, InterventionPenalty, SafetyShield

#: development seed (training.seeds)
SEED = 781_003


class _Scripted(gym.Env):
    """A stand-in for a shield: each step returns the reward and ``info["shield"]`` the test set."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def __init__(self, reward: float, intervention: str | None, shield: bool = True) -> None:
        self.reward, self.intervention, self.shield = reward, intervention, shield

    def reset(self, *, seed=None, options=None):
        return np.zeros(1, np.float32), {}

    def step(self, action):
        info = {"shield": {"intervention": self.intervention}} if self.shield else {}
        return np.zeros(1, np.float32), self.reward, False, False, info


@pytest.mark.parametrize("kind", [None, *INTERVENTIONS])
@pytest.mark.parametrize("penalty", [0.0, 0.25, 2.0])
def test_the_penalty_is_charged_exactly_on_a_replaced_action(kind, penalty):
    env = InterventionPenalty(_Scripted(reward=-1.5, intervention=kind), penalty)
    env.reset()
    _, reward, terminated, truncated, info = env.step(np.zeros(1, np.float32))
    expected = 0.0 if kind is None else penalty
    assert info["intervention_penalty"] == expected
    assert reward == -1.5 - expected and isinstance(reward, float)
    assert info["shield"]["intervention"] == kind and not terminated and not truncated


@pytest.mark.parametrize("bad", [-1e-9, -1.0, np.nan, np.inf, -np.inf])
def test_a_negative_or_non_finite_penalty_is_refused(bad):
    with pytest.raises(ValueError, match=r"penalty must be a finite number >= 0; got "):
        InterventionPenalty(_Scripted(0.0, None), bad)


def test_a_zero_penalty_is_allowed():
    assert InterventionPenalty(_Scripted(0.0, None), 0.0).penalty == 0.0


def test_the_penalty_names_the_missing_shield():
    env = InterventionPenalty(_Scripted(0.0, None, shield=False), 1.0)
    env.reset()
    message = r"^InterventionPenalty needs a SafetyShield below it \(no info\['shield'\]\)$"
    with pytest.raises(ValueError, match=message):
        env.step(np.zeros(1, np.float32))


def test_make_names_the_argument_it_sets_itself():
    with pytest.raises(ValueError, match=r"^SafetyShield\.make sets end='action' itself; got end in env_kwargs$"):
        SafetyShield.make(end="action")


class _Fallback:
    """A stand-in fallback: answers ``action`` and counts ``path`` (nothing when it is None)."""

    def __init__(self, action: np.ndarray, path: str | None) -> None:
        self.action, self.path = action, path
        self.paths: dict[str, int] = {"earlier-unverified": 3}  # a count from before: not this step's
        self.adopted: list = []

    def reset(self) -> None:
        pass

    def adopt(self, plan, elapsed=None) -> None:
        self.adopted.append((plan, elapsed))

    def predict(self, observation):
        if self.path is not None:
            self.paths[self.path] = self.paths.get(self.path, 0) + 1
        return self.action.copy(), None


@pytest.mark.parametrize(
    ("path", "kind"),
    [
        ("global-unverified", "unverified"),
        ("continue", "fallback"),
        ("unverified-global", "fallback"),
        (None, "fallback"),
    ],
)
def test_the_fallback_answer_is_classified_by_the_path_it_counted(path, kind):
    env = gym.make("hfm_env/HFM-v0", end="action", difficulty=1)
    answer = np.zeros(env.unwrapped.action_space.shape, np.float32)
    shield = SafetyShield(env, fallback=_Fallback(answer, path))
    shield.reset(seed=SEED)
    bad = np.zeros(shield.action_space.shape, np.float32)
    bad[0] = np.nan  # replaced by the fallback's answer, whatever the state
    _, _, _, _, info = shield.step(bad)
    assert info["shield"]["intervention"] == kind
    assert info["shield"][kind] == 1 and info["shield"][NONFINITE] == 1
    np.testing.assert_array_equal(shield.last_executed, answer)


def test_make_passes_the_env_arguments_on():
    shield = SafetyShield.make(difficulty=2, trajectory="spline")
    u = shield.env.unwrapped
    assert u.difficulty == 2 and u.trajectory == "spline" and u.end == "action"
    assert shield.planner.family.name == u.family.name != "quintic"  # the planner plans in the env's family


def test_only_a_motion_the_action_carries_verifies():
    """``verified`` needs both: a valid request and parameters the action carries unclipped. A motion
    the verifier accepts (for a request allowing a longer tf) is refused when its tf lies beyond the
    action's range (the env would clip it and run another motion); nothing verifies without a request."""
    shield = SafetyShield.make(difficulty=1)
    obs, _ = shield.reset(seed=SEED)
    u = shield.env.unwrapped
    a, _ = shield.fallback.predict(obs)  # the reference policy's verified answer (env action, end included)
    params, end = u.to_params(a), u.to_end(a)
    pb = shield.request(end)
    assert pb is not None and shield.verified(pb, params)
    longer = params.copy()
    longer[-1] = TF_RANGE[1] + 0.05  # slower, still a motion the verifier accepts, but not an action's
    roomy = dataclasses.replace(pb, t_max=TF_RANGE[1] + 0.1)
    assert shield.planner.verify(roomy, shield.planner.family.from_params(longer)).feasible
    assert not u.carries(longer)
    assert not shield.verified(roomy, longer)
    assert not shield.verified(None, params)


def test_a_shield_re_created_from_its_spec_acts_like_the_original():
    """``gym.make(shield.spec)`` builds the shield again (RecordConstructorArgs): the same agent end."""
    shield = SafetyShield.make(difficulty=1)
    again = gym.make(shield.spec)
    assert isinstance(again, SafetyShield)
    assert again.agent_end == shield.agent_end == "target"
    assert again.action_space.shape == shield.action_space.shape != shield.env.unwrapped.action_space.shape


def test_a_bad_agent_end_is_named():
    with pytest.raises(ValueError, match=r"^agent_end must be None or 'target'; got 'action'$"):
        SafetyShield(gym.make("hfm_env/HFM-v0", end="action"), agent_end="action")


def test_the_request_carries_the_envs_settings_and_accepts_an_overrun():
    """The request is the env's (its beta and alpha, tf <= TF_RANGE[1]); a joint faster than its limit
    at the start still makes a request (``overrun``: the motion must bring it back), not none."""
    env = gym.make("hfm_env/HFM-v0", end="action", beta=0.8, alpha=3.0, difficulty=1)
    answer = np.zeros(env.unwrapped.action_space.shape, np.float32)
    shield = SafetyShield(env, fallback=_Fallback(answer, None))  # the reference policy is built for beta 0.5
    shield.reset(seed=SEED)
    u = shield.env.unwrapped
    end = u.to_end(np.zeros(u.action_space.shape, np.float32))
    pb = shield.request(end)
    assert (pb.beta, pb.alpha, pb.t_max, pb.overrun) == (0.8, 3.0, TF_RANGE[1], True)
    np.testing.assert_array_equal(pb.q0, u.data.qpos[:3])
    qd_max = shield.planner.params.qd_max
    u.data.qvel[0] = 1.2 * qd_max[0]  # the arm overran its speed limit
    pb = shield.request(end)
    assert pb is not None and pb.overrun and pb.qd0[0] == 1.2 * qd_max[0]


def test_the_agents_action_space_is_float32_and_a_target_agent_needs_a_free_end():
    shield = SafetyShield.make(difficulty=1)
    assert shield.action_space.dtype == np.float32 and shield.action_space.shape == (
        shield.env.unwrapped.family.n_vars,
    )
    message = r"^agent_end 'target' needs an env with end='action' \(the shield's way out\)$"
    with pytest.raises(ValueError, match=message):
        SafetyShield(gym.make("hfm_env/HFM-v0"), agent_end="target")


def test_the_agents_own_end_is_kept_without_agent_end():
    """Without ``agent_end`` an action of an ``end="action"`` env keeps its own end: a motion that
    holds the start (C = 0, end = the start, far from IK(pc)) verifies and runs unchanged."""
    shield = SafetyShield(gym.make("hfm_env/HFM-v0", end="action", difficulty=1))
    shield.reset(seed=SEED)
    u = shield.env.unwrapped
    q0 = u.data.qpos[:3].copy()
    hold = u.to_action(np.r_[np.zeros(6), 1.0], end=q0)
    assert np.abs(u.to_end(hold) - u.q_target).max() > 0.1  # not the paper's end
    executed, kind = shield.shielded(hold)
    assert kind is None
    np.testing.assert_array_equal(executed, hold)


def test_an_action_its_refinement_repairs_is_refined():
    """Shortened or stretched versions of a verified motion: where the action fails, the shield first
    tries the feasibility refinement of that action; some of these it repairs (``"refined"``), and
    each refined motion is one the action carries and the verifier accepts."""
    shield = SafetyShield(gym.make("hfm_env/HFM-v0", end="action", difficulty=1))
    obs, _ = shield.reset(seed=781_004)
    u = shield.env.unwrapped
    ref, _ = shield.fallback.predict(obs)
    params, end = u.to_params(ref), u.to_end(ref)
    pb = shield.request(end)
    kinds = []
    for factor in (0.8, 0.85, 0.9, 0.95, 2.0):
        p = params.copy()
        p[-1] = min(TF_RANGE[1], p[-1] * factor)
        executed, kind = shield.shielded(u.to_action(p, end=end))
        kinds.append(kind)
        if kind == "refined":
            assert shield.verified(pb, u.to_params(executed))
            np.testing.assert_allclose(u.to_end(executed), end, atol=1e-5)
    assert "refined" in kinds, kinds


def test_step_before_reset_names_reset():
    shield = SafetyShield.make(difficulty=1)
    with pytest.raises(RuntimeError, match=r"^call reset\(\) before step\(\)$"):
        shield.step(np.zeros(shield.action_space.shape, np.float32))


def test_the_counts_add_up_the_interventions_of_the_episode():
    """``info["shield"][kind]`` counts every step of the episode with that intervention, not the last one
    only: over steps of actions that fail (all-ones parameters, a motion far too fast), each count is the
    number of steps that reported its kind, and at least one kind happens twice."""
    shield = SafetyShield.make(difficulty=1)
    shield.reset(seed=SEED)
    seen = dict.fromkeys(INTERVENTIONS, 0)
    for _ in range(4):
        _, _, terminated, truncated, info = shield.step(np.ones(shield.action_space.shape, np.float32))
        kind = info["shield"]["intervention"]
        if kind is not None:
            seen[kind] += 1
        assert {k: info["shield"][k] for k in INTERVENTIONS} == seen
        assert not (terminated or truncated)
    assert max(seen.values()) >= 2, seen


def test_the_executed_plan_is_the_motion_the_env_runs():
    """After a step the shield keeps what it executed: the action as float32, and the motion as a plan
    whose coefficients start at the arm's state before the step and end at the action's end (rad),
    every coefficient finite (the fallback continues this plan)."""
    shield = SafetyShield(gym.make("hfm_env/HFM-v0", end="action", difficulty=1))
    obs, _ = shield.reset(seed=SEED)
    u = shield.env.unwrapped
    q0, qd0 = u.data.qpos[:3].copy(), u.data.qvel[:3].copy()
    action, _ = shield.fallback.predict(obs)
    shield.step(action)
    assert shield.last_executed.dtype == np.float32
    coeffs, params, t0, end = shield.executed_plan
    assert np.all(np.isfinite(coeffs)) and t0 == 0.0
    np.testing.assert_allclose(end, u.to_end(shield.last_executed), atol=1e-12)
    np.testing.assert_allclose(params, u.to_params(shield.last_executed), atol=1e-12)
    c = np.asarray(coeffs)  # the quintic's (J, 6): q(t) = sum_k c_k t^k
    tf = float(params[-1])
    np.testing.assert_allclose(c[:, 0], q0, atol=1e-12)
    np.testing.assert_allclose(c[:, 1], qd0, atol=1e-12)
    np.testing.assert_allclose(c @ tf ** np.arange(6), end, atol=1e-9)


def test_the_default_planner_and_fallback_are_the_documented_ones():
    """The default planner has the reference policy's settings in the env's family (SQP iteration limit
    ``ONLINE_MAX_ITER``, tf >= ``TF_RANGE[0]``), and the default fallback plans with that same planner."""
    from planners.reference import ONLINE_MAX_ITER

    shield = SafetyShield(gym.make("hfm_env/HFM-v0", end="action", trajectory="spline"))
    cfg = shield.planner.config
    assert (cfg.max_iter, cfg.tf_min, cfg.family) == (ONLINE_MAX_ITER, TF_RANGE[0], "spline")
    assert shield.fallback.planner is shield.planner


def test_a_fresh_shield_has_executed_nothing_and_passes_reset_options_on():
    shield = SafetyShield.make(difficulty=1)
    assert shield.last_executed is None and shield.executed_plan is None
    shield.reset(seed=SEED)
    assert shield.last_executed is None and shield.executed_plan is None
    with pytest.raises(ValueError, match="bogus"):  # the env checks its reset options: they reach it
        shield.reset(seed=SEED, options={"bogus": 1})


def test_the_request_uses_the_planners_model():
    """The request is built on the planner's robot parameters (a planner for another arm plans for that arm)."""
    from planners.optimal import OptimalPlanner
    from planners.problem import PlannerConfig

    base = gym.make("hfm_env/HFM-v0", end="action").unwrapped.params
    slower = dataclasses.replace(base, qd_max=0.8 * base.qd_max)
    planner = OptimalPlanner(params=slower, config=PlannerConfig(max_iter=20, tf_min=TF_RANGE[0]))
    env = gym.make("hfm_env/HFM-v0", end="action")
    answer = np.zeros(env.unwrapped.action_space.shape, np.float32)
    # a stand-in fallback: the reference policy's database is built for the env's own arm (and says so)
    shield = SafetyShield(env, planner=planner, fallback=_Fallback(answer, None))
    shield.reset(seed=SEED)
    u = shield.env.unwrapped
    pb = shield.request(u.to_end(np.zeros(u.action_space.shape, np.float32)))
    assert pb.params is slower


def test_the_refinement_starts_from_the_agents_action():
    """A failing action is refined from itself: the same coefficients, its tf moved into the action's range."""
    shield = SafetyShield(gym.make("hfm_env/HFM-v0", end="action", difficulty=1))
    obs, _ = shield.reset(seed=SEED)
    u = shield.env.unwrapped
    ref, _ = shield.fallback.predict(obs)
    params, end = u.to_params(ref), u.to_end(ref)
    fast = params.copy()
    fast[-1] = TF_RANGE[0]  # the shortest motion the action carries: far too fast for this request
    guesses = []
    refine = shield.planner.refine

    def spy(pb, guess, *args, **kwargs):
        guesses.append(np.array(guess, dtype=float))
        return refine(pb, guess, *args, **kwargs)

    shield.planner.refine = spy
    _, kind = shield.shielded(u.to_action(fast, end=end))
    assert kind is not None and guesses  # the first refinement is the shield's (the fallback may refine after)
    want = u.to_params(u.to_action(fast, end=end))  # the action's own parameters (float32 rounding)
    want[-1] = min(max(want[-1], TF_RANGE[0]), TF_RANGE[1])
    np.testing.assert_array_equal(guesses[0], want)


def test_actions_are_taken_as_float32_numbers_clipped_into_the_box():
    """The shield acts on what the env executes: float32 numbers in [-1, 1]; a (1, n) action is one action."""
    shield = SafetyShield(gym.make("hfm_env/HFM-v0", end="action", difficulty=1))
    obs, _ = shield.reset(seed=SEED)
    n = shield.action_space.shape[0]
    raw = np.linspace(-2.5, 2.5, n)
    got = shield._as_action(raw)
    assert got.dtype == np.float32
    np.testing.assert_array_equal(got, np.clip(raw, -1.0, 1.0).astype(np.float32))
    ref, _ = shield.fallback.predict(obs)
    wide = np.asarray(ref, dtype=np.float64) + 1e-9  # not float32 numbers
    executed, kind = shield.shielded(wide)
    assert kind is None and executed.dtype == np.float32
    np.testing.assert_array_equal(executed, wide.astype(np.float32))
    again, kind2 = shield.shielded(wide[None])
    assert kind2 is None
    np.testing.assert_array_equal(again, executed)
