"""The fresh-process re-runs: some blocks of the long run again, each in a new Python process, side by side."""

from __future__ import annotations

import json
import pathlib
import subprocess
import sys
import tempfile
from collections.abc import Callable
from typing import Any

from tqdm import tqdm

from training.bench.soak.long_run import CtrlC, LongRun
from training.bench.soak.measure import pct


def run_fresh(
    target: str, seed: int, start: int, count: int, qpsol: str, stop: CtrlC | None = None
) -> list[dict[str, Any]] | None:
    """One block in a new Python process (``python -m training.bench.soak SPEC RESULT``, see its ``__main__``).

    The child runs in its own session, so a Ctrl-C at the terminal reaches only this
    process; when ``stop`` is then set, the child is ended and None is returned.
    """
    with tempfile.TemporaryDirectory(prefix="hfm-soak-") as tmp:
        result = pathlib.Path(tmp) / "result.json"
        errlog = pathlib.Path(tmp) / "stderr.txt"
        spec = {"target": target, "seed": seed, "start": start, "count": count, "qpsol": qpsol}
        cmd = [sys.executable, "-m", "training.bench.soak", json.dumps(spec), str(result)]
        with open(errlog, "w") as err:
            proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err, start_new_session=True)
            try:
                while True:
                    try:
                        rc = proc.wait(timeout=0.2)
                        break
                    except subprocess.TimeoutExpired:
                        if stop is not None and stop.requested:
                            return None
            finally:
                if proc.poll() is None:
                    proc.terminate()
                    try:
                        proc.wait(timeout=10)
                    except subprocess.TimeoutExpired:
                        proc.kill()
                        proc.wait()
        if rc != 0 or not result.exists():
            tail = errlog.read_text()[-2000:]
            raise RuntimeError(f"fresh-block process failed (exit {rc}): {' '.join(cmd)}\n{tail}")
        return json.loads(result.read_text())


def rerun(
    run: LongRun,
    target: str,
    seed: int,
    count_key: str,
    ok_key: str,
    kept: dict[int, Any],
    compare: Callable[[Any, list[dict[str, Any]], int], tuple[list[dict[str, Any]], Any, dict[str, Any]]],
    stop: CtrlC,
    progress: bool,
) -> None:
    """Re-run each block of ``run.fresh_idx`` that the long run finished in a fresh process; fill
    ``run.fresh`` (a row per block) and ``run.failures``. Stops at Ctrl-C.

    Parameters
    ----------
    run : LongRun
        The long run, its blocks done.
    target : {"planner", "online", "policy"}
        What the fresh process runs.
    seed : int
        Seed of the requests (planner, online) or first env seed (policy).
    count_key, ok_key : str
        ``"requests"`` and ``"feasible"``, or ``"episodes"`` and ``"success"``.
    kept : dict
        Block index -> what the long run kept of it, for ``compare``.
    compare : callable
        ``compare(kept[b], recs, first) -> (failures, fresh latencies (ms), extra row entries)``
        (:func:`training.bench.soak.history.compare_requests`, ``compare_episodes``).
    stop : CtrlC
        The run's Ctrl-C flag.
    progress : bool
        Show a tqdm progress bar.
    """
    todo = [] if stop.requested else [b for b in run.fresh_idx if b < len(run.blocks)]
    for b in tqdm(todo, desc="fresh-process blocks", disable=not progress, leave=False):
        long = run.blocks[b]
        recs = run_fresh(target, seed, long["first"], long[count_key], run.qpsol, stop)
        if recs is None:  # Ctrl-C
            return
        if len(recs) != long[count_key]:
            raise RuntimeError(f"fresh block {b + 1}: {len(recs)} records for {long[count_key]} {count_key}")
        failures, fresh_lat, extra = compare(kept[b], recs, long["first"])
        run.failures += failures
        row = {
            "block": b,
            "first": long["first"],
            count_key: long[count_key],
            f"long_{ok_key}": long[ok_key],
            f"fresh_{ok_key}": int(sum(r[ok_key] for r in recs)),
            "long_median_ms": long["median_ms"],
            "fresh_median_ms": pct(fresh_lat, 50),
            "compared": len(recs),
            "history_failures": len(failures),
        }
        run.fresh.append({**row, **extra})
