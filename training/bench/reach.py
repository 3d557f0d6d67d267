"""``hfm bench reach``: which HFM-v0 reaches can the arm make at all, whatever the policy?

For each episode (seeded as ``hfm rollout`` seeds them) an oracle knows the final contact
point and time from the start: the arm, at rest at its initial configuration, must be at rest
at IK(contact point) ``t_s`` before contact. Three bounds on the success any policy can reach
(none counts the tracker, the target switch or re-planning, so each is an upper bound):

* ``bang-bang``: the per-joint bang-bang time under the speed and acceleration limits alone
  (:func:`planners.problem.min_time_bound`) fits in the time left; nothing is faster;
* ``quintic`` / ``spline``: the family's verified time-optimal motion (global solve, beta = 1,
  every limit and the keep-out) fits.

Columns: the share of episodes each bound allows, and the median slack (time left minus the
motion's duration, s; negative: late).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import hfm_env  # noqa: F401  (registers the env)
from hfm_env.kinematics import inverse_kinematics
from hfm_env.spec import TF_RANGE
from planners.optimal import OptimalPlanner
from planners.problem import PlannerConfig, Problem, min_time_bound

#: the time bound of the oracle's requests (s): longer than any motion of the arm
T_MAX = 3.0
ROWS = ("bang-bang", "quintic", "spline")


def bench_reach(episodes: int = 200, seed: int = 600000, difficulties: tuple[int, ...] = (2, 3)) -> dict[str, Any]:
    """Measure and print the table (see the module docstring).

    Parameters
    ----------
    episodes : int
        Episodes per difficulty (seeds ``seed .. seed + episodes - 1``).
    seed : int
        First seed.
    difficulties : tuple of int
        HFM-v0 difficulties.

    Returns
    -------
    dict
        ``(difficulty, row)`` -> ``{"ok": share in [0, 1], "slack": median slack (s)}``.
    """
    planners = {
        fam: OptimalPlanner(config=PlannerConfig(tf_min=TF_RANGE[0], family=fam)) for fam in ("quintic", "spline")
    }
    out: dict[Any, dict[str, float]] = {}
    for difficulty in difficulties:
        env = gym.make("hfm_env/HFM-v0", difficulty=difficulty).unwrapped
        slack: dict[str, list[float]] = {r: [] for r in ROWS}
        for ep in tqdm(range(episodes), desc=f"reach bounds, difficulty {difficulty}", leave=False):
            env.reset(seed=seed + ep)
            q0 = env.data.qpos[:3].copy()
            qc = inverse_kinematics(env.reach.contact_point, env.params, q_ref=q0)
            left = env.reach.contact_time - env.t_s
            slack["bang-bang"].append(left - min_time_bound(q0, qc, np.zeros(3), env.params.qd_max, env.params.qdd_max))
            pb = Problem.make(q0, qc, beta=1.0, t_max=T_MAX, keep_out=True, params=env.params)
            for fam, planner in planners.items():
                res = planner.solve(pb)
                slack[fam].append(left - res.tf if res.feasible else -np.inf)
        env.close()
        for row in ROWS:
            s = np.array(slack[row])
            out[(difficulty, row)] = {"ok": float(np.mean(s >= 0.0)), "slack": float(np.median(s))}
    _print(out, episodes, seed, difficulties)
    return out


def _print(out: dict[Any, dict[str, float]], episodes: int, seed: int, difficulties: tuple[int, ...]) -> None:
    print(
        f"HFM-v0, {episodes} episodes per difficulty (seeds {seed}..{seed + episodes - 1}). An oracle knows the "
        "final contact point and time from the start; the arm, at rest at its initial configuration, must be at "
        "rest at IK(contact point) t_s before contact. The families' motions: the global solve (4 starts) at "
        f"beta = 1, t_max {T_MAX:g} s, tf >= 0.1 s, every limit and the keep-out of SP, verified. Share of the "
        "episodes where the motion fits the time left (an upper bound on any policy's success) and the median "
        "slack (s; negative: late; a family without a verified motion counts as late)."
    )
    print()
    print("| bound | " + " | ".join(f"difficulty {d}: fits | slack, median" for d in difficulties) + " |")
    print("|---|" + "---|---|" * len(difficulties))
    labels = {
        "bang-bang": "bang-bang time (speed and acceleration alone)",
        "quintic": "quintic, verified time-optimal",
        "spline": "spline, verified time-optimal",
    }
    for row in ROWS:
        cells = " | ".join(f"{100 * out[(d, row)]['ok']:.1f} % | {out[(d, row)]['slack']:+.3f} s" for d in difficulties)
        print(f"| {labels[row]} | {cells} |")
