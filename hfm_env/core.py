"""HFM-v0's one env core: every stage of a step as array operations over N arms' explicit state.

:class:`HFMCore` holds the state of N arms (physics, power, arrival, hands, trackers, random
streams) as arrays and runs a reset of one arm or a step of any of them: the actions' motions
(the family's :class:`hfm_env.action_map.ActionMap`), the reference, the gains and feed-forward
(:mod:`hfm_env.batch_control`), ONE ``mujoco.rollout`` call of every arm's period, the results, the
safety counts, the power, the hands (:class:`hfm_env.reach.ReachBatch`), the trackers
(:class:`hfm_env.tracker.TrackerBatch`), the IK of the predicted contact points, arrival, success,
reward (through :func:`hfm_env.trajectory.cost_terms`) and the observation. The single env
:class:`hfm_env.hfm_v0.HFMEnv` is its N = 1 case, the vector env
:class:`hfm_env.vector.HFMVectorEnv` its N case; both only check arguments, seed and format.

The model is one for all arms and never written to: each arm's PD gains are controls
(``hfm_env.model.env_model(split_gains=True)``: the same forces as affine motors).
"""

from __future__ import annotations

import copy
import reprlib
from dataclasses import dataclass
from typing import Any

import mujoco
import mujoco.rollout
import numpy as np

from hfm_env.action_map import ActionMap
from hfm_env.hands import ReachLike, make_hand
from hfm_env.kinematics import forward_kinematics, inverse_kinematics, tip_velocity
from hfm_env.model import HFMParams, default_params, env_model
from hfm_env.reach import DIFFICULTIES, Reach, ReachBatch
from hfm_env.tracker import TrackerBatch, tracker_time_scale
from hfm_env.batch_control import (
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
from hfm_env.settings import ALPHA, BETA, PERIOD, REST_SPEED, T_S, TF_RANGE
from hfm_env.trajectory import cost_terms, make_family
from hfm_env.workspace import sample_initial_configurations

#: per-period penalty weights (each times the share of simulation steps in violation)
PENALTY = dict.fromkeys(KINDS, 10.0)
#: terminal reward: +/- this at contact; it outweighs any episode's cost (F of a typical reach: about 20)
SUCCESS_REWARD = 50.0
#: the most threads of the batched rollout (each holds an MjData; more than the cores only add overhead)
MAX_NTHREAD = 256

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
#: the info keys of a step, in order (``violations`` a dict of ``KINDS``); a reset's lack the three rewards
STEP_INFO = (
    "reward_time",
    "reward_power",
    "reward_safety",
    "violations",
    "unsafe_steps",
    "arrived",
    "arrival_margin",
    "prediction_error",
    "contact_error",
    "predicted_contact_point",
    "predicted_contact_time",
    "actions_clipped",
    "is_success",
)


@dataclass(frozen=True)
class TaskView:
    """What a policy needs of an HFM-v0 env: its action map, observation layout and the task's settings.

    ``ReferencePolicy`` and ``SafetyShield`` act through it (``HFMEnv.task``), not through the env.
    """

    #: the action <-> the family's parameters and the motion's end
    action_map: ActionMap
    #: the trajectory family's name (``hfm_env.trajectory.FAMILIES``)
    trajectory: str
    #: the reward's time/power weight and time scale
    beta: float
    alpha: float
    #: the re-planning period T (s) and the required arrival margin before contact (s)
    period: float
    t_s: float

    @property
    def layout(self) -> dict[str, slice]:
        """Name -> index slice of the observation vector (``OBS_LAYOUT``)."""
        return {k: v[0] for k, v in OBS_LAYOUT.items()}


def observation_bounds(params: HFMParams) -> tuple[np.ndarray, np.ndarray]:
    """The observation space's bounds (``OBS_LAYOUT``), float32 values as float64 arrays."""
    low, high = np.full(OBS_DIM, -2.0), np.full(OBS_DIM, 2.0)
    for name, lo, hi in (
        ("q", params.q_min - 0.5, params.q_max + 0.5),
        ("qd", -3 * params.qd_max, 3 * params.qd_max),
        ("hand_velocity", -5.0, 5.0),
        ("time_to_contact", -1.0, 5.0),
        ("q_target", params.q_min, params.q_max),
        ("elapsed", 0.0, 10.0),
    ):
        sl = OBS_LAYOUT[name][0]
        low[sl], high[sl] = lo, hi
    return low.astype(np.float32).astype(float), high.astype(np.float32).astype(float)


#: the keys ``reset(options=...)`` accepts (none so far)
RESET_OPTIONS: tuple[str, ...] = ()


def check_options(options: Any) -> None:
    """``reset``'s ``options``: None or a dict of ``RESET_OPTIONS`` keys (ValueError naming the others)."""
    if options is None:
        return
    if not isinstance(options, dict):
        raise ValueError(f"options must be a dict or None; got {reprlib.repr(options)}")
    unknown = sorted(map(repr, set(options) - set(RESET_OPTIONS)))
    if unknown:
        raise ValueError(f"options has unknown keys {', '.join(unknown)}; accepted: {list(RESET_OPTIONS) or 'none'}")


def row_info(values: dict[str, Any], k: int, keys: tuple[str, ...] = STEP_INFO) -> dict[str, Any]:
    """Row ``k``'s info dict (Python scalars, arrays copied) of :meth:`HFMCore.step`'s or ``reset``'s values."""
    out: dict[str, Any] = {}
    for key in keys:
        if key not in values:
            continue
        v = values[key]
        if isinstance(v, dict):
            out[key] = {kind: int(c[k]) for kind, c in v.items()}
        elif np.ndim(v) > 1:
            out[key] = np.array(v[k])
        else:
            out[key] = v[k].item()
    return out


def track_arrival(arrived_at: np.ndarray, t: np.ndarray, inside: np.ndarray) -> np.ndarray:
    """When each button entered the tolerance for good (s; nan: outside now), after a period ending at ``t``."""
    return np.where(inside, np.where(np.isnan(arrived_at), t, arrived_at), np.nan)


def is_success(arrived_at: np.ndarray, contact_time: np.ndarray, tip_speed: np.ndarray, t_s: float) -> np.ndarray:
    """A contact succeeds: arrived (``arrived_at`` not nan) at least ``t_s`` (s) before ``contact_time`` (1e-9 s of
    slack), the button no faster than ``REST_SPEED`` (m/s); limits inclusive."""
    return (tip_speed <= REST_SPEED) & (contact_time - arrived_at >= t_s - 1e-9)


class HFMCore:
    """The state and the batched step of ``num`` HFM-v0 arms (the class docstring of ``HFMEnv`` says what).

    Parameters
    ----------
    num : int
        Number of arms (>= 1).
    nthread : int
        Threads of the batched rollout, in [0, ``MAX_NTHREAD``] (0: the calling thread).
    period, timestep, beta, alpha, difficulty, hand_noise, success_tolerance, t_s, trajectory, end, hand, reaches, frame
        ``HFMEnv``'s arguments (its Arguments table), checked here.

    Raises
    ------
    ValueError
        An argument out of its range, named with its value and the range.
    """

    #: the info keys of a step (a task's core adds its own)
    info_keys: tuple[str, ...] = STEP_INFO

    def __init__(
        self,
        num: int = 1,
        nthread: int = 0,
        *,
        period: float = PERIOD,
        timestep: float = 0.002,
        beta: float = BETA,
        alpha: float = ALPHA,
        difficulty: int = 1,
        hand_noise: float = 0.002,
        success_tolerance: float = 0.01,
        t_s: float = T_S,
        trajectory: str = "quintic",
        end: str = "target",
        hand: Any = "min-jerk",
        reaches: str | None = None,
        frame: str = "world",
    ) -> None:
        if not 0 < timestep <= 0.002:
            raise ValueError(f"timestep must be in (0, 0.002] s; got {timestep!r}")
        steps = period / timestep
        if period <= 0 or abs(steps - round(steps)) > 1e-9:
            raise ValueError(f"period must be a positive multiple of timestep {timestep} s; got {period!r}")
        if not 0.0 <= beta <= 1.0:
            raise ValueError(f"beta must be in [0, 1]; got {beta!r}")
        if difficulty not in DIFFICULTIES:
            raise ValueError(f"difficulty must be one of {list(DIFFICULTIES)}; got {difficulty!r}")
        self.params: HFMParams = default_params()
        prm = self.params
        self.family = make_family(trajectory, 3)  # ValueError naming the allowed families
        self.trajectory = trajectory
        if TF_RANGE[0] / self.family.segments < period:
            raise ValueError(f"period {period} s is longer than the spline's shortest piece")
        self.action_map = ActionMap(self.family, end, prm)  # ValueError naming the end modes
        #: numbers per action: the action map's (a task's core may add its own)
        self.n_action = self.action_map.n
        first = make_hand(hand, reaches, frame, prm)
        #: each arm's hand part (a replayed file's position is each arm's own)
        self.hands = [first, *(copy.deepcopy(first) for _ in range(num - 1))]
        self.num, self.period, self.frame_skip = num, float(period), round(steps)
        self.timestep = float(timestep)
        self.beta, self.alpha, self.difficulty = float(beta), float(alpha), int(difficulty)
        self.hand_noise, self.tolerance, self.t_s = float(hand_noise), float(success_tolerance), float(t_s)
        self.obs_low, self.obs_high = observation_bounds(prm)
        self.q_lo, self.q_hi = prm.q_min - 1e-6, prm.q_max + 1e-6  # the joint range, 1e-6 rad of slack
        self.sp_level = sp_level(prm)  # the button is in SP beyond SP_TOLERANCE (PanelArea.in_prohibited)
        self.grid = PeriodGrid(self.frame_skip, timestep)  # the period's simulation instants
        self.feedforward = rigid_body_feedforward(prm)  # batched over the arms (compiled C)
        self.penalty = np.array([PENALTY[k] for k in KINDS]) / self.frame_skip

        # physics: one model for all arms, never written to (each arm's PD gains are controls)
        self.model = env_model(timestep, split_gains=True)
        self.state_spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self.ctrl_spec = int(mujoco.mjtState.mjSTATE_CTRL)
        nstate, n = mujoco.mj_stateSize(self.model, self.state_spec), self.frame_skip
        self.mocap = int(self.model.body("hand").mocapid[0])
        self._vel_adr = int(self.model.sensor("button_linvel").adr[0])
        self._pos_adr = int(self.model.sensor("button_pos").adr[0])
        self._nu = self.model.nu // 3
        self._rollout = mujoco.rollout.Rollout(nthread=nthread)
        self._models = [self.model] * num
        self._scratch = [mujoco.MjData(self.model) for _ in range(max(1, nthread))]
        self._ctrl = np.empty((num, n, self.model.nu))  # -Kp, -Kd, the force
        self._states, self._sensors = np.empty((num, n, nstate)), np.empty((num, n, self.model.nsensordata))
        self._noise = np.empty((num, 3))

        # the arms' state (arrays over the arms)
        self.state = np.empty((num, nstate))  # mjSTATE_FULLPHYSICS: time, qpos, qvel, ...
        self.t, self.p2 = np.zeros(num), np.zeros(num)  # s; running integral of sum (qd tau)^2
        self.arrived_at = np.full(num, np.nan)  # nan: not arrived
        self.clipped = np.zeros(num, dtype=int)
        self.hand_obs, self.hand_prev, self.hand_vel, self.hand_true = (np.zeros((num, 3)) for _ in range(4))
        self.q_target, self.tip, self.tip_v = (np.zeros((num, 3)) for _ in range(3))
        self.reaches: list[ReachLike | None] = [None] * num
        self.contact_point, self.contact_time = np.zeros((num, 3)), np.zeros(num)
        self.rngs: list[np.random.Generator | None] = [None] * num
        self._batch = ReachBatch([Reach(np.zeros(3), np.zeros(3), 1.0)] * num)
        scale = tracker_time_scale(self.difficulty)
        self.trackers = TrackerBatch(prm.panel, num, noise=self.hand_noise, time_scale=scale, onset=first.onset)

    # ------------------------------------------------------------------ reset
    def reset(self, i: int, rng: np.random.Generator) -> tuple[np.ndarray, dict[str, Any]]:
        """Start arm ``i``'s episode from its random stream ``rng``: its observation (float32) and info values.

        ``rng`` draws the reach (the hand part's ``draw``), the arm's start (SE at rest) and,
        from then on, the observation noise of arm ``i``.
        """
        prm, d = self.params, self._scratch[0]
        self.rngs[i] = rng
        reach = self._draw(i, rng)
        q0 = sample_initial_configurations(1, int(rng.integers(2**31)), prm)[0]
        mujoco.mj_resetData(self.model, d)
        d.qpos[:] = q0
        d.mocap_pos[self.mocap] = reach.start
        mujoco.mj_getState(self.model, d, self.state[i], self.state_spec)
        self.set_reach(i, reach)
        self.t[i], self.p2[i], self.arrived_at[i], self.clipped[i] = 0.0, 0.0, np.nan, 0
        self.tip[i], self.tip_v[i] = forward_kinematics(q0, prm), 0.0
        rows = np.array([i])
        self.trackers.reset(rows)
        self._observe_hands(rows, rows, self.t[rows], first=True)
        values = self._values(rows, np.zeros((1, len(KINDS)), dtype=int), np.zeros(1, dtype=int), np.zeros(1, bool))
        return self._get_obs(rows)[0], values

    def _draw(self, i: int, rng: np.random.Generator) -> ReachLike:
        """Arm ``i``'s episode's reach, from its stream ``rng`` (the hand part's; a task draws its own)."""
        return self.hands[i].draw(rng, self.difficulty, self.params)

    def set_reach(self, i: int, reach: ReachLike) -> None:
        """Arm ``i``'s hand follows ``reach`` from now on (``reset`` draws one; a scripted scenario sets its own)."""
        self.reaches[i] = reach
        self._batch.set(i, reach)
        self.contact_point[i], self.contact_time[i] = reach.contact_point, reach.contact_time

    # ------------------------------------------------------------------ step
    def step(self, rows: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
        """One period of the arms ``rows`` (increasing indices) under ``actions`` (R, n) in [-1, 1] (out of
        range: clipped, counted).

        Returns
        -------
        obs : np.ndarray
            (R, ``OBS_DIM``) float32.
        reward : np.ndarray
            (R,): ``reward_time + reward_power + reward_safety`` (+-``SUCCESS_REWARD`` at contact).
        terminated : np.ndarray
            (R,) bool: the period ends at the true contact time.
        values : dict
            The info values of ``STEP_INFO``, each an array over ``rows`` (``violations`` a dict).

        Raises
        ------
        ValueError
            A non-finite action, naming its row; ``rows`` not increasing indices of arms.
        """
        prm, count = self.params, len(rows)
        if count and not (rows[0] >= 0 and rows[-1] < self.num and np.all(np.diff(rows) > 0)):
            raise ValueError(f"rows must be increasing indices in [0, {self.num}); got {rows!r}")
        idx, rows = rows, (slice(None) if count == self.num else rows)  # all arms (0..N-1): views, not copies
        coeffs, tf = self._motions(idx, actions)
        q_ref, qd_ref, qdd_ref = reference(self.grid, coeffs, tf)
        state0 = self.state[rows]
        ctrl, kp, kd = controls(self.grid, q_ref, qd_ref, qdd_ref, self.feedforward)
        nu, ctrl_all = self._nu, self._ctrl[:count]
        ctrl_all[:, :, :nu] = -kp[:, None]  # the shared model's controls: -Kp, -Kd (held), the force
        ctrl_all[:, :, nu : 2 * nu] = -kd[:, None]
        ctrl_all[:, :, 2 * nu :] = ctrl
        states, sensors = self._states[:count], self._sensors[:count]
        self._rollout.rollout(
            self._models[:count],
            self._scratch,
            state0,
            ctrl_all,
            control_spec=self.ctrl_spec,
            skip_checks=True,
            nstep=self.frame_skip,
            state=states,
            sensordata=sensors,
        )
        qs, qds, saturated, power = results(state0, states, ctrl, kp, kd, prm.tau_max)
        counts, unsafe = violations(
            qs,
            sensors[:, :, self._vel_adr : self._vel_adr + 3],
            sensors[:, :, self._pos_adr : self._pos_adr + 3],
            saturated,
            prm.v_max_ee,
            self.q_lo,
            self.q_hi,
            prm.panel.normal,
            self.sp_level,
            qds,
            accelerations(qds, states, self.timestep),
            prm.qd_max,
            prm.qdd_max,
        )
        end = states[:, -1]
        self.state[rows] = end
        t = self.t[rows] + self.timestep * self.frame_skip
        self.t[rows] = t
        p_before = np.sqrt(self.p2[rows])
        self.p2[rows] += np.einsum("rnj,rnj->r", power, power) * self.timestep
        moving = np.abs(qs[:, -1] - qs[:, 0]).max(axis=1) > 1e-4  # T_moving = T
        d_p = np.sqrt(self.p2[rows]) - p_before
        self._observe_hands(idx, rows, t)
        # the button at the period's end (FK, as MuJoCo's site and velocity sensor)
        q_end, qd_end = end[:, 1:4], end[:, 4:7]
        self.tip[rows], self.tip_v[rows] = forward_kinematics(q_end, prm), tip_velocity(q_end, qd_end, prm)
        inside = np.linalg.norm(self.tip[rows] - self.contact_point[rows], axis=1) <= self.tolerance
        self.arrived_at[rows] = arrived = track_arrival(self.arrived_at[rows], t, inside)
        terminated = t >= self.contact_time[rows] - 1e-9
        speed = np.linalg.norm(self.tip_v[rows], axis=1)
        success = terminated & is_success(arrived, self.contact_time[rows], speed, self.t_s)
        reward, values = self._get_rew(moving, d_p, counts, terminated, success)
        values.update(self._values(rows, counts, unsafe, success))
        return self._get_obs(rows), reward, terminated, values

    def _get_rew(
        self, moving: np.ndarray, d_p: np.ndarray, counts: np.ndarray, terminated: np.ndarray, success: np.ndarray
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The period's rewards and their terms (``HFMEnv``'s Rewards), arrays over R arms.

        Parameters
        ----------
        moving : np.ndarray
            (R,) bool: the arm moved during the period (then the time term counts T, s).
        d_p : np.ndarray
            (R,): the increase of the executed motion's P (Eq. 9) over the period (W s^(1/2)).
        counts : np.ndarray
            (R, len(KINDS)) int: simulation steps of the period in violation, by kind.
        terminated, success : np.ndarray
            (R,) bool: the period ends at contact (then +-``SUCCESS_REWARD``), and the contact succeeded.

        Returns
        -------
        reward : np.ndarray
            (R,): ``reward_time + reward_power + reward_safety`` (+-``SUCCESS_REWARD`` at contact).
        terms : dict of str to np.ndarray
            ``reward_time`` = -beta alpha T_moving, ``reward_power`` = -(1 - beta) dP,
            ``reward_safety`` = -sum_k w_k share_k.
        """
        time_term, power_term = cost_terms(self.beta, self.alpha, np.where(moving, self.period, 0.0), d_p)
        penalty = counts @ self.penalty
        bonus = np.where(terminated, np.where(success, 1.0, -1.0), 0.0) * SUCCESS_REWARD
        reward = -(time_term + power_term) - penalty + bonus
        return reward, {"reward_time": -time_term, "reward_power": -power_term, "reward_safety": -penalty}

    def _motions(self, rows: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The actions validated and clipped: the motions' first-piece coefficients (R, 6, 3) and durations (R,)."""
        a = np.asarray(actions, dtype=float)
        bad = ~(np.abs(a).max(axis=1) <= 1.0)  # out of range, or NaN
        if bad.any():
            finite = np.isfinite(a).all(axis=1)
            if not finite.all():
                k = int(np.argmax(~finite))
                raise ValueError(
                    f"actions[{int(rows[k])}] must be {self.action_map.n} finite numbers in [-1, 1]; got {actions[k]!r}"
                )
            self.clipped[rows[bad]] += 1
            a = np.clip(a, -1.0, 1.0)
        c = self.action_map.to_params(a)
        end = self.action_map.to_end(a, self.q_target[rows])
        return self.family.first_piece(c, self.state[rows, 1:4], self.state[rows, 4:7], end), c[:, -1]

    # ------------------------------------------------------------------ hands and observations
    def _observe_hands(self, rows: np.ndarray, sel: Any, t: np.ndarray, first: bool = False) -> None:
        """The hands at ``t``: their noisy observations (each arm's own stream), the trackers, IK(pc).

        ``sel`` indexes the arrays' rows ``rows`` (a slice when they are all the arms).
        """
        true = self.hand_true[sel] = self._hand_positions(t, rows)
        noise = self._noise[: len(rows)]
        for k, i in enumerate(rows):
            # standard_normal times sigma is bitwise numpy's normal(0, sigma, 3) (it draws loc + scale z)
            self.rngs[i].standard_normal(out=noise[k])
        obs = true + noise * self.hand_noise
        self.hand_vel[sel] = 0.0 if first else (obs - self.hand_prev[sel]) / self.period
        self.hand_prev[sel] = self.hand_obs[sel] = obs
        self._predict(rows, sel, t, obs)

    def _hand_positions(self, t: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """The true hand positions (m), (R, 3), of ``rows`` at ``t``: their reaches'."""
        return self._batch.position(t, rows)

    def _predict(self, rows: np.ndarray, sel: Any, t: np.ndarray, obs: np.ndarray) -> None:
        """The predictions from the observed hands ``obs`` (R, 3) at ``t``: the trackers and IK(pc)."""
        self.trackers.observe(t, obs, rows)
        self.q_target[sel] = inverse_kinematics(self.prediction(sel)[0], self.params)

    def prediction(self, rows: Any) -> tuple[np.ndarray, np.ndarray]:
        """The predicted contact points (m), (R, 3), and times (s), (R,), of ``rows``: the trackers'."""
        return self.trackers.pc[rows], self.trackers.tc[rows]

    def hand_position(self, i: int) -> np.ndarray:
        """Arm ``i``'s true hand position (m) at its last observation (now, after a reset or a step)."""
        return self.hand_true[i].copy()

    def sync(self, i: int, data: mujoco.MjData) -> None:
        """MuJoCo's ``data`` at arm ``i``'s state, the hand at its true position (derived quantities updated)."""
        mujoco.mj_setState(self.model, data, self.state[i], self.state_spec)
        data.mocap_pos[self.mocap] = self.hand_position(i)
        mujoco.mj_forward(self.model, data)

    def _get_obs(self, rows: Any) -> np.ndarray:
        """The observations of ``rows`` (``OBS_LAYOUT``), clipped into the observation space, float32."""
        return np.minimum(np.maximum(self._observation(rows), self.obs_low), self.obs_high).astype(np.float32)

    def _observation(self, rows: Any) -> np.ndarray:
        """The observations of ``rows`` (``OBS_LAYOUT``; a task's core appends its own), float64, unclipped."""
        (pc, tc), t = self.prediction(rows), self.t[rows]
        return np.concatenate(
            [
                self.state[rows, 1:7],
                self.tip[rows],
                self.hand_obs[rows],
                self.hand_vel[rows],
                pc,
                (tc - t)[:, None],
                self.q_target[rows],
                t[:, None],
            ],
            axis=1,
        )

    def _values(self, rows: Any, counts: np.ndarray, unsafe: np.ndarray, success: np.ndarray) -> dict[str, Any]:
        """The info values of ``rows`` but the rewards (``STEP_INFO``)."""
        contact, (pc, tc) = self.contact_point[rows], self.prediction(rows)
        arrived = ~np.isnan(self.arrived_at[rows])
        return {
            "violations": {k: counts[:, j] for j, k in enumerate(KINDS)},
            "unsafe_steps": unsafe,  # simulation steps in violation of any kind (each step once)
            "arrived": arrived,  # the button is within tolerance of the true contact point
            "arrival_margin": np.where(arrived, self.contact_time[rows] - self.arrived_at[rows], 0.0),
            "prediction_error": np.linalg.norm(pc - contact, axis=1),
            "contact_error": np.linalg.norm(self.tip[rows] - contact, axis=1),
            "predicted_contact_point": pc.copy(),
            "predicted_contact_time": tc.copy(),
            "actions_clipped": self.clipped[rows].copy(),
            "is_success": success,
        }
