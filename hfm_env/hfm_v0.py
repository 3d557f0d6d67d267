"""HFM-v0: the arm brings the button to a moving hand's predicted contact point."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import mujoco
import mujoco.rollout
import numpy as np
from gymnasium import spaces, utils

from hfm_env.hands import ReachLike, make_hand
from hfm_env.kinematics import inverse_kinematics
from hfm_env.model import SCENE_XML, TIP_SITE, HFMParams, default_params, env_model
from hfm_env.model import hand_model as model_hand_model
from hfm_env.period import (
    KINDS,
    PeriodGrid,
    accelerations,
    controls,
    reference,
    results,
    rigid_body_feedforward,
    sp_level,
    violations,
)
from hfm_env.reach import DIFFICULTIES
from hfm_env.spec import ALPHA, BETA, C2_MAX, C3_MAX, PERIOD, REST_SPEED, SPLINE_CONTROL_MARGIN, T_S, TF_RANGE
from hfm_env.tracker import Tracker, tracker_time_scale
from hfm_env.trajectory import QUINTIC, cost_terms, make_family
from hfm_env.workspace import sample_initial_configurations

#: per-period penalty weights (each times the share of simulation steps in violation)
PENALTY = {
    "v_ee": 10.0,
    "torque": 10.0,
    "joint_limit": 10.0,
    "prohibited": 10.0,
    "joint_speed": 10.0,
    "joint_acceleration": 10.0,
}
#: terminal reward: +/- this at contact; it outweighs any episode's cost (F of a typical reach: about 20)
SUCCESS_REWARD = 50.0

#: where a motion ends: ``"target"``, IK(pc) (the paper's action); ``"action"``, an end configuration the
#: action carries (three more numbers), so that a policy can continue or stop a motion away from a target
#: that has just moved
END_MODES = ("target", "action")
#: the action's scale per entry of C: |c2| <= C2_MAX, |c3| <= C3_MAX (tf maps affinely onto TF_RANGE)
ACTION_SCALE = QUINTIC.join(np.full(3, C2_MAX), np.full(3, C3_MAX), 1.0)

# observation layout: name -> (slice, unit)
OBS_LAYOUT: dict[str, tuple[slice, str]] = {
    "q": (slice(0, 3), "rad"),
    "qd": (slice(3, 6), "rad/s"),
    "tip": (slice(6, 9), "m"),
    "hand": (slice(9, 12), "m"),
    "hand_velocity": (slice(12, 15), "m/s"),
    "pc": (slice(15, 18), "m"),
    "time_to_contact": (slice(18, 19), "s"),
    "q_target": (slice(19, 22), "rad"),
    "elapsed": (slice(22, 23), "s"),
}
OBS_DIM = max(sl.stop for sl, _ in OBS_LAYOUT.values())


def hand_model(scene: str = str(SCENE_XML)) -> mujoco.MjModel:
    """The scene with the user's hand added as a mocap sphere (visual only): a fresh copy of a compile
    cached per process (:func:`hfm_env.model.hand_model`)."""
    return model_hand_model(scene)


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
    the simulated arm at every simulation step (:func:`hfm_env.period.violations`):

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
    | ``shared_model`` | None | keyword only: another HFM-v0's ``model`` (same ``timestep``) to use, not a copy |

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

    def __init__(
        self,
        period: float = PERIOD,
        timestep: float = 0.002,
        beta: float = BETA,
        alpha: float = ALPHA,
        difficulty: int = 1,
        hand_noise: float = 0.002,
        success_tolerance: float = 0.01,
        t_s: float = T_S,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
        trajectory: str = "quintic",
        end: str = "target",
        hand: str | Any = "min-jerk",
        reaches: str | None = None,
        frame: str = "world",
        *,
        shared_model: mujoco.MjModel | None = None,
    ) -> None:
        utils.EzPickle.__init__(
            self,
            period,
            timestep,
            beta,
            alpha,
            difficulty,
            hand_noise,
            success_tolerance,
            t_s,
            render_mode,
            width,
            height,
            trajectory,
            end,
            hand,
            reaches,
            frame,
        )
        if end not in END_MODES:
            raise ValueError(f"end must be one of {list(END_MODES)}; got {end!r}")
        if not 0 < timestep <= 0.002:
            raise ValueError(f"timestep must be in (0, 0.002] s; got {timestep!r}")
        steps = period / timestep
        if period <= 0 or abs(steps - round(steps)) > 1e-9:
            raise ValueError(f"period must be a positive multiple of timestep {timestep} s; got {period!r}")
        if not 0.0 <= beta <= 1.0:
            raise ValueError(f"beta must be in [0, 1]; got {beta!r}")
        if difficulty not in DIFFICULTIES:
            raise ValueError(f"difficulty must be one of {list(DIFFICULTIES)}; got {difficulty!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None; got {render_mode!r}")
        self.params: HFMParams = default_params()
        #: the hand part (``hfm_env.hands``): draws each episode's reach
        self.hand = make_hand(hand, reaches, frame, self.params)
        self.period, self.frame_skip = float(period), round(steps)
        self.beta, self.alpha, self.difficulty = float(beta), float(alpha), int(difficulty)
        self.hand_noise, self.tolerance, self.t_s = float(hand_noise), float(success_tolerance), float(t_s)
        self.render_mode, self.width, self.height = render_mode, int(width), int(height)
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.period)}

        # semi-implicit Euler and affine motors, PD gains set each period, saturating in force (env_model)
        if shared_model is None:
            self.model = env_model(timestep)
        elif not (isinstance(shared_model, mujoco.MjModel) and shared_model.opt.timestep == timestep):
            raise ValueError(f"shared_model must be an HFM-v0 model with timestep {timestep} s; got {shared_model!r}")
        else:
            self.model = shared_model
        self.data = mujoco.MjData(self.model)
        self._site = self.model.site(TIP_SITE).id
        self._mocap = int(self.model.body("hand").mocapid[0])
        self._vel_adr = int(self.model.sensor("button_linvel").adr[0])
        self._pos_adr = int(self.model.sensor("button_pos").adr[0])
        self._ctrl_spec = int(mujoco.mjtState.mjSTATE_CTRL)
        self._state_spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self._nstate = mujoco.mj_stateSize(self.model, self._state_spec)
        # the feed-forward: the rigid body's inverse dynamics (no joint-limit or contact forces), compiled
        self._feedforward = rigid_body_feedforward(self.params)
        self._rollout = mujoco.rollout.Rollout(nthread=0)  # runs in the calling thread
        n = self.frame_skip
        self._state0 = np.empty((1, self._nstate))
        self._states = np.empty((1, n, self._nstate))
        self._sensors = np.empty((1, n, self.model.nsensordata))
        self._grid = PeriodGrid(n, timestep)  # the period's simulation instants and what depends on them
        self._s = self._grid.s
        prm = self.params
        self.trajectory = trajectory
        self.family = make_family(trajectory, 3)  # ValueError naming the allowed families
        if self.family.name != "quintic" and TF_RANGE[0] / self.family.segments < self.period:
            raise ValueError(f"period {self.period} s is longer than the spline's shortest piece")
        mid, half = (prm.q_min + prm.q_max) / 2, (prm.q_max - prm.q_min) / 2 + SPLINE_CONTROL_MARGIN
        m = self.family.n_vars // 3  # free control points of each joint, joint after joint
        self._ctrl_mid, self._ctrl_half = np.repeat(mid, m), np.repeat(half, m)  # the spline's action map
        self.end = end
        self._end_mid, self._end_half = (prm.q_min + prm.q_max) / 2, (prm.q_max - prm.q_min) / 2
        self._n_action = self.family.n_vars + (3 if end == "action" else 0)
        self.action_space = spaces.Box(-1.0, 1.0, (self._n_action,), np.float32)
        low = np.full(OBS_DIM, -2.0)
        high = np.full(OBS_DIM, 2.0)
        for name, lo, hi in (
            ("q", prm.q_min - 0.5, prm.q_max + 0.5),
            ("qd", -3 * prm.qd_max, 3 * prm.qd_max),
            ("hand_velocity", -5.0, 5.0),
            ("time_to_contact", -1.0, 5.0),
            ("q_target", prm.q_min, prm.q_max),
            ("elapsed", 0.0, 10.0),
        ):
            sl = OBS_LAYOUT[name][0]
            low[sl], high[sl] = lo, hi
        low, high = low.astype(np.float32).astype(float), high.astype(np.float32).astype(float)
        self.observation_space = spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)
        self._obs_low, self._obs_high = low, high
        self._q_lo, self._q_hi = prm.q_min - 1e-6, prm.q_max + 1e-6  # the joint range, 1e-6 rad of slack
        self._sp_level = sp_level(prm)  # the button is in SP beyond SP_TOLERANCE (PanelArea.in_prohibited)
        self.tracker = Tracker(
            prm.panel, noise=self.hand_noise, time_scale=tracker_time_scale(self.difficulty), onset=self.hand.onset
        )
        self._renderer: Any = None
        self._viewer: Any = None
        self.reach: ReachLike | None = None

    # ------------------------------------------------------------------ API
    @property
    def observation_structure(self) -> dict[str, slice]:
        """Name -> index slice of the observation vector."""
        return {k: v[0] for k, v in OBS_LAYOUT.items()}

    @staticmethod
    def params_from_action(action: np.ndarray) -> np.ndarray:
        """The paper's C (SI) of an action in [-1, 1]^7 (or of a batch of them, (N, 7))."""
        a = np.asarray(action, dtype=float)
        c = a * ACTION_SCALE
        c[..., -1] = TF_RANGE[0] + 0.5 * (a[..., -1] + 1.0) * (TF_RANGE[1] - TF_RANGE[0])
        return c

    @staticmethod
    def representable(params: np.ndarray) -> bool:
        """Whether the paper's C (SI) lies inside the action's physical ranges (no clipping)."""
        c = np.asarray(params, dtype=float)
        return bool(np.all(np.abs(c[:-1]) <= ACTION_SCALE[:-1]) and TF_RANGE[0] <= c[-1] <= TF_RANGE[1])

    @staticmethod
    def action_from_params(params: np.ndarray) -> np.ndarray:
        """The action in [-1, 1]^7 (float32, clipped) that encodes the paper's C."""
        c = np.asarray(params, dtype=float)
        a = c / ACTION_SCALE
        a[-1] = 2.0 * (c[-1] - TF_RANGE[0]) / (TF_RANGE[1] - TF_RANGE[0]) - 1.0
        return np.clip(a, -1.0, 1.0).astype(np.float32)

    def to_params(self, action: np.ndarray) -> np.ndarray:
        """The family's parameter vector (SI) of an action in [-1, 1]^n (the quintic's: :meth:`params_from_action`).

        With ``end="action"`` the action's last three numbers (the end, :meth:`to_end`) are not part of it.
        """
        a = np.asarray(action, dtype=float)[: self.family.n_vars]
        if self.family.name == "quintic":
            return self.params_from_action(a)
        c = np.empty(a.shape)
        c[:-1] = self._ctrl_mid + a[:-1] * self._ctrl_half
        c[-1] = TF_RANGE[0] + 0.5 * (a[-1] + 1.0) * (TF_RANGE[1] - TF_RANGE[0])
        return c

    def to_action(self, params: np.ndarray, end: np.ndarray | None = None) -> np.ndarray:
        """The action (float32, clipped) of the family's parameters (quintic: :meth:`action_from_params`).

        With ``end="action"`` the motion's end configuration ``end`` (rad; default the current
        IK(pc)) follows, mapped linearly from [q_min, q_max] onto [-1, 1].
        """
        if self.family.name == "quintic":
            a = self.action_from_params(params)
        else:
            c = np.asarray(params, dtype=float)
            a = np.empty(c.shape)
            a[:-1] = (c[:-1] - self._ctrl_mid) / self._ctrl_half
            a[-1] = 2.0 * (c[-1] - TF_RANGE[0]) / (TF_RANGE[1] - TF_RANGE[0]) - 1.0
            a = np.clip(a, -1.0, 1.0).astype(np.float32)
        if self.end == "action":
            q_end = self._q_target if end is None else np.asarray(end, dtype=float)
            a_end = np.clip((q_end - self._end_mid) / self._end_half, -1.0, 1.0).astype(np.float32)
            a = np.concatenate([a, a_end])
        return a

    def to_end(self, action: np.ndarray) -> np.ndarray:
        """The motion's end configuration (rad) of an action: IK(pc), or with ``end="action"`` its
        last three numbers mapped from [-1, 1] onto [q_min, q_max]."""
        if self.end != "action":
            return self._q_target.copy()
        return self._end_mid + np.asarray(action, dtype=float)[-3:] * self._end_half

    def carries(self, params: np.ndarray) -> bool:
        """Whether the action can carry the family's parameter vector unclipped (quintic: :meth:`representable`)."""
        if self.family.name == "quintic":
            return self.representable(params)
        c = np.asarray(params, dtype=float)
        inside = np.abs(c[:-1] - self._ctrl_mid) <= self._ctrl_half
        return bool(c.shape == (self.family.n_vars,) and np.all(inside) and TF_RANGE[0] <= c[-1] <= TF_RANGE[1])

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        accepted: tuple[str, ...] = ()  # the option keys reset reads (none so far)
        if options is not None and not isinstance(options, dict):
            raise ValueError(f"options must be a dict or None; got {options!r}")
        unknown = sorted(map(repr, set(options or {}) - set(accepted)))
        if unknown:
            raise ValueError(f"options has unknown keys {', '.join(unknown)}; accepted: {list(accepted) or 'none'}")
        super().reset(seed=seed)
        self.reach = self.hand.draw(self.np_random, self.difficulty, self.params)
        q0 = sample_initial_configurations(1, int(self.np_random.integers(2**31)), self.params)[0]
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = q0
        self.data.mocap_pos[self._mocap] = self.reach.start
        mujoco.mj_forward(self.model, self.data)
        self.t = 0.0
        self.tracker.reset()
        self._hand_prev: np.ndarray | None = None
        self._observe_hand()
        self._plan = None  # (coeffs (6, 3), tf), starting at the current period
        self._p2 = 0.0  # running integral of sum (qd tau)^2
        self._arrived_at: float | None = None
        self._clipped = 0
        return self._get_obs(), self._info({})

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        ctrl = self._begin_period(action)
        self._run_period(ctrl)
        return self._end_period(ctrl)

    # ------------------------------------------------------------ a period in three parts
    # (hfm_env.vector.HFMVectorEnv runs the middle one for all its envs in one batched call)
    def _begin_period(self, action: np.ndarray) -> np.ndarray:
        """The action's motion, the period's reference and controls; the state at its start in ``_state0``."""
        if self.reach is None:
            raise RuntimeError("call reset() before step()")
        self._start_plan(self._action_params(action), self._q_end)
        q_ref, qd_ref, qdd_ref = self._reference()  # at the n + 1 simulation instants of the period
        return self._period_controls(q_ref, qd_ref, qdd_ref)

    def _run_period(self, ctrl: np.ndarray) -> None:
        """One ``mujoco.rollout`` call of the period from ``_state0``; fills ``_states`` and ``_sensors``."""
        self._rollout.rollout(
            [self.model],
            [self.data],
            self._state0,
            ctrl[None],
            control_spec=self._ctrl_spec,
            skip_checks=True,
            nstep=self.frame_skip,
            state=self._states,
            sensordata=self._sensors,
        )

    def _end_period(self, ctrl: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Everything after the physics: the state, power, safety, hand, reward and observation."""
        qs, vs, tips, saturated, power = self._finish_period(ctrl)
        d_p = self._add_power(power)
        moving = float(np.abs(qs[-1] - qs[0]).max()) > 1e-4  # T_moving = T
        counts = self._safety(qs, vs, tips, saturated, self._qds, self._qdds)
        self._update_hand()
        self._track_arrival()
        terminated = self.t >= self.reach.contact_time - 1e-9
        success = terminated and self._success()
        reward, reward_info = self._get_rew(moving, d_p, counts, terminated, success)
        observation = self._get_obs()
        info = self._info(reward_info, counts)
        info["is_success"] = bool(success)
        if self.render_mode == "human":
            self.render()
        return observation, reward, bool(terminated), False, info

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
    def _observe_hand(self, true: np.ndarray | None = None) -> None:
        if true is None:
            true = self.reach.position(self.t)
        obs = true + self.np_random.normal(0.0, self.hand_noise, 3)
        self._hand_vel = np.zeros(3) if self._hand_prev is None else (obs - self._hand_prev) / self.period
        self._hand_prev = obs
        self._hand_obs = obs
        self.tracker.observe(self.t, obs)
        self._pc, self._tc = self.tracker.predict()
        self._q_target = inverse_kinematics(self._pc, self.params)

    def _action_params(self, action: np.ndarray) -> np.ndarray:
        """The paper's C of a step's action, the action validated and clipped into [-1, 1]^7.

        Parameters
        ----------
        action : array_like
            7 finite numbers (dimensionless, in [-1, 1]; any shape that flattens to 7).
            Out-of-range entries are clipped; each clipped action adds one to
            ``info["actions_clipped"]``.

        Returns
        -------
        np.ndarray
            C = (c2, c3 of joints 1, 2, 3 interleaved, tf), shape (7,): rad/s^2, rad/s^3, s.

        Raises
        ------
        ValueError
            The action is not 7 numbers or not finite; the message shows it.
        """
        n = self._n_action
        try:
            a = np.asarray(action, dtype=float).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"action must be {n} finite numbers in [-1, 1]; got {action!r}") from exc
        if a.shape != (n,):
            raise ValueError(f"action must be {n} finite numbers in [-1, 1]; got {action!r}")
        if not np.abs(a).max() <= 1.0:  # one reduction in the usual case; NaN lands here too
            if not np.isfinite(a).all():
                raise ValueError(f"action must be {n} finite numbers in [-1, 1]; got {action!r}")
            self._clipped += 1
            a = np.clip(a, -1.0, 1.0)
        self._q_end = self.to_end(a)
        return self.to_params(a)

    def _start_plan(self, c: np.ndarray, end: np.ndarray | None = None) -> None:
        """The motion from the current state to ``end`` (default IK(pc)) with the action's free parameters.

        Only its first period is ever run (the next action re-plans); a spline's first piece
        lasts at least ``TF_RANGE[0] / 4`` (0.025 s), longer than a period, so the first piece's
        coefficients hold for the whole period, as the quintic's do.
        """
        end = self._q_target if end is None else end
        if self.family.name == "quintic":
            coeffs = QUINTIC.coefficients_of_params(c, self.data.qpos, self.data.qvel, end)
        else:
            traj = self.family.trajectory(self.family.from_params(c), self.data.qpos, self.data.qvel, end)
            coeffs = traj.coeffs[0]
        self._plan = (coeffs.T, float(c[-1]))  # ascending powers x joints

    def _reference(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Commanded (q, qd, qdd) at the period's n + 1 simulation instants, each (n + 1, 3).

        The plan starts now; after its tf the end state is held (:func:`hfm_env.period.reference`).
        """
        coeffs, tf = self._plan
        q, qd, qdd = reference(self._grid, coeffs[None], np.array([tf]))
        return q[0], qd[0], qdd[0]

    def _simulate_period(
        self, q_ref: np.ndarray, qd_ref: np.ndarray, qdd_ref: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Track the reference for one period T (one ``mujoco.rollout`` call); advance ``data`` and ``t``.

        Tracking controller, run inside MuJoCo: inverse-dynamics feed-forward of the reference
        plus PD feedback, ``tau = ff + Kp (q_ref - q) + Kd (qd_ref - qd)``, ``Kp = KP M_jj``,
        ``Kd = KD M_jj``, gains scheduled on the inertia at the period's start, ``ff`` the rigid
        body's inverse dynamics (:func:`hfm_env.period.rigid_body_feedforward`: ``mj_inverse``
        without constraint forces, no push against a joint stop) of the reference at the period's
        ends, with the acceleration of the middle of the adjacent simulation step, and linear
        between them. Each actuator is affine
        (force = ctrl - Kp q - Kd qd) and saturates at +-tau_max. MuJoCo integrates with
        semi-implicit Euler (set in ``__init__``), so the feed-forward's acceleration is the
        one the arm gets.

        Parameters
        ----------
        q_ref, qd_ref, qdd_ref : np.ndarray
            Commanded joint angles (rad), speeds (rad/s) and accelerations (rad/s^2) at the
            period's n + 1 simulation instants, each (n + 1, 3).

        Returns
        -------
        qs : np.ndarray
            Joint angles (rad) at the start of each of the n simulation steps, (n, 3).
        vs : np.ndarray
            Button velocity (m/s) at each step's start, (n, 3).
        tips : np.ndarray
            Button position (m) at each step's start, (n, 3).
        saturated : np.ndarray
            Whether each joint's commanded torque exceeds tau_max (Nm) at each step, (n, 3) bool.
        power : np.ndarray
            Joint powers ``qd tau`` (W) of the torques the saturating motors apply, (n, 3).

        ``qs``, ``vs`` and ``tips`` are views of the env's buffers, valid until the next period.
        """
        ctrl = self._period_controls(q_ref, qd_ref, qdd_ref)
        self._run_period(ctrl)
        return self._finish_period(ctrl)

    def _period_controls(self, q_ref: np.ndarray, qd_ref: np.ndarray, qdd_ref: np.ndarray) -> np.ndarray:
        """The period's PD gains (written into the model) and controls, (n, 3); its start state in ``_state0``
        (:func:`hfm_env.period.controls`)."""
        model, d = self.model, self.data
        ctrl, kp, kd = controls(self._grid, q_ref[None], qd_ref[None], qdd_ref[None], self._feedforward)
        self._gains = (kp[0], kd[0])
        model.actuator_biasprm[:, 1], model.actuator_biasprm[:, 2] = -kp[0], -kd[0]
        mujoco.mj_getState(model, d, self._state0[0], self._state_spec)
        return ctrl[0]

    def _finish_period(self, ctrl: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The period's results from ``_states`` and ``_sensors``: advance ``data`` and ``t``
        (see :meth:`_simulate_period` for what is returned; :func:`hfm_env.period.results`)."""
        kp, kd = self._gains
        mujoco.mj_setState(self.model, self.data, self._states[0, -1], self._state_spec)
        self.t += self.model.opt.timestep * self.frame_skip
        qs, qds, saturated, power = results(
            self._state0, self._states, ctrl[None], kp[None], kd[None], self.params.tau_max
        )
        # the simulated joint speeds at each step's start and accelerations during it, for _safety
        self._qds, self._qdds = qds[0], accelerations(qds, self._states, self.model.opt.timestep)[0]
        vs = self._sensors[0, :, self._vel_adr : self._vel_adr + 3]
        tips = self._sensors[0, :, self._pos_adr : self._pos_adr + 3]
        return qs[0], vs, tips, saturated[0], power[0]

    def _add_power(self, power: np.ndarray) -> float:
        """Add a period's joint powers to the executed motion's P (Eq. 9); return P's increase.

        Parameters
        ----------
        power : np.ndarray
            Joint powers (W) at each simulation step of the period, (n, 3).

        Returns
        -------
        float
            dP, the increase of ``P = sqrt(integral of sum (qd tau)^2 dt)`` (W s^(1/2)).
        """
        p_before = math.sqrt(self._p2)
        self._p2 += float(np.vdot(power, power)) * self.model.opt.timestep
        return math.sqrt(self._p2) - p_before

    def _safety(
        self,
        qs: np.ndarray,
        vs: np.ndarray,
        tips: np.ndarray,
        saturated: np.ndarray,
        qds: np.ndarray | None = None,
        qdds: np.ndarray | None = None,
    ) -> dict[str, int]:
        """Simulation steps of the period in violation, by kind (:func:`hfm_env.period.violations`).

        Parameters
        ----------
        qs, vs, tips : np.ndarray
            Joint angles (rad), button velocity (m/s) and position (m) at each step, (n, 3).
        saturated : np.ndarray
            Torque saturation per joint and step, (n, 3) bool.
        qds, qdds : np.ndarray, optional
            Joint speeds (rad/s) at each step's start and accelerations (rad/s^2) during it,
            (n, 3); not given: zero (the arm at rest, for counting the other kinds alone).

        Also sets ``self._unsafe_steps``: the steps in violation of any kind (a step
        that breaks two limits counts once).
        """
        prm = self.params
        qds = np.zeros(qs.shape) if qds is None else qds
        qdds = np.zeros(qs.shape) if qdds is None else qdds
        counts, unsafe = violations(
            qs[None],
            vs[None],
            tips[None],
            saturated[None],
            prm.v_max_ee,
            self._q_lo,
            self._q_hi,
            prm.panel.normal,
            self._sp_level,
            qds[None],
            qdds[None],
            prm.qd_max,
            prm.qdd_max,
        )
        self._unsafe_steps = int(unsafe[0])
        return {k: int(v) for k, v in zip(KINDS, counts[0], strict=True)}

    def _update_hand(self) -> None:
        """Move the hand to its true position at ``t``, update MuJoCo's derived quantities, observe the hand."""
        hand = self.reach.position(self.t)
        self.data.mocap_pos[self._mocap] = hand
        mujoco.mj_forward(self.model, self.data)
        self._observe_hand(hand)

    def _track_arrival(self) -> None:
        err = math.dist(self.data.site_xpos[self._site], self.reach.contact_point)
        if err <= self.tolerance:
            if self._arrived_at is None:
                self._arrived_at = self.t
        else:
            self._arrived_at = None

    def _tip_speed(self) -> float:
        return float(np.linalg.norm(self.data.sensordata[self._vel_adr : self._vel_adr + 3]))

    def _success(self) -> bool:
        if self._arrived_at is None:
            return False
        return self._tip_speed() <= REST_SPEED and self.reach.contact_time - self._arrived_at >= self.t_s - 1e-9

    def _get_rew(
        self, moving: bool, d_p: float, counts: dict[str, int], terminated: bool, success: bool
    ) -> tuple[float, dict[str, float]]:
        """The period's reward and its terms (the class docstring's Rewards).

        Parameters
        ----------
        moving : bool
            Whether the arm moved during the period (then the time term counts T, s).
        d_p : float
            Increase of the executed motion's P (Eq. 9) over the period (W s^(1/2)).
        counts : dict of str to int
            Simulation steps of the period in violation, by kind (keys of ``PENALTY``).
        terminated : bool
            Whether the period ends at contact (then the +-``SUCCESS_REWARD`` bonus is added).
        success : bool
            Whether the contact succeeded (read only when ``terminated``).

        Returns
        -------
        reward : float
            ``reward_time + reward_power + reward_safety`` (+-``SUCCESS_REWARD`` at contact).
        reward_info : dict of str to float
            ``reward_time`` = -beta alpha T_moving, ``reward_power`` = -(1 - beta) dP,
            ``reward_safety`` = -sum_k w_k share_k.
        """
        time_term, power_term = cost_terms(self.beta, self.alpha, self.period if moving else 0.0, d_p)
        penalty = sum(PENALTY[k] * v for k, v in counts.items()) / self.frame_skip
        reward = -(time_term + power_term) - penalty
        if terminated:
            reward += SUCCESS_REWARD if success else -SUCCESS_REWARD
        reward_info = {"reward_time": -time_term, "reward_power": -power_term, "reward_safety": -penalty}
        return float(reward), reward_info

    def _get_obs(self) -> np.ndarray:
        """The observation (``OBS_LAYOUT``), clipped into the observation space, float32 (23,)."""
        d = self.data
        obs = np.concatenate(
            [
                d.qpos,
                d.qvel,
                d.site_xpos[self._site],
                self._hand_obs,
                self._hand_vel,
                self._pc,
                [self._tc - self.t],
                self._q_target,
                [self.t],
            ]
        )
        return np.minimum(np.maximum(obs, self._obs_low), self._obs_high).astype(np.float32)

    def _info(self, terms: dict[str, float], counts: dict[str, int] | None = None) -> dict[str, Any]:
        reach = self.reach
        tip = self.data.site_xpos[self._site]
        arrived = self._arrived_at is not None
        margin = reach.contact_time - self._arrived_at if arrived else 0.0
        return {
            **terms,
            "violations": dict(counts or dict.fromkeys(PENALTY, 0)),
            # simulation steps of the period in violation of any kind (each step once)
            "unsafe_steps": int(self._unsafe_steps if counts else 0),
            "arrived": arrived,  # the button is within tolerance of the true contact point
            "arrival_margin": float(margin),  # s before contact (0 when not arrived)
            "prediction_error": math.dist(self._pc, reach.contact_point),
            "contact_error": math.dist(tip, reach.contact_point),
            "predicted_contact_point": self._pc.copy(),
            "predicted_contact_time": float(self._tc),
            "actions_clipped": int(self._clipped),
            "is_success": False,
        }
