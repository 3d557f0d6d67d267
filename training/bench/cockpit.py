"""``hfm bench cockpit``: HFMCockpit-v0 sessions by the reference policy, an ablation, beside an upper bound.

Each row runs the same sessions (reset seeds ``seed ..``, :data:`training.seeds.COCKPIT_TEST_SESSIONS`
by default; 8 reaches each by the human-like hand) with one configuration:

* ``tracker``: the reference policy planning to HFM-v0's tracker's prediction (``target="tracker"``);
* ``goal``: + the layout and the goal inference (``target="goal"``, the env's default): the
  reference policy plans to the posterior's expected contact point;
* ``prepos``: + pre-positioning (:class:`planners.cockpit_reference.CockpitReferencePolicy`,
  ``end="action"``): a ready pose between reaches, the expected-best point while the posterior is
  spread;
* ``cue``: + the application's cue ``cue_lead`` s (default 0.3) before the hand starts;
* ``warp``: ``prepos`` + hand redirection, ``warp_max`` deg (default 4), without the cue: the
  policy asks for a warp towards its button once the inference commits;
* ``cue+warp``: both.

Columns, per reach: success (HFM-v0's test at each contact), the failure breakdown (late, wrong
place, moving at contact: ``hfm_env.cockpit.OUTCOMES``), the simulation steps in violation of any
kind (and the reaches with one), the periods answered by an unverified motion (the reference
policy's ``*-unverified`` paths), the policy's latency per period (median, p99, ms), and the
**bound**: the share of reaches that any policy could still meet from the arm's true state at
the previous contact (the session's start for the first reach), knowing the contact point and
time from then on. It relaxes the env's success test: a success needs the button inside the
tolerance ball by ``tc - t_s``, so no motion whose joint speeds and accelerations stay within
1.05 x the limits (:data:`training.bench.reach.LIMIT_SCALE`) can succeed when the box each joint
can travel from its state in the time left (accelerating at the limit from its speed, then at the
speed limit) holds no configuration within the ball (:func:`training.bench.reach.ball_out_of_box`).
The bench checks that the bound holds on every reach the policy met.

Units: ms, s.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import pathlib
from dataclasses import dataclass
from typing import Any

import numpy as np
from tqdm import tqdm

from planners.cockpit_reference import CONTACT_LEAD, SERVO_MARGIN
from training.config import check_range, option
from training.seeds import COCKPIT_TEST_SESSIONS, ROLLOUT_TEST_EPISODES

#: the ablation's rows (each adds to ``prepos``; ``cue+warp`` both): name -> (the env's settings, the policy)
ROWS = {
    "tracker": ({"target": "tracker"}, "reference"),
    "goal": ({"target": "goal"}, "reference"),
    "prepos": ({"end": "action"}, "cockpit"),
    "cue": ({"end": "action", "cue": True}, "cockpit"),
    "warp": ({"end": "action", "warp": True}, "cockpit"),
    "cue+warp": ({"end": "action", "cue": True, "warp": True}, "cockpit"),
}


def travel_from(t: float, qd0: np.ndarray, qd_max: np.ndarray, qdd_max: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The largest distances (rad) each joint can travel in ``t`` (s) down and up from speed ``qd0``.

    Accelerate at the limit towards the speed limit, then coast at it (an initial speed beyond the
    limit counts as the limit's): returns (down, up), each shape (3,), >= 0 where reachable.
    """

    def ahead(v0: np.ndarray) -> np.ndarray:
        v0 = np.minimum(v0, qd_max)
        t_acc = (qd_max - v0) / qdd_max
        short = v0 * t + 0.5 * qdd_max * t * t
        long = (qd_max**2 - v0**2) / (2.0 * qdd_max) + qd_max * (t - t_acc)
        return np.maximum(np.where(t <= t_acc, short, long), 0.0)

    qd0 = np.asarray(qd0, dtype=float)
    return ahead(-qd0), ahead(qd0)


def reach_bound(q: np.ndarray, qd: np.ndarray, target: np.ndarray, window: float, radius: float, params: Any) -> bool:
    """Whether the ball (``radius``, m) around ``target`` may be reachable within ``window`` (s) from (q, qd)."""
    from training.bench.reach import LIMIT_SCALE, ball_out_of_box

    if window < 0:
        return False
    down, up = travel_from(window, qd, LIMIT_SCALE * params.qd_max, LIMIT_SCALE * params.qdd_max)
    return not ball_out_of_box(q - down, q + up, target, radius, params)


@dataclass(frozen=True)
class CockpitConfig:
    """``hfm bench cockpit``'s settings."""

    sessions: int = option(200, "sessions per row (default %(default)s)")
    seed: int = option(COCKPIT_TEST_SESSIONS.start, "first reset seed (default %(default)s: test sessions)")
    reaches: int = option(8, "reaches per session (default %(default)s)")
    rows: tuple[str, ...] = option(tuple(ROWS), "rows to run (default: all)", choices=tuple(ROWS))
    cue_lead: float = option(0.3, "the cue rows' announcement lead (s, default %(default)s)")
    warp_max: float = option(4.0, "the warp row's largest warp (deg, default %(default)s)")
    workers: int = option(2, "worker processes (default %(default)s; 0: this one)")
    plots: str | None = option(
        None, "write the figures (success by reach duration; a reach's posterior) into this folder"
    )
    hfm_v0_episodes: int = option(
        0, "HFM-v0 difficulty-3 test episodes of the second table (default %(default)s: none)"
    )

    def __post_init__(self) -> None:
        check_range(self, "sessions", hi=len(COCKPIT_TEST_SESSIONS))
        check_range(self, "reaches", hi=50)
        check_range(self, "workers", lo=0, hi=64)
        check_range(self, "hfm_v0_episodes", lo=0, hi=len(ROLLOUT_TEST_EPISODES))
        if not 0.0 <= self.cue_lead <= 10.0:
            raise ValueError(f"cue_lead must be in [0, 10] s; got {self.cue_lead!r}")
        if not 0.0 < self.warp_max <= 10.0:
            raise ValueError(f"warp_max must be in (0, 10] deg; got {self.warp_max!r}")


def _unverified(paths: dict[str, int]) -> int:
    return sum(v for k, v in paths.items() if k.endswith("-unverified"))


def run_session(seed: int, env_kwargs: dict[str, Any], policy_kind: str = "reference") -> list[dict[str, Any]]:
    """One session by the reference policy (``"cockpit"``: with pre-positioning): a record per reach
    (outcome, safety, latency, warp, the bound)."""
    import time

    import gymnasium as gym

    import hfm_env  # noqa: F401
    from planners.cockpit_reference import CockpitReferencePolicy
    from planners.reference import ReferencePolicy

    env = gym.make("hfm_env/HFMCockpit-v0", **env_kwargs)
    core = env.unwrapped.core
    policy = (CockpitReferencePolicy if policy_kind == "cockpit" else ReferencePolicy).for_env(env)
    obs, _ = env.reset(seed=seed)
    policy.reset()
    records: list[dict[str, Any]] = []
    start = (float(core.t[0]), core.state[0, 1:4].copy(), core.state[0, 4:7].copy())
    unsafe, kinds, unverified, latency = 0, {}, _unverified(policy.paths), []
    while True:
        t0 = time.perf_counter()
        action, _ = policy.predict(obs, deterministic=True)
        latency.append(1000.0 * (time.perf_counter() - t0))
        obs, _, terminated, truncated, info = env.step(action)
        unsafe += info["unsafe_steps"]
        for k, v in info["violations"].items():
            kinds[k] = kinds.get(k, 0) + v
        if info["reach_done"]:
            reach = core.sessions[0][info["reach_index"]]
            t_prev, q, qd = start
            window = reach.contact_time - core.t_s - t_prev
            now_unverified = _unverified(policy.paths)
            radius = core.tolerance + (
                float(np.tan(np.radians(core.warp_max))) * float(np.linalg.norm(reach.contact_point - reach.start))
                if core.warp_max > 0
                else 0.0
            )
            records.append(
                {
                    "seed": seed,
                    "reach": int(info["reach_index"]),
                    "outcome": int(info["outcome"]),
                    "unsafe_steps": int(unsafe),
                    "violations": {k: int(v) for k, v in kinds.items()},
                    "unverified": now_unverified - unverified,
                    "latency_ms": latency,
                    "duration": float(reach.contact_time - reach.onset),
                    "warp_deg": float(info["warp_deg"]),
                    # with warps the contact point may lie anywhere within the warp's disc around the button
                    "bound": reach_bound(q, qd, reach.contact_point, window, radius, core.params),
                }
            )
            start = (float(core.t[0]), core.state[0, 1:4].copy(), core.state[0, 4:7].copy())
            unsafe, kinds, unverified, latency = 0, {}, now_unverified, []
        if terminated or truncated:
            break
    env.close()
    return records


def run_hfm_v0_episode(seed: int, hand: str) -> dict[str, Any]:
    """One HFM-v0 difficulty-3 episode by the reference policy: success, safety, unverified periods and the
    reach bound (:func:`training.bench.reach.episode_bound`). The policy pre-positions where it can: during
    the human-like hand's reaction time it plans to the tracker's prior, the panel's centre."""
    import gymnasium as gym

    import hfm_env  # noqa: F401
    from planners.reference import ReferencePolicy
    from training.bench.reach import episode_bound

    env = gym.make("hfm_env/HFM-v0", difficulty=3, hand=hand)
    policy = ReferencePolicy.for_env(env)
    obs, _ = env.reset(seed=seed)
    policy.reset()
    bound, deadline = episode_bound(env.unwrapped)
    unsafe = 0
    while True:
        action, _ = policy.predict(obs, deterministic=True)
        obs, _, terminated, truncated, info = env.step(action)
        unsafe += info["unsafe_steps"]
        if terminated or truncated:
            break
    env.close()
    return {
        "success": bool(info["is_success"]),
        "unsafe_steps": int(unsafe),
        "unverified": _unverified(policy.paths),
        "bound": bool(bound <= deadline),
    }


def _pool_map(fn: Any, args: list[tuple[Any, ...]], workers: int, desc: str) -> list[Any]:
    """``fn(*a)`` for each of ``args``, in order, over ``workers`` spawned processes (0: here)."""
    if workers == 0:
        return [fn(*a) for a in tqdm(args, desc=desc, leave=False)]
    ctx = multiprocessing.get_context("spawn")
    with cf.ProcessPoolExecutor(workers, mp_context=ctx) as pool:
        futures = [pool.submit(fn, *a) for a in args]
        for _ in tqdm(cf.as_completed(futures), total=len(futures), desc=desc, leave=False):
            pass
        return [f.result() for f in futures]


def _env_kwargs(config: CockpitConfig, row: str) -> dict[str, Any]:
    spec = dict(ROWS[row][0])
    cue, warp = spec.pop("cue", False), spec.pop("warp", False)
    return {
        **spec,
        "session_reaches": config.reaches,
        "cue_lead": config.cue_lead if cue else None,
        "warp_max": config.warp_max if warp else 0.0,
    }


def run_row(config: CockpitConfig, row: str) -> list[dict[str, Any]]:
    """Every session of ``row``, in parallel over ``config.workers`` processes; the reach records in seed order."""
    seeds = range(config.seed, config.seed + config.sessions)
    kwargs, kind = _env_kwargs(config, row), ROWS[row][1]
    sessions = _pool_map(run_session, [(s, kwargs, kind) for s in seeds], config.workers, row)
    return [r for s in sessions for r in s]


def summarize(records: list[dict[str, Any]]) -> dict[str, Any]:
    """A row's figures from its reach records."""
    from hfm_env.cockpit import OUTCOMES

    outcome = np.array([r["outcome"] for r in records])
    bound = np.array([r["bound"] for r in records])
    latency = np.concatenate([r["latency_ms"] for r in records]) if records else np.zeros(1)
    kinds: dict[str, int] = {}
    for r in records:
        for k, v in r["violations"].items():
            kinds[k] = kinds.get(k, 0) + v
    return {
        "reaches": len(records),
        "success": float(np.mean(outcome == 0)),
        "breakdown": {name: int(np.sum(outcome == k)) for k, name in enumerate(OUTCOMES)},
        "unsafe_steps": int(sum(r["unsafe_steps"] for r in records)),
        "reaches_with_violation": int(sum(r["unsafe_steps"] > 0 for r in records)),
        "violations": kinds,
        "unverified_periods": int(sum(r["unverified"] for r in records)),
        "latency_ms": {"median": float(np.median(latency)), "p99": float(np.percentile(latency, 99))},
        "mean_warp_deg": float(np.mean([r["warp_deg"] for r in records])) if records else 0.0,
        "bound": float(np.mean(bound)),
        "bound_holds": bool(np.all(bound[outcome == 0])),
    }


def bench_cockpit(config: CockpitConfig) -> dict[str, Any]:
    """Print the ablation table of ``config``; return each row's figures and reach records."""
    out: dict[str, Any] = {}
    for row in config.rows:
        records = run_row(config, row)
        out[row] = {"summary": summarize(records), "records": records}
    seeds = range(config.seed, config.seed + config.sessions)
    print(
        f"HFMCockpit-v0, the reference policy, {config.sessions} sessions of {config.reaches} reaches (human-like "
        f"hand, default layout of 39 buttons), reset seeds {seeds.start}-{seeds.stop - 1} (training.seeds."
        "COCKPIT_TEST_SESSIONS unless --seed says otherwise); per reach; goal adds the goal inference to tracker, "
        f"prepos pre-positioning to goal, cue and warp each add to prepos (cue_lead {config.cue_lead:g} s, "
        f"warp_max {config.warp_max:g} deg), cue+warp both; the pre-positioning rows' policy plans with servo_margin "
        f"{SERVO_MARGIN:g} and contact_lead {CONTACT_LEAD:g} s (tracker and goal: the model's limits, the predicted "
        "contact). Bound: the share of reaches any policy could still meet "
        "from the arm's state at the previous contact (a relaxation of the success test; with warps, anywhere within "
        "the warp's disc).\n"
    )
    print(
        "| row | reaches | success | late | wrong place | moving | steps in violation (reaches) | unverified "
        "periods | mean warp (deg) | latency median / p99 (ms) | bound | bound >= policy |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for row in config.rows:
        s = out[row]["summary"]
        b = s["breakdown"]
        print(
            f"| {row} | {s['reaches']} | {100 * s['success']:.1f} % | {b['late']} | {b['wrong_place']} | {b['moving']} "
            f"| {s['unsafe_steps']} ({s['reaches_with_violation']}) | {s['unverified_periods']} "
            f"| {s['mean_warp_deg']:.2f} "
            f"| {s['latency_ms']['median']:.2f} / {s['latency_ms']['p99']:.2f} | {100 * s['bound']:.1f} % "
            f"| {'yes' if s['bound_holds'] else 'NO'} |"
        )
    kinds = [
        f"{row}: " + ", ".join(f"{k} {v}" for k, v in out[row]["summary"]["violations"].items() if v)
        for row in config.rows
        if out[row]["summary"]["unsafe_steps"]
    ]
    print(f"\nSteps in violation by kind: {'; '.join(kinds) if kinds else 'none'}.")
    if config.hfm_v0_episodes:
        out["hfm_v0"] = _hfm_v0_table(config)
    if config.plots:
        from training.figures.cockpit import plot_posterior, plot_success_by_duration

        folder = pathlib.Path(config.plots)
        a = plot_success_by_duration({row: out[row]["records"] for row in config.rows}, folder / "cockpit_success.png")
        b = plot_posterior(config.seed, folder / "cockpit_posterior.png")
        print(f"\nwrote {a} and {b} (the posterior of session {config.seed}'s first reach)")
    return out


def _hfm_v0_table(config: CockpitConfig) -> dict[str, Any]:
    """The second table: HFM-v0 difficulty 3 by the reference policy, min-jerk and human-like hands."""
    seeds = range(ROLLOUT_TEST_EPISODES.start, ROLLOUT_TEST_EPISODES.start + config.hfm_v0_episodes)
    out: dict[str, Any] = {}
    for hand in ("min-jerk", "human"):
        eps = _pool_map(run_hfm_v0_episode, [(s, hand) for s in seeds], config.workers, f"HFM-v0 {hand}")
        out[hand] = {
            "episodes": len(eps),
            "success": float(np.mean([e["success"] for e in eps])),
            "unsafe_steps": int(sum(e["unsafe_steps"] for e in eps)),
            "unverified_periods": int(sum(e["unverified"] for e in eps)),
            "bound": float(np.mean([e["bound"] for e in eps])),
            "bound_holds": all(e["bound"] for e in eps if e["success"]),
        }
    print(
        "\nHFM-v0 difficulty 3 (no layout: any point of the panel; one reach per episode from a random start in SE), "
        f"the reference policy, test episodes {seeds.start}-{seeds.stop - 1} (training.seeds.ROLLOUT_TEST_EPISODES). "
        "Pre-positioning applies only as far as the policy plans to the tracker's prior (the panel's centre) while "
        "the human-like hand waits out its reaction time. Bound: hfm bench reach's (the 1-cm ball by tc - t_s from "
        "the start at rest, any chain of motions within 1.05 x the joint speed and acceleration limits).\n"
    )
    print("| hand | episodes | success | steps in violation | unverified periods | bound | bound >= policy |")
    print("|---|---|---|---|---|---|---|")
    for hand, r in out.items():
        print(
            f"| {hand} | {r['episodes']} | {100 * r['success']:.1f} % | {r['unsafe_steps']} | "
            f"{r['unverified_periods']} | {100 * r['bound']:.1f} % | {'yes' if r['bound_holds'] else 'NO'} |"
        )
    return out
