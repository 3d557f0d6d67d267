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
from hfm_env.session import SessionReach, SessionSettings, draw_session, human_reaches, replayed_reaches
from hfm_env.settings import REST_SPEED
from hfm_env.vector import HFMVectorEnv

#: a reach's outcome at its contact, ``info["failure"]``'s codes: 0 success, then why it failed:
#: ``late`` (the arm was going to the contact point but not there ``t_s`` before the contact),
#: ``wrong_place`` (it was going elsewhere), ``moving`` (there in time, not at rest)
OUTCOMES = ("success", "late", "wrong_place", "moving")
#: where the prediction comes from: the goal inference over the layout, or HFM-v0's tracker
TARGETS = ("goal", "tracker")
#: the announced button's prior probability (the rest shared by the others: an announcement may be wrong)
CUE_PROBABILITY = 0.95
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
)
#: the observation's parts after HFM-v0's 23 numbers: the layout, then the application's cue
COCKPIT_OBS = ("buttons", "cue_button", "cue_age")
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
        session = {k: settings.pop(f"session_{k}" if k == "reaches" else k) for k in SESSION_ARGS if _given(k, settings)}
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
        nb = len(self.layout)
        self.obs_low = np.concatenate([self.obs_low, np.full(3 * nb + 3, -2.0), [-1.0]])
        # the time since the reach's phase began is negative between reaches (the press and the retract)
        self.obs_low[OBS_LAYOUT["elapsed"][0]] = -1.0
        self.obs_high = np.concatenate([self.obs_high, np.full(3 * nb + 3, 2.0), [10.0]])
        self._flat_buttons = self.layout.positions.reshape(-1)

    # ------------------------------------------------------------------ the session
    def _draw(self, i: int, rng: np.random.Generator) -> ReachLike:
        """Arm ``i``'s session (from a generator seeded by one draw of ``rng``); its first reach."""
        hand_rng = np.random.default_rng(int(rng.integers(2**63)))
        self.sessions[i] = draw_session(hand_rng, self.layout, self.params.panel, self.session, self.sources[i])
        self.k[i], self.live[i], self.cued[i], self.successes[i], self.unsafe[i] = 0, False, False, 0, 0
        return self.sessions[i][0]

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
            prior = np.full((len(due), len(self.layout)), (1.0 - CUE_PROBABILITY) / max(len(self.layout) - 1, 1))
            prior[np.arange(len(due)), [self.current(i).first_button for i in due]] = CUE_PROBABILITY
            self.goal.set_prior(due, prior)
            self.cued[due] = True
        if on.any():
            r = rows[on]
            self.trackers.observe(t[on], obs[on], r)
            self.goal.observe(t[on], obs[on], r)
            self.q_target[r] = inverse_kinematics(self.prediction(r)[0], self.params)

    def prediction(self, rows: Any) -> tuple[np.ndarray, np.ndarray]:
        """The predicted contact points (m) and times (s) of ``rows``: the goal inference's or the tracker's."""
        if self.target == "tracker":
            return super().prediction(rows)
        return self.goal.pc[rows], self.goal.tc[rows]

    # ------------------------------------------------------------------ step
    def step(self, rows: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
        """HFM-v0's step; at a reach's contact its outcome is recorded and the session goes on to the
        next reach (terminated after the last one)."""
        pc_before = self.prediction(rows)[0].copy()
        reach_index = self.k[rows].copy()
        obs, reward, done, values = super().step(rows, actions)
        self.unsafe[rows] += values["unsafe_steps"]
        outcome = np.zeros(len(rows), dtype=int)
        terminated = done.copy()
        reach_unsafe = self.unsafe[rows].copy()
        for j in np.flatnonzero(done):
            i = int(rows[j])
            reach = self.current(i)
            outcome[j] = self._outcome(i, bool(values["is_success"][j]), pc_before[j], reach)
            self.successes[i] += outcome[j] == 0
            if self.k[i] + 1 < len(self.sessions[i]):
                self.k[i] += 1
                self.set_reach(i, self.current(i))
                self.arrived_at[i], self.live[i], self.cued[i], self.unsafe[i] = np.nan, False, False, 0
                terminated[j] = False
        # obs and values are the finished reach's (the next one's phase starts after the retract)
        values.update(
            reach_index=reach_index,
            reach_done=done,
            outcome=outcome,
            reach_unsafe_steps=reach_unsafe,
            session_successes=self.successes[rows].copy(),
            session_reaches_done=reach_index + done,
        )
        return obs, reward, terminated, values

    def _outcome(self, i: int, success: bool, pc: np.ndarray, reach: SessionReach) -> int:
        """Reach ``i``'s outcome code (``OUTCOMES``) at its contact; ``pc``: the prediction it was planned to."""
        if success:
            return 0
        inside = np.linalg.norm(self.tip[i] - reach.contact_point) <= self.tolerance
        on_time = inside and not np.isnan(self.arrived_at[i]) and bool(
            is_success(self.arrived_at[i : i + 1], self.contact_time[i : i + 1], np.zeros(1), self.t_s)[0]
        )
        if on_time and np.linalg.norm(self.tip_v[i]) > REST_SPEED:
            return OUTCOMES.index("moving")
        going = np.linalg.norm(pc - reach.contact_point) <= self.tolerance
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
            [np.broadcast_to(self._flat_buttons, (len(idx), self._flat_buttons.size)), cue_point, cue_age[:, None]],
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

    ## Rewards
    HFM-v0's per period, +-50 at each reach's contact.

    ## Episode End
    Terminated at the last reach's contact; truncated by ``max_episode_steps`` (the
    registration's 3000 periods, 60 s). ``info`` per step: HFM-v0's keys (of the current reach),
    and ``reach_index``, ``reach_done`` (a contact in this period), ``outcome`` (at a contact:
    ``OUTCOMES`` code 0 success, 1 late, 2 wrong place, 3 moving), ``reach_unsafe_steps`` (the
    reach's steps in violation so far), ``session_successes``, ``session_reaches_done``,
    ``button`` (the current reach's true button), ``goal_button``, ``goal_probability`` and
    ``posterior`` (the goal inference's).

    ## Arguments
    HFM-v0's (``hand`` defaults to ``"human"``, ``difficulty`` to 3), and:

    | argument | default | meaning |
    |---|---|---|
    | ``buttons`` | None | the layout: None (the default), an (n, 3) array (m) or a file (``hfm_env.buttons.load_layout``) |
    | ``session_reaches`` | 8 | reaches per session |
    | ``pause`` | (0.5, 2.0) | the idle pause before each reach, uniform (s) |
    | ``switch_share`` | 0.0 | the share of reaches that switch to another button |
    | ``cue_lead`` | None | the application announces the button this long (s) before the hand starts |
    | ``target`` | ``"goal"`` | the prediction: ``"goal"`` (goal inference) or ``"tracker"`` |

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
        }


class HFMCockpitVectorEnv(HFMVectorEnv):
    """N HFMCockpit-v0 sessions stepped together (``HFMVectorEnv``'s semantics, truncation after
    ``MAX_EPISODE_STEPS`` periods)."""

    core_class = CockpitCore
    env_class = HFMCockpitEnv

    def __init__(self, num_envs: int = 1, max_episode_steps: int = MAX_EPISODE_STEPS, nthread: int = 0, **kwargs: Any):
        super().__init__(num_envs, max_episode_steps, nthread, **kwargs)
