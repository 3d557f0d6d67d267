"""``hfm bench paper`` and ``hfm bench compare``: each figure is what its text says.

The benches run end to end on tiny draws; their figures are recomputed here by an
independent loop (predict, refine, verify, eF by hand) and compared with the tables.
"""

from __future__ import annotations

import numpy as np
import pytest

from planners.database import load
from planners.online import DEFAULT_DB
from planners.predictors.regression import CMkNN
from training import seeds
from training.bench.paper import EF, PaperConfig, bench_paper, database_domain


def test_ef_statistics_by_hand():
    fa = np.array([10.0, 20.0, 40.0, 5.0])
    fp = np.array([11.0, np.nan, 42.0, 5.0])  # the second result failed verification
    e = EF.of(fp, fa)
    np.testing.assert_allclose(e.values, [10.0, 5.0, 0.0])
    assert e.mean == pytest.approx(5.0, abs=1e-12)
    assert e.median == pytest.approx(5.0, abs=1e-12)
    assert e.p95 == pytest.approx(9.5, abs=1e-12)  # numpy's linear interpolation
    assert e.feasible == pytest.approx(75.0, abs=1e-12)
    # an input without Fa is not scored, but its failure still counts in 'feasible'
    e2 = EF.of(np.array([11.0, 3.0]), np.array([10.0, np.nan]))
    assert e2.mean == pytest.approx(10.0) and e2.feasible == pytest.approx(100.0)
    none = EF.of(np.array([np.nan]), np.array([1.0]))
    assert np.isnan(none.mean) and none.feasible == 0.0


def test_spread_of_20_input_means_matches_the_central_limit():
    rng = np.random.default_rng(3)
    vals = rng.exponential(5.0, 4000)
    e = EF(float(vals.mean()), float(np.median(vals)), 0.0, 100.0, vals)
    lo, hi = e.spread(n=20, draws=20000, seed=1)
    half = 1.6449 * vals.std() / np.sqrt(20)
    # the exponential is skewed: the bootstrap range is shifted, its width is the CLT's to ~5 %
    assert hi - lo == pytest.approx(2 * half, rel=0.05)
    assert lo < vals.mean() < hi
    assert e.spread(n=20, draws=20000, seed=1) == (lo, hi)  # seeded


def test_databases_must_share_their_settings():
    db = load(DEFAULT_DB.with_name("db_20x5.npz"))
    dom = database_domain({"20x5": db, "60x15": load(DEFAULT_DB.with_name("db_60x15.npz"))})
    assert (dom.beta, dom.alpha, dom.t_max) == (0.5, 10.0, 2.0)
    import dataclasses

    other = dataclasses.replace(db, meta={**db.meta, "beta": 0.7})
    with pytest.raises(ValueError, match="differ in their settings"):
        database_domain({"20x5": db, "other": other})


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bp")
    res = bench_paper(PaperConfig(inputs=5, val_inputs=4, k_max=3, lambdas=(0.1, 0.5), out=out))
    return res, (out / "tables.md").read_text(), out


def test_bench_paper_scores_at_the_databases_beta_and_tunes_on_its_own_draw(paper_run, planner):
    from training.requests import random_problems

    res, text, out = paper_run
    assert res["drawn"] == 5 and res["n"] + res["dropped"] == 5
    assert res["val"]["drawn"] == 4 and res["val"]["seed"] == 2000 and res["seed"] == 1000
    assert "beta 0.5, alpha 10, t_max 2 s" in res["domain"]
    # the tuned k is the tuning draw's best, not the test draw's
    val = {k: res["knn_val"]["100x25", "feasibility", k].mean for k in (1, 2, 3)}
    k_tuned = min(val, key=val.get)
    # recompute that k's test eF by hand: every test input, at beta 0.5, feasibility refinement
    db = load(DEFAULT_DB, params=planner.params)
    pred = CMkNN(k_tuned).fit(db)
    problems = random_problems(5, 1000, moving=0.0, beta=0.5, alpha=10.0)
    e, with_fa = [], 0
    for pb in problems:
        fa = planner.solve(pb)
        if not fa.feasible:
            continue
        with_fa += 1
        r = planner.refine(pb, pred.predict(pb.q0, pb.qc, t_max=pb.t_max), mode="feasibility")
        if r.feasible:
            e.append(100.0 * abs(r.cost - fa.cost) / fa.cost)
    assert with_fa == res["n"] and len(e) >= 1
    got = res["knn"]["100x25", "feasibility", k_tuned]
    assert got.mean == pytest.approx(np.mean(e), rel=1e-9, abs=1e-12)
    assert got.feasible == pytest.approx(100.0 * len(e) / with_fa)
    row = f"| 100x25 | feasibility | {got.mean:.3f}; {got.median:.3f}; {got.p95:.3f} | {k_tuned} | 6.56 (6) |"
    assert row in text
    assert f"| 100x25 | CM-k-NN, tuned k = {k_tuned} | {got.mean:.3f}; {got.median:.3f}; {got.p95:.3f} |" in text
    lo, hi = got.spread()
    assert f"| {lo:.2f} - {hi:.2f} |" in text
    lam = res["lwr"]["100x25", "feasibility", 0.5]
    assert f"| 100x25 | CM-LWR, the paper's lambda = 0.5 | {lam.mean:.3f}; {lam.median:.3f}; {lam.p95:.3f} |" in text
    for fig in ("fig12.png", "fig13.png", "fig14.png"):
        assert (out / fig).read_bytes()[:4] == b"\x89PNG"


def test_bench_paper_neural_row_and_timings_cover_every_input(paper_run):
    res, text, _ = paper_run
    nn = res["neural"]["feasibility"]
    assert f"| feasibility | {nn.mean:.3f}; {nn.median:.3f}; {nn.p95:.3f} | {nn.feasible:.1f} % |" in text
    for t in res["timing"].values():
        assert len(t["TT"]) == res["n"]
        np.testing.assert_allclose(t["TT"], t["TR"] + t["TO"], rtol=1e-9, atol=1e-6)


def test_bench_paper_refuses_tuning_on_the_test_draw(tmp_path):
    with pytest.raises(ValueError, match="val_seed must differ from seed"):
        PaperConfig(inputs=2, val_inputs=2, seed=5, val_seed=5, out=tmp_path)


def test_bench_compare_keeps_every_request(tmp_path, planner):
    from training.bench.compare import CompareConfig, bench_compare
    from training.requests import SETTLE_SET
    from training.requests import replanning_requests

    res = bench_compare(CompareConfig(inputs=3, episodes=1, replan_episodes=1, out=tmp_path / "bc", toppra_inputs=1))
    text = (tmp_path / "bc" / "compare.md").read_text()
    # the peers' rows, on both approach sets (Ruckig and both families everywhere, TOPP-RA at rest only)
    peer = {(r["set"], r["method"]) for r in res["peers"]}
    for method in ("quintic, global", "spline, global", "Ruckig, limits scaled until verified"):
        assert ("paper", method) in peer and ("re-planning", method) in peer
        assert f"| paper | {method} |" in text
    assert ("paper", "TOPP-RA, straight joint path") in peer
    req = replanning_requests(1)
    n_replan = len(req)
    assert res["counts"]["paper"][0] == 3
    assert res["counts"]["re-planning"][0] == sum(p.beta == 0.5 for p in req)
    assert res["counts"][SETTLE_SET][0] == sum(p.beta == 0.0 for p in req)
    assert res["counts"]["re-planning"][0] + res["counts"][SETTLE_SET][0] == n_replan  # every request kept
    # database predictors (beta 0.5) are not scored on the beta-0 settle requests, and the table says so
    assert {r["method"] for r in res["rows"] if r["set"] == SETTLE_SET} == {
        "global NLP (cold, 4 starts)",
        "min-jerk (fixed time)",
    }
    assert len(res["skipped"]) == 4 and all("(built for beta 0.5)" in k for k in res["skipped"])
    for row in res["rows"]:
        n = res["counts"][row["set"]][0]
        assert len(row["TT"]) == n  # every request timed, failures included
        if row["method"].startswith("global NLP"):
            assert row["after"] == pytest.approx(100.0 * res["counts"][row["set"]][1] / n)
    grid = [r for r in res["rows"] if r["method"].startswith("CM-k-NN")]
    assert {r["domain"] for r in grid if r["set"] == "paper"} == {"inside"}
    assert all(r["domain"].startswith("outside: ") for r in grid if r["set"] == "re-planning")
    replan_nn = [r for r in res["rows"] if r["method"] == "neural (re-planning)"]
    assert {r["domain"] for r in replan_nn} == {"inside"}
    assert f"Re-planning: all {n_replan} requests" in text
    first = seeds.ENV_TEST_SEED
    assert f"(seeds {first}..{first})" in text and f"(seed {seeds.TEST_SEED})" in text
    # the reference policy executes verified motions only
    for key, env in res["env"].items():
        if key.endswith("|full"):
            assert env["unsafe_steps"] == 0.0, key
    assert (tmp_path / "bc" / "ef_vs_tt.png").read_bytes()[:4] == b"\x89PNG"
