"""The reference policy for N envs at once: one batched prediction per step, solves over workers.

:class:`BatchReferencePolicy` answers a batch of observations (one per sub-env of a vector
env, ``hfm_env.vector.HFMVectorEnv``) with one :class:`planners.reference.ReferencePolicy` per
sub-env. Each step, every policy reads its observation (:meth:`ReferencePolicy.begin`), ONE
batched call of the predictor answers all their queries, and each policy then refines and
verifies its own plan (:meth:`ReferencePolicy.finish`). With ``workers > 0`` the sub-envs are
spread over that many processes, each holding its sub-envs' policies (the plans and phases stay
there) and making one batched prediction for them; the caller sends observations and receives
actions through pipes.

A sub-env's actions are exactly those its own ReferencePolicy gives, step by step, whatever
``workers`` is (tested): the batch changes where the work runs, not what it computes.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
from collections.abc import Callable
from typing import Any

import numpy as np

from planners.problem import stacked
from planners.reference import ReferencePolicy, SB3Predict


def _answer(policies: list[ReferencePolicy], observations: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """The policies' actions for their observations: begin each, one batched prediction, finish each."""
    pending = [p.begin(o, s) for p, o, s in zip(policies, observations, starts, strict=True)]
    asked = [k for k, pe in enumerate(pending) if pe.query is not None]
    predicted: list[Any] = [None] * len(pending)
    if asked:
        batch = stacked([pending[k].query for k in asked])
        rows = np.atleast_2d(policies[asked[0]].online.predictor.predict(**batch))
        for k, row in zip(asked, rows, strict=True):
            predicted[k] = row
    return np.stack([p.finish(pe, pr) for p, pe, pr in zip(policies, pending, predicted, strict=True)])


def _worker(connection: Any, make_policy: Callable[[], ReferencePolicy], count: int) -> None:
    """A worker process: ``count`` policies; answers (observations, starts) with actions until None."""
    policies = [make_policy() for _ in range(count)]
    connection.send("ready")
    while True:
        message = connection.recv()
        if message is None:
            break
        try:
            connection.send(_answer(policies, *message))
        except Exception as exc:
            connection.send(exc)
    connection.close()


class BatchReferencePolicy(SB3Predict):
    """N reference policies answering a vector env's observations together.

    Parameters
    ----------
    make_policy : callable
        Returns a new :class:`planners.reference.ReferencePolicy` (for one sub-env; with
        ``workers > 0`` it must be picklable, e.g. a ``functools.partial`` of a module-level
        function, and is called in the workers).
    num : int
        Number of sub-envs (>= 1).
    workers : int
        Worker processes (0: all in this process). Sub-env ``i`` goes to worker ``i % workers``.

    Notes
    -----
    ``predict`` follows stable-baselines3's signature with batched observations; ``close``
    stops the workers (also on garbage collection).
    """

    def __init__(self, make_policy: Callable[[], ReferencePolicy], num: int, workers: int = 0) -> None:
        self._pipes: list[Any] = []
        self._procs: list[Any] = []
        if not (isinstance(num, int) and num >= 1):
            raise ValueError(f"num must be an integer in [1, inf); got {num!r}")
        if not (isinstance(workers, int) and 0 <= workers):
            raise ValueError(f"workers must be an integer in [0, inf); got {workers!r}")
        self.num, self.workers = num, min(workers, num)
        self._started = np.ones(num, dtype=bool)  # the first observation of each sub-env starts an episode
        self.policies: list[ReferencePolicy] = []
        if self.workers == 0:
            self.policies = [make_policy() for _ in range(num)]
            return
        ctx = mp.get_context("spawn")  # no fork of a process holding casadi, MuJoCo and torch threads
        self._groups = [np.arange(w, num, self.workers) for w in range(self.workers)]
        for group in self._groups:
            here, there = ctx.Pipe()
            proc = ctx.Process(target=_worker, args=(there, make_policy, len(group)), daemon=True)
            proc.start()
            self._pipes.append(here)
            self._procs.append(proc)
        for pipe in self._pipes:
            if pipe.recv() != "ready":
                raise RuntimeError("a reference-policy worker failed to start")

    def reset(self, rows: Any = None) -> None:
        """Forget the plans of sub-envs ``rows`` (default: all): their next observation starts an episode."""
        self._started[slice(None) if rows is None else rows] = True

    def _act(self, observation: np.ndarray, episode_start: Any) -> np.ndarray:
        """:meth:`predict`'s actions (N, n) for the sub-envs' observations (N, obs).

        ``episode_start`` (N,) marks first observations of episodes (a policy also resets
        when the observation's elapsed time goes back, as after an autoreset).
        """
        obs = np.asarray(observation, dtype=float)
        if obs.ndim != 2 or len(obs) != self.num:
            raise ValueError(f"observation must have one row per sub-env ({self.num}); got shape {obs.shape}")
        starts = self._started.copy()
        if episode_start is not None:
            starts |= np.asarray(episode_start, dtype=bool)
        self._started[:] = False
        if self.workers == 0:
            return _answer(self.policies, obs, starts)
        for pipe, group in zip(self._pipes, self._groups, strict=True):
            pipe.send((obs[group], starts[group]))
        actions: np.ndarray | None = None
        for pipe, group in zip(self._pipes, self._groups, strict=True):
            out = pipe.recv()
            if isinstance(out, Exception):
                raise out
            if actions is None:
                actions = np.empty((self.num, out.shape[1]), dtype=out.dtype)
            actions[group] = out
        return actions

    def close(self) -> None:
        """Stop the worker processes."""
        for pipe in self._pipes:
            with contextlib.suppress(OSError):  # a worker that is gone already (BrokenPipeError)
                pipe.send(None)
        for proc in self._procs:
            proc.join(timeout=5)
            if proc.is_alive():
                proc.kill()
        self._pipes, self._procs = [], []

    def __del__(self) -> None:
        self.close()
