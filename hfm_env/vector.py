"""A native vector HFM-v0: N arms stepped together, every stage batched over them.

``gymnasium.make_vec("hfm_env/HFM-v0", num_envs=N, vectorization_mode="vector_entry_point")``
returns an :class:`HFMVectorEnv`: the env core :class:`hfm_env.core.HFMCore` with N arms, whose
step runs every stage once for all of them as array operations over N (ONE ``mujoco.rollout``
call of every arm's period, ``nthread`` threads); the single env is the same core with one arm.
A sub-env's episode is the one a single ``HFM-v0`` with the same seed and actions runs (each
arm has its own random stream and hand part). What this class adds: the seeds, autoreset,
truncation, the info arrays and rendering of sub-env 0.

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
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from hfm_env.core import MAX_NTHREAD, HFMCore, check_options, row_info
from hfm_env.hfm_v0 import HFMEnv
from hfm_env.validate import count, integer_in

#: the registration's episode length (periods)
MAX_EPISODE_STEPS = 300
#: the ``options`` keys a reset reads: ``HFMEnv.reset``'s (none so far); any other is refused before a reset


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
    #: the env core's and the single env's classes (a task's vector env sets its own)
    core_class: type[HFMCore] = HFMCore
    env_class: type[HFMEnv] = HFMEnv

    def __init__(self, num_envs: int = 1, max_episode_steps: int = MAX_EPISODE_STEPS, nthread: int = 0, **kwargs: Any):
        num_envs = count(num_envs, "num_envs")
        max_episode_steps = count(max_episode_steps, "max_episode_steps")
        nthread = integer_in(nthread, "nthread", 0, MAX_NTHREAD)
        render_mode = kwargs.pop("render_mode", None)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None; got {render_mode!r}")
        width, height = int(kwargs.pop("width", 480)), int(kwargs.pop("height", 480))
        # what pickling and deepcopy build the env again from (__getstate__)
        self._init_kwargs = {"num_envs": num_envs, "max_episode_steps": max_episode_steps, "nthread": nthread}
        self._init_kwargs.update(kwargs, render_mode=render_mode, width=width, height=height)
        #: the env core with one arm per sub-env (:class:`hfm_env.core.HFMCore`)
        self.core = self.core_class(num_envs, nthread, **kwargs)
        #: one sub-env's settings: its spaces, action map and metadata (it never steps)
        self.single_env = self.env_class(**kwargs)
        self.num_envs = num_envs
        self.max_episode_steps = max_episode_steps
        self.render_mode, self._size = render_mode, (height, width)
        self.single_observation_space = self.single_env.observation_space
        self.single_action_space = self.single_env.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.metadata = {**self.metadata, "render_fps": self.single_env.metadata["render_fps"]}
        self._n_action = self.core.n_action
        self._rngs: list[np.random.Generator | None] = [None] * num_envs
        self._ready = np.zeros(num_envs, dtype=bool)  # reset since the construction
        self._steps = np.zeros(num_envs, dtype=int)
        self._autoreset = np.zeros(num_envs, dtype=bool)
        self._renderer: Any = None
        self._infos: dict[str, Any] = {}
        self._reset_infos: dict[int, dict[str, Any]] = {}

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
        check_options(options)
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

    def render(self) -> np.ndarray | None:
        """Sub-env 0's frame (``render_mode="rgb_array"``), None without a render mode."""
        if self.render_mode is None:
            return None
        if not self._ready[0]:
            raise RuntimeError("call reset() before render()")
        core = self.core
        if self._renderer is None:
            self._renderer = mujoco.Renderer(core.model, *self._size)
            self._data = mujoco.MjData(core.model)
        core.sync(0, self._data)
        self._renderer.update_scene(self._data)
        return self._renderer.render()

    def close_extras(self, **kwargs: Any) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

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

    def _unready(self) -> str:
        """The sub-envs not reset yet, for a message (the first few)."""
        return reprlib.repr(np.flatnonzero(~self._ready).tolist())

    # ------------------------------------------------------------ internals
    def _reset_row(self, i: int, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple:
        """Reset sub-env ``i``: its random stream seeded as ``gymnasium.Env.reset`` seeds it, then the core's arm."""
        if seed is not None or self._rngs[i] is None:
            self._rngs[i] = seeding.np_random(seed)[0]
        obs, values = self.core.reset(i, self._rngs[i])
        self._ready[i], self._steps[i] = True, 0
        info = self._reset_infos[i] = row_info(values, 0, self.core.info_keys)
        return obs, info

    def _step_rows(self, rows: np.ndarray, actions: np.ndarray) -> tuple:
        """One period of the sub-envs ``rows``: observations, rewards, terminations and the info arrays."""
        obs, reward, terminated, values = self.core.step(rows, actions)
        return obs, reward, terminated, self._batched_info(rows, values)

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

        for key in self.core.info_keys:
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
