"""The online planner and ``hfm plan``: every result verified, stage times reported."""

from __future__ import annotations

import json

import numpy as np
import pytest

from planners.database import load
from planners.online import DEFAULT_DB, OnlinePlanner
from planners.problem import Problem
from planners.regression import CMkNN
from training.bench_nlp import random_problems
from training.cli import main


@pytest.fixture(scope="module")
def db():
    return load(DEFAULT_DB)


@pytest.mark.parametrize("method", ["knn", "lwr", "k0kc"])
@pytest.mark.parametrize("refine", ["none", "feasibility", "full"])
def test_results_pass_verification(planner, db, method, refine):
    kw = {"k0": 8, "kc": 4} if method == "k0kc" else {}
    online = OnlinePlanner.from_database(db, method=method, refine=refine, planner=planner, **kw)
    for pb in random_problems(8, seed=31, moving=0.0):
        res = online.plan(pb)
        assert res.path in {"predict", "refine", "fallback"}
        assert res.feasible
        assert planner.verify(pb, res.z).feasible
        assert set(res.timing_ms) == {"predict", "refine", "total"}
        assert res.timing_ms["total"] >= res.timing_ms["predict"] + res.timing_ms["refine"] - 1e-6


def test_full_refinement_finds_the_global_optimum(planner, db):
    online = OnlinePlanner.from_database(db, method="knn", refine="full", planner=planner)
    gaps = []
    for pb in random_problems(20, seed=32, moving=0.0):
        res, glob = online.plan(pb), planner.solve(pb)
        gaps.append((res.cost - glob.cost) / glob.cost)
    assert np.median(gaps) < 1e-6


def test_failed_prediction_falls_back(planner, db):
    """A prediction far outside its database (here t_max shorter than every entry's tf) is never returned."""
    online = OnlinePlanner(CMkNN(6).fit(db), refine="none", planner=planner)
    pb = Problem.make([-0.3, -0.2, -1.7], [0.3, 0.2, -1.0], t_max=0.9)
    res = online.plan(pb)
    assert res.path in {"fallback", "none"}
    if res.feasible:
        assert res.tf <= 0.9 + 1e-9
    no_fb = OnlinePlanner(CMkNN(6).fit(db), refine="none", planner=planner, fallback=False).plan(pb)
    assert not no_fb.feasible and no_fb.path == "none"


def test_plan_cli_json(capsys, planner):
    rc = main(
        [
            "plan",
            "--method",
            "knn",
            "--k",
            "6",
            "--refine",
            "feasibility",
            "--q0",
            "-0.3,-0.2,-1.7",
            "--qc",
            "0.3,0.2,-1.0",
            "--json",
        ]
    )
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["feasible"] and out["path"] == "refine"
    assert {"predict", "refine", "total"} <= set(out["timing_ms"])
    assert len(out["params"]) == 7


def test_plan_cli_batch_and_nlp(tmp_path, capsys, planner):
    f = tmp_path / "r.jsonl"
    f.write_text(json.dumps({"q0": [-0.3, -0.2, -1.7], "qc": [0.3, 0.2, -1.0]}) + "\nbad\n")
    assert main(["plan", "--method", "lwr", "--lam", "0.5", "--batch", str(f)]) == 0
    lines = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    assert lines[0]["feasible"] and lines[1]["status"].startswith("invalid")
    assert main(["plan", "--method", "nlp", "--q0", "-0.3,-0.2,-1.7", "--qc", "0.3,0.2,-1.0", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["path"] == "nlp"


def test_plan_cli_bad_database(tmp_path, capsys):
    bad = tmp_path / "x.npz"
    bad.write_bytes(b"not a zip")
    assert main(["plan", "--db", str(bad), "--q0", "-0.3,-0.2,-1.7", "--qc", "0.3,0.2,-1.0"]) == 2
    assert "x.npz' is not a readable .npz" in capsys.readouterr().err
    assert main(["plan", "--k", "0", "--q0", "-0.3,-0.2,-1.7", "--qc", "0.3,0.2,-1.0"]) == 2
    assert "k must be an integer in [1, 25]" in capsys.readouterr().err
