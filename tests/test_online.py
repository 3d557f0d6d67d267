"""The online planner and ``hfm plan``: every result verified, stage times reported."""

from __future__ import annotations

import json

import numpy as np
import pytest

from planners.database import load
from planners.online import DEFAULT_DB, OnlinePlanner
from planners.problem import Problem
from planners.predictors.regression import CMkNN
from training.requests import random_problems
from training.cli import main


@pytest.fixture(scope="module")
def db():
    return load(DEFAULT_DB)


@pytest.mark.parametrize("method", ["knn", "lwr", "k0kc"])
@pytest.mark.parametrize("refine", ["none", "feasibility", "full"])
def test_results_pass_verification(planner, db, method, refine):
    kw = {"k0": 8, "kc": 4} if method == "k0kc" else {}
    online = OnlinePlanner.from_database(db, method=method, refine=refine, planner=planner, **kw)
    paths = []
    for pb in random_problems(8, seed=31, moving=0.0, beta=0.5):  # the database's beta
        res = online.plan(pb)
        # the path is the one the stages imply, recomputed here stage by stage
        guess = online.predictor.predict(pb.q0, pb.qc, t_max=pb.t_max)
        if refine == "none":
            stage_ok = planner.verify(pb, planner.family.from_params(guess)).feasible
        else:
            stage_ok = planner.refine(pb, guess, mode=refine).feasible
        want = ("predict" if refine == "none" else "refine") if stage_ok else "fallback"
        assert res.path == want
        paths.append(res.path)
        assert res.feasible
        assert planner.verify(pb, res.z).feasible
        assert set(res.timing_ms) == {"predict", "refine", "total"}
        assert res.timing_ms["total"] >= res.timing_ms["predict"] + res.timing_ms["refine"] - 1e-6
    if refine == "none":  # raw predictions pass about half the time: both paths are exercised here
        assert paths.count("predict") >= 1 and paths.count("fallback") >= 1
    else:  # a refinement answers nearly every request
        assert paths.count("fallback") <= 1


def test_full_refinement_finds_the_global_optimum(planner, db):
    online = OnlinePlanner.from_database(db, method="knn", refine="full", planner=planner)
    gaps = []
    for pb in random_problems(20, seed=32, moving=0.0, beta=0.5):
        res, glob = online.plan(pb), planner.solve(pb)
        assert res.feasible and glob.feasible
        gaps.append((res.cost - glob.cost) / glob.cost)
    assert len(gaps) == 20 and np.median(gaps) < 1e-6 and max(gaps) < 1e-3


def test_failed_prediction_falls_back(planner, db):
    """A prediction far outside its database (here t_max shorter than every entry's tf) is never returned."""
    online = OnlinePlanner(CMkNN(6).fit(db), refine="none", planner=planner)
    pb = Problem.make([-0.3, -0.2, -1.7], [0.3, 0.2, -1.0], t_max=0.9)
    guess = online.predictor.predict(pb.q0, pb.qc, t_max=pb.t_max)
    assert not planner.verify(pb, planner.family.from_params(guess)).feasible  # the prediction fails
    glob = planner.solve(pb)
    res = online.plan(pb)
    assert glob.feasible and res.path == "fallback" and res.feasible
    assert res.tf <= 0.9 + 1e-9 and res.cost == pytest.approx(glob.cost, rel=1e-12)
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
