"""HFM-v0: the arm brings the button to a moving hand's predicted contact point."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces, utils

from hfm_env.action_map import ACTION_SCALE, END_MODES, action_from_params, params_from_action, representable
from hfm_env.core import OBS_DIM, OBS_LAYOUT, PENALTY, SUCCESS_REWARD, HFMCore, TaskView, check_options, row_info
from hfm_env.hands import ReachLike
from hfm_env.model import TIP_SITE, hand_model  # hand_model: the scene with the user's hand (visual only)

__all__ = [
    "ACTION_SCALE",
    "END_MODES",
    "OBS_DIM",
    "OBS_LAYOUT",
    "PENALTY",
    "SUCCESS_REWARD",
    "HFMEnv",
    "hand_model",
]
#: the one arm of the single env's core
_ROW = np.array([0])


class HFMEnv(gym.Env, utils.EzPickle):
    """
    ## Description
    A virtual-cockpit user reaches for a button that exists only in VR; the haptic
    feedback manipulator (HFM) must bring the real button (site ``button``) to the point
    ``pc`` where the hand will touch the control panel, before the contact time ``tc``,
    and stand still there. Every period ``T`` a tracker predicts (pc, tc) from the
    observed, noisy hand positions; the policy answers with the 7 parameters of a quintic
    trajectory (the paper's C) from the arm's current state to IK(pc), which a
    controller tracks until the next period (the paper's Fig. 2 and 6).

    The controller is MuJoCo's: each joint's motor is an affine actuator whose force
    ``ff + Kp (q_ref - q) + Kd (qd_ref - qd)`` saturates at +-180 Nm. ``ff`` is the
    rigid body's inverse dynamics (``mj_inverse`` without constraint forces) of the reference at
    the period's two ends,
    linear in between; ``Kp = 900 M_jj``, ``Kd = 60 M_jj`` (1/s^2, 1/s) with M_jj the
    joint's inertia at the period's start. A period runs as one ``mujoco.rollout``
    call; the button follows the commanded quintic to a few micro-radians.

    ## Action Space
    ``Box(-1, 1, (7,), float32)``, mapped linearly to the paper's C:

    | index | action | min | max | unit |
    |---|---|---|---|---|
    | 0, 2, 4 | c2 of joints 1, 2, 3 | -7.5 | 7.5 | rad/s^2 |
    | 1, 3, 5 | c3 of joints 1, 2, 3 | -100 | 100 | rad/s^3 |
    | 6 | tf, duration of the new motion | 0.1 | 3.0 | s |

    c0 = q and c1 = qdot are the current state; c4, c5 follow from q(tf) = IK(pc),
    qdot(tf) = 0. Out-of-range actions are clipped (counted in ``info``); non-finite
    actions raise ``ValueError``.

    ## Observation Space
    ``Box(low, high, (23,), float32)``; ``HFMEnv.observation_structure`` maps names to
    index slices.

    | index | observation | unit |
    |---|---|---|
    | 0-2 | joint angles q | rad |
    | 3-5 | joint speeds qdot | rad/s |
    | 6-8 | button position | m |
    | 9-11 | observed hand position (noisy) | m |
    | 12-14 | observed hand velocity (finite difference) | m/s |
    | 15-17 | predicted contact point pc (on the panel) | m |
    | 18 | predicted time to contact tc - t | s |
    | 19-21 | IK(pc), the objective configuration | rad |
    | 22 | time since the reach began | s |

    ## Rewards
    Per period: ``-(beta * alpha * T_moving + (1 - beta) * dP) - sum_k w_k * share_k``,
    where ``dP`` is the increase of the executed motion's P (Eq. 9, so the episode's sum is
    the paper's F of the executed motion), ``T_moving`` is T while the arm is moving, and
    ``share_k`` the share of simulation steps with a safety violation of kind k (the table
    below), weights ``w_k = 10``. At contact: +50 on success, -50 otherwise, so that succeeding outweighs
    any episode's cost (F of a typical reach is about 20).

    ``info["violations"]`` counts the period's simulation steps in violation, by kind;
    ``info["unsafe_steps"]`` counts the steps in violation of any kind (a step that breaks two
    limits counts once). Every limit is strict (a value on it is allowed); each is measured on
    the simulated arm at every simulation step (:func:`hfm_env.batch_control.violations`):

    | kind | a simulation step counts when (measured at the step's start, unless said) |
    |---|---|
    | ``v_ee`` | the button is faster than Vs = 1.866 m/s (ISO/TS 15066; MuJoCo's velocity sensor) |
    | ``torque`` | a motor's commanded torque (PD + feed-forward, before saturation) exceeds tau_max |
    | ``joint_limit`` | a joint angle is outside its range (1e-6 rad of slack) |
    | ``prohibited`` | the button is in SP: more than ``SP_TOLERANCE`` = 1 mm beyond the panel plane |
    | ``joint_speed`` | a joint is faster than qd_max = 100 deg/s |
    | ``joint_acceleration`` | during the step, ``abs(qd(t + h) - qd(t)) / h`` of a joint exceeds qdd_max |

    Speed and acceleration are the simulated arm's, not the commanded motion's: the arm's own
    state at every physics step, as for the joint range (a commanded motion within the limits
    that the arm overshoots still counts). With semi-implicit Euler the finite difference of
    the simulated speed over a step is exactly the acceleration MuJoCo applied in it (motor and
    joint-stop forces), so it carries no differentiation noise. The controller tracks a motion
    to about 0.01 rad/s and 1 rad/s^2, so a verified motion run at a limit can be counted in a
    step or two: the reference policy (50 development episodes, seeds 600000-600049) has no such
    step at difficulty 1 and one joint-acceleration step in each of 4 episodes at difficulty 2.

    ## Starting State
    The hand rests on the user's side; the arm starts from a configuration drawn from
    SE at rest. With the default hand (``hand="min-jerk"``) the reach (target on the panel;
    duration 1.8-2.6 s, or at difficulty 3 by Fitts' law of the start-to-target distance,
    0.76-0.98 s: ``hfm_env.reach.fitts_duration``) starts at t = 0. The human-like hand
    (``hand="human"``) starts a reaction time (about 0.32 s) later and reaches at human speed
    whatever the difficulty (the difficulty sets the targets and the switch); a replayed reach
    (``hand="replay"``) starts at its file's first sample.

    ## Episode End
    Terminated at the true contact time. Success: the button is within
    ``success_tolerance`` of the true contact point, slower than ``REST_SPEED`` = 0.05 m/s, and arrived
    (entered the tolerance for good) at least ``t_s`` earlier. Truncated by
    ``max_episode_steps`` (300 periods, 6 s, in the registration).

    ## Arguments
    | argument | default | meaning |
    |---|---|---|
    | ``period`` | 0.02 | re-planning period T (s) |
    | ``timestep`` | 0.002 | simulation step (s), <= 0.002, divides T |
    | ``beta`` | 0.5 | time/power weight of the reward |
    | ``alpha`` | 10.0 | time scale factor |
    | ``difficulty`` | 1 | 0: panel centre; 1: whole panel; 2: plus a mid-reach target switch; 3: as 2, human speed |
    | ``hand_noise`` | 0.002 | std of the observed hand position (m) |
    | ``success_tolerance`` | 0.01 | contact position tolerance (m) |
    | ``t_s`` | 0.1 | required arrival margin before contact (s) |
    | ``render_mode`` | None | ``"rgb_array"`` or ``"human"`` |
    | ``width``, ``height`` | 480, 480 | rgb_array size |
    | ``trajectory`` | ``"quintic"`` | the action's family: ``"quintic"`` (the table above) or ``"spline"`` |
    | ``end`` | ``"target"`` | where the motion ends: ``"target"``, IK(pc); ``"action"``, three more action numbers |
    | ``hand`` | ``"min-jerk"`` | the hand (``hfm_env.hands``): ``"min-jerk"``, ``"human"``, ``"replay"``, a ``Hand`` |
    | ``reaches`` | None | ``hand="replay"``: the reach file (CSV ``reach,t,x,y,z[,button]``, ``hfm_env.replay``) |
    | ``frame`` | ``"world"`` | ``hand="replay"``: ``"world"`` (as given) or ``"fit"`` (mapped onto HFM-v0's geometry) |

    With ``trajectory="spline"`` the action is ``Box(-1, 1, (16,))``: the 5 free control
    points of each joint's quintic B-spline (:class:`hfm_env.trajectory.QuinticSpline`, 4
    pieces), joint after joint, each mapped linearly onto [q_min - 0.5, q_max + 0.5] rad of
    its joint (``SPLINE_CONTROL_MARGIN``), then tf in [0.1, 3] s. The first and last two
    control points follow from the current state and from IK(pc) at rest, as c0, c1, c4 and
    c5 do for the quintic.

    With ``end="action"`` three numbers follow the family's: the motion's end configuration,
    each mapped linearly from [-1, 1] onto [q_min, q_max] of its joint (``HFMEnv.to_end``),
    instead of IK(pc). A policy can then continue a verified motion to where it was going, or
    stop, when the target moves and no verified motion to the new IK(pc) exists (the reference
    policy does; ``ReferencePolicy``).

    ## Version History
    * v0: initial version.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 50}  # noqa: RUF012
    #: the env core's class (a task's env sets its own)
    core_class: type[HFMCore] = HFMCore

    def __init__(self, render_mode: str | None = None, width: int = 480, height: int = 480, **settings: Any) -> None:
        """``settings``: the Arguments table's others (``HFMCore``'s keywords), checked by the core."""
        utils.EzPickle.__init__(self, render_mode=render_mode, width=width, height=height, **settings)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None; got {render_mode!r}")
        #: the one-arm core (:class:`hfm_env.core.HFMCore`): the state and the step
        self.core = core = self.core_class(1, **settings)
        self.params, self.family, self.action_map = core.params, core.family, core.action_map
        self.end, self.trajectory = core.action_map.end, core.trajectory
        self.hand, self.difficulty = core.hands[0], core.difficulty
        self.period, self.frame_skip, self.beta, self.alpha = core.period, core.frame_skip, core.beta, core.alpha
        self.hand_noise, self.tolerance, self.t_s = core.hand_noise, core.tolerance, core.t_s
        self.render_mode, self.width, self.height = render_mode, int(width), int(height)
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.period)}
        self.action_space = spaces.Box(-1.0, 1.0, (core.n_action,), np.float32)
        self.observation_space = spaces.Box(
            core.obs_low.astype(np.float32), core.obs_high.astype(np.float32), dtype=np.float32
        )
        self.model = core.model  # MuJoCo's view of the arm (``data``), for rendering and inspection
        self.data = mujoco.MjData(self.model)
        self._site = self.model.site(TIP_SITE).id
        self._renderer: Any = None
        self._viewer: Any = None
        self._ready = False

    # ------------------------------------------------------------------ API
    @property
    def observation_structure(self) -> dict[str, slice]:
        """Name -> index slice of the observation vector."""
        return self.task.layout

    params_from_action = staticmethod(params_from_action)
    action_from_params = staticmethod(action_from_params)
    representable = staticmethod(representable)

    @property
    def task(self) -> TaskView:
        """What a policy needs of the env: the action map, observation layout and task settings."""
        return TaskView(self.action_map, self.trajectory, self.beta, self.alpha, self.period, self.t_s)

    @property
    def t(self) -> float:
        """Time since the episode began (s)."""
        return float(self.core.t[0])

    @property
    def reach(self) -> ReachLike | None:
        """The episode's reach (None before the first reset)."""
        return self.core.reaches[0]

    @property
    def q_target(self) -> np.ndarray:
        """IK(pc), the objective configuration (rad), (3,)."""
        return self.core.q_target[0].copy()

    @property
    def predicted_contact(self) -> tuple[np.ndarray, float]:
        """The predicted contact point pc (m) and time tc (s) (HFM-v0: the tracker's)."""
        pc, tc = self.core.prediction(_ROW)
        return pc[0].copy(), float(tc[0])

    def to_params(self, action: np.ndarray) -> np.ndarray:
        """The family's parameter vector (SI) of an action in [-1, 1]^n (:class:`hfm_env.action_map.ActionMap`)."""
        return self.action_map.to_params(action)

    def to_action(self, params: np.ndarray, end: np.ndarray | None = None) -> np.ndarray:
        """The action (float32, clipped) of the family's parameters; with ``end="action"`` the end
        configuration ``end`` (rad; default the current IK(pc)) follows."""
        return self.action_map.to_action(params, self.q_target if end is None else end)

    def to_end(self, action: np.ndarray) -> np.ndarray:
        """The motion's end configuration (rad) of an action: IK(pc), or its last three numbers."""
        return self.action_map.to_end(action, self.q_target)

    def carries(self, params: np.ndarray) -> bool:
        """Whether the action can carry the family's parameter vector unclipped."""
        return self.action_map.carries(params)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        check_options(options)
        super().reset(seed=seed)
        obs, values = self.core.reset(0, self.np_random)
        self._ready = True
        self.core.sync(0, self.data)
        return obs, row_info(values, 0, self.core.info_keys)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        if not self._ready:
            raise RuntimeError("call reset() before step()")
        obs, reward, terminated, values = self.core.step(_ROW, self._check_action(action))
        self.core.sync(0, self.data)
        if self.render_mode == "human":
            self.render()
        return obs[0], float(reward[0]), bool(terminated[0]), False, row_info(values, 0, self.core.info_keys)

    def render(self) -> np.ndarray | None:
        if self.render_mode == "rgb_array":
            if self._renderer is None:
                self._renderer = mujoco.Renderer(self.model, self.height, self.width)
            self._renderer.update_scene(self.data)
            return self._renderer.render()
        if self.render_mode == "human":
            if self._viewer is None:
                from mujoco import viewer as mj_viewer

                self._viewer = mj_viewer.launch_passive(self.model, self.data)
            self._viewer.sync()
        return None

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None

    # ------------------------------------------------------------ internals
    def _get_obs(self) -> np.ndarray:
        """The observation now (``OBS_LAYOUT``), clipped into the observation space, float32 (23,)."""
        return self.core._get_obs(_ROW)[0]

    def _check_action(self, action: Any) -> np.ndarray:
        """The action as one row (1, n) of floats; ``ValueError`` if it is not n finite numbers."""
        n = self.core.n_action
        try:
            a = np.asarray(action, dtype=float).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"action must be {n} finite numbers in [-1, 1]; got {action!r}") from exc
        if a.shape != (n,) or not np.isfinite(a).all():
            raise ValueError(f"action must be {n} finite numbers in [-1, 1]; got {action!r}")
        return a[None]
