"""A database of re-planning optima: the requests HFM-v0's reference policy makes.

The paper's database holds requests from rest with one time bound (qd0 = 0,
t_max = 2 s). Re-planning every period asks other questions: the arm moves
(qd0 != 0) and the deadline shrinks (t_max = tc - t - Ts - margin). This
module solves exactly those requests globally.

Sampling (documented, seeded; :func:`training.requests.replan_request_arrays`): ``episodes``
episodes of ``hfm_env/HFM-v0`` (seeds ``seed .. seed + episodes - 1``, the given difficulty) run by
:class:`planners.reference.ReferencePolicy`; every ``stride``-th period the
policy's request is recorded: the joint state (q, qd) clipped to the limits,
the objective configuration IK(pc), the time bound
``t_max = clip(tc - t - Ts - 0.1 s, 0.1 s, 3 s)`` and the keep-out flag. Requests
are then solved by the global solve (the planner's default starts, the env's
beta and alpha), in parallel worker processes. Generation is resumable: chunks
of requests are written atomically to ``<out>.parts/``.

Sampled over beta (``beta_range``, ``hfm build-replan-db --beta-range 0,1``): the same
episodes (the policy runs at the env's ``beta``, so the states, deadlines and keep-out flags
are that policy's), then every request's beta is replaced by a draw uniform in
``beta_range`` (one generator, seed ``beta_seed``, default
:data:`training.seeds.REPLAN_BETA_DB_SEED`; the settle requests, beta 0 in the policy, are
drawn too). t_max stays the request's own (the deadline, or the settle time): it is a state
of the episode, already an input of the re-planning network, within
:data:`hfm_env.settings.TF_RANGE`. Such a database records ``kind`` ``"beta"``
(:data:`training.data.beta_db.KIND`), ``beta_range``, ``beta_seed``, ``t_max_range``
(:data:`hfm_env.settings.TF_RANGE`) and the episodes' beta as ``env_beta``; ``hfm train-regressor``
then trains a network with the inputs (q0, qd0, qc, t_max, beta): one re-planning network for
every beta (shipped as ``checkpoints/neural_replan_beta.safetensors``).
"""

from __future__ import annotations

import dataclasses
import os
import pathlib
import shutil
from collections.abc import Callable
from typing import Any

import numpy as np

from hfm_env.model import default_params, limits_hash
from planners import codegen
from planners.database import REPLAN_FORMAT, ReplanDatabase, atomic_savez
from hfm_env.reach import DIFFICULTIES
from planners.problem import ALPHA, BETA, PlannerConfig
from training.config import option
from training.data.beta_ranges import KIND, check_beta_range
from training.data.grid import _local_map, open_parts, output_lock, solve_problems
from training.requests import problems_of, replan_request_arrays
from training.seeds import REPLAN_BETA_DB_SEED, REPLAN_DB_EPISODES

#: requests per resumable chunk
CHUNK = 64


def _solve_chunk(args: tuple[int, dict[str, np.ndarray], float]) -> tuple[int, dict[str, np.ndarray]]:
    k, req, alpha = args
    return k, solve_problems(problems_of(req, alpha), len(req["t_max"]), ("cost", "tf"))


@dataclasses.dataclass(frozen=True)
class ReplanDBConfig:
    """``hfm build-replan-db``'s settings.

    Attributes
    ----------
    out : str or pathlib.Path
        Output ``.npz``; finished chunks live in ``<out>.parts/`` until the end.
    episodes, seed, stride, difficulty
        Sampling, see :func:`training.requests.replan_request_arrays`.
    workers : int, optional
        Worker processes (default: all cores); 1 runs in this process.
    beta, alpha : float
        The env's objective weights (each request keeps the beta the policy used, unless
        ``beta_range`` samples it).
    progress : bool
        Show tqdm progress bars.
    planner : PlannerConfig, optional
        Planner settings of the global solves; default: tf >= the action's shortest
        duration (0.1 s), as the reference policy plans, so that every optimum can be
        executed by the env's action.
    beta_range : (float, float) or str, optional
        Sample every request's beta uniformly in this interval (within [0, 1]; ``"LOW,HIGH"`` as
        on the command line; see the module docstring): a database over beta
        (``meta["kind"] == "beta"``). ``None`` (default): the policy's beta.
    beta_seed : int
        Seed of the sampled betas (default :data:`training.seeds.REPLAN_BETA_DB_SEED`); used
        with ``beta_range`` only.
    """

    out: str | pathlib.Path = option(help="output .npz", required=True)
    episodes: int = option(300, "HFM-v0 episodes sampled (default %(default)s)")
    seed: int = option(REPLAN_DB_EPISODES.start, "first episode seed (default %(default)s)")
    stride: int = option(4, "record every stride-th period (default %(default)s)")
    difficulty: int = option(1, "env difficulty (default %(default)s)", choices=list(DIFFICULTIES))
    beta: float = option(BETA, "the env's beta (default %(default)s)")
    beta_range: tuple[float, float] | str | None = option(
        None,
        "sample every request's beta uniformly in [LOW, HIGH] (e.g. 0,1: a database over beta for one "
        "re-planning network for every beta; the episodes run at --beta); default: the policy's beta",
        type=str,
        nargs=None,
        metavar="LOW,HIGH",
    )
    beta_seed: int = option(REPLAN_BETA_DB_SEED, "with --beta-range: seed of the sampled betas (default %(default)s)")
    workers: int | None = option(None, "worker processes (default: all cores)")
    alpha: float = ALPHA
    progress: bool = True
    planner: PlannerConfig | None = None

    def __post_init__(self) -> None:
        if isinstance(self.beta_range, str):
            try:
                pair = tuple(float(v) for v in self.beta_range.split(","))
            except ValueError:
                pair = ()
            if len(pair) != 2:
                raise ValueError(f"--beta-range must be two numbers LOW,HIGH within [0, 1]; got {self.beta_range!r}")
            object.__setattr__(self, "beta_range", pair)
        if self.beta_range is not None:
            check_beta_range(self.beta_range)


def build(config: ReplanDBConfig) -> ReplanDatabase:
    """Sample the requests of ``config``, solve them globally (parallel, resumable) and write ``out``."""
    from hfm_env.settings import TF_RANGE

    c = config
    b_rng = None if c.beta_range is None else check_beta_range(c.beta_range)
    cfg = c.planner or PlannerConfig(tf_min=TF_RANGE[0])
    sampling = {k: int(getattr(c, k)) for k in ("episodes", "seed", "stride", "difficulty")}
    meta = solve_meta(c.alpha, cfg, **sampling, beta=float(c.beta))
    if b_rng is not None:  # beta varies: the requests hold it; the episodes' beta is the env's
        meta["env_beta"] = meta.pop("beta")
        meta.update(
            kind=KIND,
            beta_range=[float(v) for v in b_rng],
            beta_seed=int(c.beta_seed),
            t_max_range=[float(v) for v in TF_RANGE],
        )
    return solve_requests(
        c.out,
        meta,
        lambda: replan_request_arrays(c.episodes, c.seed, c.stride, c.difficulty, c.beta, b_rng, c.beta_seed),
        alpha=c.alpha,
        config=cfg,
        workers=c.workers,
        progress=c.progress,
        desc="re-planning optima" if b_rng is None else "re-planning optima over beta",
    )


def run(config: ReplanDBConfig) -> None:
    """``hfm build-replan-db``: :func:`build`, then a line saying what it wrote."""
    rdb = build(config)
    b_rng = config.beta_range
    over = "" if b_rng is None else f" (beta uniform in [{b_rng[0]:g}, {b_rng[1]:g}])"
    print(
        f"wrote {config.out}: {len(rdb)} re-planning requests{over} from {config.episodes} HFM-v0 episodes, "
        f"{int(rdb.valid.sum())} verified optima, median solve {np.median(rdb.solve_ms):.2f} ms"
    )


def solve_meta(alpha: float, config: PlannerConfig, **sampling: Any) -> dict[str, Any]:
    """A :func:`solve_requests` database's metadata: what identifies its code, model and solves, and ``sampling``."""
    from planners.optimal import DEFAULT_STARTS

    return {
        "format": REPLAN_FORMAT,
        "code": codegen.CODE_VERSION,
        "model": limits_hash(default_params()),
        **sampling,
        "alpha": float(alpha),
        "starts": int(DEFAULT_STARTS),
        "planner": dataclasses.asdict(config),
    }


def solve_requests(
    out: str | pathlib.Path,
    meta: dict[str, Any],
    sample: Callable[[], dict[str, np.ndarray]],
    alpha: float,
    config: PlannerConfig,
    workers: int | None = None,
    progress: bool = True,
    desc: str = "optima",
) -> ReplanDatabase:
    """Solve sampled requests globally (parallel, resumable) and write them as a :class:`ReplanDatabase`.

    The machinery shared by every sampler of requests (:func:`build` here, and
    :func:`training.data.beta_db.build`): the requests are drawn once by ``sample`` and kept in
    ``<out>.parts/requests.npz``; chunks of :data:`CHUNK` requests are solved (in this
    process or in ``workers`` processes) and written atomically to ``<out>.parts/c#####.npz``.
    A re-run with the same ``meta`` skips the finished chunks (the solves are
    deterministic: every array but ``solve_ms`` is then an uninterrupted run's); another
    ``meta`` is refused (:func:`training.data.grid.open_parts`). At the end the database
    is written atomically to ``out`` and ``<out>.parts/`` is removed. The build holds the
    lock on ``<out>.lock`` throughout (:func:`training.data.grid.output_lock`: a second
    build of ``out`` is refused) and its workers die with it (:func:`training.data.grid.worker_pool`).

    Parameters
    ----------
    out : str or pathlib.Path
        Output ``.npz``.
    meta : dict
        The settings that identify the database (format :data:`planners.database.REPLAN_FORMAT`,
        model hash, sampling, planner), stored in it and in ``<out>.parts/meta.json``.
    sample : callable
        ``sample()`` draws the requests: ``q0``, ``qd0``, ``qc`` (N, 3; rad, rad/s, rad),
        ``t_max`` (N,; s), ``beta`` (N,; -), ``keep_out`` (N,; bool). Called only when
        ``<out>.parts/`` holds no requests yet.
    alpha : float
        Time-term scale of every request (1/s).
    config : PlannerConfig
        Planner settings of the global solves (:data:`planners.optimal.DEFAULT_STARTS` starts).
    workers : int, optional
        Worker processes (default: all cores); 1 runs in this process.
    progress : bool
        Show a tqdm progress bar.
    desc : str
        What the progress bar says it solves.

    Returns
    -------
    ReplanDatabase

    Raises
    ------
    ValueError
        Another build holds ``out``'s lock, or ``<out>.parts/`` holds results of other (or
        unknown) settings.
    """
    from tqdm import tqdm

    from planners.optimal import DEFAULT_STARTS

    out = pathlib.Path(out)
    with output_lock(out):
        parts = open_parts(out, meta)
        req_file = parts / "requests.npz"
        if req_file.exists():
            with np.load(req_file, allow_pickle=False) as f:
                req = {k: f[k] for k in f.files}
        else:
            req = sample()
            atomic_savez(req_file, **req)
        n = len(req["t_max"])
        chunks = [(k, slice(k * CHUNK, min(n, (k + 1) * CHUNK))) for k in range((n + CHUNK - 1) // CHUNK)]
        todo = [
            (k, {a: v[sl] for a, v in req.items()}, alpha) for k, sl in chunks if not (parts / f"c{k:05d}.npz").exists()
        ]
        workers = (os.cpu_count() or 1) if workers is None else max(1, int(workers))
        done = n - sum(len(t[1]["t_max"]) for t in todo)
        bar = tqdm(total=n, initial=done, desc=f"{desc} ({n} requests)", unit="pb", disable=not progress)
        try:
            for k, part in _local_map(todo, config, DEFAULT_STARTS, workers, _solve_chunk):
                atomic_savez(parts / f"c{k:05d}.npz", **part)
                bar.update(len(part["tf"]))
        finally:
            bar.close()
        pieces = []
        for k, _ in chunks:
            with np.load(parts / f"c{k:05d}.npz", allow_pickle=False) as f:
                pieces.append({a: f[a] for a in f.files})
        solved = {a: np.concatenate([p[a] for p in pieces]) for a in ("params", "cost", "tf", "status", "solve_ms")}
        db = ReplanDatabase(**req, **solved, meta=meta, path=out)
        db.save(out)
        shutil.rmtree(parts)
        return db
