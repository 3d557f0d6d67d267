"""HFMCockpit-v0: sessions of reaches to a cockpit's buttons, the target inferred over the layout.

Built from the env core's parts: the robot, the physics and the step are HFM-v0's
(:class:`hfm_env.core.HFMCore`); the task is a session (:mod:`hfm_env.session`) over a button
layout (:mod:`hfm_env.buttons`), and the prediction the goal inference over the layout
(:class:`hfm_env.goal.GoalInference`; ``target="tracker"``: HFM-v0's tracker). :class:`CockpitCore`
is the core with this task; :class:`HFMCockpitEnv` its N = 1 case, :class:`HFMCockpitVectorEnv`
its N case.

Units: m, s, rad.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hfm_env.buttons import ButtonLayout, load_layout
from hfm_env.core import OBS_LAYOUT, STEP_INFO, HFMCore, is_success
from hfm_env.goal import GoalInference
from hfm_env.hands import ReachLike
from hfm_env.hfm_v0 import HFMEnv
from hfm_env.human import HumanHandParams
from hfm_env.kinematics import inverse_kinematics
from hfm_env.session import SessionReach, SessionSettings, cue_prior, draw_session, human_reaches, replayed_reaches
from hfm_env.settings import REST_SPEED
from hfm_env.reach import min_jerk
from hfm_env.vector import HFMVectorEnv
from hfm_env.warp import PENALTY_PER_DEGREE, warp_angle, warp_offset, warp_ratio

#: a reach's outcome at its contact, ``info["failure"]``'s codes: 0 success, then why it failed:
#: ``late`` (the arm was going to the contact point but not there ``t_s`` before the contact),
#: ``wrong_place`` (it was going elsewhere), ``moving`` (there in time, not at rest)
OUTCOMES = ("success", "late", "wrong_place", "moving")
#: where the prediction comes from: the goal inference over the layout, or HFM-v0's tracker
TARGETS = ("goal", "tracker")
#: the info keys a cockpit step adds to HFM-v0's
COCKPIT_INFO = (
    "reach_index",
    "reach_done",
    "outcome",
    "reach_unsafe_steps",
    "session_successes",
    "session_reaches_done",
    "button",
    "goal_button",
    "goal_probability",
    "posterior",
    "warp_deg",
)
#: the observation's parts after HFM-v0's 23 numbers: the layout, then the application's cue
COCKPIT_OBS = ("buttons", "cue_button", "cue_age", "warp", "warp_applied")
#: the largest ``warp_max`` accepted (deg)
WARP_LIMIT = 10.0
#: the registration's episode length (periods: 60 s, a session of 8 reaches lasts about 30 s)
MAX_EPISODE_STEPS = 3000


#: the session's arguments (``session_reaches`` is ``SessionSettings.reaches``)
SESSION_ARGS = ("reaches", "pause", "switch_share", "cue_lead")


def _given(name: str, settings: dict[str, Any]) -> bool:
    return (f"session_{name}" if name == "reaches" else name) in settings


class CockpitCore(HFMCore):
    """The env core with a cockpit session per arm (``HFMCockpitEnv``'s Arguments).

    Parameters
    ----------
    num, nthread
        As :class:`hfm_env.core.HFMCore`'s.
    buttons : None, array_like or path
        The layout (:func:`hfm_env.buttons.load_layout`; None: the default cockpit layout).
    target : {"goal", "tracker"}
        The prediction in the observation (pc, tc - t, IK(pc)).
    **settings
        The session's ``session_reaches``, ``pause``, ``switch_share`` and ``cue_lead``
        (:class:`hfm_env.session.SessionSettings`), and HFM-v0's arguments (the hand defaults to
        ``"human"``, the difficulty to 3: the tracker's human time scale).
    """

    info_keys = STEP_INFO + COCKPIT_INFO

    def __init__(self, num: int = 1, nthread: int = 0, *, buttons: Any = None, target: str = "goal", **settings: Any):
        if target not in TARGETS:
            raise ValueError(f"target must be one of {list(TARGETS)}; got {target!r}")
        warp_max = settings.pop("warp_max", 0.0)
        if not (isinstance(warp_max, (int, float, np.floating)) and 0.0 <= warp_max <= WARP_LIMIT):
            raise ValueError(f"warp_max must be in [0, {WARP_LIMIT}] deg; got {warp_max!r}")
        session = {
            k: settings.pop(f"session_{k}" if k == "reaches" else k) for k in SESSION_ARGS if _given(k, settings)
        }
        self.session = SessionSettings(**session)
        settings = {"hand": "human", "difficulty": 3, **settings}
        if settings["hand"] not in ("human", "replay"):
            raise ValueError(f"hand must be 'human' or 'replay' in HFMCockpit-v0; got {settings['hand']!r}")
        super().__init__(num, nthread, **settings)
        self.layout: ButtonLayout = load_layout(buttons, self.params.panel)
        self.target = target
        panel = self.params.panel
        #: each arm's source of reaches: the human-like model, or its copy of the reach file's sequence
        self.sources = [
            human_reaches(HumanHandParams())
            if h.name == "human"
            else replayed_reaches(h.recordings, h.frame, panel, str(h.path))
            for h in self.hands
        ]
        self.goal = GoalInference(self.layout.positions, num, noise=self.hand_noise)
        self.sessions: list[list[SessionReach]] = [[] for _ in range(num)]
        self.k = np.zeros(num, dtype=int)  # the current reach
        self.live = np.zeros(num, dtype=bool)  # its predictors have started (the hand rests or reaches)
        self.cued = np.zeros(num, dtype=bool)  # its announcement is in the prior
        self.successes, self.unsafe = np.zeros(num, dtype=int), np.zeros(num, dtype=int)
        # hand redirection: the action's last two numbers request a warp (hfm_env.warp)
        self.warp_max = float(warp_max)
        self.n_action = self.action_map.n + (2 if self.warp_max > 0 else 0)
        #: each arm's warp of the current reach (m; zero: none), where it began (the virtual hand, m),
        #: the offset applied now (m), the previous reach's warp fading over the retract (m)
        self.warp, self.warp_from, self.applied, self.fading = (np.zeros((num, 3)) for _ in range(4))
        self.warped = np.zeros(num, dtype=bool)
        nb = len(self.layout)
        self.obs_low = np.concatenate([self.obs_low, np.full(3 * nb + 3, -2.0), [-1.0], np.full(6, -0.2)])
        # the time since the reach's phase began is negative between reaches (the press and the retract)
        self.obs_low[OBS_LAYOUT["elapsed"][0]] = -1.0
        self.obs_high = np.concatenate([self.obs_high, np.full(3 * nb + 3, 2.0), [10.0], np.full(6, 0.2)])
        self._flat_buttons = self.layout.positions.reshape(-1)

    # ------------------------------------------------------------------ the session
    def _draw(self, i: int, rng: np.random.Generator) -> ReachLike:
        """Arm ``i``'s session (from a generator seeded by one draw of ``rng``); its first reach."""
        hand_rng = np.random.default_rng(int(rng.integers(2**63)))
        self.sessions[i] = draw_session(hand_rng, self.layout, self.params.panel, self.session, self.sources[i])
        self.k[i], self.live[i], self.cued[i], self.successes[i], self.unsafe[i] = 0, False, False, 0, 0
        self.warp[i], self.applied[i], self.fading[i], self.warped[i] = 0.0, 0.0, 0.0, False
        return self.sessions[i][0]

    def _hand_positions(self, t: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """The physical hands: the virtual ones (the sessions') plus each arm's warp now (``applied``)."""
        virtual = super()._hand_positions(t, rows)
        reaches = [self.current(i) for i in rows]
        alpha = np.where(self.warped[rows], warp_ratio(virtual, self.warp_from[rows], self._virtual_button(rows)), 0.0)
        # the previous reach's warp fades out over the retract (the physical hand leaves the physical button)
        span = np.array([max(r.phase_start - r.retract_start, 1e-9) for r in reaches])
        u = np.clip((t - np.array([r.retract_start for r in reaches])) / span, 0.0, 1.0)
        before = t < np.array([r.phase_start for r in reaches])
        fade = np.where(before, 1.0 - min_jerk(u), 0.0)
        self.applied[rows] = alpha[:, None] * self.warp[rows] + fade[:, None] * self.fading[rows]
        return virtual + self.applied[rows]

    def _virtual_button(self, rows: np.ndarray) -> np.ndarray:
        """The current reaches' virtual contact points (m), (R, 3)."""
        return np.array([self.current(i).contact_point for i in rows])

    def current(self, i: int) -> SessionReach:
        """Arm ``i``'s current reach."""
        return self.sessions[i][self.k[i]]

    def _predict(self, rows: np.ndarray, sel: Any, t: np.ndarray, obs: np.ndarray) -> None:
        """The predictors of the arms whose reach's phase has started (the others hold their last prediction)."""
        phase = np.array([self.current(i).phase_start for i in rows])
        on = t >= phase - 1e-9
        new = rows[on & ~self.live[rows]]
        if len(new):
            self.trackers.reset(new)
            self.goal.reset(new)
            self.live[new], self.cued[new] = True, False
        cue = np.array([self.current(i).announced for i in rows])
        due = rows[(t >= cue - 1e-9) & ~self.cued[rows]]
        if len(due):
            prior = np.array([cue_prior(len(self.layout), self.current(i).first_button) for i in due])
            self.goal.set_prior(due, prior)
            self.cued[due] = True
        if on.any():
            r = rows[on]
            virtual = obs[on] - self.applied[r]  # the system knows the warp it applies
            self.trackers.observe(t[on], virtual, r)
            self.goal.observe(t[on], virtual, r)
            self.q_target[r] = inverse_kinematics(self.prediction(r)[0], self.params)

    def prediction(self, rows: Any) -> tuple[np.ndarray, np.ndarray]:
        """The predicted contact points (m) and times (s) of ``rows``: the goal inference's or the tracker's."""
        pc, tc = super().prediction(rows) if self.target == "tracker" else (self.goal.pc[rows], self.goal.tc[rows])
        return pc + self.warp[rows], tc  # the physical contact point: the virtual one plus the warp

    # ------------------------------------------------------------------ step
    def step(self, rows: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
        """HFM-v0's step; at a reach's contact its outcome is recorded and the session goes on to the
        next reach (terminated after the last one)."""
        actions = np.asarray(actions, dtype=float)
        if self.warp_max > 0:
            self._request_warps(rows, actions[:, self.action_map.n :])
            actions = actions[:, : self.action_map.n]
        pc_before = self.prediction(rows)[0].copy()
        reach_index = self.k[rows].copy()
        obs, reward, done, values = super().step(rows, actions)
        starts = np.array([self.current(i).start for i in rows])
        warp_deg = warp_angle(self.warp[rows], starts, self._virtual_button(rows))
        reward = reward - PENALTY_PER_DEGREE * warp_deg * done
        self.unsafe[rows] += values["unsafe_steps"]
        outcome = np.zeros(len(rows), dtype=int)
        terminated = done.copy()
        reach_unsafe = self.unsafe[rows].copy()
        for j in np.flatnonzero(done):
            i = int(rows[j])
            outcome[j] = self._outcome(i, bool(values["is_success"][j]), pc_before[j])
            self.successes[i] += outcome[j] == 0
            if self.k[i] + 1 < len(self.sessions[i]):
                self.k[i] += 1
                self.set_reach(i, self.current(i))
                self.arrived_at[i], self.live[i], self.cued[i], self.unsafe[i] = np.nan, False, False, 0
                self.fading[i], self.warp[i], self.warped[i] = self.warp[i], 0.0, False
                terminated[j] = False
        # obs and values are the finished reach's (the next one's phase starts after the retract)
        values.update(
            reach_index=reach_index,
            reach_done=done,
            outcome=outcome,
            reach_unsafe_steps=reach_unsafe,
            session_successes=self.successes[rows].copy(),
            session_reaches_done=reach_index + done,
            warp_deg=warp_deg,
        )
        return obs, reward, terminated, values

    def _request_warps(self, rows: np.ndarray, request: np.ndarray) -> None:
        """Set the warps requested (R, 2) of arms whose hand is moving and whose reach has none yet."""
        request = np.clip(np.nan_to_num(request), -1.0, 1.0)
        moving = ~np.isnan(self.goal.moving_since[rows]) & self.live[rows]
        new = moving & ~self.warped[rows] & (np.abs(request).max(axis=1) > 1e-6)
        for j in np.flatnonzero(new):
            i = int(rows[j])
            reach = self.current(i)
            button = reach.contact_point
            delta = warp_offset(request[j : j + 1], reach.start[None], button[None], self.params.panel, self.warp_max)[
                0
            ]
            self.warp[i], self.warp_from[i], self.warped[i] = delta, self.hand_true[i] - self.applied[i], True
            self.contact_point[i] = button + delta  # the physical hand meets the physical button

    def _outcome(self, i: int, success: bool, pc: np.ndarray) -> int:
        """Reach ``i``'s outcome code (``OUTCOMES``) at its contact; ``pc``: the prediction it was planned to."""
        if success:
            return 0
        contact = self.contact_point[i]  # the physical contact point (the button plus a warp)
        inside = np.linalg.norm(self.tip[i] - contact) <= self.tolerance
        on_time = (
            inside
            and not np.isnan(self.arrived_at[i])
            and bool(is_success(self.arrived_at[i : i + 1], self.contact_time[i : i + 1], np.zeros(1), self.t_s)[0])
        )
        if on_time and np.linalg.norm(self.tip_v[i]) > REST_SPEED:
            return OUTCOMES.index("moving")
        going = np.linalg.norm(pc - contact) <= self.tolerance
        return OUTCOMES.index("late" if (inside or going) else "wrong_place")

    def _values(self, rows: Any, counts: np.ndarray, unsafe: np.ndarray, success: np.ndarray) -> dict[str, Any]:
        values = super()._values(rows, counts, unsafe, success)
        idx = np.arange(self.num)[rows]
        post = self.goal.posterior[rows]
        values.update(
            button=np.array([self.current(i).button for i in idx]),
            goal_button=np.argmax(post, axis=1),
            goal_probability=post.max(axis=1),
            posterior=post.copy(),
        )
        return values

    def _observation(self, rows: Any) -> np.ndarray:
        """HFM-v0's observation (its ``elapsed``: since the reach's phase began), the layout and the cue."""
        base = super()._observation(rows)
        idx = np.arange(self.num)[rows]
        t = self.t[rows]
        reaches = [self.current(i) for i in idx]
        base[:, 22] = t - np.array([r.phase_start for r in reaches])
        announced = np.array([r.announced for r in reaches])
        heard = t >= announced - 1e-9
        cue_point = np.where(heard[:, None], self.layout.positions[[r.first_button for r in reaches]], 0.0)
        cue_age = np.where(heard, t - np.where(heard, announced, 0.0), -1.0)
        extra = np.concatenate(
            [
                np.broadcast_to(self._flat_buttons, (len(idx), self._flat_buttons.size)),
                cue_point,
                cue_age[:, None],
                self.warp[rows],
                self.applied[rows],
            ],
            axis=1,
        )
        return np.concatenate([base, extra], axis=1)


class HFMCockpitEnv(HFMEnv):
    """
    ## Description
    A cockpit session (``hfm_env.session``): a checklist of ``session_reaches`` reaches to buttons
    of a layout (``hfm_env.buttons``; the default: 39 buttons of 2 cm at 4-6 cm pitch in five
    groups), each after an idle pause, by the human-like hand; the arm must bring its button to
    each button the hand will touch, in time and at rest, as in HFM-v0. The robot, the action,
    the physics, the safety counts and the rewards are HFM-v0's; the prediction comes from the
    goal inference over the layout (``hfm_env.goal``; ``target="tracker"``: HFM-v0's tracker).
    Between reaches the hand presses the button for 0.2 s and retracts to a rest point over
    0.5 s; the predictors start afresh when it rests.

    ## Observation Space
    HFM-v0's 23 numbers (index 22: the time since the current reach's phase began, s, in
    [-1, 10]: negative between reaches, while the hand presses and retracts; 15-21: the
    prediction), then:

    | index | observation | unit |
    |---|---|---|
    | 23 ... 23 + 3B - 1 | the B button centres, x y z each | m |
    | 23 + 3B ... 25 + 3B | the announced button's centre (zeros: none yet) | m |
    | 26 + 3B | time since the announcement (-1: none) | s |
    | 27 + 3B ... 29 + 3B | the current reach's warp: its physical contact point minus the button (zeros: none) | m |
    | 30 + 3B ... 32 + 3B | the offset of the physical hand from the virtual one now | m |

    ## Rewards
    HFM-v0's per period, +-50 at each reach's contact.

    ## Episode End
    Terminated at the last reach's contact; truncated by ``max_episode_steps`` (the
    registration's 3000 periods, 60 s). ``info`` per step: HFM-v0's keys (of the current reach),
    and ``reach_index``, ``reach_done`` (a contact in this period), ``outcome`` (at a contact:
    ``OUTCOMES`` code 0 success, 1 late, 2 wrong place, 3 moving), ``reach_unsafe_steps`` (the
    reach's steps in violation so far), ``session_successes``, ``session_reaches_done``,
    ``button`` (the current reach's true button), ``goal_button``, ``goal_probability`` and
    ``posterior`` (the goal inference's), ``warp_deg`` (the reach's warp).

    ## Arguments
    HFM-v0's (``hand`` defaults to ``"human"``, ``difficulty`` to 3), and:

    | argument | default | meaning |
    |---|---|---|
    | ``buttons`` | None | the layout: None (the default), an (n, 3) array (m) or a file (``load_layout``) |
    | ``session_reaches`` | 8 | reaches per session |
    | ``pause`` | (0.5, 2.0) | the idle pause before each reach, uniform (s) |
    | ``switch_share`` | 0.0 | the share of reaches that switch to another button |
    | ``cue_lead`` | None | the application announces the button this long (s) before the hand starts |
    | ``target`` | ``"goal"`` | the prediction: ``"goal"`` (goal inference) or ``"tracker"`` |
    | ``warp_max`` | 0 | hand redirection (deg, in [0, 10]; 4: unnoticed): two more action numbers |

    ## Hand redirection
    With ``warp_max > 0`` the action has two more numbers, in [-1, 1]: a warp of the current
    reach's physical contact point along the panel's u and v axes, scaled to the largest that the
    angle ``warp_max`` seen from the reach's start allows (``hfm_env.warp``). The first nonzero
    request once the hand moves sets the reach's warp; the env applies it by body warping (the
    physical hand is the virtual one plus the warp times Azmandian's ratio, growing from 0 where it
    began to 1 at the button), so the physical hand meets the button plus the warp, where the arm's
    button must be. The prediction (index 15-17) is then the physical contact point; the observed
    hand is the physical one (the goal inference takes the warp it applied off). ``info["warp_deg"]``
    gives the reach's warp (deg); its contact's reward loses 1 per degree.

    ## Version History
    * v0: initial version.
    """

    core_class = CockpitCore

    @property
    def buttons(self) -> np.ndarray:
        """The button centres (m), world frame, (B, 3)."""
        return self.core.layout.positions.copy()

    @property
    def observation_structure(self) -> dict[str, slice]:
        """Name -> index slice of the observation vector (HFM-v0's, then ``COCKPIT_OBS``)."""
        nb = len(self.core.layout)
        return {
            **self.task.layout,
            "buttons": slice(23, 23 + 3 * nb),
            "cue_button": slice(23 + 3 * nb, 26 + 3 * nb),
            "cue_age": slice(26 + 3 * nb, 27 + 3 * nb),
            "warp": slice(27 + 3 * nb, 30 + 3 * nb),
            "warp_applied": slice(30 + 3 * nb, 33 + 3 * nb),
        }


class HFMCockpitVectorEnv(HFMVectorEnv):
    """N HFMCockpit-v0 sessions stepped together (``HFMVectorEnv``'s semantics, truncation after
    ``MAX_EPISODE_STEPS`` periods)."""

    core_class = CockpitCore
    env_class = HFMCockpitEnv

    def __init__(self, num_envs: int = 1, max_episode_steps: int = MAX_EPISODE_STEPS, nthread: int = 0, **kwargs: Any):
        super().__init__(num_envs, max_episode_steps, nthread, **kwargs)
