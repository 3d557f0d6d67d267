"""The reference policy of HFM-v0: database regression + refinement, re-planned every period.

Each period it reads the arm state and the tracker's prediction from the
observation, warm-starts from the better-placed of (a) the previous plan shifted
in time (a quintic shifted in time is again a quintic with the same end
conditions) and (b) the database regression's prediction, refines with the
current qdot0 and t_max = predicted time to contact - Ts, verifies, and falls
back to the global solve, then to continuing the previous plan. It has
stable-baselines3's ``predict`` signature and records its planning latency.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from hfm_env.hfm_v0 import TF_RANGE, HFMEnv
from planners.online import OnlinePlanner
from planners.optimal import OptimalPlanner, default_planner
from planners.problem import Problem


#: once the button is this close to the predicted contact point (m) ...
SETTLE_RADIUS = 0.005
#: ... corrections take at least this long (s), at least power
SETTLE_TIME = 0.5


class ReferencePolicy:
    """Optimization + CMR policy for ``hfm_env/HFM-v0``.

    Parameters
    ----------
    env : gymnasium.Env
        The environment (wrapped or not); supplies the observation layout and the
        action mapping.
    db : str or pathlib.Path, optional
        Database file (default: the shipped 100 x 25).
    method : {"knn", "k0kc", "lwr"}
        Regression method of the first plan.
    refine : {"feasibility", "full"}
        Refinement each period (``"full"``: warm-started full objective).
    planner : OptimalPlanner, optional
        Shared planner.
    **kwargs
        ``k``, ``k0``, ``kc``, ``lam`` of the regression.
    """

    def __init__(
        self,
        env: Any,
        db: Any = None,
        method: str = "knn",
        refine: str = "full",
        planner: OptimalPlanner | None = None,
        **kwargs: Any,
    ) -> None:
        self.env: HFMEnv = env.unwrapped
        self.planner = planner or default_planner()
        self.online = OnlinePlanner.from_database(db, method=method, refine=refine, planner=self.planner, **kwargs)
        self.mode = "warm" if refine == "full" else "feasibility"
        self.t_s = self.env.t_s
        self.latencies: list[float] = []
        self.paths: dict[str, int] = {}
        self.reset()

    def reset(self) -> None:
        """Forget the previous plan (call at the start of each episode)."""
        self._plan: tuple[np.ndarray, np.ndarray, float] | None = None  # (coeffs (3, 6), C, t_start)
        self._last_elapsed = np.inf

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """Action for one observation (stable-baselines3 signature); ``state`` is passed through."""
        t0 = time.perf_counter()
        st = self.env.observation_structure
        obs = np.asarray(observation, dtype=float)
        elapsed = float(obs[st["elapsed"]][0])
        if elapsed < self._last_elapsed or (episode_start is not None and np.any(episode_start)):
            self.reset()
        self._last_elapsed = elapsed
        c = self._plan_params(obs, st, elapsed)
        self.latencies.append(1e3 * (time.perf_counter() - t0))
        return self.env.action_from_params(c), state

    # ------------------------------------------------------------------
    def _plan_params(self, obs: np.ndarray, st: dict[str, slice], elapsed: float) -> np.ndarray:
        prm = self.planner.params
        q = np.clip(obs[st["q"]], prm.q_min, prm.q_max)
        qd = np.clip(obs[st["qd"]], -prm.qd_max, prm.qd_max)
        qc = obs[st["q_target"]].astype(float)
        ttc = float(obs[st["time_to_contact"]][0])
        t_max = float(np.clip(ttc - self.t_s, TF_RANGE[0], TF_RANGE[1]))
        beta = self.env.beta
        if float(np.linalg.norm(obs[st["tip"]] - obs[st["pc"]])) < SETTLE_RADIUS:
            # arrived: the predicted point only jitters with the sensor noise; follow it gently
            # (least power, no hurry) so that the button is at rest at contact
            t_max, beta = max(t_max, SETTLE_TIME), 0.0
        shifted = self._shifted(elapsed)
        try:
            pb = Problem.make(q, qc, qd0=qd, beta=beta, alpha=self.env.alpha, t_max=t_max, params=prm)
        except ValueError:
            return self._keep(shifted, "invalid-state")
        guess = shifted if shifted is not None else self.online.predictor.predict(q, qc)
        res = None
        if guess is not None and np.all(np.isfinite(guess)):
            guess = guess.copy()
            guess[-1] = min(max(guess[-1], 0.05), t_max)
            res = self.planner.refine(pb, guess, mode=self.mode)
        path = "refine"
        if res is None or not res.feasible:
            res = self.planner.solve(pb, starts=2)
            path = "fallback-global"
        if not res.feasible:
            return self._keep(shifted, "fallback-continue")
        self.paths[path] = self.paths.get(path, 0) + 1
        self._plan = (res.trajectory.coeffs[0].copy(), res.params.copy(), elapsed)
        return res.params

    def _shifted(self, elapsed: float) -> np.ndarray | None:
        """The previous plan from now on, as the paper's C (None when it has ended)."""
        if self._plan is None:
            return None
        coeffs, c, t0 = self._plan
        s = elapsed - t0
        tf = float(c[-1]) - s
        if tf <= 0.05:
            return None
        k = np.arange(6)
        qdd = coeffs[:, 2:] @ (k[2:] * (k[2:] - 1) * s ** (k[2:] - 2))
        jerk = coeffs[:, 3:] @ (k[3:] * (k[3:] - 1) * (k[3:] - 2) * s ** (k[3:] - 3))
        out = np.empty(7)
        out[0:6:2], out[1:6:2], out[6] = qdd / 2.0, jerk / 6.0, tf
        return out

    def _keep(self, shifted: np.ndarray | None, path: str) -> np.ndarray:
        """Safe answer when no verified plan exists: continue the previous plan, or move slowly."""
        self.paths[path] = self.paths.get(path, 0) + 1
        if shifted is not None:
            return shifted
        c = np.zeros(7)
        c[6] = TF_RANGE[1]
        return c
