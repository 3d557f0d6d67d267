"""The policy target of the soak: one reference policy and one env run HFM-v0 episodes with consecutive seeds."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from planners.problem import PlannerConfig
from training.bench.soak import fresh, history
from training.bench.soak.config import POLICY_SEED_BASE
from training.bench.soak.long_run import CtrlC, LongRun
from training.bench.soak.measure import pct, rss_mib
from training.bench.soak.planner_soak import optimal_planner
from training.episode import run_episode

if TYPE_CHECKING:
    from training.bench.soak.config import SoakConfig


def make_env_and_policy(qpsol: str) -> tuple[Any, Any]:
    """A new ``HFM-v0`` env and its :class:`planners.reference.ReferencePolicy` (its planner with ``qpsol``)."""
    import gymnasium as gym

    import hfm_env  # noqa: F401  (registers the env)
    from planners.reference import ReferencePolicy

    env = gym.make("hfm_env/HFM-v0")
    if qpsol == PlannerConfig().qpsol:  # exactly the shipped policy
        return env, ReferencePolicy.for_env(env)
    return env, ReferencePolicy.for_env(env, planner=optimal_planner(qpsol, online_limits=True))


def episode(env: Any, pol: Any, env_seed: int) -> dict[str, Any]:
    """One HFM-v0 episode as in :func:`training.rollout.rollout`; its success, violations, cost, latencies."""
    n_lat = len(pol.latencies)
    ep = run_episode(env, pol, env_seed)
    lat = [float(x) for x in pol.latencies[n_lat:]]
    del pol.latencies[n_lat:]  # the bench keeps them itself (the policy's list grows without bound)
    return {
        "seed": env_seed,
        "success": ep.success,
        "violations": ep.violations,
        "steps": ep.length,
        "cost": float(ep.cost),
        "latencies": lat,
    }


def soak_policy(config: SoakConfig) -> dict[str, Any]:
    """Soak of the reference policy: ``episodes`` HFM-v0 episodes in one process (its tables:
    :func:`training.bench.soak.report.print_policy`).

    Episode ``i`` uses env seed ``POLICY_SEED_BASE + seed + i`` (difficulty 1, the env's
    defaults); one :class:`planners.reference.ReferencePolicy` (its planner with ``qpsol``)
    and one env serve all episodes.

    Parameters
    ----------
    config : SoakConfig
        Its ``episodes``, block (:meth:`~.config.SoakConfig.block_of`, episodes per block),
        ``seed`` (the offset of the env seeds from :data:`POLICY_SEED_BASE`), ``fresh_blocks``
        (re-run in a fresh process; an episode whose success, violation counts, steps or cost
        differs from the long run is a history failure), ``qpsol`` (of the SQP) and ``progress``.

    Returns
    -------
    dict
        ``blocks`` (per block: ``success``, ``violations`` per episode by kind,
        ``median_ms``, ``p99_ms`` of the planning calls, ``rss_mib``), ``fresh``,
        ``memory_growth_mib``, ``history_failures`` and the settings.
    """
    from hfm_env.hfm_v0 import PENALTY

    episodes, block, seed, qpsol = config.episodes, config.block_of("policy"), config.seed, config.qpsol
    first_seed = POLICY_SEED_BASE + seed
    run, (env, pol) = LongRun.begin(qpsol, config.fresh_blocks, episodes, block, lambda: make_env_and_policy(qpsol))
    kept: dict[int, list[dict[str, Any]]] = {b: [] for b in run.fresh_idx}
    # every planning latency (ms), preallocated (and touched) before the first block
    max_steps = (env.spec.max_episode_steps if env.spec is not None else None) or 1000
    lat_all = np.full(episodes * max_steps, np.nan, dtype=np.float32)
    n_lat = 0

    def episode_block(b: int, e0: int, e1: int, stop: CtrlC, bar: Any) -> None:
        nonlocal n_lat
        recs = []
        for e in range(e0, e1):
            recs.append(episode(env, pol, first_seed + e))
            bar.update(1)
            if stop.requested:
                break
        lat = np.concatenate([np.asarray(r["latencies"], float) for r in recs])
        lat_all[n_lat : n_lat + lat.size] = lat[: lat_all.size - n_lat]
        n_lat = min(n_lat + lat.size, lat_all.size)
        if b in kept:
            kept[b] = [{k: v for k, v in r.items() if k != "latencies"} for r in recs]
        row = {
            "block": b,
            "first": e0,
            "episodes": len(recs),
            "seeds": [first_seed + e0, first_seed + e0 + len(recs) - 1],
            "success": int(sum(r["success"] for r in recs)),
            "success_rate": float(np.mean([r["success"] for r in recs])),
            "violations": {k: float(np.mean([r["violations"][k] for r in recs])) for k in PENALTY},
            "mean_cost": float(np.mean([r["cost"] for r in recs])),
            "planning_calls": int(lat.size),
            "median_ms": pct(lat, 50),
            "p99_ms": pct(lat, 99),
            "rss_mib": rss_mib(),
        }
        run.blocks.append(row)
        bar.set_postfix(success=f"{row['success']}/{row['episodes']}", rss=f"{row['rss_mib']:.0f}M")

    def rerun(stop: CtrlC) -> None:
        fresh.rerun(
            run, "policy", first_seed, "episodes", "success", kept, history.compare_episodes, stop, config.progress
        )

    run.soak(episodes, block, f"soak policy ({qpsol})", "ep", config.progress, episode_block, rerun, close=env.close)
    done = sum(bl["episodes"] for bl in run.blocks)
    head = {"target": "policy", "episodes": episodes, "episodes_done": done, "block": block}
    head |= {"seed": seed, "first_env_seed": first_seed}
    totals = {
        "success": int(sum(bl["success"] for bl in run.blocks)),
        "violations": {
            k: (sum(bl["violations"][k] * bl["episodes"] for bl in run.blocks) / done if done else float("nan"))
            for k in PENALTY
        },
    }
    return run.result(head, totals, lat_all[:n_lat].astype(float))
