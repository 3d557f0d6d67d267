"""A native vector HFM-v0: N arms whose physics runs in one batched ``mujoco.rollout`` call.

``gymnasium.make_vec("hfm_env/HFM-v0", num_envs=N, vectorization_mode="vector_entry_point")``
returns an :class:`HFMVectorEnv`. Each sub-env is an :class:`hfm_env.hfm_v0.HFMEnv`; a step
runs, for every sub-env, the part of ``HFMEnv.step`` before the physics (the action's motion,
the reference, the controller's gains and controls), then ONE ``mujoco.rollout`` call for all
of them (``nthread`` threads), then the part after the physics (the state, power, safety
counts, hand, tracker, reward, observation). A sub-env's episode is therefore the one a single
``HFM-v0`` with the same seed and actions runs (tested to 1e-9). The tracker, the IK and the
observation are not vectorised yet.

Semantics are Gymnasium 1.x's:

* autoreset ``NEXT_STEP`` (``metadata["autoreset_mode"]``): the step after a sub-env's episode
  ends resets it, ignores its action, and returns its first observation with reward 0 and
  ``terminated = truncated = False``;
* truncation after ``max_episode_steps`` (300, the registration's ``TimeLimit``);
* ``reset(seed=s)`` seeds sub-env ``i`` with ``s + i`` (a list gives one seed per sub-env);
* ``info``: each key an array over the sub-envs with its ``"_key"`` mask, as
  ``gymnasium.vector.SyncVectorEnv`` builds them;
* ``render`` shows sub-env 0.
"""

from __future__ import annotations

from typing import Any

import mujoco
import mujoco.rollout
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from hfm_env.hfm_v0 import HFMEnv

#: the registration's episode length (periods)
MAX_EPISODE_STEPS = 300


class HFMVectorEnv(VectorEnv):
    """``num_envs`` HFM-v0 envs stepped together, their physics in one batched rollout.

    Parameters
    ----------
    num_envs : int
        Number of sub-envs (>= 1).
    max_episode_steps : int
        Truncation length in periods (the registration's 300).
    nthread : int
        Threads of the batched rollout (0: the calling thread).
    **kwargs
        ``HFMEnv`` arguments, the same for every sub-env (``difficulty``, ``trajectory``, ...).
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": ["rgb_array"]}  # noqa: RUF012

    def __init__(self, num_envs: int = 1, max_episode_steps: int = MAX_EPISODE_STEPS, nthread: int = 0, **kwargs: Any):
        if not (isinstance(num_envs, int) and num_envs >= 1):
            raise ValueError(f"num_envs must be an integer in [1, inf); got {num_envs!r}")
        if not (isinstance(max_episode_steps, int) and max_episode_steps >= 1):
            raise ValueError(f"max_episode_steps must be an integer in [1, inf); got {max_episode_steps!r}")
        self.envs = [HFMEnv(**kwargs) for _ in range(num_envs)]
        first = self.envs[0]
        self.num_envs = num_envs
        self.max_episode_steps = max_episode_steps
        self.render_mode = first.render_mode
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.metadata = {**self.metadata, "render_fps": first.metadata["render_fps"]}
        n, nstate = first.frame_skip, first._nstate
        self._rollout = mujoco.rollout.Rollout(nthread=int(nthread))
        self._scratch = [mujoco.MjData(first.model) for _ in range(max(1, int(nthread)))]
        self._state0 = np.empty((num_envs, nstate))
        self._ctrl = np.empty((num_envs, n, first.model.nu))
        self._states = np.empty((num_envs, n, nstate))
        self._sensors = np.empty((num_envs, n, first.model.nsensordata))
        self._steps = np.zeros(num_envs, dtype=int)
        self._autoreset = np.zeros(num_envs, dtype=bool)
        #: each sub-env's own ``info`` of the last reset or step
        self.last_infos: list[dict[str, Any]] = [{} for _ in range(num_envs)]

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None) -> tuple:
        if seed is None or isinstance(seed, int | np.integer):
            seeds = [None if seed is None else int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed must be an int, None or {self.num_envs} seeds; got {seed!r}")
        obs, infos = [], {}
        for i, (env, s) in enumerate(zip(self.envs, seeds, strict=True)):
            o, info = env.reset(seed=s, options=options)
            obs.append(o)
            self.last_infos[i] = info
            infos = self._add_info(infos, info, i)
        self._steps[:] = 0
        self._autoreset[:] = False
        return np.stack(obs), infos

    def step(self, actions: Any) -> tuple:
        actions = np.asarray(actions)
        if actions.shape[0] != self.num_envs:
            raise ValueError(f"actions must have one row per sub-env ({self.num_envs}); got shape {actions.shape}")
        live = np.flatnonzero(~self._autoreset)
        for k, i in enumerate(live):
            env = self.envs[i]
            self._ctrl[k] = env._begin_period(actions[i])
            self._state0[k] = env._state0[0]
        if len(live):
            self._rollout.rollout(
                [self.envs[i].model for i in live],
                self._scratch,
                self._state0[: len(live)],
                self._ctrl[: len(live)],
                control_spec=self.envs[0]._ctrl_spec,
                skip_checks=True,
                nstep=self.envs[0].frame_skip,
                state=self._states[: len(live)],
                sensordata=self._sensors[: len(live)],
            )
        obs = np.empty((self.num_envs, *self.single_observation_space.shape), self.single_observation_space.dtype)
        rewards = np.zeros(self.num_envs)
        terminated = np.zeros(self.num_envs, dtype=bool)
        truncated = np.zeros(self.num_envs, dtype=bool)
        infos: dict[str, Any] = {}
        for k, i in enumerate(live):
            env = self.envs[i]
            env._states[0], env._sensors[0] = self._states[k], self._sensors[k]
            obs[i], rewards[i], terminated[i], truncated[i], info = env._end_period(self._ctrl[k])
            self._steps[i] += 1
            truncated[i] |= self._steps[i] >= self.max_episode_steps and not terminated[i]
            self.last_infos[i] = info
            infos = self._add_info(infos, info, i)
        for i in np.flatnonzero(self._autoreset):
            obs[i], info = self.reset_sub_env(int(i))
            infos = self._add_info(infos, info, i)
        self._autoreset = terminated | truncated
        return obs, rewards, terminated, truncated, infos

    def reset_sub_env(self, i: int, seed: int | None = None) -> tuple[np.ndarray, dict]:
        """Reset sub-env ``i`` now (its next step is then a normal one); its first observation and info."""
        obs, info = self.envs[i].reset(seed=seed)
        self._steps[i] = 0
        self._autoreset[i] = False
        self.last_infos[i] = info
        return obs, info

    def render(self) -> np.ndarray | None:
        return self.envs[0].render()

    def close_extras(self, **kwargs: Any) -> None:
        for env in self.envs:
            env.close()
