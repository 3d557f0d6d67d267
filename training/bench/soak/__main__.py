"""The fresh process of ``hfm bench soak``: ``python -m training.bench.soak SPEC RESULT`` runs one block.

``SPEC`` is a JSON object ``{"target", "seed", "start", "count", "qpsol"}`` (target "planner",
"online" or "policy"; seed: of the requests, or the first env seed; start, count: the first
request index or episode offset, and how many) and ``RESULT`` the file the records are written to
(see :func:`training.bench.soak.fresh.run_fresh`, which starts it). Internal plumbing.
"""

from __future__ import annotations

import json
import pathlib
import sys

from training.bench.soak.planner_soak import make_solver, timed
from training.bench.soak.policy_soak import episode, make_env_and_policy
from training.requests import soak_requests


def fresh_block(target: str, seed: int, start: int, count: int, qpsol: str) -> list[dict]:
    """One block in this process with a new planner (env and policy) that has seen nothing else: its records."""
    if target == "policy":
        env, pol = make_env_and_policy(qpsol)
        recs = [episode(env, pol, seed + start + i) for i in range(count)]
        env.close()
        return recs
    solve = make_solver(target, qpsol)
    return [timed(solve, pb) for pb in soak_requests(count, seed, start)]


if __name__ == "__main__":
    spec, result = json.loads(sys.argv[1]), pathlib.Path(sys.argv[2])
    part = result.with_name(result.name + ".part")
    part.write_text(json.dumps(fresh_block(**spec)))  # floats round-trip exactly; NaN is allowed in this private file
    part.replace(result)
