"""A database of optima sampled over the objective weight beta and the time bound t_max.

The paper's database (:mod:`training.data.grid`) holds the optima of one objective,
F = beta alpha tf + (1 - beta) P, at one beta (0.5) and one t_max (2 s); a predictor built
on it predicts for that beta only. This database samples beta and t_max too, so that one
predictor (the neural regressor with inputs ``"q0,qd0,qc,t_max,beta"``) serves every beta.

Sampling (documented, seeded; :func:`training.requests.beta_requests`), N independent requests:

* q0 from SE (:func:`hfm_env.workspace.sample_initial_configurations`, seed ``seed``),
* qc from SC (:func:`hfm_env.workspace.sample_objective_configurations`, seed ``seed + 1``),
* qd0 = 0 (starts at rest, as the paper's database),
* beta uniform in :data:`BETA_RANGE` = [0, 1] and t_max uniform in :data:`T_MAX_RANGE`
  = [2, 3] s (one generator, seed ``seed + 2``: beta first, then t_max),
* keep_out False (the paper's grid databases, :func:`training.data.grid.solve_row`),

at the paper's alpha. Every time-optimal SE -> SC motion fits the t_max range: over 1,000
seeded requests the time-optimal tf (beta = 1) ranged 0.25-1.82 s (median 0.90 s, 99 % below
1.65 s), so the lower bound 2 s (the paper's t_max) leaves it a margin of 0.18 s and every
request of the range has an optimum (F is the time-optimal one's at beta = 1; at beta = 0
the least-power motion takes the whole bound, tf = t_max).

Every request is solved by the global solve (:data:`planners.optimal.DEFAULT_STARTS` starts,
the paper's planner settings :class:`planners.problem.PlannerConfig`), in parallel worker
processes, resumably (:func:`training.data.replan.solve_requests`: chunks written
atomically to ``<out>.parts/``). The result is a :class:`planners.database.ReplanDatabase`
(its per-request ``beta``, ``t_max``, ``qd0``, ``keep_out``) whose metadata records the
sampling: ``kind`` ``"beta"``, ``n``, ``seed``, ``beta_range``, ``t_max_range``.
"""

from __future__ import annotations

import dataclasses
import pathlib

import numpy as np

from planners.database import ReplanDatabase
from planners.problem import ALPHA, PlannerConfig
from training.config import Checked, option
from training.data.beta_ranges import BETA_RANGE, KIND, T_MAX_RANGE, check_count, check_ranges
from training.data.replan import solve_meta, solve_requests
from training.requests import beta_requests
from training.seeds import BETA_DB_SEED


def make_meta(
    n: int,
    seed: int,
    alpha: float,
    beta_range: tuple[float, float],
    t_max_range: tuple[float, float],
    config: PlannerConfig,
) -> dict[str, object]:
    """The metadata that identifies a beta database (and must match to resume one)."""
    return solve_meta(
        alpha,
        config,
        kind=KIND,
        n=int(n),
        seed=int(seed),
        beta_range=[float(v) for v in beta_range],
        t_max_range=[float(v) for v in t_max_range],
        qd0=0.0,
        keep_out=False,
    )


def is_beta_database(db: object) -> bool:
    """Whether a database was sampled over beta (its metadata's ``kind`` is :data:`KIND`)."""
    meta = getattr(db, "meta", None)
    return isinstance(meta, dict) and meta.get("kind") == KIND


@dataclasses.dataclass(frozen=True)
class BetaDBConfig(Checked):
    """``hfm build-beta-db``'s settings.

    Attributes
    ----------
    out : str or pathlib.Path
        Output ``.npz``; finished chunks live in ``<out>.parts/`` until the end.
    seed : int
        Sampler seed (default :data:`training.seeds.BETA_DB_SEED`), see :func:`training.requests.beta_requests`.
    workers : int, optional
        Worker processes (default: all cores); 1 runs in this process.
    alpha : float
        Time-term scale of every request (1/s).
    beta_range, t_max_range : (float, float)
        Sampling intervals of beta (-) and t_max (s).
    progress : bool
        Show a tqdm progress bar.
    planner : PlannerConfig, optional
        Planner settings of the global solves (default: the paper's, as the grid databases).
    """

    n: int = option(help="number of requests", required=True, lo=1)
    out: str | pathlib.Path = option(help="output .npz", required=True)
    workers: int | None = option(None, "worker processes (default: all cores)")
    seed: int = option(
        BETA_DB_SEED, "sampler seed: q0 from S, qc from S + 1, beta and t_max from S + 2 (default %(default)s)"
    )
    alpha: float = ALPHA
    beta_range: tuple[float, float] = BETA_RANGE
    t_max_range: tuple[float, float] = T_MAX_RANGE
    progress: bool = True
    planner: PlannerConfig | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        check_count(self.n)
        check_ranges(self.beta_range, self.t_max_range)


def build(config: BetaDBConfig) -> ReplanDatabase:
    """Sample ``config.n`` requests over beta and t_max, solve them globally (parallel, resumable), write ``out``.

    Returns
    -------
    ReplanDatabase
        With ``meta["kind"] == "beta"``.
    """
    n, seed, alpha = check_count(config.n), config.seed, config.alpha
    b_rng, t_rng = check_ranges(config.beta_range, config.t_max_range)
    cfg = config.planner or PlannerConfig()
    meta = make_meta(n, seed, alpha, b_rng, t_rng, cfg)
    return solve_requests(
        config.out,
        meta,
        lambda: beta_requests(n, seed, b_rng, t_rng),
        alpha=float(alpha),
        config=cfg,
        workers=config.workers,
        progress=config.progress,
        desc="beta optima",
    )


def run(config: BetaDBConfig) -> None:
    """``hfm build-beta-db``: :func:`build`, then a line saying what it wrote."""
    bdb = build(config)
    lo, hi = bdb.meta["t_max_range"]
    print(
        f"wrote {config.out}: {len(bdb)} rest-to-rest requests (beta in [0, 1], t_max in [{lo:g}, {hi:g}] s, "
        f"seed {bdb.meta['seed']}), {int(bdb.valid.sum())} verified optima, median solve "
        f"{np.median(bdb.solve_ms):.2f} ms"
    )
