"""A safety shield for HFM-v0: every action passes through the planner's verifier first.

:class:`SafetyShield` wraps ``hfm_env/HFM-v0`` (either trajectory family, either end mode).
Before each step it builds the motion the action commands, from the arm's true state (not
clipped: the state the env builds the motion from) to the action's end (IK(pc), or the
action's own end with ``end="action"``), and checks it in continuous time against every
limit: joint range, speed, acceleration, torque, ISO tip speed, |qdd(tf)| <= a_s, tf <= 3 s
and the keep-out of SP (unless the button already is in SP), with the verifier of
:class:`planners.optimal.OptimalPlanner`. A joint faster than its limit at the start (the arm
overran it) makes a request with ``overrun=True``: only a motion that brings that joint's speed
straight back within the limit verifies (:mod:`planners.verify`); a joint outside its range makes
no valid request (no action verifies; the fallback's answer is then ``unverified``). Then:

* the motion verifies: the action is executed unchanged;
* it does not: the feasibility refinement of that same action (one local solve from it,
  objective removed, paper Eq. 27), executed when it verifies and the action carries it
  (``refined``);
* else the reference policy's answer for the observation (:class:`planners.reference.ReferencePolicy`,
  which tries refinements, the global solve, continuations and slow motions, each verified)
  (``fallback``). If even that is unverified, the step counts as ``unverified``.

The shield keeps the motion it executed last (whoever proposed it) and hands it to the
fallback as the plan in progress, so the fallback can continue it. A way out then always exists
when the env lets the action carry the motion's end: ``SafetyShield.make`` (what
``hfm rollout --shield`` and ``hfm train-rl --shield`` use) wraps ``HFM-v0(end="action")`` and
shows the agent the paper's action (``agent_end="target"``: the agent's motions end at IK(pc), as
in the default env), while the fallback may continue the executed verified motion to its own end
when the target has just moved (the reference policy's ``continue`` stage). With the default env
(``end="target"``) every executable motion ends at the new IK(pc), and after a target move none
may pass the verifier: the step is then ``unverified``.

A non-finite action (NaN or infinity in any entry) is replaced like any unsafe one, by the
fallback's answer (there is nothing to refine); ``info["shield"]["nonfinite"]`` counts such
actions in the episode. An action of the wrong length, or not numbers, raises ``ValueError``
naming the shield's action space.

``info["shield"]`` holds the step's intervention (``None``, ``"refined"``, ``"fallback"`` or
``"unverified"``), the episode's counts of each so far and ``nonfinite``. The shield is a ``gymnasium.Wrapper``, so
stable-baselines3 trains through it like through the env; its work is the planner's, about
0.3 ms a step when the action verifies and a few ms when it refines.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from hfm_env.model import TIP_SITE
from hfm_env.settings import TF_RANGE
from planners.optimal import OptimalPlanner
from planners.problem import PlannerConfig, Problem
from planners.reference import ONLINE_MAX_ITER, ReferencePolicy

#: the interventions, in the order they are tried
INTERVENTIONS = ("refined", "fallback", "unverified")
#: the ``info["shield"]`` key counting the episode's non-finite actions (each replaced by the fallback's)
NONFINITE = "nonfinite"


class SafetyShield(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Verify every action of an HFM-v0 env; replace one that fails by a verified motion.

    Parameters
    ----------
    env : gymnasium.Env
        ``hfm_env/HFM-v0`` (possibly wrapped).
    planner : OptimalPlanner, optional
        Its verifier and refinement; default the reference policy's settings in the env's
        family (SQP iteration limit 20, tf >= 0.1 s).
    fallback : ReferencePolicy, optional
        The verified fallback; default a reference policy on the same env and planner.
    """

    def __init__(
        self, env: gym.Env, planner: OptimalPlanner | None = None, fallback: Any = None, agent_end: str | None = None
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, agent_end=agent_end)  # a re-created shield: default planner
        gym.Wrapper.__init__(self, env)
        u = env.unwrapped
        #: the env's action map, observation layout and settings (``HFMEnv.task``)
        self.task = task = u.task
        self._map = task.action_map
        if agent_end not in (None, "target"):
            raise ValueError(f"agent_end must be None or 'target'; got {agent_end!r}")
        if agent_end == "target":
            if self._map.end != "action":
                raise ValueError("agent_end 'target' needs an env with end='action' (the shield's way out)")
            # the agent sees the family's parameters only; its motions end at IK(pc)
            self.action_space = gym.spaces.Box(-1.0, 1.0, (self._map.family.n_vars,), np.float32)
        self.agent_end = agent_end
        self.planner = planner or OptimalPlanner(
            config=PlannerConfig(max_iter=ONLINE_MAX_ITER, tf_min=TF_RANGE[0], family=task.trajectory)
        )
        self.fallback = fallback or ReferencePolicy(task, planner=self.planner)
        self.counts = dict.fromkeys(INTERVENTIONS, 0)
        self.nonfinite = 0  # the episode's non-finite actions
        self._obs: np.ndarray | None = None
        self._tip_site = u.model.site(TIP_SITE).id
        #: the action the last step executed (float32, in [-1, 1]; the env's action, end included)
        self.last_executed: np.ndarray | None = None
        #: the motion the last step executed, as a reference-policy plan: (the family's plan
        #: coefficients, parameters, start time (s), end (rad))
        self.executed_plan: tuple | None = None

    @classmethod
    def make(cls, **env_kwargs: Any) -> SafetyShield:
        """A shield over ``gym.make("hfm_env/HFM-v0", end="action", **env_kwargs)`` whose agent acts
        with the paper's action (``agent_end="target"``): the shield always has a verified way out
        (the executed motion's continuation) to fall back on."""
        if "end" in env_kwargs:
            raise ValueError("SafetyShield.make sets end='action' itself; got end in env_kwargs")
        return cls(gym.make("hfm_env/HFM-v0", end="action", **env_kwargs), agent_end="target")

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        obs, info = self.env.reset(seed=seed, options=options)
        self._obs = obs
        self.fallback.reset()
        self.executed_plan = None
        self.counts = dict.fromkeys(INTERVENTIONS, 0)
        self.nonfinite = 0
        info["shield"] = {"intervention": None, **self.counts, NONFINITE: 0}
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        finite = self._finite(action)
        executed, kind = self.shielded(action)
        if not finite:
            self.nonfinite += 1
        self.last_executed = np.asarray(executed, dtype=np.float32)
        self.executed_plan = self._plan_of(self.last_executed)
        obs, reward, terminated, truncated, info = self.env.step(executed)
        self._obs = obs
        if kind is not None:
            self.counts[kind] += 1
        info["shield"] = {"intervention": kind, **self.counts, NONFINITE: self.nonfinite}
        return obs, reward, terminated, truncated, info

    # ------------------------------------------------------------------ the check
    def request(self, end: np.ndarray) -> Problem | None:
        """The request the commanded motion must satisfy: from the arm's true state (not clipped)
        to ``end`` (rad), tf <= ``TF_RANGE[1]``, the env's beta and alpha, the keep-out unless the
        button is already in SP, a start speed above the limit accepted (``overrun``: the motion
        must bring it back at once); None when the state is not a valid request (a joint outside
        its range, a tip faster than the ISO limit)."""
        u = self.env.unwrapped
        prm = self.planner.params
        q, qd = u.data.qpos[:3].copy(), u.data.qvel[:3].copy()
        tip = u.data.site_xpos[self._tip_site]
        try:
            return Problem.make(
                q,
                end,
                qd0=qd,
                beta=self.task.beta,
                alpha=self.task.alpha,
                t_max=TF_RANGE[1],
                params=prm,
                keep_out=not bool(prm.panel.in_prohibited(tip)),
                overrun=True,
            )
        except ValueError:
            return None

    def verified(self, pb: Problem | None, params: np.ndarray) -> bool:
        """Whether the action carries ``params`` unclipped and their motion passes the verifier."""
        if pb is None or not self._map.carries(params):
            return False
        return bool(self.planner.verify(pb, self.planner.family.from_params(params)).feasible)

    def shielded(self, action: Any) -> tuple[np.ndarray, str | None]:
        """The env's action to execute for ``action`` and the intervention (None: unchanged).

        With ``agent_end="target"`` an action of the family's parameters only ends at IK(pc)
        (a full env action, end included, is taken as it is: the reference policy's). A
        non-finite action is replaced by the fallback's answer.

        Raises
        ------
        ValueError
            The action is not numbers, or not as many as the shield's action space holds.
        """
        amap, target = self._map, self.env.unwrapped.q_target
        a = self._as_action(action)
        if not np.all(np.isfinite(a)):
            return self._fall_back()
        if self.agent_end == "target" and a.shape == self.action_space.shape:
            a = amap.to_action(amap.to_params(a), target)  # the paper's action: the motion ends at IK(pc)
        params, end = amap.to_params(a), amap.to_end(a, target)
        pb = self.request(end)
        if self.verified(pb, params):
            return a, None
        if pb is not None:
            guess = params.copy()
            guess[-1] = min(max(guess[-1], TF_RANGE[0]), TF_RANGE[1])
            res = self.planner.refine(pb, guess, mode="feasibility")
            if res.feasible and self.verified(pb, res.params):
                return self._action(res.params, end), "refined"
        return self._fall_back()

    def _fall_back(self) -> tuple[np.ndarray, str]:
        """The fallback's answer for the last observation, with the executed motion handed over:
        (action, ``"fallback"``, or ``"unverified"`` when even it found no verified motion)."""
        paths = dict(self.fallback.paths)
        self._hand_over()
        fb, _ = self.fallback.predict(self._obs)
        path = next((k for k, v in self.fallback.paths.items() if v != paths.get(k, 0)), "")
        return np.asarray(fb), "unverified" if path.endswith("-unverified") else "fallback"

    def _as_action(self, action: Any) -> np.ndarray:
        """``action`` as float32 numbers clipped into [-1, 1] (NaN kept), of the shield's action
        space's length (or, with ``agent_end="target"``, of the env's, end included).

        Raises
        ------
        ValueError
            Not numbers, or another length; the message names the shield's action space.
        """
        shapes = {self.action_space.shape, self.env.unwrapped.action_space.shape}
        n = self.action_space.shape[0]
        try:
            a = np.asarray(action, dtype=float).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"action must be {n} numbers in [-1, 1] (the shield's action space); got {action!r}"
            ) from exc
        if a.shape not in shapes:
            raise ValueError(
                f"action must be {n} numbers in [-1, 1] (the shield's action space); got {a.size}: {action!r}"
            )
        return np.clip(a, -1.0, 1.0).astype(np.float32)

    @staticmethod
    def _finite(action: Any) -> bool:
        """Whether ``action`` holds only finite numbers (False also for what is not numbers)."""
        try:
            return bool(np.all(np.isfinite(np.asarray(action, dtype=float))))
        except (TypeError, ValueError):
            return False

    def _plan_of(self, action: np.ndarray) -> tuple | None:
        """The motion ``action`` commands from the arm's state now, as a reference-policy plan."""
        u = self.env.unwrapped
        fam = self.planner.family
        try:
            params, end = self._map.to_params(action), self._map.to_end(action, u.q_target)
            traj = fam.trajectory(fam.from_params(params), u.data.qpos[:3].copy(), u.data.qvel[:3].copy(), end)
        except ValueError:
            return None
        return fam.plan_coeffs(traj), params, self._elapsed(), np.asarray(end, dtype=float).copy()

    def _elapsed(self) -> float:
        """The episode time (s) of the last observation, as the reference policy reads it."""
        return float(np.asarray(self._obs)[self.task.layout["elapsed"]][0])

    def _hand_over(self) -> None:
        """Give the fallback the executed motion as its plan in progress (it may not have proposed it).

        The shield resets the fallback with each episode, so the fallback's own episode detection
        (an observation older than its last one) is set not to fire.
        """
        if self.executed_plan is not None and self._obs is not None:
            self.fallback.adopt(self.executed_plan, self._elapsed())

    def _action(self, params: np.ndarray, end: np.ndarray) -> np.ndarray:
        return self._map.to_action(params, end)


class InterventionPenalty(gym.Wrapper):
    """Subtract ``penalty`` from the reward of each step whose action a :class:`SafetyShield` below replaced.

    Training through the shield alone, an agent never learns that its action was not the one
    executed; with this wrapper (``hfm train-rl --shield --intervention-penalty P``) every
    intervention (``refined``, ``fallback`` or ``unverified``) costs it ``P``. ``info["shield"]``
    is the shield's, and ``info["intervention_penalty"]`` the step's penalty (0 or ``P``).

    Parameters
    ----------
    env : gymnasium.Env
        A :class:`SafetyShield` (possibly wrapped): its steps' ``info`` holds ``"shield"``.
    penalty : float
        The penalty per intervention (>= 0; the env's terminal reward is +-50).
    """

    def __init__(self, env: gym.Env, penalty: float) -> None:
        super().__init__(env)
        if not (np.isfinite(penalty) and penalty >= 0.0):
            raise ValueError(f"penalty must be a finite number >= 0; got {penalty!r}")
        self.penalty = float(penalty)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        if "shield" not in info:
            raise ValueError("InterventionPenalty needs a SafetyShield below it (no info['shield'])")
        p = self.penalty if info["shield"]["intervention"] is not None else 0.0
        info["intervention_penalty"] = p
        return obs, float(reward) - p, terminated, truncated, info
