"""A stable-baselines3 ``VecEnv`` over the native vector HFM-v0, so that SB3 trains on it directly.

SB3 resets a sub-env in the step where its episode ends and returns the first observation of
the next one, the last one in ``info["terminal_observation"]``; Gymnasium's ``NEXT_STEP``
autoreset (:class:`hfm_env.vector.HFMVectorEnv`) resets it one step later. The adapter resets
an ended sub-env at once (``HFMVectorEnv.reset_sub_env``), so that each sub-env's episodes
are the vector env's, and gives SB3 one info dict per sub-env with ``TimeLimit.truncated``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from hfm_env.vector import HFMVectorEnv


class SB3VecEnv(VecEnv):
    """SB3's vectorised-env interface over an :class:`hfm_env.vector.HFMVectorEnv`.

    Parameters
    ----------
    vec_env : gymnasium.vector.VectorEnv
        ``gymnasium.make_vec("hfm_env/HFM-v0", ..., vectorization_mode="vector_entry_point")``.
    """

    def __init__(self, vec_env: Any) -> None:
        self.vec = vec_env.unwrapped if hasattr(vec_env, "unwrapped") else vec_env
        if not isinstance(self.vec, HFMVectorEnv):
            raise ValueError(f"vec_env must be an HFMVectorEnv; got {type(self.vec).__name__}")
        super().__init__(self.vec.num_envs, self.vec.single_observation_space, self.vec.single_action_space)
        self._actions: np.ndarray | None = None
        self._seed: int | None = None

    def reset(self) -> np.ndarray:
        obs, _ = self.vec.reset(seed=self._seed)
        self._seed = None
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        obs, rewards, terminated, truncated, _ = self.vec.step(self._actions)
        dones = terminated | truncated
        infos = []
        for i in range(self.num_envs):
            info = self.vec.sub_info(i)
            info["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
            if dones[i]:
                info["terminal_observation"] = obs[i].copy()
                obs[i], _ = self.vec.reset_sub_env(i)
            infos.append(info)
        return obs, rewards.astype(np.float32), dones, infos

    def seed(self, seed: int | None = None) -> list[int | None]:
        self._seed = seed
        return [None if seed is None else seed + i for i in range(self.num_envs)]

    def close(self) -> None:
        self.vec.close()

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        """A sub-env setting (the same in every sub-env: ``single_env``'s), once per index."""
        return [getattr(self.vec.single_env, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        raise NotImplementedError("the native vector env's sub-envs are rows of one core: no attribute to set")

    def env_method(self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any) -> list[Any]:
        """A sub-env's settings method (``single_env``'s: ``to_action``, ...), once per index."""
        method = getattr(self.vec.single_env, method_name)
        return [method(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: Any, indices: Any = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]
