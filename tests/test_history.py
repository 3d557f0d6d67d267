"""The planner's results do not depend on what the same instance solved before.

The old defect (issue 10): casadi's ``sqpmethod`` calls its QP solver with memory 0 on
every run, and the qpOASES interface hot-starts every QP after the first from the previous
working set, across requests. A long run inherited a broken state and every later solve
failed (a reported input of 3,000 hard requests: 0 feasible per 300 after about
request 1,250). ``tests/data/qpoases_poison_8.jsonl`` holds 8 of those requests (lines
386, 389, 390, 393-395, 556 and 557 of the reported file, found by delta debugging of its
shortest failing prefix, 1,277 requests): after them a qpOASES planner fails the README's
example request, which a fresh one solves. The default QP solver, DAQP, keeps no state.
"""

from __future__ import annotations

import json
import pathlib

import numpy as np
import pytest

from training.cli.planning import _request
from planners.nlp import RawSolution
from planners.optimal import OptimalPlanner
from planners.problem import PlannerConfig, Problem

#: every test here compares solver runs to the last bits: run again under another numeric setting (.ci/run)
pytestmark = pytest.mark.recorded

POISON = pathlib.Path(__file__).parent / "data" / "qpoases_poison_8.jsonl"
PROBE = Problem.make(q0=[-0.3, -0.2, -1.7], qc=[1.3, 0.5, -0.9], beta=0.5)


def _requests() -> list[Problem]:
    return [_request(json.loads(line)) for line in POISON.read_text().splitlines()]


def _same(a, b) -> bool:
    if a.status != b.status or (a.params is None) != (b.params is None):
        return False
    return a.params is None or float(np.max(np.abs(a.params - b.params))) <= 1e-9


def _runs(planner: OptimalPlanner, pbs: list[Problem]) -> list[tuple[tuple, dict, RawSolution]]:
    """Every SQP run (its arguments, copied, and its result) of ``planner`` solving ``pbs`` in order."""
    runs, solve = [], planner.nlp.solve

    def recording(*args, **kwargs):
        raw = solve(*args, **kwargs)
        copy = tuple(a.copy() if isinstance(a, np.ndarray) else a for a in args)
        runs.append((copy, {k: v.copy() if isinstance(v, np.ndarray) else v for k, v in kwargs.items()}, raw))
        return raw

    planner.nlp.solve = recording
    try:
        for pb in pbs:
            planner.solve(pb)
    finally:
        del planner.nlp.solve  # the class's method again
    return runs


def _same_run(a: RawSolution, b: RawSolution) -> bool:
    """Same SQP outcome: status, success and (when solved) the solution to 1e-9."""
    if (a.status, a.success) != (b.status, b.success):
        return False
    return not a.success or float(np.max(np.abs(a.z - b.z))) <= 1e-9


def _history_dependent(planner: OptimalPlanner, pbs: list[Problem]) -> list[tuple[int, tuple, dict, RawSolution]]:
    """The SQP runs of ``planner`` solving ``pbs`` in order whose result differs from the same run by a
    fresh instance (a new planner for each run): (index, args, kwargs, fresh result)."""
    runs = _runs(planner, pbs)
    out = []
    for i, (args, kwargs, raw) in enumerate(runs):
        again = OptimalPlanner(config=planner.config).nlp.solve(*args, **kwargs)  # no memory
        if not _same_run(raw, again):
            out.append((i, args, kwargs, again))
    return out


def test_the_poison_sequence_changes_what_the_stateful_qpoases_solver_answers():
    """Guards the regression tests below: their comparison (each run after the others against the same
    run by a fresh instance) does see a stateful QP solver's memory. With qpOASES, SQP runs of the 8
    requests give other answers after the runs before them than a fresh instance gives (9 of 36 on the
    machine this test was written on, e.g. Non_Regular_Sensitivities after 14 iterations against
    Maximum_Iterations_Exceeded after 60). Which runs differ, and whether the README's request then
    fails (as it did where the sequence was found), depends on the machine's last bits; the search goes
    on over 40 requests of the soak sequence, and skips, saying so, only when no run differs (e.g. a
    casadi whose qpOASES forgets between calls). ``reset`` then drops that memory: the history's own
    instance, reset, gives each differing run the fresh answer."""
    from training.requests import soak_requests

    planner = OptimalPlanner(config=PlannerConfig(qpsol="qpoases"))
    found = _history_dependent(planner, [*_requests(), PROBE])
    if not found:
        planner = OptimalPlanner(config=PlannerConfig(qpsol="qpoases"))
        found = _history_dependent(planner, [*_requests(), PROBE, *soak_requests(40)])
    if not found:
        pytest.skip("qpOASES gave every SQP run of the poison and soak requests a fresh instance's answer here")
    for _, args, kwargs, fresh in found:
        planner.reset()
        assert _same_run(planner.nlp.solve(*args, **kwargs), fresh)


def test_after_the_poison_sequence_each_default_run_answers_as_a_fresh_one():
    """The same comparison with the default QP solver (DAQP, no state): every SQP run of the poison
    sequence and the README's request gives what a fresh instance gives, to the last bit's tolerance."""
    assert _history_dependent(OptimalPlanner(), [*_requests(), PROBE]) == []


def test_after_the_poison_sequence_the_default_planner_answers_as_a_fresh_one():
    fresh = OptimalPlanner().solve(PROBE)
    planner = OptimalPlanner()
    for pb in _requests():
        planner.solve(pb)
    after = planner.solve(PROBE)
    assert fresh.feasible and after.feasible
    np.testing.assert_array_equal(after.params, fresh.params)


@pytest.mark.parametrize("mode", ["solve", "feasibility", "full"])
def test_a_sequence_replayed_in_another_order_gives_the_same_results(mode):
    """Same request, same result (parameters to 1e-9, same status) whatever came before."""
    pbs = [*_requests(), PROBE]
    guess = np.array([1.0, -1.0, 1.0, -1.0, 0.0, 0.5, 1.5])

    def run(order):
        planner = OptimalPlanner()
        out = {}
        for i in order:
            pb = pbs[i]
            out[i] = planner.solve(pb) if mode == "solve" else planner.refine(pb, guess, mode=mode)
        return out

    forward, backward = run(range(len(pbs))), run(reversed(range(len(pbs))))
    bad = [i for i in forward if not _same(forward[i], backward[i])]
    assert not bad, [(i, forward[i].status, backward[i].status) for i in bad]


@pytest.mark.parametrize("mode", ["solve", "full"])
def test_the_spline_family_is_history_independent_too(mode):
    """The spline planner (with its quintic sub-planner, used for its starts and its refinement
    fallback) gives the same results in either order; ``reset`` resets the sub-planner too."""
    pbs = [*_requests()[:4], PROBE]
    config = PlannerConfig(family="spline", max_iter=20, tf_min=0.1)

    def run(order):
        planner = OptimalPlanner(config=config)
        out = {}
        for i in order:
            pb = pbs[i]
            if mode == "solve":
                out[i] = planner.solve(pb)
            else:
                guess = planner.family.adopt(np.array([1.0, -1.0, 1.0, -1.0, 0.0, 0.5, 1.5]), pb.q0, pb.qd0, pb.qc)
                out[i] = planner.refine(pb, guess, mode=mode)
        return out, planner

    (forward, planner), (backward, _) = run(range(len(pbs))), run(reversed(range(len(pbs))))
    bad = [i for i in forward if not _same(forward[i], backward[i])]
    assert not bad, [(i, forward[i].status, backward[i].status) for i in bad]
    sub = planner._quintic
    assert sub is not None  # the sub-planner was used
    before = sub.nlp
    planner.reset()
    assert planner._quintic is sub and sub.nlp is not before  # reset reaches the sub-planner
