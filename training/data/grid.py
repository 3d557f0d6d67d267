"""Generation of the paper's database of optima (Section 5): Np0 x Npc global solves.

Np0 initial configurations from SE times Npc objective configurations from SC, every
pair solved by the planner's global solve; the result is a
:class:`planners.database.Database`. The planner's trajectory family
(``family``, or ``config.family``; default the paper's quintic) is the database's:
its optima, stored as that family's parameter vectors, and its metadata
(``meta["planner"]["family"]``).

Generation is parallel (one planner per worker process) and resumable: each row
i (one q0 against every qc) is written atomically to ``<out>.parts/`` as it
finishes; a re-run with the same arguments skips finished rows, and the final
file is assembled atomically. Every array but ``solve_ms`` is then identical
to an uninterrupted run's (the solves are deterministic; their times are not).

The resume machinery (shared with :mod:`training.data.replan` and :mod:`training.data.beta_db`):

* a build holds an exclusive lock on ``<out>.lock`` (:func:`output_lock`, ``fcntl.flock``)
  from start to end; a second build of the same output is refused at once (ValueError);
* ``<out>.parts/meta.json``, the build's settings, is written (atomically) before any
  result, and a resumed build must have the same ones; a ``.parts/`` folder with results but
  without a readable settings file is refused, never adopted (:func:`open_parts`);
* every file is written to a temporary name and renamed (``os.replace``); temporary files
  left by a killed build are removed when it resumes;
* the worker processes die with the build (:func:`die_with_parent`): a ``kill -9`` of the
  build leaves no worker behind.
"""

from __future__ import annotations

import contextlib
import json
import os
import pathlib
import shutil
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

from hfm_env import strict_json
from hfm_env.workspace import sample_initial_configurations, sample_objective_configurations
from planners.database import STATUS_INFEASIBLE, STATUS_OPTIMAL, Database, atomic_savez, atomic_write_text, make_meta
from planners.problem import ALPHA, BETA, T_MAX, PlannerConfig, Problem
from training.seeds import GRID_DB_SEED

#: the planner of this worker process (one per process)
WORKER: dict[str, Any] = {}


def init_worker(config: PlannerConfig, starts: int) -> None:
    from planners.optimal import OptimalPlanner

    if WORKER.get("config") != (config, starts):  # one planner per worker process
        WORKER["planner"] = OptimalPlanner(config=config)
        WORKER["starts"] = starts
        WORKER["config"] = (config, starts)


#: seconds between two looks of a worker process at its parent (the fallback of PR_SET_PDEATHSIG)
PARENT_POLL_S = 0.5
#: Linux prctl option: the signal the kernel sends this process when its parent dies
PR_SET_PDEATHSIG = 1


def die_with_parent() -> None:
    """Make this (worker) process end when its parent process ends, even by ``kill -9``.

    On Linux the kernel is asked to send SIGKILL at the parent's death (``prctl(PR_SET_PDEATHSIG)``
    through ctypes); everywhere a daemon thread also checks every :data:`PARENT_POLL_S` s that the
    parent is still this process's parent and ends the process (``os._exit``) when it is not.
    Call it first in a pool's initializer, never in the main process.
    """
    parent = os.getppid()
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):  # pragma: no cover - a libc without prctl: the thread remains
            pass
    if os.getppid() != parent or parent == 1:  # the parent died before prctl took effect
        os._exit(1)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(PARENT_POLL_S)
        os._exit(1)

    threading.Thread(target=watch, name="die-with-parent", daemon=True).start()


def init_pool_worker(config: PlannerConfig, starts: int) -> None:
    """Initializer of a worker process of a build's pool: it dies with the build, then builds its planner."""
    die_with_parent()
    init_worker(config, starts)


def worker_pool(workers: int, config: PlannerConfig, starts: int) -> ProcessPoolExecutor:
    """A pool of ``workers`` processes, each with its planner, that end when the build ends (even killed)."""
    return ProcessPoolExecutor(workers, initializer=init_pool_worker, initargs=(config, starts))


@contextlib.contextmanager
def output_lock(out: str | pathlib.Path) -> Iterator[pathlib.Path]:
    """Hold an exclusive lock on ``<out>.lock`` while building ``out``.

    The lock is ``fcntl.flock`` on the file: the kernel releases it when the holder ends,
    however it ends (a stale lock file is no obstacle). The holder writes its pid into the
    file and removes it when done; a process that locked a file meanwhile removed retries on
    the new one, so two builds never both hold the lock. Without ``fcntl`` (Windows) the build
    runs without the lock.

    Parameters
    ----------
    out : str or pathlib.Path
        The output the build writes (``<out>.parts/`` and ``out``).

    Yields
    ------
    pathlib.Path
        The lock file.

    Raises
    ------
    ValueError
        Another process holds the lock (names the output, the lock file and the holder's pid).
    """
    out = pathlib.Path(out)
    lock = out.with_name(out.name + ".lock")
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield lock
        return
    lock.parent.mkdir(parents=True, exist_ok=True)
    while True:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.read(fd, 32).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            raise ValueError(
                f"another build is writing {str(out)!r} (it holds {str(lock)!r}, pid {holder}); "
                "wait for it to end, or give another --out"
            ) from None
        try:
            same = os.path.samestat(os.fstat(fd), os.stat(lock))
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)  # the holder before us removed this file: lock the new one
    try:
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        yield lock
    finally:
        lock.unlink(missing_ok=True)
        os.close(fd)


def solve_problems(problems: Iterable[Problem], n: int, fields: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Global solves of ``n`` requests with this process's planner (:func:`init_worker`).

    Returns ``params`` (n, n_vars), the result's ``fields`` (n,; e.g. ``cost``, ``tf`` s,
    ``power``), ``status`` and ``solve_ms`` (ms); NaN and :data:`STATUS_INFEASIBLE` where
    no verified optimum is found.
    """
    planner = WORKER["planner"]
    planner.reset()  # bit-identical results whatever ran before in this process
    out = {
        "params": np.full((n, planner.family.n_vars), np.nan),
        **{f: np.full(n, np.nan) for f in fields},
        "status": np.full(n, STATUS_INFEASIBLE, dtype=np.int8),
        "solve_ms": np.zeros(n, dtype=np.float32),
    }
    for i, pb in enumerate(problems):
        t0 = time.perf_counter()
        res = planner.solve(pb, starts=WORKER["starts"])
        out["solve_ms"][i] = 1e3 * (time.perf_counter() - t0)
        if res.feasible:
            out["params"][i] = res.params
            for f in fields:
                out[f][i] = getattr(res, f)
            out["status"][i] = STATUS_OPTIMAL
    return out


def solve_row(q0: np.ndarray, qc: np.ndarray, beta: float, alpha: float, t_max: float) -> dict[str, np.ndarray]:
    """Global solves of one initial configuration against every objective configuration."""
    if WORKER.get("planner") is None:
        init_worker(PlannerConfig(), make_meta(1, 1, 0)["starts"])
    problems = (Problem.make(q0, c, beta=beta, alpha=alpha, t_max=t_max) for c in qc)
    return solve_problems(problems, len(qc), ("cost", "tf", "power"))


def _task(args: tuple[int, np.ndarray, np.ndarray, float, float, float]) -> tuple[int, dict[str, np.ndarray]]:
    i, q0, qc, beta, alpha, t_max = args
    return i, solve_row(q0, qc, beta, alpha, t_max)


def _batch_task(config: PlannerConfig, starts: int, batch: list[Any]) -> list[tuple[int, dict[str, np.ndarray]]]:
    init_worker(config, starts)
    return [_task(t) for t in batch]


def _local_map(
    tasks: list[Any], config: PlannerConfig, starts: int, workers: int, fn: Callable[[Any], Any] = _task
) -> Iterator[Any]:
    """``fn`` (default: a row) of each task in this process (workers = 1) or in a local process pool."""
    if workers == 1:
        init_worker(config, starts)
        yield from map(fn, tasks)
        return
    with worker_pool(workers, config, starts) as pool:
        yield from pool.map(fn, tasks)


def _ray_map(tasks: list[Any], config: PlannerConfig, starts: int, address: str | None, batch: int) -> Iterator[Any]:
    """Rows on a Ray cluster (``address`` = None: a running local one, or start one), ``batch`` rows per task."""
    try:
        import ray
    except ImportError as exc:  # pragma: no cover - depends on the optional extra
        raise ValueError("the ray executor needs Ray: pip install -e '.[distributed]'") from exc
    if not ray.is_initialized():
        ray.init(address=address, ignore_reinit_error=True, log_to_driver=False)
    remote = ray.remote(_batch_task)
    pending = [remote.remote(config, starts, tasks[k : k + batch]) for k in range(0, len(tasks), batch)]
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        yield from ray.get(done[0])


#: executors of :func:`build`
EXECUTORS = ("process", "ray")


def build(
    out: str | pathlib.Path,
    n0: int,
    nc: int,
    seed: int = GRID_DB_SEED,
    workers: int | None = None,
    beta: float = BETA,
    alpha: float = ALPHA,
    t_max: float = T_MAX,
    progress: bool = True,
    config: PlannerConfig | None = None,
    executor: str = "process",
    address: str | None = None,
    batch: int = 4,
    family: str | None = None,
) -> Database:
    """Build (or resume building) a database and write it to ``out``.

    Parameters
    ----------
    out : str or pathlib.Path
        Output ``.npz``; finished rows live in ``<out>.parts/`` until the end.
    n0, nc : int
        Np0 initial (SE) and Npc objective (SC) configurations.
    seed : int
        Seed of the samplers (q0 from ``seed``, qc from ``seed + 1``).
    workers : int, optional
        Worker processes (default: all cores); 1 runs in this process.
    beta, alpha, t_max : float
        Objective weights and motion-time bound of every entry.
    progress : bool
        Show a tqdm progress bar with ETA.
    config : PlannerConfig, optional
        Planner settings.
    executor : {"process", "ray"}
        Local worker processes, or tasks on a Ray cluster.
    address : str, optional
        Ray cluster address (``"auto"``, ``"ray://host:10001"``, ...); default: the
        running one, else a local one started for the job.
    batch : int
        Rows per Ray task.
    family : {"quintic", "spline"}, optional
        Trajectory family of the optima (:func:`hfm_env.trajectory.make_family`); default
        ``config.family`` (the paper's quintic unless set).

    Returns
    -------
    Database
    """
    from tqdm import tqdm

    from planners.optimal import DEFAULT_STARTS

    cfg = config or PlannerConfig()
    if family is not None:
        cfg = cfg.replace(family=family)
    if n0 < 1 or nc < 1:
        raise ValueError(f"n0 and nc must be integers in [1, inf); got {n0}, {nc}")
    out = pathlib.Path(out)
    meta = make_meta(n0, nc, seed, beta, alpha, t_max, DEFAULT_STARTS, config=cfg)
    q0 = sample_initial_configurations(n0, seed)
    qc = sample_objective_configurations(nc, seed + 1)
    if executor not in EXECUTORS:
        raise ValueError(f"executor must be one of {list(EXECUTORS)}; got {executor!r}")
    with output_lock(out):
        parts = open_parts(out, meta)
        todo = [i for i in range(n0) if not (parts / f"row{i:05d}.npz").exists()]
        workers = (os.cpu_count() or 1) if workers is None else max(1, int(workers))
        tasks = [(i, q0[i], qc, beta, alpha, t_max) for i in todo]
        # fmt: off
        # (progress display only; its mutants hang mutmut's forked workers, see README "Mutation testing")
        bar = tqdm(  # pragma: no mutate
            total=n0 * nc, initial=(n0 - len(todo)) * nc, unit="pb",  # pragma: no mutate
            desc=f"build {n0}x{nc}", disable=not progress,  # pragma: no mutate
        )
        # fmt: on
        try:
            if executor == "ray":
                results = _ray_map(tasks, cfg, DEFAULT_STARTS, address, max(1, int(batch)))
            else:
                results = _local_map(tasks, cfg, DEFAULT_STARTS, workers)
            _drain(results, parts, bar, nc)
        finally:
            bar.close()
        rows = [np.load(parts / f"row{i:05d}.npz", allow_pickle=False) for i in range(n0)]
        stack = {k: np.stack([r[k] for r in rows]) for k in ("params", "cost", "tf", "power", "status", "solve_ms")}
        for r in rows:
            r.close()
        db = Database(q0=q0, qc=qc, meta=meta, path=out, **stack)
        db.save(out)
        shutil.rmtree(parts)
        return db


def open_parts(out: pathlib.Path, meta: dict[str, Any]) -> pathlib.Path:
    """The folder ``<out>.parts/`` of a resumable build, created or reused (call it under :func:`output_lock`).

    A new (or empty) folder first records ``meta`` in ``meta.json``, atomically, before any
    result is written; an existing one must hold the same settings, else the build would mix
    results of other settings. Temporary files of a killed build are removed.

    Parameters
    ----------
    out : pathlib.Path
        The build's output.
    meta : dict
        The settings that identify its results.

    Returns
    -------
    pathlib.Path

    Raises
    ------
    ValueError
        The folder holds results of other settings (naming the differences), results without
        a settings file (a crashed or older build), or an unreadable settings file.
    """
    parts = out.with_name(out.name + ".parts")
    parts.mkdir(parents=True, exist_ok=True)
    for tmp in parts.glob("*.tmp"):  # a write a killed build left unfinished (never renamed into place)
        tmp.unlink(missing_ok=True)
    meta_file = parts / "meta.json"
    if meta_file.exists():
        try:
            old = json.loads(meta_file.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise ValueError(
                f"{str(parts)!r} holds an unfinished build whose settings file {str(meta_file)!r} is unreadable "
                f"({exc}); remove the folder to start again"
            ) from exc
        if old != meta:
            raise ValueError(
                f"{str(parts)!r} holds an unfinished build with other settings ({settings_diff(old, meta)}); "
                "remove it or use the same arguments"
            )
        return parts
    found = sorted(p.name for p in parts.iterdir())
    if found:
        raise ValueError(
            f"{str(parts)!r} holds {len(found)} result file(s) (e.g. {found[0]!r}) but no settings file meta.json "
            "(left by a crashed or older build), so they cannot be checked against this build's settings; "
            "remove the folder to start again"
        )
    atomic_write_text(meta_file, strict_json.dumps(meta, sort_keys=True))
    return parts


def _drain(results: Iterator[tuple[int, dict[str, np.ndarray]]], parts: pathlib.Path, bar: Any, nc: int) -> None:
    for i, row in results:
        atomic_savez(parts / f"row{i:05d}.npz", **row)
        bar.update(nc)


def settings_diff(a: dict[str, Any], b: dict[str, Any]) -> str:
    keys = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
    return ", ".join(f"{k}: {a.get(k)!r} vs {b.get(k)!r}" for k in keys)
