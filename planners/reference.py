"""The reference policy of HFM-v0: database regression + refinement, re-planned every period.

Each period it reads the arm state and the tracker's prediction from the
observation and warm-starts from the better of (a) the previous plan shifted in
time (a quintic shifted in time is again a quintic with the same end
conditions) and (b) the predictor's guess (database regression or neural
network); "better" is judged by the NLP itself: the smaller constraint violation on
its grid, then the smaller objective F (ties keep the shifted plan). It
refines with the current qdot0 and t_max = predicted time to contact - Ts -
``TIME_MARGIN``, verifies, asks for the earliest verified arrival when the
deadline cannot be met, and falls back to the global solve (first period), then
to the previous plan or a slow motion, verified when possible. It has
stable-baselines3's ``predict`` signature and records its planning latency.

Each period is a small state machine: :meth:`ReferencePolicy._read` turns the
observation into a :class:`PeriodInput`, :meth:`ReferencePolicy._next_phase` moves
the :class:`Phase` (APPROACH or SETTLED), :meth:`ReferencePolicy._request` builds the
:class:`Request` of that phase, and the stages ``_stage_refine``,
``_stage_refine_late``, ``_stage_global`` and ``_stage_keep`` are tried in that order
until one answers. Only the driver, ``begin`` and ``finish``, changes state: the phase, the
stored plan, ``last_problem`` and the count of the answering stage in ``paths``.
"""

from __future__ import annotations

import enum
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from hfm_env.core import TaskView
from hfm_env.kinematics import tip_velocity
from hfm_env.settings import REST_SPEED, TF_MIN, TF_RANGE, TIME_MARGIN, replan_t_max
from planners.nlp import RawSolution
from planners.online import OnlinePlanner
from planners.optimal import OptimalPlanner
from planners.problem import PlannerConfig, Problem, min_time_bound


#: SQP iteration limit on-line: converging refinements need at most 18 (measured over 3,400
#: solves), while a hopeless deadline would otherwise burn 60 iterations (~15 ms)
ONLINE_MAX_ITER = 20
#: durations (s) of the slow fallback motions, tried in turn
SLOW_DURATIONS = (0.5, 1.0, 2.0, TF_RANGE[1])
#: time stretches tried for a verified plan whose c3 the action cannot carry
STRETCH = (1.3, 1.7)
#: starts of the global fallback solve
RESCUE_STARTS = 4
#: once the button is this close to the predicted contact point (m) at the end of a
#: motion (and until it is twice as far) ...
SETTLE_RADIUS = 0.005
#: ... corrections aim at the least power with this receding horizon (s)
SETTLE_TIME = 0.3
#: tip speed (m/s) below which the button counts as at rest (HFM-v0's success threshold)
SETTLE_SPEED = REST_SPEED

#: a stored plan: (the family's plan coefficients, its parameters, start time (s), end configuration (rad))
Plan = tuple[np.ndarray, np.ndarray, float, np.ndarray]


class Phase(enum.Enum):
    """The policy's mode between periods (see :meth:`ReferencePolicy._next_phase`)."""

    #: moving to the predicted contact point: arrive within the deadline, the env's beta
    APPROACH = "approach"
    #: arrived: follow the predicted point with the least power, receding horizon ``SETTLE_TIME``
    SETTLED = "settled"


@dataclass(frozen=True, eq=False)
class PeriodInput:
    """What one period's observation says (:meth:`ReferencePolicy._read`).

    Attributes
    ----------
    elapsed : float
        Episode time (s).
    q, qd : numpy.ndarray, shape (3,)
        Joint angles (rad) and speeds (rad/s) as measured, not clipped: the state the env's next
        motion starts from (a speed above its limit is planned from as it is, ``Problem.overrun``).
    qc : numpy.ndarray, shape (3,)
        Joint angles of the predicted contact point (rad).
    ttc : float
        Predicted time to contact tc - t (s).
    t_max : float
        The deadline ``replan_t_max(ttc, Ts)`` (s).
    plan : tuple or None
        The stored plan (coefficients, C, start time in s), None when there is none.
    shifted : numpy.ndarray, shape (7,), or None
        The stored plan from now on, as the paper's C (None when it has ended).
    dist : float
        Distance from the button to the predicted contact point (m).
    at_rest : bool
        Tip speed below ``SETTLE_SPEED`` (m/s).
    keep_out : bool
        Whether the request keeps the button out of SP (False when it is already inside).
    """

    elapsed: float
    q: np.ndarray
    qd: np.ndarray
    qc: np.ndarray
    ttc: float
    t_max: float
    plan: Plan | None
    shifted: np.ndarray | None
    dist: float
    at_rest: bool
    keep_out: bool


@dataclass(frozen=True, eq=False)
class Request:
    """The period's requests in its phase (:meth:`ReferencePolicy._request`).

    Attributes
    ----------
    inp : PeriodInput
        The reading they come from.
    phase : Phase
        This period's phase.
    t_max : float
        Motion-time bound of the first request (s): the deadline, or ``SETTLE_TIME`` when settled.
    beta : float
        Time/power weight of the first request (0 when settled).
    problem : Problem or None
        The first (deadline) request; None when the state is not a valid request.
    late : Problem or None
        The same with tf up to ``TF_RANGE[1]`` and beta = 1 (earliest arrival) or 0 (settled).
    guess : numpy.ndarray, shape (7,), or None
        The warm start: the better of the shifted plan and the predictor's guess.
    reachable : bool
        Whether the deadline is worth refining (not below the bang-bang bound, no late plan running).
    """

    inp: PeriodInput
    phase: Phase
    t_max: float
    beta: float
    problem: Problem | None
    late: Problem | None
    guess: np.ndarray | None
    reachable: bool


@dataclass(frozen=True, eq=False)
class Answer:
    """A stage's answer.

    Attributes
    ----------
    params : numpy.ndarray, shape (7,)
        The paper's C to execute.
    plan : tuple or None
        The plan to store from now on (coefficients, C, start time in s); None forgets it.
    result : PlanResult or None
        The verified result it comes from (None for a kept plan or a slow motion).
    end : numpy.ndarray or None
        Where the motion ends (rad), for an env with ``end="action"``; None: the env's IK(pc).
    """

    params: np.ndarray
    plan: Plan | None
    result: Any = None
    end: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class Pending:
    """A period between :meth:`ReferencePolicy.begin` and :meth:`ReferencePolicy.finish`.

    Attributes
    ----------
    inp : PeriodInput
        The period's reading.
    phase : Phase
        The period's phase.
    problem : Problem or None
        The deadline request (None: the state is not a valid request).
    query : dict or None
        The predictor's keyword arguments for it (``q0``, ``qc``, ``qd0``, ``t_max``, ``beta``).
    """

    inp: PeriodInput
    phase: Phase
    problem: Problem | None
    query: dict[str, Any] | None


class SB3Predict:
    """stable-baselines3's ``predict`` over a policy's ``_act(observation, episode_start)``."""

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """The action(s) for ``observation``, and ``state`` passed through (the policy is deterministic)."""
        return self._act(observation, episode_start), state

    def _act(self, observation: np.ndarray, episode_start: Any) -> np.ndarray:
        raise NotImplementedError


class ReferencePolicy(SB3Predict):
    """Optimization + CMR policy for ``hfm_env/HFM-v0``.

    Parameters
    ----------
    task : hfm_env.core.TaskView
        What the policy needs of the env (``env.unwrapped.task``): the action map, the observation
        layout and the task's beta, alpha, period and t_s. :meth:`for_env` takes an env.
    db : str or pathlib.Path, optional
        Database file (default: the shipped 100 x 25).
    method : {"knn", "k0kc", "lwr"}
        Regression method of the first plan.
    refine : {"feasibility", "full"}
        Refinement each period (``"full"``: warm-started full objective).
    predictor : optional
        A fitted predictor with ``predict(q0, qc, qd0=, t_max=, beta=)`` (CMR or
        :class:`planners.predictors.neural.NeuralPredictor`); default: ``method`` fitted on ``db``.
    planner : OptimalPlanner, optional
        Planner (default: the shipped model with ``max_iter = ONLINE_MAX_ITER`` and
        ``tf_min`` the action's shortest duration). Plans the action cannot carry
        unclipped are not used.
    servo_margin : float
        The default planner's :attr:`planners.problem.PlannerConfig.servo_margin` (room under qdd_max
        for the servo's overshoot; default 0, the model's limit).
    **kwargs
        ``k``, ``k0``, ``kc``, ``lam`` of the regression.

    Raises
    ------
    ValueError
        The env's beta or alpha is not the one the predictor's database was built for.
    """

    def __init__(
        self,
        task: TaskView,
        db: Any = None,
        method: str = "knn",
        refine: str = "full",
        planner: OptimalPlanner | None = None,
        predictor: Any = None,
        servo_margin: float = 0.0,
        **kwargs: Any,
    ) -> None:
        if refine not in ("feasibility", "full"):
            raise ValueError(f"refine must be one of ['feasibility', 'full']; got {refine!r}")
        if not isinstance(task, TaskView):
            raise TypeError(f"task must be an HFM-v0 env's TaskView (env.unwrapped.task); got {task!r}")
        self.task = task
        self._map, self._layout = task.action_map, task.layout
        # plans must fit the action: tf in TF_RANGE (the NLP's own lower bound is 0.05 s), in the env's family
        config = PlannerConfig(
            max_iter=ONLINE_MAX_ITER, tf_min=TF_RANGE[0], family=task.trajectory, servo_margin=servo_margin
        )
        self.planner = planner or OptimalPlanner(config=config)
        #: the same planner with the full SQP iteration limit, for the global fallback
        full = self.planner.config.replace(max_iter=PlannerConfig().max_iter)
        self.rescue = OptimalPlanner(self.planner.params, full)
        if predictor is None:
            self.online = OnlinePlanner.from_database(db, method=method, refine=refine, planner=self.planner, **kwargs)
        else:
            self.online = OnlinePlanner(predictor, refine=refine, planner=self.planner)
        if self.online.domain is not None:  # the env's objective must be the database's
            self.online.domain.check_objective(task.beta, task.alpha)
        #: the period's first (deadline) request, for logs and datasets
        self.last_problem: Problem | None = None
        self.mode = refine  # "full" (warm-started full objective) or "feasibility"
        self.t_s = task.t_s
        #: whether the env's action carries the motion's end (``HFMEnv(end="action")``)
        self._free_end = self._map.end == "action"
        self.latencies: list[float] = []
        self.paths: dict[str, int] = {}
        self.reset()

    @classmethod
    def for_env(cls, env: Any, **kwargs: Any) -> ReferencePolicy:
        """The policy for an HFM-v0 env (wrapped or not): ``ReferencePolicy(env.unwrapped.task, **kwargs)``."""
        return cls(env.unwrapped.task, **kwargs)

    def reset(self) -> None:
        """Forget the previous plan (call at the start of each episode)."""
        self._plan: Plan | None = None  # (the family's plan_coeffs, C, t_start, end)
        self._end: np.ndarray | None = None  # where the period's motion ends (None: the env's IK(pc))
        self._last_elapsed = np.inf
        self._phase = Phase.APPROACH

    def adopt(self, plan: Plan | None, elapsed: float | None = None) -> None:
        """Take ``plan`` as the plan in progress: a motion that was executed although this policy did
        not propose it (a safety shield's, a learner's). Its stages then continue it or warm-start
        from it. With ``elapsed`` (s), an observation at that time is not taken for a new episode.

        Parameters
        ----------
        plan : tuple or None
            (the family's plan coefficients, parameters, start time (s), end (rad)), as the policy
            stores its own plans; None forgets the plan.
        elapsed : float, optional
            Episode time of the next observation (s).
        """
        self._plan = plan
        if elapsed is not None:
            self._last_elapsed = min(self._last_elapsed, float(elapsed))

    @property
    def _settled(self) -> bool:
        """Whether the policy is in :attr:`Phase.SETTLED`."""
        return self._phase is Phase.SETTLED

    def _act(self, observation: np.ndarray, episode_start: Any) -> np.ndarray:
        """:meth:`predict`'s action for one observation (its planning latency recorded)."""
        t0 = time.perf_counter()
        pending = self.begin(observation, episode_start)
        predicted = None if pending.query is None else self.online.predictor.predict(**pending.query)
        action = self.finish(pending, predicted)
        self.latencies.append(1e3 * (time.perf_counter() - t0))
        return action

    # ------------------------------------------------------------------ the driver
    def begin(self, observation: np.ndarray, episode_start: Any = None) -> Pending:
        """The first half of :meth:`predict`: read the observation, update the phase, build the
        deadline request, and say what to ask the predictor (``Pending.query``, the keyword
        arguments of its ``predict``; None when the state is not a valid request).
        :class:`planners.batch_reference.BatchReferencePolicy` asks for many policies' queries in
        one batched call between :meth:`begin` and :meth:`finish`.

        Parameters
        ----------
        observation : numpy.ndarray
            The env's observation.
        episode_start : array_like, optional
            True at an episode's first observation (then the policy resets; so it does when the
            observation's elapsed time goes back).

        Returns
        -------
        Pending
        """
        st = self._layout
        obs = np.asarray(observation, dtype=float)
        elapsed = float(obs[st["elapsed"]][0])
        if elapsed < self._last_elapsed or (episode_start is not None and np.any(episode_start)):
            self.reset()
        self._last_elapsed = elapsed
        inp = self._read(obs, st, elapsed)
        self._phase = self._next_phase(self._phase, inp)
        pb = self._deadline_problem(inp, self._phase)
        return Pending(inp, self._phase, pb, None if pb is None else pb.query())

    def finish(self, pending: Pending, predicted: Any) -> np.ndarray:
        """The second half of :meth:`predict`: the period's action, given the predictor's answer to
        ``pending.query`` (None when the query is None).

        With :meth:`begin` (which updates the phase), the only place that changes the policy's
        planning state: ``last_problem``, the stored plan and the count of the answering stage
        in ``paths`` (the action-range repairs of :meth:`_executable` count their own sub-paths).

        Parameters
        ----------
        pending : Pending
            :meth:`begin`'s result for this period.
        predicted : array_like or None
            The predictor's parameters for ``pending.query``.

        Returns
        -------
        numpy.ndarray
            The action.
        """
        req = self._request(pending, predicted)
        self.last_problem = req.problem
        answer, path = self._first_answer(req)
        self.paths[path] = self.paths.get(path, 0) + 1
        self._plan, self._end = answer.plan, answer.end
        end = pending.inp.qc if self._end is None else self._end  # no end of its own: IK(pc), as observed
        return self._map.to_action(answer.params, end)

    def _first_answer(self, req: Request) -> tuple[Answer, str]:
        """The first stage's answer that is a verified executable plan, else :meth:`_stage_keep`'s.

        Stages, in order: :meth:`_stage_refine`, :meth:`_stage_refine_late`,
        :meth:`_stage_global`, :meth:`_stage_continue`; each returns ``(answer or None, path name)``.
        """
        for stage in (self._stage_refine, self._stage_refine_late, self._stage_global, self._stage_continue):
            answer, path = stage(req)
            if answer is not None:
                return answer, path
        return self._stage_keep(req)

    # ------------------------------------------------------------------ inputs and phase
    def _read(self, obs: np.ndarray, st: dict[str, slice], elapsed: float) -> PeriodInput:
        """What the observation says this period (changes nothing).

        Joint angles and speeds are the measured ones, not clipped to the limits: the env builds
        the period's motion from the arm's true state, so the policy verifies the motion from
        that same state (the observation's float32 rounding, 6e-8 relative, is the only
        difference). A speed above its limit gets a request with ``overrun=True`` (the verified
        motion brings the joint back at once); an angle outside the joint range is no valid request
        (the period's path is then ``invalid-state``). The deadline is
        :func:`hfm_env.settings.replan_t_max` of the predicted time to contact.

        Parameters
        ----------
        obs : numpy.ndarray
            The observation (float64).
        st : dict of str to slice
            The env's observation layout.
        elapsed : float
            Episode time of the observation (s).

        Returns
        -------
        PeriodInput
        """
        prm = self.planner.params
        q, qd = obs[st["q"]].astype(float), obs[st["qd"]].astype(float)
        ttc = float(obs[st["time_to_contact"]][0])
        return PeriodInput(
            elapsed=elapsed,
            q=q,
            qd=qd,
            qc=obs[st["q_target"]].astype(float),
            ttc=ttc,
            t_max=replan_t_max(ttc, self.t_s),
            plan=self._plan,
            shifted=self._shifted(elapsed),
            dist=float(np.linalg.norm(obs[st["tip"]] - obs[st["pc"]])),
            at_rest=float(np.linalg.norm(tip_velocity(q, qd, prm))) < SETTLE_SPEED,
            # keep the button out of the user's area SP, unless it is already there (then the
            # constraint cannot hold at the start; the plan brings it back to the panel). SP is the
            # env's and the verifier's one definition (PanelArea.in_prohibited): a test "d <= 0" here
            # dropped the constraint as soon as the button touched the plane (seed 200014)
            keep_out=not bool(prm.panel.in_prohibited(obs[st["tip"]])),
        )

    def _next_phase(self, phase: Phase, inp: PeriodInput) -> Phase:
        """The phase after this period's reading (the settle / unsettle rule; changes nothing).

        SETTLED when the arrival deadline tc - Ts - ``TIME_MARGIN`` is within ``SETTLE_TIME``
        with the button at rest and within 2 ``SETTLE_RADIUS`` of the predicted point (a
        deadline clipped to 0.1 s would make each small update of the prediction a fast
        correction, 0.07-0.09 m/s at contact, measured; a button still moving fast would
        overshoot with a slow plan), or when it is within ``SETTLE_RADIUS`` with no plan
        running for two more periods; APPROACH when it is beyond 2 ``SETTLE_RADIUS`` (the
        target moved away: a switch); else unchanged (hysteresis).

        Parameters
        ----------
        phase : Phase
            The phase of the previous period.
        inp : PeriodInput
            This period's reading.

        Returns
        -------
        Phase
        """
        ending = inp.ttc - self.t_s - TIME_MARGIN < SETTLE_TIME and inp.dist < 2 * SETTLE_RADIUS and inp.at_rest
        arrived = inp.dist < SETTLE_RADIUS and (inp.shifted is None or inp.shifted[-1] < 2 * self.task.period)
        if ending or arrived:
            return Phase.SETTLED  # the motion to the contact point is over
        if inp.dist > 2 * SETTLE_RADIUS:
            return Phase.APPROACH  # the target moved away (a switch)
        return phase

    def _deadline_problem(self, inp: PeriodInput, phase: Phase) -> Problem | None:
        """The period's deadline request in ``phase`` (None when the state is not a valid request).

        APPROACH asks for arrival within the deadline with the env's beta; SETTLED follows
        the predicted point (it only moves by millimetres as the tracker converges) gently,
        with the least power and a receding horizon of ``SETTLE_TIME``, so that the button
        is at rest at contact.
        """
        t_max, beta = (SETTLE_TIME, 0.0) if phase is Phase.SETTLED else (inp.t_max, self.task.beta)
        return self._problem(inp, inp.qc, beta, t_max)

    def _problem(self, inp: PeriodInput, qc: np.ndarray, beta: float, t_max: float) -> Problem | None:
        """The request from the measured state to ``qc`` (speeds above their limits accepted), None when invalid."""
        try:
            return Problem.make(
                inp.q, qc, inp.qd, beta, self.task.alpha, t_max, self.planner.params, inp.keep_out, overrun=True
            )
        except ValueError:
            return None

    def _request(self, pending: Pending, predicted: Any) -> Request:
        """The period's requests, the warm start and whether the deadline is reachable.

        The late request (tf up to ``TF_RANGE[1]``) asks for the earliest arrival (APPROACH) or
        the least power (SETTLED). The warm start is the better of the stored plan's
        continuation and ``predicted``, the predictor's answer to the deadline request.

        Parameters
        ----------
        pending : Pending
            :meth:`begin`'s reading, phase and deadline request.
        predicted : array_like or None
            The predictor's parameters for the deadline request.

        Returns
        -------
        Request
            With ``problem = late = guess = None`` and ``reachable = False`` when the state is
            not a valid request.
        """
        prm = self.planner.params
        inp, phase, pb = pending.inp, pending.phase, pending.problem
        settled = phase is Phase.SETTLED
        t_max, beta = (SETTLE_TIME, 0.0) if settled else (inp.t_max, self.task.beta)
        if pb is None:
            return Request(inp, phase, t_max, beta, None, None, None, False)
        shifted = inp.shifted
        guess = self._better_guess(pb, shifted, None if predicted is None else np.asarray(predicted, dtype=float))
        # a deadline below the bang-bang bound is hopeless: do not spend solver iterations on it
        # (and a late plan, time-optimal, still running longer than the deadline says the same)
        late_running = not settled and shifted is not None and shifted[-1] > t_max + 1e-6
        reachable = not late_running and min_time_bound(inp.q, inp.qc, inp.qd, prm.qd_max, prm.qdd_max) <= t_max
        late = pb.replace(beta=0.0 if settled else 1.0, t_max=TF_RANGE[1])
        return Request(inp, phase, t_max, beta, pb, late, guess, bool(reachable))

    # ------------------------------------------------------------------ the stages
    def _stage_refine(self, req: Request) -> tuple[Answer | None, str]:
        """Stage 1: the refinement of the deadline request; skipped when it is unreachable.

        Returns
        -------
        (Answer or None, "refine")
        """
        if not req.reachable:
            return None, "refine"
        return self._answer(self._refine(req.problem, req.guess), req), "refine"

    def _stage_refine_late(self, req: Request) -> tuple[Answer | None, str]:
        """Stage 2: the deadline cannot be met (the tracker's early tc is often short, or the arm
        is late): the refinement of the late request, the earliest (SETTLED: least-power)
        verified arrival; skipped when the deadline already is ``TF_RANGE[1]``.

        Returns
        -------
        (Answer or None, "refine-late")
        """
        if req.late is None or req.t_max >= TF_RANGE[1]:
            return None, "refine-late"
        return self._answer(self._refine(req.late, req.guess), req), "refine-late"

    def _stage_global(self, req: Request) -> tuple[Answer | None, str]:
        """Stage 3: no local solve worked: the global multi-start (``RESCUE_STARTS``) of the late
        request with the full iteration limit, then, when that request weighs time (beta > 0),
        its gentle least-power variant (beta = 0).

        The global solve takes a few ms, in about 1 % of the periods, and finds a verified plan
        in nearly every period where the refinements fail (measured at difficulty 2). The
        time-optimal arrival can be out of reach of the action (c3) or of the limits near the
        target; the least-power one is gentle (measured: it exists in every such period at
        difficulty 0).

        Returns
        -------
        (Answer or None, "fallback-global")
        """
        if req.late is None:
            return None, "fallback-global"
        res = self._executable(self.rescue.solve(req.late, starts=RESCUE_STARTS))
        if (res is None or not res.feasible) and req.late.beta > 0.0:
            gentle = req.late.replace(beta=0.0)
            res = self._executable(self.rescue.solve(gentle, starts=RESCUE_STARTS))
        return self._answer(res, req), "fallback-global"

    def _stage_continue(self, req: Request) -> tuple[Answer | None, str]:
        """Stage 4 (an env with ``end="action"`` only): no verified motion reaches IK(pc), typically
        just after the target moved while the button approaches the panel fast. Go on to where the
        stored plan was going: its continuation when it verifies from the measured state, else the
        refinement of that continuation, else the global solve, each to the plan's end, at rest, with
        the least power (beta 0), tf up to ``TF_RANGE[1]``, every limit and the keep-out included.

        Returns
        -------
        (Answer or None, "continue")
        """
        plan, inp = req.inp.plan, req.inp
        if not self._free_end or plan is None:
            return None, "continue"
        end = plan[3]
        pb = self._problem(inp, end, 0.0, TF_RANGE[1])
        if pb is None:
            return None, "continue"
        shifted = inp.shifted
        if shifted is not None and self._verifies(pb, shifted):
            return Answer(shifted, plan, None, end.copy()), "continue"
        guess = shifted if shifted is not None else self.planner.family.slow(inp.q, inp.qd, end, SLOW_DURATIONS[0])
        res = self._refine(pb, guess)
        if res is None or not res.feasible:
            res = self._executable(self.rescue.solve(pb, starts=RESCUE_STARTS))
        return self._answer(res, req), "continue"

    def _stage_keep(self, req: Request) -> tuple[Answer, str]:
        """Stage 4, the answer when no plan was found: the previous plan continued, or a slow motion.

        Each candidate is verified against the late request (the one with the longest tf)
        when there is one; the path is ``fallback`` (``invalid-state`` when the state is not
        a valid request) with ``-verified`` or ``-unverified``. The slow motions have
        c2 = c3 = 0 and tf in ``SLOW_DURATIONS``, shortest first (a 3 s one from a moving
        state keeps drifting away from the target for a while). The stored plan is kept
        only when the answer continues it (a slow motion replaces it).

        Returns
        -------
        (Answer, path)
        """
        path = "invalid-state" if req.problem is None else "fallback"
        inp, late = req.inp, req.late
        slows = [self.planner.family.slow(inp.q, inp.qd, inp.qc, tf) for tf in SLOW_DURATIONS]
        candidates = [c for c in (inp.shifted, *slows) if c is not None]
        verified = None if late is None else next((c for c in candidates if self._verifies(late, c)), None)
        chosen = candidates[0] if verified is None else verified
        plan = inp.plan if chosen is inp.shifted else None
        return Answer(chosen, plan), f"{path}-verified" if verified is not None else f"{path}-unverified"

    def _verifies(self, pb: Problem, c: np.ndarray) -> bool:
        """Whether the action carries the parameters ``c`` unclipped and they verify for ``pb``."""
        return self._map.carries(c) and self.planner.verify(pb, self.planner.family.from_params(c)).feasible

    def _answer(self, res: Any, req: Request) -> Answer | None:
        """A verified executable result as the answer (stored as the plan from now on), else None."""
        if res is None or not res.feasible:
            return None
        end = np.asarray(res.problem.qc, dtype=float).copy()
        plan = (self.planner.family.plan_coeffs(res.trajectory), res.params.copy(), req.inp.elapsed, end)
        return Answer(res.params, plan, res, end)

    # ------------------------------------------------------------------ pieces
    def _better_guess(self, pb: Problem, *guesses: np.ndarray | None) -> np.ndarray | None:
        """The guess that is better for the NLP: the smaller constraint violation on its grid,
        then the smaller objective F; ties go to the earlier one (the shifted plan)."""
        best, best_score = None, (np.inf, np.inf)
        for c in guesses:
            if c is None or not np.all(np.isfinite(c)):
                continue
            c = np.asarray(c, dtype=float).copy()
            c[-1] = min(max(c[-1], TF_RANGE[0]), pb.t_max)
            c = self.planner.family.adopt(c, pb.q0, pb.qd0, pb.qc)  # a predicted quintic C into the family
            score = self.planner.nlp.merit(pb, self.planner.family.from_params(c))
            if score < best_score:
                best, best_score = c, score
        return best

    def _refine(self, pb: Problem, guess: np.ndarray | None) -> Any:
        if guess is None:
            return None
        guess = guess.copy()
        guess[-1] = min(max(guess[-1], TF_MIN), pb.t_max)
        # settling (least power, receding horizon): within the quintic, which a containing family
        # represents exactly (OptimalPlanner.refine_as_quintic says why)
        settle_as_quintic = self._settled and self.planner.family.contains_quintic
        refine = self.planner.refine_as_quintic if settle_as_quintic else self.planner.refine
        return self._executable(refine(pb, guess, mode=self.mode))

    def _executable(self, res: Any) -> Any:
        """A verified plan counts only if the action can carry it unclipped (else
        :meth:`_within_action`'s replacement, or None)."""
        if res.feasible and not self._map.carries(res.params):
            return self._within_action(res)
        return res

    def _within_action(self, res: Any) -> Any:
        """A verified replacement, inside the action's ranges, of a plan whose c3 is beyond them.

        First the plan with c3 clipped (c4 and c5 follow from the end conditions, as in the
        env), then feasibility refinements of the plan stretched in time by ``STRETCH``
        (c3 scales as 1/tf^3); None when none passes the verifier.
        """
        # clipped into the action's box; the SQP meets tf's bound to its tolerance (tf = 3 + 4e-16 s,
        # 0.1 - 1e-8 s), so tf is snapped into the action's range too
        repaired = self._verified_as(res, self._map.clip(res.params))
        if repaired is not None:
            return repaired
        for k in STRETCH:
            g = self.planner.family.stretched(res.params, k)
            if g is None or g[-1] > min(res.problem.t_max, TF_RANGE[1]):
                break
            r2 = self.planner.refine(res.problem, g, mode="feasibility")
            if r2.feasible and self._map.carries(r2.params):
                self.paths["stretched"] = self.paths.get("stretched", 0) + 1
                return r2
        self.paths["not-representable"] = self.paths.get("not-representable", 0) + 1
        return None

    def _verified_as(self, res: Any, c: np.ndarray) -> Any:
        """``res`` with its parameters replaced by the repaired ``c``, verified (None when the action
        cannot carry ``c`` or the verifier refuses it); counted as ``clipped-verified``."""
        if not self._map.carries(c):
            return None
        z = self.planner.family.from_params(c)
        ver = self.planner.verify(res.problem, z)
        if not ver.feasible:
            return None
        self.paths["clipped-verified"] = self.paths.get("clipped-verified", 0) + 1
        raw = RawSolution(z, float("nan"), np.zeros(0), np.zeros(0), True, "clipped", 0, 0.0)
        return self.planner.make_result(res.problem, raw, ver, res.status, res.method, {}, 0)

    def _shifted(self, elapsed: float) -> np.ndarray | None:
        """The previous plan from now on, as the paper's C (None when it has ended)."""
        if self._plan is None:
            return None
        coeffs, c, t0, _ = self._plan
        return self.planner.family.remaining(coeffs, c, elapsed - t0)
