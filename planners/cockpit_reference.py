"""The cockpit's reference policy: pre-positioning at a ready pose and planning to the expected-best point.

:class:`CockpitReferencePolicy` wraps :class:`planners.reference.ReferencePolicy` for
HFMCockpit-v0 (``end="action"``: the policy chooses where each motion ends). It runs its own
goal inference (:class:`hfm_env.goal.GoalInference`) on what the observation holds: the observed
hand, the layout and the application's cue. Each period it gives the reference policy a target
point in place of the observation's prediction:

* while the hand rests (between reaches), a **ready pose**: among candidate points on and behind
  the panel (never in SP), the one with the least expected *verified* time-optimal arrival time
  (beta 1, at rest, every limit) over the prior of the next button (uniform, or the cue's);
  :func:`ready_candidates` gives the candidates, the ``shortlist`` best by the bang-bang bound
  (:func:`planners.problem.min_time_bound`) are solved exactly to each button of at least
  ``EXACT_SHARE`` of the prior (the bound counts for the others);
* with ``warp_max``, once its inference commits, a **warp** towards where the arm's button can come to
  rest soonest;
* while the hand moves, the **expected-best point**: the candidate (ready points and the buttons
  themselves) of least expected bang-bang time over the posterior, which is the most probable
  button as soon as the posterior concentrates on it (committing as it sharpens).

The reference policy then plans a verified motion to that point, to arrive ``contact_lead`` (s) before
the predicted contact time (it falls back to a verified safe motion when none reaches it), with
``servo_margin`` of room under the joint acceleration limit.

Units: m, s, rad.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hfm_env.goal import GoalInference
from hfm_env.session import cue_prior
from hfm_env.kinematics import forward_kinematics, inverse_kinematics
from hfm_env.model import HFMParams, default_params
from hfm_env.warp import warp_request
from planners.problem import Problem, min_time_bound
from planners.reference import ReferencePolicy

#: candidate ready points: how far behind the panel plane (m), and the grid over the layout's extent
READY_DEPTHS = (0.0, 0.03, 0.06)
READY_GRID = (5, 4)
#: a ready pose's expected time counts the verified time-optimal motion to each button of at least this prior
#: probability, and the bang-bang bound to the others (a cue's prior: one solve per candidate, not one per button)
EXACT_SHARE = 0.01
#: the policy's room under qdd_max for the servo (:attr:`planners.problem.PlannerConfig.servo_margin`): a warp
#: moves the contact point at once and the re-plan to it rides the acceleration limit (the period's reference
#: peaked at 0.990-0.996 x qdd_max), which the tracking went over for one 2 ms step without it (7 of 480
#: development reaches, sessions 1700060-1700119)
SERVO_MARGIN = 0.02
#: the plans arrive this much earlier (s) than the goal inference's predicted contact: its contact time is
#: late by up to about 0.1 s through the homing tail, and with the true contact time every reach of the 10
#: development sessions that had a late one was met (sessions 1700120-1700189, warp 4 deg: 11 of 560 reaches
#: late with 0, 4 with 0.05 s, 2 with 0.1 s); selected on validation sessions 1710000-1710069 (560 reaches:
#: 4 late with none, 4 with 0.1 s, 2 with 0.15 s)
CONTACT_LEAD = 0.15


def ready_candidates(buttons: np.ndarray, params: HFMParams) -> np.ndarray:
    """Candidate ready points (m): a grid over the buttons' extent and their centroid, at each of ``READY_DEPTHS``.

    Points lie on the panel plane or behind it (the arm's side), never in SP.
    """
    panel = params.panel
    rel = buttons - panel.center
    u, v = rel @ panel.u_axis, rel @ panel.v_axis
    gu, gv = np.meshgrid(np.linspace(u.min(), u.max(), READY_GRID[0]), np.linspace(v.min(), v.max(), READY_GRID[1]))
    uv = np.concatenate([np.stack([gu.ravel(), gv.ravel()], axis=1), [[u.mean(), v.mean()]]])
    on_panel = panel.point(uv[:, 0], uv[:, 1])
    return np.concatenate([on_panel - depth * panel.normal for depth in READY_DEPTHS])


def bang_bang_table(q_from: np.ndarray, q_to: np.ndarray, params: HFMParams) -> np.ndarray:
    """Rest-to-rest bang-bang times (s) from each configuration of ``q_from`` (C, 3) to each of ``q_to`` (B, 3)."""
    zero = np.zeros(3)
    return np.array([[min_time_bound(a, b, zero, params.qd_max, params.qdd_max) for b in q_to] for a in q_from])


def stopping_configuration(q: np.ndarray, qd: np.ndarray, qdd_max: np.ndarray) -> np.ndarray:
    """Where each joint comes to rest soonest from speed ``qd`` (rad/s) braking at ``qdd_max`` (rad/s^2):
    ``q + qd |qd| / (2 qdd_max)`` (rad), (3,)."""
    q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
    return q + qd * np.abs(qd) / (2.0 * qdd_max)


class CockpitReferencePolicy:
    """The reference policy with pre-positioning and the expected-best point (module docstring).

    Parameters
    ----------
    task : hfm_env.core.TaskView
        The env's task view (``env.unwrapped.task``); its end mode must be ``"action"``.
    structure : dict of str to slice
        The env's observation structure (``env.unwrapped.observation_structure``).
    buttons : numpy.ndarray
        The layout (m), (B, 3).
    shortlist : int
        Ready candidates solved exactly for each prior.
    noise : float
        The observed hand's noise (m), for the goal inference.
    warp_max : float
        The env's largest warp (deg); 0: the policy asks for none.
    servo_margin : float
        The planner's room under qdd_max for the servo (default :data:`SERVO_MARGIN`).
    contact_lead : float
        How much earlier than the predicted contact (s) the plans are to arrive (default :data:`CONTACT_LEAD`).
    **kwargs
        :class:`planners.reference.ReferencePolicy`'s.
    """

    def __init__(
        self,
        task: Any,
        structure: dict[str, slice],
        buttons: np.ndarray,
        shortlist: int = 5,
        noise: float = 0.002,
        warp_max: float = 0.0,
        servo_margin: float = SERVO_MARGIN,
        contact_lead: float = CONTACT_LEAD,
        **kwargs: Any,
    ) -> None:
        if not 0.0 <= contact_lead <= 0.5:
            raise ValueError(f"contact_lead must be in [0, 0.5] s; got {contact_lead!r}")
        if task.action_map.end != "action":
            raise ValueError(
                f"the cockpit reference policy needs an env with end='action'; got {task.action_map.end!r}"
            )
        self.reference = ReferencePolicy(task, servo_margin=servo_margin, **kwargs)
        self.params = default_params()
        self.structure = structure
        self.buttons = np.asarray(buttons, dtype=float)
        self.goal = GoalInference(self.buttons, noise=noise)
        ready = ready_candidates(self.buttons, self.params)
        self.points = np.concatenate([ready, self.buttons])  # candidates of the expected-best point
        self.q_points = inverse_kinematics(self.points, self.params)
        self.n_ready = len(ready)
        self.q_buttons = self.q_points[self.n_ready :]
        self.proxy = bang_bang_table(self.q_points, self.q_buttons, self.params)  # (C + B, B)
        self.shortlist = int(shortlist)
        self.warp_max = float(warp_max)
        self.contact_lead = float(contact_lead)
        self._qdd = self.reference.planner.config.qdd_limit(self.params)  # the planned acceleration limits
        self._exact: dict[bytes, int] = {}  # a prior's ready pose, by the prior
        self.reset()

    @classmethod
    def for_env(cls, env: Any, **kwargs: Any) -> CockpitReferencePolicy:
        """The policy for an HFMCockpit-v0 env made with ``end="action"``."""
        u = env.unwrapped
        return cls(
            u.task, u.observation_structure, u.buttons, noise=u.core.hand_noise, warp_max=u.core.warp_max, **kwargs
        )

    @property
    def paths(self) -> dict[str, int]:
        """The reference policy's planning paths (periods per path)."""
        return self.reference.paths

    @property
    def latencies(self) -> list[float]:
        """The reference policy's planning times (ms per period; the goal inference's not included)."""
        return self.reference.latencies

    def reset(self) -> None:
        """Forget the reach (call at each episode's start)."""
        self.reference.reset()
        self.goal.reset()
        self._elapsed, self._cued, self.target = np.inf, False, None

    def ready_pose(self, prior: np.ndarray) -> int:
        """The index (into the ready candidates) of the ready pose for ``prior`` (B,): least expected verified time."""
        key = np.round(prior, 6).tobytes()
        if key not in self._exact:
            expected = self.proxy[: self.n_ready] @ prior
            best, best_time = int(np.argmin(expected)), np.inf
            planner = self.reference.planner
            heavy = np.flatnonzero(prior >= EXACT_SHARE)
            for c in np.argsort(expected)[: self.shortlist]:
                times = self.proxy[c].copy()  # the light buttons' times: the bang-bang bound
                for b in heavy:
                    pb = Problem.make(
                        self.q_points[c], self.q_buttons[b], beta=1.0, t_max=3.0, keep_out=True, params=self.params
                    )
                    res = planner.solve(pb, starts=1)
                    times[b] = res.params[-1] if res.feasible else np.inf
                value = float(prior @ times)
                if value < best_time:
                    best, best_time = int(c), value
            self._exact[key] = best
        return self._exact[key]

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True):
        """SB3-style ``predict``: the action for ``observation`` and None."""
        obs = np.asarray(observation, dtype=float)
        st = self.structure
        elapsed = float(obs[st["elapsed"]][0])
        if elapsed < self._elapsed - 1e-9 or (episode_start is not None and np.any(episode_start)):
            self.goal.reset()
            self._cued = False
        self._elapsed = elapsed
        if not self._cued and obs[st["cue_age"]][0] >= 0.0:
            k = int(np.argmin(np.linalg.norm(self.buttons - obs[st["cue_button"]], axis=1)))
            self.goal.set_prior(np.array([0]), cue_prior(len(self.buttons), k))
            self._cued = True
        if elapsed >= 0.0:  # the reach's phase (the hand rests or reaches): the inference follows it
            virtual = obs[st["hand"]] - obs[st["warp_applied"]]  # the warp the env applies taken off
            self.goal.observe(np.array([elapsed]), virtual[None])
        post = self.goal.posterior[0]
        if np.isnan(self.goal.moving_since[0]):
            c = self.ready_pose(post)
        else:
            c = int(np.argmin(self.proxy @ post))
        self.target = c
        warp = obs[st["warp"]]
        point = self.points[c] + warp  # a set warp moves the physical contact point
        mod = obs.copy()
        mod[st["pc"]] = point
        mod[st["time_to_contact"]] -= self.contact_lead  # plan to be there earlier than the predicted contact
        mod[st["q_target"]] = self.q_points[c] if not warp.any() else inverse_kinematics(point, self.params)
        action, state = self.reference.predict(mod.astype(np.float32), deterministic=deterministic)
        if self.warp_max > 0:
            action = np.concatenate([action, self._warp_request(obs, warp)]).astype(np.float32)
        return action, state

    def _warp_request(self, obs: np.ndarray, warp: np.ndarray) -> np.ndarray:
        """The warp to ask for (2,): once the inference has committed to a button and no warp is set, one that
        brings the physical contact point towards where the arm's button can come to rest soonest (its
        :func:`stopping_configuration`, projected onto the panel; towards its present place instead: 11 late
        reaches of 560 against 10 on development sessions 1700120-1700189). (Asking only
        when the bang-bang bound says the arm cannot be there in time gave no gain on development sessions
        1700000-1700019: the bound is optimistic, 151 of 160 reaches met against 157 of 160 asking always.)"""
        b = int(self.goal.committed[0])
        if b < 0 or warp.any():
            return np.zeros(2)
        panel = self.params.panel
        stop = forward_kinematics(
            stopping_configuration(obs[self.structure["q"]], obs[self.structure["qd"]], self._qdd)
        )
        on_panel = stop - float(panel.signed_distance(stop)) * panel.normal
        offset = on_panel - self.buttons[b]
        if np.linalg.norm(offset) <= 0.01:  # the arm is there already: no warp
            return np.zeros(2)
        return warp_request(offset, self.goal.start[0], self.buttons[b], panel, self.warp_max)
