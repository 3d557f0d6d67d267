"""The sizes of ``hfm bench compare``: the ``--quick`` preset and where the full comparison is.

Kept apart from :mod:`training.bench.compare` (which imports the planners, torch and TOPP-RA)
so that the command line can show them without importing those.
"""

from __future__ import annotations

from typing import Any

#: the full comparison (every option of ``hfm bench compare`` at its default) and its committed results
FULL_COMMAND = "hfm bench compare --out docs/results/compare"
FULL_REPORT = "docs/results/compare/compare.md"

#: ``hfm bench compare --quick``, the README's main job: every method and every table on a small
#: sample (100 paper requests drawn with the paper set's seed, the first 4 re-planning episodes,
#: the first 5 env episodes per policy, the peers on 10 requests of each set with TOPP-RA on the
#: first 5 at rest among them, and the spline family in casadi's VM unless its C library is already
#: cached: its compile takes about 2 min of one core); the headers state these sizes and seeds.
#: With ``hfm table5`` before it (which compiles the quintic NLP) it is meant to finish within
#: 3 min on 2 cores from a fresh cache
QUICK: dict[str, Any] = {
    "inputs": 100,
    "episodes": 5,
    "replan_episodes": 4,
    "peer_inputs": 10,
    "toppra_inputs": 5,
    "compile_spline": False,
}


def quick_flags() -> str:
    """:data:`QUICK` as command-line options.

    Examples
    --------
    >>> quick_flags()
    '--inputs 100 --episodes 5 --replan-episodes 4 --peer-inputs 10 --toppra-inputs 5 --no-spline-compile'
    """
    flags = []
    for name, value in QUICK.items():
        if name == "compile_spline":
            if not value:
                flags.append("--no-spline-compile")
        else:
            flags.append(f"--{name.replace('_', '-')} {value}")
    return " ".join(flags)
