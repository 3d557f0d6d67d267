"""A native vector HFM-v0: N arms stepped together, every stage batched over them.

``gymnasium.make_vec("hfm_env/HFM-v0", num_envs=N, vectorization_mode="vector_entry_point")``
returns an :class:`HFMVectorEnv`. A step runs each stage of ``HFMEnv.step`` once for all arms,
as array operations over N (:mod:`hfm_env.period` for the reference, the controls, the results
and the safety counts, the same functions the single env calls with N = 1): the actions'
motions, the reference, the gains and feed-forward (one batched inverse-dynamics call), ONE
``mujoco.rollout`` call of every arm's period (``nthread`` threads), the results, safety counts
and power, the hands (:class:`hfm_env.reach.ReachBatch`), the trackers
(:class:`hfm_env.tracker.TrackerBatch`), the IK of the predicted contact points, arrival, reward,
observation and the info arrays. What stays per arm: its random stream (the observation noise
of its own generator), its PD gains (controls of the one shared model,
``hfm_env.model.env_model(split_gains=True)``, whose actuators take -Kp, -Kd and the force as
controls: the same forces as the single env's affine motors) and a tracker's two-movement fit
after a detected target switch. A sub-env's episode is the one a single ``HFM-v0`` with the
same seed and actions runs (tested to 1e-9).

The sub-envs ``envs[i]`` are :class:`hfm_env.hfm_v0.HFMEnv` objects that reset (seed, reach,
start) and render, all with one model (``shared_model``: nothing per sub-env is compiled); between
resets the vector env's arrays hold their state (``render`` syncs sub-env 0 first).

Semantics are Gymnasium 1.x's:

* autoreset ``NEXT_STEP`` (``metadata["autoreset_mode"]``): the step after a sub-env's episode
  ends resets it, ignores its action, and returns its first observation with reward 0 and
  ``terminated = truncated = False``;
* truncation after ``max_episode_steps`` (300, the registration's ``TimeLimit``);
* ``reset(seed=s)`` seeds sub-env ``i`` with ``s + i`` (a list gives one seed per sub-env); every
  argument is checked before any sub-env resets, so a refused reset changes nothing; ``step`` and
  ``render`` before the first ``reset`` raise ``RuntimeError``;
* ``info``: each key an array over the sub-envs with its ``"_key"`` mask, as
  ``gymnasium.vector.SyncVectorEnv`` builds them (:meth:`HFMVectorEnv.sub_info` gives one
  sub-env's dict);
* ``render`` shows sub-env 0;
* pickling and ``copy.deepcopy`` build the env again from its constructor's arguments (as
  ``gymnasium.utils.EzPickle`` does for the single env): the copy starts unreset, and a reset with
  the same seed gives the same episodes.
"""

from __future__ import annotations

import reprlib
from collections.abc import Sequence
from typing import Any

import mujoco
import mujoco.rollout
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from hfm_env.hfm_v0 import PENALTY, SUCCESS_REWARD, HFMEnv
from hfm_env.kinematics import forward_kinematics, inverse_kinematics, tip_velocity
from hfm_env.model import env_model
from hfm_env.period import KINDS, accelerations, controls, reference, results, violations
from hfm_env.reach import Reach, ReachBatch
from hfm_env.spec import REST_SPEED
from hfm_env.tracker import Tracker, TrackerBatch
from hfm_env.trajectory import QUINTIC
from hfm_env.validate import count, integer_in

#: the registration's episode length (periods)
MAX_EPISODE_STEPS = 300
#: the most threads of the batched rollout (each holds an MjData; more than the cores only add overhead)
MAX_NTHREAD = 256
#: the ``options`` keys a reset reads: ``HFMEnv.reset``'s (none so far); any other is refused before a reset
RESET_OPTIONS: tuple[str, ...] = ()
#: the info keys of a step, in the single env's order (``violations`` a dict of ``KINDS``)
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


class HFMVectorEnv(VectorEnv):
    """``num_envs`` HFM-v0 envs stepped together, every stage batched over them.

    Parameters
    ----------
    num_envs : int
        Number of sub-envs, in [1, inf) (numpy integers accepted, ``bool`` refused).
    max_episode_steps : int
        Truncation length in periods, in [1, inf) (the registration's 300).
    nthread : int
        Threads of the batched rollout, in [0, ``MAX_NTHREAD``] (0: the calling thread).
    **kwargs
        ``HFMEnv`` arguments, the same for every sub-env (``difficulty``, ``trajectory``, ...);
        ``render_mode`` is None or ``"rgb_array"`` (``metadata["render_modes"]``).

    Raises
    ------
    ValueError
        An argument out of its range, named with its value and the range.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": ["rgb_array"]}  # noqa: RUF012

    def __init__(self, num_envs: int = 1, max_episode_steps: int = MAX_EPISODE_STEPS, nthread: int = 0, **kwargs: Any):
        num_envs = count(num_envs, "num_envs")
        max_episode_steps = count(max_episode_steps, "max_episode_steps")
        nthread = integer_in(nthread, "nthread", 0, MAX_NTHREAD)
        render_mode = kwargs.get("render_mode")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None; got {render_mode!r}")
        if "shared_model" in kwargs:
            raise ValueError("shared_model is not an argument of the vector env (its sub-envs share their own)")
        # what pickling and deepcopy build the env again from (__getstate__)
        self._init_kwargs = {"num_envs": num_envs, "max_episode_steps": max_episode_steps, "nthread": nthread, **kwargs}
        first = HFMEnv(**kwargs)  # checks the HFMEnv arguments
        # one model for all sub-envs: they only reset and render (read it), the vector env steps them
        self.envs = [first, *(HFMEnv(**kwargs, shared_model=first.model) for _ in range(num_envs - 1))]
        self.num_envs = num_envs
        self.max_episode_steps = max_episode_steps
        self.render_mode = first.render_mode
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.metadata = {**self.metadata, "render_fps": first.metadata["render_fps"]}
        n, nstate, self._n_action = first.frame_skip, first._nstate, first._n_action
        self._rollout = mujoco.rollout.Rollout(nthread=nthread)
        # the periods' model, shared by all arms, never written to: each arm's PD gains are controls
        self._model = env_model(first.model.opt.timestep, split_gains=True)
        self._models = [self._model] * num_envs  # one entry per arm (rollout with skip_checks), one model
        self._scratch = [mujoco.MjData(self._model) for _ in range(max(1, nthread))]
        self._ctrl = np.empty((num_envs, n, self._model.nu))  # -Kp, -Kd, the force ctrl (each nu of first's)
        self._nu = first.model.nu
        self._ready = np.zeros(num_envs, dtype=bool)  # reset since the construction
        self._states = np.empty((num_envs, n, nstate))
        self._sensors = np.empty((num_envs, n, first.model.nsensordata))
        self._steps = np.zeros(num_envs, dtype=int)
        self._autoreset = np.zeros(num_envs, dtype=bool)
        # every sub-env's state between resets (arrays over the sub-envs)
        self._state = np.empty((num_envs, nstate))  # mjSTATE_FULLPHYSICS: time, qpos, qvel, ...
        self._t = np.zeros(num_envs)
        self._p2 = np.zeros(num_envs)  # running integral of sum (qd tau)^2
        self._arrived_at = np.full(num_envs, np.nan)  # nan: not arrived
        self._clipped = np.zeros(num_envs, dtype=int)
        self._hand_obs, self._hand_prev, self._hand_vel = (np.zeros((num_envs, 3)) for _ in range(3))
        self._noise = np.empty((num_envs, 3))  # the observation noise of a step, before its scale
        self._q_target, self._tip, self._tip_v = (np.zeros((num_envs, 3)) for _ in range(3))
        self._contact_point, self._contact_time = np.zeros((num_envs, 3)), np.zeros(num_envs)
        self._reaches = ReachBatch([Reach(np.zeros(3), np.zeros(3), 1.0)] * num_envs)  # set at reset
        self._trackers = TrackerBatch([self._new_tracker(first) for _ in range(num_envs)])
        self._feedforward = first._feedforward  # batched over the arms (compiled C)
        self._penalty = np.array([PENALTY[k] for k in KINDS]) / n
        self._infos: dict[str, Any] = {}
        self._reset_infos: dict[int, dict[str, Any]] = {}

    @staticmethod
    def _new_tracker(env: HFMEnv) -> Tracker:
        t = env.tracker
        return Tracker(env.params.panel, noise=env.hand_noise, time_scale=t.time_scale, onset=t.onset)

    # ------------------------------------------------------------------ API
    def reset(self, *, seed: int | Sequence[int | None] | None = None, options: dict[str, Any] | None = None) -> tuple:
        """Reset every sub-env: sub-env ``i`` with ``seed + i`` (an int), ``seed[i]`` (a sequence) or afresh (None).

        Parameters
        ----------
        seed : int, sequence of (int or None), or None
            An integer in [0, inf), or one such integer or None per sub-env (``num_envs`` of them:
            a list, tuple or 1-d integer array; numpy integers accepted, ``bool`` refused).
        options : dict or None
            Keys of ``RESET_OPTIONS`` only (none so far).

        Raises
        ------
        ValueError
            A seed or option out of range, named with its value; then no sub-env was reset.
        """
        seeds = self._seeds(seed)
        self._check_options(options)
        obs, infos = [], {}
        self._reset_infos = {}
        for i, s in enumerate(seeds):
            o, info = self._reset_row(i, s, options)
            obs.append(o)
            infos = self._add_info(infos, info, i)
        self._infos = infos
        self._autoreset[:] = False
        return np.stack(obs), infos

    def step(self, actions: Any) -> tuple:
        if not self._ready.all():
            raise RuntimeError(f"call reset() before step() (sub-envs never reset: {self._unready()})")
        actions = np.asarray(actions)
        if actions.ndim != 2 or actions.shape != (self.num_envs, self._n_action):
            raise ValueError(
                f"actions must have one row per sub-env ({self.num_envs}) of {self._n_action} numbers; "
                f"got shape {actions.shape}"
            )
        obs = np.empty((self.num_envs, *self.single_observation_space.shape), self.single_observation_space.dtype)
        rewards = np.zeros(self.num_envs)
        terminated = np.zeros(self.num_envs, dtype=bool)
        truncated = np.zeros(self.num_envs, dtype=bool)
        live = np.flatnonzero(~self._autoreset)
        infos: dict[str, Any] = {}
        if len(live):
            obs[live], rewards[live], terminated[live], infos = self._step_rows(live, actions[live])
            self._steps[live] += 1
            truncated[live] = (self._steps[live] >= self.max_episode_steps) & ~terminated[live]
        self._reset_infos = {}
        for i in np.flatnonzero(self._autoreset):
            obs[i], info = self._reset_row(int(i))
            infos = self._add_info(infos, info, i)
        self._infos = infos
        self._autoreset = terminated | truncated
        return obs, rewards, terminated, truncated, infos

    def reset_sub_env(self, i: int, seed: int | None = None) -> tuple[np.ndarray, dict]:
        """Reset sub-env ``i`` now (its next step is then a normal one); its first observation and info.

        ``i`` is an integer in [0, num_envs), ``seed`` None or an integer in [0, inf) (ValueError otherwise).
        """
        i = integer_in(i, "i", 0, self.num_envs - 1)
        seed = self._seed(seed, "seed")
        obs, info = self._reset_row(i, seed)
        self._autoreset[i] = False
        return obs, info

    def sub_info(self, i: int) -> dict[str, Any]:
        """Sub-env ``i``'s own ``info`` dict of the last reset or step (as the single env returns it)."""
        if i in self._reset_infos:
            return self._reset_infos[i]
        out: dict[str, Any] = {}
        for key, value in self._infos.items():
            if key.startswith("_") or not self._infos.get(f"_{key}", np.zeros(self.num_envs, bool))[i]:
                continue
            if isinstance(value, dict):
                out[key] = {k: int(v[i]) for k, v in value.items() if not k.startswith("_")}
            elif isinstance(value[i], np.ndarray):
                out[key] = value[i].copy()
            else:
                out[key] = value[i].item()
        return out

    @property
    def last_infos(self) -> list[dict[str, Any]]:
        """Each sub-env's own ``info`` of the last reset or step (:meth:`sub_info`)."""
        return [self.sub_info(i) for i in range(self.num_envs)]

    def render(self) -> np.ndarray | None:
        """Sub-env 0's frame (``render_mode="rgb_array"``), None without a render mode."""
        if self.render_mode is None:
            return None
        if not self._ready[0]:
            raise RuntimeError("call reset() before render()")
        env = self.envs[0]
        mujoco.mj_setState(env.model, env.data, self._state[0], env._state_spec)
        env.data.mocap_pos[env._mocap] = env.reach.position(float(self._t[0]))
        mujoco.mj_forward(env.model, env.data)
        return env.render()

    def close_extras(self, **kwargs: Any) -> None:
        for env in self.envs:
            env.close()

    def __getstate__(self) -> dict[str, Any]:
        """The constructor's arguments and ``spec``: unpickling builds the env again (as ``EzPickle`` does)."""
        return {"kwargs": dict(self._init_kwargs), "spec": self.spec}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(type(self)(**state["kwargs"]).__dict__)
        self.spec = state["spec"]

    # ------------------------------------------------------------ arguments
    def _seed(self, seed: Any, name: str) -> int | None:
        """One seed: None or an integer in [0, inf) (numpy integers too, not ``bool``), as an int."""
        if seed is None:
            return None
        if isinstance(seed, bool | np.bool_) or not isinstance(seed, int | np.integer) or seed < 0:
            raise ValueError(f"{name} must be None or an integer in [0, inf); got {seed!r}")
        return int(seed)

    def _seeds(self, seed: Any) -> list[int | None]:
        """Each sub-env's seed of ``reset(seed=...)``, checked (see :meth:`reset`)."""
        n = self.num_envs
        if seed is None or isinstance(seed, int | np.integer | bool | np.bool_):
            s = self._seed(seed, "seed")
            return [None if s is None else s + i for i in range(n)]
        if isinstance(seed, str | bytes) or not isinstance(seed, Sequence | np.ndarray) or np.ndim(seed) != 1:
            raise ValueError(
                f"seed must be None, an integer in [0, inf) or a sequence of {n} (one per sub-env) of integers "
                f"in [0, inf) or None; got {reprlib.repr(seed)}"
            )
        if len(seed) != n:
            raise ValueError(f"seed must hold one seed per sub-env, {n}; got {len(seed)}: {reprlib.repr(seed)}")
        return [self._seed(s, f"seed[{i}]") for i, s in enumerate(seed)]

    @staticmethod
    def _check_options(options: Any) -> None:
        """``reset``'s ``options``: None or a dict of ``RESET_OPTIONS`` keys (as ``HFMEnv.reset`` checks them)."""
        if options is None:
            return
        if not isinstance(options, dict):
            raise ValueError(f"options must be a dict or None; got {reprlib.repr(options)}")
        unknown = sorted(map(repr, set(options) - set(RESET_OPTIONS)))
        if unknown:
            raise ValueError(
                f"options has unknown keys {', '.join(unknown)}; accepted: {list(RESET_OPTIONS) or 'none'}"
            )

    def _unready(self) -> str:
        """The sub-envs not reset yet, for a message (the first few)."""
        return reprlib.repr(np.flatnonzero(~self._ready).tolist())

    # ------------------------------------------------------------ internals
    def _reset_row(self, i: int, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple:
        """Reset sub-env ``i`` (its ``HFMEnv.reset``) and take its state into the arrays."""
        env = self.envs[i]
        obs, info = env.reset(seed=seed, options=options)
        self._ready[i] = True
        mujoco.mj_getState(env.model, env.data, self._state[i], env._state_spec)
        self._t[i], self._p2[i], self._arrived_at[i], self._clipped[i], self._steps[i] = 0.0, 0.0, np.nan, 0, 0
        self._hand_obs[i] = self._hand_prev[i] = env._hand_obs
        self._hand_vel[i] = 0.0
        self._q_target[i] = env._q_target
        self._tip[i] = env.data.site_xpos[env._site]
        self._contact_point[i], self._contact_time[i] = env.reach.contact_point, env.reach.contact_time
        self._reaches.set(i, env.reach)
        rows = np.array([i])
        self._trackers.reset(rows)
        self._trackers.observe(np.zeros(1), env._hand_obs[None], rows)
        self._reset_infos[i] = info
        return obs, info

    def _params(self, rows: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The actions validated and clipped (``HFMEnv._action_params``): the motions' coefficients
        (R, 6, 3) and durations (R,)."""
        env = self.envs[0]
        a = actions.astype(float)
        bad = ~(np.abs(a).max(axis=1) <= 1.0)  # out of range, or NaN
        if bad.any():
            finite = np.isfinite(a).all(axis=1)
            if not finite.all():
                k = int(np.argmax(~finite))
                raise ValueError(
                    f"actions[{int(rows[k])}] must be {self._n_action} finite numbers in [-1, 1]; got {actions[k]!r}"
                )
            self._clipped[rows[bad]] += 1
            a = np.clip(a, -1.0, 1.0)
        q0, qd0 = self._state[rows, 1:4], self._state[rows, 4:7]
        if env.end == "action":
            end = env._end_mid + a[:, -3:] * env._end_half
        else:
            end = self._q_target[rows]
        if env.family.name == "quintic":
            c = env.params_from_action(a[:, :7])
            return QUINTIC.coefficients_of_params(c, q0, qd0, end).transpose(0, 2, 1), c[:, -1]
        coeffs, tf = np.empty((len(rows), 6, 3)), np.empty(len(rows))
        for k in range(len(rows)):
            c = env.to_params(a[k])
            traj = env.family.trajectory(env.family.from_params(c), q0[k], qd0[k], end[k])
            coeffs[k], tf[k] = traj.coeffs[0].T, c[-1]
        return coeffs, tf

    def _step_rows(self, rows: np.ndarray, actions: np.ndarray) -> tuple:
        """One period of the sub-envs ``rows``: observations, rewards, terminations and the info arrays."""
        env = self.envs[0]
        prm, count = env.params, len(rows)
        rows_arr, rows = rows, (slice(None) if count == self.num_envs else rows)  # all live: views, not copies
        coeffs, tf = self._params(rows_arr, actions)
        q_ref, qd_ref, qdd_ref = reference(env._grid, coeffs, tf)
        state0 = self._state[rows]
        ctrl, kp, kd = controls(env._grid, q_ref, qd_ref, qdd_ref, self._feedforward)
        # the shared model's controls: -Kp, -Kd (held over the period), then the single env's ctrl
        nu, ctrl_all = self._nu, self._ctrl[:count]
        ctrl_all[:, :, :nu] = -kp[:, None]
        ctrl_all[:, :, nu : 2 * nu] = -kd[:, None]
        ctrl_all[:, :, 2 * nu :] = ctrl
        states, sensors = self._states[:count], self._sensors[:count]
        self._rollout.rollout(
            self._models[:count],
            self._scratch,
            state0,
            ctrl_all,
            control_spec=env._ctrl_spec,
            skip_checks=True,
            nstep=env.frame_skip,
            state=states,
            sensordata=sensors,
        )
        qs, qds, saturated, power = results(state0, states, ctrl, kp, kd, prm.tau_max)
        vs = sensors[:, :, env._vel_adr : env._vel_adr + 3]
        tips = sensors[:, :, env._pos_adr : env._pos_adr + 3]
        counts, unsafe = violations(
            qs, vs, tips, saturated, prm.v_max_ee, env._q_lo, env._q_hi, prm.panel.normal, env._sp_level,
            qds, accelerations(qds, states, env.model.opt.timestep), prm.qd_max, prm.qdd_max,
        )
        end = states[:, -1]
        self._state[rows] = end
        t = self._t[rows] + env.model.opt.timestep * env.frame_skip
        self._t[rows] = t
        p_before = np.sqrt(self._p2[rows])
        self._p2[rows] += np.einsum("rnj,rnj->r", power, power) * env.model.opt.timestep
        d_p = np.sqrt(self._p2[rows]) - p_before
        moving = np.abs(qs[:, -1] - qs[:, 0]).max(axis=1) > 1e-4
        self._observe_hands(rows_arr, rows, t)
        # the button at the period's end (FK, as MuJoCo's site and velocity sensor)
        q_end, qd_end = end[:, 1:4], end[:, 4:7]
        tip, tip_v = forward_kinematics(q_end, prm), tip_velocity(q_end, qd_end, prm)
        self._tip[rows], self._tip_v[rows] = tip, tip_v
        contact = self._contact_point[rows]
        inside = np.linalg.norm(tip - contact, axis=1) <= env.tolerance
        arrived = np.where(inside, np.where(np.isnan(self._arrived_at[rows]), t, self._arrived_at[rows]), np.nan)
        self._arrived_at[rows] = arrived
        terminated = t >= self._contact_time[rows] - 1e-9
        margin = np.where(inside, self._contact_time[rows] - arrived, 0.0)
        resting = np.linalg.norm(tip_v, axis=1) <= REST_SPEED
        success = terminated & inside & resting & (margin >= env.t_s - 1e-9)
        time_term = env.beta * env.alpha * np.where(moving, env.period, 0.0)
        power_term = (1 - env.beta) * d_p
        penalty = counts @ self._penalty
        reward = (
            -(time_term + power_term)
            - penalty
            + np.where(terminated, np.where(success, 1.0, -1.0), 0.0) * (SUCCESS_REWARD)
        )
        obs = self._get_obs(rows)  # rows: a slice or the indices
        values = {
            "reward_time": -time_term,
            "reward_power": -power_term,
            "reward_safety": -penalty,
            "violations": {k: counts[:, j] for j, k in enumerate(KINDS)},
            "unsafe_steps": unsafe,
            "arrived": inside,
            "arrival_margin": margin,
            "prediction_error": np.linalg.norm(self._trackers.pc[rows] - contact, axis=1),
            "contact_error": np.linalg.norm(tip - contact, axis=1),
            "predicted_contact_point": self._trackers.pc[rows].copy(),
            "predicted_contact_time": self._trackers.tc[rows].copy(),
            "actions_clipped": self._clipped[rows].copy(),
            "is_success": success,
        }
        return obs, reward, terminated, self._batched_info(rows_arr, values)

    def _observe_hands(self, rows: np.ndarray, sel: Any, t: np.ndarray) -> None:
        """The hands at ``t``: their noisy observations (each sub-env's own generator), the trackers, IK(pc).

        ``sel`` indexes the arrays' rows ``rows`` (a slice when they are all the sub-envs).
        """
        env = self.envs[0]
        true = self._reaches.position(t, rows)
        # each sub-env's own stream (set by its reset): standard_normal times sigma is bitwise the single env's
        # normal(0, sigma, 3) (numpy draws loc + scale z), written in place
        noise = self._noise[: len(rows)]
        for k, i in enumerate(rows):
            self.envs[i]._np_random.standard_normal(out=noise[k])
        obs = true + noise * env.hand_noise
        self._hand_vel[sel] = (obs - self._hand_prev[sel]) / env.period
        self._hand_prev[sel] = self._hand_obs[sel] = obs
        self._trackers.observe(t, obs, rows)
        self._q_target[sel] = inverse_kinematics(self._trackers.pc[sel], env.params)

    def _get_obs(self, rows: np.ndarray) -> np.ndarray:
        """The observations of ``rows`` (``OBS_LAYOUT``), clipped into the observation space, float32."""
        env, tr, t = self.envs[0], self._trackers, self._t[rows]
        obs = np.concatenate(
            [
                self._state[rows, 1:7],
                self._tip[rows],
                self._hand_obs[rows],
                self._hand_vel[rows],
                tr.pc[rows],
                (tr.tc[rows] - t)[:, None],
                self._q_target[rows],
                t[:, None],
            ],
            axis=1,
        )
        return np.minimum(np.maximum(obs, env._obs_low), env._obs_high).astype(np.float32)

    def _batched_info(self, rows: np.ndarray, values: dict[str, Any]) -> dict[str, Any]:
        """The info arrays over all sub-envs of a step of ``rows`` (masks ``"_key"``), as ``_add_info`` builds them."""
        infos: dict[str, Any] = {}
        mask = np.zeros(self.num_envs, dtype=bool)
        mask[rows] = True
        every = len(rows) == self.num_envs  # the usual step: the values are already the arrays (fresh ones)

        def spread(value: np.ndarray, dtype: Any) -> np.ndarray:
            if every:
                return np.ascontiguousarray(value, dtype=dtype)
            arr = np.zeros((self.num_envs, *value.shape[1:]), dtype=dtype)
            arr[rows] = value
            return arr

        for key in STEP_INFO:
            value = values[key]
            if isinstance(value, dict):
                sub = {}
                for k, v in value.items():
                    sub[k], sub[f"_{k}"] = spread(v, int), mask.copy()
                infos[key] = sub
            else:
                value = np.asarray(value)
                infos[key] = spread(value, value.dtype)
            infos[f"_{key}"] = mask.copy()
        return infos
