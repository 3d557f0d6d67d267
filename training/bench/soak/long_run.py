"""The long run of a soak: its blocks in order in one process, Ctrl-C between items, and the result's layout."""

from __future__ import annotations

import dataclasses
import signal
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from tqdm import tqdm

from training.bench.soak.measure import machine, pct, rss_mib


class CtrlC:
    """Within the block, Ctrl-C (SIGINT) only sets :attr:`requested`; the bench stops at the next request.

    casadi polls Python's signal handlers inside its solvers: the default handler's
    ``KeyboardInterrupt`` raised there is swallowed and just ends that solve early (a silently
    failed start), so the run went on with a corrupted result. With this handler the running
    solve finishes undisturbed and the bench stops between requests (episodes). A second Ctrl-C
    raises ``KeyboardInterrupt`` at once.
    """

    def __init__(self) -> None:
        self.requested = False
        self._old: Any = None

    def __enter__(self) -> CtrlC:
        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
            self._old = None

    def _handler(self, signum: int, frame: Any) -> None:
        if self.requested:
            signal.signal(signal.SIGINT, signal.default_int_handler)
            raise KeyboardInterrupt
        self.requested = True


def fresh_indices(n_blocks: int, k: int) -> list[int]:
    """``k`` block indices spread over ``n_blocks``: first, last and evenly between (k = 1: the last)."""
    if k <= 0 or n_blocks <= 0:
        return []
    if k == 1:
        return [n_blocks - 1]
    return sorted({round(float(x)) for x in np.linspace(0, n_blocks - 1, min(k, n_blocks))})


@dataclasses.dataclass
class LongRun:
    """What every soak target measures: the settings, the machine, the memory, the block rows and the re-runs.

    :meth:`begin` builds the target, :meth:`soak` runs the long run's blocks and then the fresh
    processes; :meth:`result` lays the measurements out around the target's own entries.

    Attributes
    ----------
    qpsol : str
        QP solver of the SQP.
    fresh_blocks : int
        Blocks asked to be re-run in a fresh process.
    fresh_idx : list of int
        Their indices (:func:`fresh_indices`).
    machine : dict
        :func:`~training.bench.soak.measure.machine`, read before anything is built.
    rss_start_mib, rss_built_mib : float
        :func:`~training.bench.soak.measure.rss_mib` before and after the planner (env and policy) were built.
    blocks, fresh, failures : list of dict
        Rows of the block table and of the fresh table, and the history failures.
    seconds : float
        Wall time of the long run's blocks (s).
    interrupted : bool
        Whether Ctrl-C stopped the run.
    """

    qpsol: str
    fresh_blocks: int
    fresh_idx: list[int]
    machine: dict[str, Any]
    rss_start_mib: float
    rss_built_mib: float = float("nan")
    blocks: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    fresh: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    failures: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    seconds: float = float("nan")
    interrupted: bool = False

    @classmethod
    def begin(
        cls, qpsol: str, fresh_blocks: int, total: int, block: int, build: Callable[[], Any]
    ) -> tuple[LongRun, Any]:
        """A long run of ``total`` items in blocks of ``block``, and what ``build()`` made (memory read around it)."""
        if total < 1 or block < 1 or fresh_blocks < 0:
            raise ValueError(
                f"the items and block must be integers in [1, inf), fresh_blocks in [0, inf); "
                f"got {total}, {block}, {fresh_blocks}"
            )
        mach = machine()
        run = cls(qpsol, fresh_blocks, fresh_indices(-(-total // block), fresh_blocks), mach, rss_mib())
        built = build()
        run.rss_built_mib = rss_mib()
        return run, built

    def soak(
        self,
        total: int,
        block: int,
        desc: str,
        unit: str,
        progress: bool,
        run_block: Callable[[int, int, int, CtrlC, Any], None],
        rerun: Callable[[CtrlC], None],
        close: Callable[[], None] | None = None,
    ) -> None:
        """Run the blocks of ``total`` items in order, then re-run some in fresh processes; Ctrl-C stops both.

        Parameters
        ----------
        total, block : int
            Items (requests or episodes) and items per block.
        desc, unit : str
            Label and unit of the tqdm progress bar.
        progress : bool
            Show the progress bar.
        run_block : callable
            ``run_block(b, first, end, stop, bar)`` runs the items ``first .. end - 1`` of
            block ``b``, appends the block's row to :attr:`blocks` and returns after the
            current item once ``stop.requested`` is set.
        rerun : callable
            ``rerun(stop)`` fills :attr:`fresh` and :attr:`failures`
            (:func:`training.bench.soak.fresh.rerun`).
        close : callable, optional
            Called once the long run's blocks are done (or failed), after the progress bar closes.
        """
        t_start = time.perf_counter()
        with CtrlC() as stop:
            bar = tqdm(total=total, desc=desc, unit=unit, disable=not progress, leave=False)
            try:
                for b in range(-(-total // block)):
                    run_block(b, b * block, min((b + 1) * block, total), stop, bar)
                    if stop.requested:
                        break
            finally:
                bar.close()
                if close is not None:
                    close()
            self.seconds = time.perf_counter() - t_start
            rerun(stop)
            self.interrupted = stop.requested

    def result(self, head: dict[str, Any], totals: dict[str, Any], lat: Any) -> dict[str, Any]:
        """The result of a soak: ``head`` (target, counts, settings), the run, ``totals``, latency and history.

        Parameters
        ----------
        head : dict
            The target's first entries (target, sizes, seeds).
        totals : dict
            The target's totals (feasible count, or success and violations), after the tables.
        lat : array_like
            Every latency of the run (ms), for ``median_ms`` and ``p99_ms``.

        Returns
        -------
        dict
        """
        growth = (self.blocks[-1]["rss_mib"] - self.blocks[0]["rss_mib"]) if self.blocks else float("nan")
        return {
            **head,
            "qpsol": self.qpsol,
            "fresh_blocks": self.fresh_blocks,
            "machine": self.machine,
            "rss_start_mib": self.rss_start_mib,
            "rss_built_mib": self.rss_built_mib,
            "blocks": self.blocks,
            "fresh": self.fresh,
            **totals,
            "median_ms": pct(lat, 50),
            "p99_ms": pct(lat, 99),
            "memory_growth_mib": growth,
            "history_compared": int(sum(f["compared"] for f in self.fresh)),
            "history_failures": len(self.failures),
            "failures": self.failures,
            "seconds": self.seconds,
            "interrupted": self.interrupted,
        }
