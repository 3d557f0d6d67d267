"""``hfm bench reach``: which HFM-v0 reaches can any policy make at all, and what one motion can do.

For each episode (seeded as ``hfm rollout`` seeds them) an oracle knows the final contact
point ``pc`` and contact time ``tc`` from the start; the arm starts at rest at its initial
configuration ``q0`` at t = 0.

**The bound** (row ``bound``) is a relaxation of the env's own success test
(:meth:`hfm_env.hfm_v0.HFMEnv._success`): success needs the button within
``success_tolerance`` (1 cm) of ``pc`` from an arrival at least ``t_s`` before ``tc`` on, and
slower than ``REST_SPEED`` at ``tc``. So a success needs, at the least, the button somewhere in
the 1-cm ball around ``pc`` at some time ``t <= tc - t_s``, at any speed, after any sequence
of motions. :func:`arrival_time_bound` gives a time before which no motion of the arm from
rest at ``q0`` whose joint speeds and accelerations stay within ``LIMIT_SCALE`` times the
limits can put the button in that ball:

* in time ``t`` joint ``i`` travels at most ``D_i(t)`` from ``q0_i``, the distance of the
  bang-coast profile from rest with its end speed free (accelerate at the limit, then coast
  at the speed limit): every reachable configuration lies in the box ``|q_i - q0_i| <= D_i(t)``,
  whatever the motions chained (joint range, torque, tip speed and keep-out are dropped:
  each only removes motions);
* a branch and bound over that box proves that no configuration in it puts the button within
  the tolerance (the button moves at most ``L_i = (l2 + l3, l2 + l3, l3)`` metres per radian of
  joint ``i``, so a sub-box of centre ``c`` and half-widths ``h`` stays at least
  ``|FK(c) - pc| - sum_i L_i h_i`` from ``pc``); a box it cannot settle counts as reachable;
* a bisection on ``t`` keeps the largest ``t`` so proved.

No policy (within those limits) can succeed when this time exceeds ``tc - t_s``: the share of
episodes where it does not is an upper bound on any such policy's success (``tests/
test_reach_bound.py`` checks it against the reference policy episode by episode). The
arrival itself is only checked at the ends of periods, which can only make it later.

**One rest-to-rest motion** (rows ``bang-bang``, ``quintic``, ``spline``; not bounds: a policy
may end anywhere within the tolerance, still moving at arrival, and chain motions):

* ``bang-bang``: the per-joint bang-bang time from rest at ``q0`` to rest at IK(pc) under the
  speed and acceleration limits alone (:func:`planners.problem.min_time_bound`) fits in
  ``tc - t_s``;
* ``quintic`` / ``spline``: the family's verified time-optimal motion to IK(pc) at rest (global
  solve, beta = 1, every limit and the keep-out) fits.

Columns: the share of episodes each row allows, and the median slack (``tc - t_s`` minus the
row's time, s; negative: late).
"""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import hfm_env  # noqa: F401  (registers the env)
from hfm_env.kinematics import forward_kinematics, inverse_kinematics
from hfm_env.model import HFMParams
from hfm_env.reach import DIFFICULTIES
from hfm_env.settings import REST_SPEED, TF_RANGE
from hfm_env.trajectory import FAMILIES
from planners.optimal import OptimalPlanner
from planners.problem import PlannerConfig, Problem, min_time_bound
from training.config import Checked, option
from training.seeds import REACH_TEST_SEED

#: the time bound of the oracle's requests (s): longer than any motion of the arm
T_MAX = 3.0
#: the bound holds for every motion whose joint speeds and accelerations stay within this factor
#: of the limits; a verified motion stays within 1x, the rest covers the tracker's deviation from it
LIMIT_SCALE = 1.05
#: a box of the branch and bound counts as settled only when proved; past this many boxes it counts
#: as reachable (the bound then errs on the side of "possible")
MAX_BOXES = 100_000
ROWS = ("bound", "bang-bang", "quintic", "spline")


def travel(t: float, qd_max: Any, qdd_max: Any) -> np.ndarray:
    """The largest distance each joint can travel from rest in time ``t``, its end speed free.

    Parameters
    ----------
    t : float
        Time (s), >= 0.
    qd_max, qdd_max : array_like
        Joint speed (rad/s) and acceleration (rad/s^2) limits, shape (3,).

    Returns
    -------
    numpy.ndarray
        Distances (rad), shape (3,): accelerate at the limit, then coast at the speed limit.

    Examples
    --------
    >>> travel(2.0, [1.0], [1.0])  # 1 s of acceleration (0.5 rad), then 1 s at 1 rad/s
    array([1.5])
    """
    v, a = np.asarray(qd_max, dtype=float), np.asarray(qdd_max, dtype=float)
    t_acc = v / a
    return np.where(t <= t_acc, 0.5 * a * t * t, 0.5 * v * t_acc + v * (t - t_acc))


def ball_out_of_box(lo: Any, hi: Any, target: Any, radius: float, params: HFMParams) -> bool:
    """Whether no configuration in the box ``[lo, hi]`` can put the button within ``radius`` of ``target`` (proved).

    A branch and bound: the button moves at most ``L = (l2 + l3, l2 + l3, l3)`` metres per radian
    of each joint (``|dp/dq1| = |r| <= l2 + l3``, ``|dp/dq2| = |(r, h)| <= l2 + l3``,
    ``|dp/dq3| = l3``), so a box of centre ``c`` and half-widths ``h`` keeps the button at least
    ``|FK(c) - target| - sum_i L_i h_i`` from the target; boxes that this does not rule out are
    halved along their widest ``L_i h_i``.

    Parameters
    ----------
    lo, hi : array_like
        Corners of the box (rad), shape (3,).
    target : array_like
        The point (m), shape (3,).
    radius : float
        The tolerance (m).
    params : HFMParams
        The arm (its lengths).

    Returns
    -------
    bool
        True: proved out of reach. False: a configuration within the tolerance was found, or the
        search stopped undecided after ``MAX_BOXES`` boxes.
    """
    lip = np.array([params.l2 + params.l3, params.l2 + params.l3, params.l3])
    target = np.asarray(target, dtype=float)
    lo, hi = np.asarray(lo, dtype=float)[None], np.asarray(hi, dtype=float)[None]
    # the proof tolerates rounding: a box is ruled out only 1 um beyond the tolerance
    prune = radius + 1e-6
    while True:
        c, h = 0.5 * (lo + hi), 0.5 * (hi - lo)
        d = np.linalg.norm(forward_kinematics(c, params) - target, axis=-1)
        if np.any(d <= radius):
            return False
        spread = h * lip
        keep = d - spread.sum(axis=1) <= prune
        if not np.any(keep):
            return True
        lo, hi, spread = lo[keep], hi[keep], spread[keep]
        if 2 * len(lo) > MAX_BOXES:
            return False
        rows, k = np.arange(len(lo)), np.argmax(spread, axis=1)
        mid = 0.5 * (lo[rows, k] + hi[rows, k])
        lo_b, hi_a = lo.copy(), hi.copy()
        hi_a[rows, k], lo_b[rows, k] = mid, mid
        lo, hi = np.concatenate([lo, lo_b]), np.concatenate([hi_a, hi])


def arrival_time_bound(
    q0: Any,
    target: Any,
    radius: float,
    params: HFMParams,
    limit_scale: float = LIMIT_SCALE,
    t_max: float = T_MAX,
    resolution: float = 1e-3,
) -> float:
    """A time (s) before which no motion from rest at ``q0`` puts the button within ``radius`` of ``target``.

    Any sequence of motions whose joint speeds and accelerations stay within ``limit_scale``
    times ``params.qd_max`` and ``params.qdd_max`` keeps joint ``i`` within :func:`travel` of
    ``q0_i`` until ``t``; a bisection keeps the largest ``t`` at which :func:`ball_out_of_box`
    proves the tolerance ball out of that box (an undecided box counts as reachable, so the time
    returned only errs low).

    Parameters
    ----------
    q0 : array_like
        The start, at rest (rad), shape (3,).
    target : array_like
        The point (m), shape (3,).
    radius : float
        The tolerance (m), >= 0.
    params : HFMParams
        The arm (lengths and limits).
    limit_scale : float
        The factor on the speed and acceleration limits, > 0.
    t_max : float
        The search's end (s): the bound returned is at most ``t_max``.
    resolution : float
        The bisection's stop (s).

    Returns
    -------
    float
        The bound (s), in [0, t_max]; 0 when the button starts within the tolerance.
    """
    q0 = np.asarray(q0, dtype=float)
    vmax, amax = limit_scale * params.qd_max, limit_scale * params.qdd_max

    def proved(t: float) -> bool:
        d = travel(t, vmax, amax)
        return ball_out_of_box(q0 - d, q0 + d, target, radius, params)

    if not proved(0.0):
        return 0.0
    if proved(t_max):
        return float(t_max)
    lo, hi = 0.0, float(t_max)
    while hi - lo > resolution:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if proved(mid) else (lo, mid)
    return lo


def episode_bound(env: Any, limit_scale: float = LIMIT_SCALE) -> tuple[float, float]:
    """The bound of an HFM-v0 episode just reset: (:func:`arrival_time_bound`, the deadline ``tc - t_s``), s.

    Parameters
    ----------
    env : hfm_env.hfm_v0.HFMEnv
        The unwrapped env, right after ``reset`` (the arm at rest at t = 0).
    limit_scale : float
        As :func:`arrival_time_bound`.

    Returns
    -------
    bound : float
        No success (within ``limit_scale`` x the limits) arrives before it (s).
    deadline : float
        The latest arrival the env's success test accepts, ``contact_time - t_s`` (s).
    """
    deadline = env.reach.contact_time - env.t_s
    q0 = env.data.qpos[:3].copy()
    t_hi = max(T_MAX, deadline + 0.5)
    bound = arrival_time_bound(q0, env.reach.contact_point, env.tolerance, env.params, limit_scale, t_hi)
    return bound, deadline


@dataclass(frozen=True)
class ReachConfig(Checked):
    """``hfm bench reach``'s settings.

    Attributes
    ----------
    episodes : int
        Episodes per difficulty (seeds ``seed .. seed + episodes - 1``).
    """

    episodes: int = option(200, "episodes per difficulty (default %(default)s)", lo=1)
    seed: int = option(REACH_TEST_SEED, "first seed (default %(default)s: test episodes)")
    difficulties: tuple[int, ...] = option((2, 3), "difficulties (default 2 3)", choices=list(DIFFICULTIES))


def bench_reach(config: ReachConfig) -> dict[str, Any]:
    """Measure and print the table of ``config`` (see the module docstring).

    Returns
    -------
    dict
        ``(difficulty, row)`` -> ``{"ok": share in [0, 1], "slack": median slack (s)}``.
    """
    episodes, seed, difficulties = config.episodes, config.seed, config.difficulties
    planners = {fam: OptimalPlanner(config=PlannerConfig(tf_min=TF_RANGE[0], family=fam)) for fam in FAMILIES}
    out: dict[Any, dict[str, float]] = {}
    for difficulty in difficulties:
        env = gym.make("hfm_env/HFM-v0", difficulty=difficulty).unwrapped
        slack: dict[str, list[float]] = {r: [] for r in ROWS}
        for ep in tqdm(range(episodes), desc=f"reach bounds, difficulty {difficulty}", leave=False):
            env.reset(seed=seed + ep)
            q0 = env.data.qpos[:3].copy()
            qc = inverse_kinematics(env.reach.contact_point, env.params, q_ref=q0)
            bound, left = episode_bound(env)
            slack["bound"].append(left - bound)
            slack["bang-bang"].append(left - min_time_bound(q0, qc, np.zeros(3), env.params.qd_max, env.params.qdd_max))
            pb = Problem.make(q0, qc, beta=1.0, t_max=T_MAX, keep_out=True, params=env.params)
            for fam, planner in planners.items():
                res = planner.solve(pb)
                slack[fam].append(left - res.tf if res.feasible else -np.inf)
        tolerance, t_s = env.tolerance, env.t_s
        env.close()
        for row in ROWS:
            s = np.array(slack[row])
            out[(difficulty, row)] = {"ok": float(np.mean(s >= -1e-9)), "slack": float(np.median(s))}
    _print(out, episodes, seed, difficulties, SimpleNamespace(tolerance=tolerance, t_s=t_s))
    return out


def _print(out: dict[Any, dict[str, float]], episodes: int, seed: int, difficulties: tuple[int, ...], env: Any) -> None:
    print(
        f"HFM-v0, {episodes} episodes per difficulty (seeds {seed}..{seed + episodes - 1}). An oracle knows the "
        "final contact point pc and time tc from the start; the arm starts at rest at its initial configuration. "
        f"Bound: success needs the button within {100 * env.tolerance:g} cm of pc from an arrival at least "
        f"t_s = {env.t_s:g} s before tc on (and slower than {REST_SPEED:g} m/s at tc); the row counts the "
        "episodes where the button can be within that ball by tc - t_s, at any speed, after any chain of motions "
        f"whose joint speeds and accelerations stay within {LIMIT_SCALE:g} x the limits (joint range, torque, tip "
        "speed and keep-out dropped; a proved lower bound on the arrival time, so an upper bound on the success of "
        "any policy within those limits). The other rows are one motion from rest to rest at IK(pc), not bounds "
        "(a policy may end anywhere in the ball, still moving, after chained motions): the bang-bang time under "
        "the speed and acceleration limits alone, and the families' verified time-optimal motions (global solve, "
        f"4 starts, beta = 1, t_max {T_MAX:g} s, tf >= 0.1 s, every limit and the keep-out of SP). Share of the "
        "episodes where the row's time fits tc - t_s, and the median slack (tc - t_s minus that time, s; "
        "negative: late; a family without a verified motion counts as late)."
    )
    print()
    print("| row | " + " | ".join(f"difficulty {d}: fits | slack, median" for d in difficulties) + " |")
    print("|---|" + "---|---|" * len(difficulties))
    labels = {
        "bound": f"bound: the {100 * env.tolerance:g}-cm ball by tc - t_s, any chain of motions (upper bound)",
        "bang-bang": "bang-bang time, rest to rest at IK(pc), speed and acceleration alone (one motion)",
        "quintic": "quintic, verified time-optimal, rest to rest at IK(pc) (one motion)",
        "spline": "spline, verified time-optimal, rest to rest at IK(pc) (one motion)",
    }
    for row in ROWS:
        cells = " | ".join(f"{100 * out[(d, row)]['ok']:.1f} % | {out[(d, row)]['slack']:+.3f} s" for d in difficulties)
        print(f"| {labels[row]} | {cells} |")
