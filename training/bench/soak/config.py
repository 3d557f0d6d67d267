"""``hfm bench soak``'s settings (:class:`SoakConfig`), read by every soak target."""

from __future__ import annotations

import pathlib
from dataclasses import dataclass

from planners.problem import PlannerConfig
from training.config import check_range, option
from training.seeds import SOAK_POLICY_SEED_BASE, SOAK_SEED

TARGETS = ("planner", "online", "policy", "all")
#: default requests per block (planner, online) and episodes per block (policy)
DEFAULT_BLOCK = {"planner": 1000, "online": 1000, "policy": 100}
#: policy episodes use env seeds POLICY_SEED_BASE + seed + i (test episodes: training.seeds.SOAK_POLICY_EPISODES)
POLICY_SEED_BASE = SOAK_POLICY_SEED_BASE


@dataclass
class SoakConfig:
    """``hfm bench soak``'s settings.

    Attributes
    ----------
    block : int, optional
        None: :data:`DEFAULT_BLOCK` of each target.
    seed : int
        The policy's env seeds start at ``POLICY_SEED_BASE + seed``.
    out : str or pathlib.Path, optional
        Every number as strict JSON (non-finite numbers as null).
    progress, quiet : bool
        Progress bars; no printing.
    """

    requests: int = option(100_000, "requests, in order (default %(default)s)")
    block: int | None = option(
        None, f"requests per block (default {DEFAULT_BLOCK['planner']}; policy: episodes, {DEFAULT_BLOCK['policy']})"
    )
    fresh_blocks: int = option(5, "blocks re-run in a fresh process (first, last, evenly between; default %(default)s)")
    target: str = option(
        "planner",
        f"OptimalPlanner, OnlinePlanner, ReferencePolicy on HFM-v0 (env seeds {POLICY_SEED_BASE} + --seed on), or all",
        choices=TARGETS,
    )
    episodes: int = option(2000, "--target policy: episodes (default %(default)s)")
    seed: int = option(SOAK_SEED, "seed of the request stream (default %(default)s)")
    out: str | pathlib.Path | None = option(None, "JSON file of the results (optional)")
    qpsol: str = option(PlannerConfig().qpsol, "QP solver inside the SQP (default %(default)s; e.g. qpoases)")
    progress: bool = True
    quiet: bool = False

    def __post_init__(self) -> None:
        if self.target not in TARGETS:
            raise ValueError(f"--target must be one of {list(TARGETS)}; got {self.target!r}")
        check_range(self, "requests", "episodes", "block")
        check_range(self, "fresh_blocks", "seed", lo=0)

    def block_of(self, target: str) -> int:
        """Items per block of ``target``: ``block``, else its :data:`DEFAULT_BLOCK`."""
        return self.block or DEFAULT_BLOCK[target]
