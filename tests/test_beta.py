"""One neural regressor for every beta: the database sampled over beta, the network, its domain, hfm bench beta."""

from __future__ import annotations

import types

import numpy as np
import pytest

from planners import database as dbm
from planners.domain import domain_of
from planners.online import OnlinePlanner
from planners.predictors.neural import BETA_MODEL, DEFAULT_MODEL, REPLAN_MODEL, NeuralPredictor
from planners.problem import Problem
from training import requests
from training.data import beta_db
from training.data import beta_ranges
from training.data import replan as replan_db
from training.train_regressor import RegressorConfig, dataset, train

Q0, QC = np.array([-0.3, -0.2, -1.7]), np.array([0.3, 0.2, -1.0])


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """12 requests over beta and t_max, solved in this process (6 chunks of 2)."""
    mp = pytest.MonkeyPatch()
    mp.setattr(replan_db, "CHUNK", 2)
    out = tmp_path_factory.mktemp("beta") / "b.npz"
    try:
        db = beta_db.build(beta_db.BetaDBConfig(12, out, seed=77, workers=1, progress=False))
    finally:
        mp.undo()
    return out, db


def test_sampler_is_seeded_at_rest_and_in_its_ranges():
    a = requests.beta_requests(40, seed=9)
    b = requests.beta_requests(40, seed=9)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
    assert a["q0"].shape == a["qc"].shape == a["qd0"].shape == (40, 3)
    assert not a["qd0"].any() and not a["keep_out"].any() and a["keep_out"].dtype == bool
    assert (a["beta"] >= 0).all() and (a["beta"] <= 1).all() and np.ptp(a["beta"]) > 0.5
    lo, hi = beta_ranges.T_MAX_RANGE
    assert (a["t_max"] >= lo).all() and (a["t_max"] <= hi).all()
    assert not np.array_equal(requests.beta_requests(40, seed=10)["q0"], a["q0"])
    with pytest.raises(ValueError, match=r"beta_range must be an interval .* within \[0, 1\]; got \(0\.0, 1\.5\)"):
        requests.beta_requests(4, beta_range=(0.0, 1.5))
    with pytest.raises(ValueError, match="t_max_range"):
        requests.beta_requests(4, t_max_range=(0.0, 2.0))
    with pytest.raises(ValueError, match=r"n must be an integer in \[1, inf\); got 0"):
        beta_db.build(beta_db.BetaDBConfig(0, "unused.npz"))


def test_build_records_the_sampling_and_every_optimum_verifies(tiny, planner):
    out, db = tiny
    assert isinstance(db, dbm.ReplanDatabase) and len(db) == 12
    back = dbm.load_replan(out)
    np.testing.assert_array_equal(back.params, db.params)
    assert back.meta["kind"] == "beta" and back.meta["n"] == 12 and back.meta["seed"] == 77
    assert back.meta["beta_range"] == [0.0, 1.0] and back.meta["t_max_range"] == list(beta_ranges.T_MAX_RANGE)
    assert "beta" not in back.meta  # it varies: the requests hold it
    req = requests.beta_requests(12, seed=77)
    for k in ("q0", "qd0", "qc", "t_max", "beta", "keep_out"):
        np.testing.assert_array_equal(getattr(back, k), req[k])
    assert back.valid.all()  # every request of the range has an optimum
    for pb, z in zip(back.problems(), back.params, strict=True):
        assert pb.keep_out is False and not pb.qd0.any()
        res = planner.verify(pb, planner.family.from_params(z))
        assert res.feasible
    # the stored optimum is the global solve's
    res = planner.solve(back.problems()[3])
    np.testing.assert_allclose(back.cost[3], res.cost, rtol=1e-6)


def test_resume_solves_only_the_missing_chunk(tiny, tmp_path, monkeypatch):
    _, full = tiny
    monkeypatch.setattr(replan_db, "CHUNK", 2)
    monkeypatch.setattr(replan_db, "shutil", types.SimpleNamespace(rmtree=lambda p: None))  # keep the parts
    out = tmp_path / "b.npz"
    solve, calls = replan_db._solve_chunk, []
    monkeypatch.setattr(replan_db, "_solve_chunk", lambda args: (calls.append(args[0]), solve(args))[1])
    beta_db.build(beta_db.BetaDBConfig(12, out, seed=77, workers=1, progress=False))
    assert calls == [0, 1, 2, 3, 4, 5]
    parts = tmp_path / "b.npz.parts"
    (parts / "c00003.npz").unlink()
    out.unlink()
    calls.clear()
    again = beta_db.build(beta_db.BetaDBConfig(12, out, seed=77, workers=1, progress=False))
    assert calls == [3]  # only the deleted chunk is solved again
    for k in ("q0", "qd0", "qc", "t_max", "beta", "params", "cost", "tf", "status"):
        np.testing.assert_array_equal(getattr(again, k), getattr(full, k), err_msg=k)
    # other settings refuse to resume these parts
    with pytest.raises(ValueError, match="unfinished build with other settings"):
        beta_db.build(beta_db.BetaDBConfig(12, out, seed=78, workers=1, progress=False))


def test_dataset_picks_the_beta_features(tiny, tmp_path):
    out, db = tiny
    x, y, inputs = dataset(db)
    assert inputs == "q0,qd0,qc,t_max,beta" and x.shape == (12, 11) and y.shape == (12, 7)
    np.testing.assert_array_equal(x[:, 10], db.beta)
    np.testing.assert_array_equal(x[:, 9], db.t_max)
    # the other databases keep their feature sets (the re-planning one holds beta 0.5 and 0)
    assert dataset(dbm.load_replan(DEFAULT_MODEL.parent / "db_replan.npz"))[2] == "q0,qd0,qc,t_max"
    assert dataset(dbm.load(DEFAULT_MODEL.parent / "db_20x5.npz"))[2] == "q0,qc"
    pred, _ = train(RegressorConfig(out, epochs=20, hidden=(8,), patience=20, batch=4, progress=False))
    assert pred.inputs == "q0,qd0,qc,t_max,beta" and pred.uses_beta
    assert "beta" not in pred.meta and pred.meta["beta_range"] == [0.0, 1.0] and pred.meta["moving"] is False
    assert pred.outputs == "time-scaled"  # the default for a database over beta
    assert np.isfinite(pred.weights[0][0]).all() and (pred.x_std[3:6] == 1.0).all()  # qd0: centred, not scaled
    back = NeuralPredictor.load(pred.save(tmp_path / "b.safetensors"))
    np.testing.assert_array_equal(back.predict(Q0, QC, t_max=2.5, beta=0.2), pred.predict(Q0, QC, t_max=2.5, beta=0.2))


def test_time_scaled_outputs_are_converted_to_c():
    """A network giving (c2 tf^2, c3 tf^3, tf) predicts C: c2 = out / tf^2, c3 = out / tf^3 (tf clipped first)."""
    from training.train_regressor import time_scale

    out = np.array([0.4, -0.3, 0.2, 0.1, -0.5, 0.6, 1.5])
    kw = {"x_mean": np.zeros(11), "x_std": np.ones(11), "y_mean": out, "y_std": np.ones(7)}
    net = NeuralPredictor(
        weights=[(np.zeros((11, 7)), np.zeros(7))], inputs="q0,qd0,qc,t_max,beta", meta={"outputs": "time-scaled"}, **kw
    )
    c = net.predict(Q0, QC, t_max=2.0, beta=0.5)
    np.testing.assert_allclose(c[0:6:2], out[0:6:2] / 1.5**2)
    np.testing.assert_allclose(c[1:6:2], out[1:6:2] / 1.5**3)
    np.testing.assert_allclose(time_scale(c[None])[0], out)
    clipped = net.predict(np.tile(Q0, (2, 1)), np.tile(QC, (2, 1)), t_max=[2.0, 1.0], beta=[0.5, 0.5])
    np.testing.assert_allclose(clipped[0], c)
    assert clipped[1, -1] == 1.0 and np.allclose(time_scale(clipped[1:])[0, :6], out[:6])  # the shape is kept
    with pytest.raises(ValueError, match=r"outputs must be one of \['params', 'time-scaled'\]; got 'other'"):
        NeuralPredictor(
            weights=[(np.zeros((11, 7)), np.zeros(7))], inputs="q0,qd0,qc,t_max,beta", meta={"outputs": "other"}, **kw
        )


@pytest.fixture(scope="module")
def shipped():
    return NeuralPredictor.load(BETA_MODEL)


def test_shipped_beta_network_predicts_for_every_beta(shipped, planner):
    assert BETA_MODEL.name == "neural_beta.safetensors" and shipped.inputs == "q0,qd0,qc,t_max,beta"
    from hfm_env.workspace import sample_initial_configurations, sample_objective_configurations

    q0, qc = sample_initial_configurations(5, 31), sample_objective_configurations(5, 32)
    t_max = np.array([2.0, 2.2, 2.5, 2.8, 3.0])
    for b in (0.0, 1.0):
        one = shipped.predict(q0[0], qc[0], t_max=2.0, beta=b)
        assert one.shape == (7,) and np.isfinite(one).all() and 0.1 <= one[-1] <= 2.0
        batch = shipped.predict(q0, qc, t_max=t_max, beta=b)
        assert batch.shape == (5, 7) and np.isfinite(batch).all()
        assert (batch[:, -1] >= 0.1).all() and (batch[:, -1] <= t_max).all()
        np.testing.assert_allclose(batch[0], one if b == 0.0 else shipped.predict(q0[0], qc[0], t_max=2.0, beta=b))
    slow, fast = shipped.predict(q0, qc, t_max=t_max, beta=0.0), shipped.predict(q0, qc, t_max=t_max, beta=1.0)
    assert not np.allclose(slow, fast)
    assert (fast[:, -1] < slow[:, -1]).all()  # beta 1 is time-optimal, beta 0 takes (about) the whole bound
    # one beta per request of a batch, and the same as one call per request
    mixed = shipped.predict(q0, qc, t_max=t_max, beta=np.array([0.0, 1.0, 0.0, 1.0, 0.0]))
    np.testing.assert_allclose(mixed[[0, 2, 4]], slow[[0, 2, 4]])
    np.testing.assert_allclose(mixed[[1, 3]], fast[[1, 3]])


def test_missing_or_bad_beta_is_refused(shipped):
    with pytest.raises(ValueError, match=r"beta is an input of this network .*pass beta"):
        shipped.predict(Q0, QC, t_max=2.0)
    with pytest.raises(ValueError, match="beta is an input"):
        shipped.predict(np.tile(Q0, (2, 1)), np.tile(QC, (2, 1)))
    for bad in (1.5, -0.1, float("nan"), "0.5", [[0.5]]):
        with pytest.raises(ValueError, match=r"beta must be a number in \[0, 1\]"):
            shipped.predict(Q0, QC, beta=bad)
    with pytest.raises(ValueError, match=r"beta must be one number or one per request \(2\); got 3 values"):
        shipped.predict(np.tile(Q0, (2, 1)), np.tile(QC, (2, 1)), beta=[0.1, 0.2, 0.3])
    with pytest.raises(ValueError, match="beta of one request must be one number"):
        shipped.predict(Q0, QC, beta=[0.1, 0.2])


def test_networks_of_one_beta_ignore_beta():
    for model in (DEFAULT_MODEL, REPLAN_MODEL):
        nn = NeuralPredictor.load(model)
        assert not nn.uses_beta
        np.testing.assert_array_equal(nn.predict(Q0, QC, beta=0.3), nn.predict(Q0, QC))
        batch = np.tile(Q0, (3, 1)), np.tile(QC, (3, 1))
        np.testing.assert_array_equal(nn.predict(*batch, beta=np.zeros(3)), nn.predict(*batch))


def test_domain_accepts_every_beta_in_range(shipped):
    dom = domain_of(shipped)
    assert dom.beta is None and dom.alpha == 10.0 and dom.t_max is None and not dom.moving
    assert dom.betas == (0.0, 1.0) and dom.t_max_range == (2.0, 3.0)
    assert "beta an input in [0, 1]" in dom.describe() and "t_max an input in [2, 3] s" in dom.describe()
    for b in (0.0, 0.3, 1.0):
        dom.check(Problem.make(Q0, QC, beta=b))
        dom.check_objective(b, 10.0)
        assert dom.outside(Problem.make(Q0, QC, beta=b, t_max=2.5)) == []
    with pytest.raises(ValueError, match=r"beta = 1\.5 is outside .*allowed beta: \[0\.0, 1\.0\]"):
        dom.check_objective(1.5, 10.0)
    with pytest.raises(ValueError, match=r"alpha = 5\.0 is outside"):
        dom.check_objective(0.3, 5.0)
    assert dom.outside(Problem.make(Q0, QC, beta=0.3, t_max=1.0)) == ["t_max"]
    assert dom.outside(Problem.make(Q0, QC, beta=0.3, qd0=[0.1, 0.0, 0.0])) == ["qd0"]  # trained at rest


def test_online_planner_and_plan_cli_take_any_beta(shipped, planner, capsys):
    online = OnlinePlanner(shipped, planner=planner)
    for b in (0.0, 0.3, 1.0):
        res = online.plan(Problem.make(Q0, QC, beta=b, t_max=2.5))
        assert res.feasible and res.problem.beta == b
    from training.cli import main

    for b in ("0", "0.3", "1"):
        argv = ["plan", "--method", "neural", "--model", str(BETA_MODEL), "--beta", b]
        assert main([*argv, "--q0", "-0.3,-0.2,-1.7", "--qc", "0.3,0.2,-1.0"]) == 0
        assert "status     " in capsys.readouterr().out


def test_build_beta_db_cli(tmp_path, capsys):
    from training.cli import main

    out = tmp_path / "c.npz"
    assert main(["build-beta-db", "--n", "3", "--out", str(out), "--workers", "1", "--seed", "5"]) == 0
    assert "wrote" in capsys.readouterr().out and dbm.load_replan(out).meta["seed"] == 5
    assert main(["build-beta-db", "--n", "0", "--out", str(out)]) == 2
    assert "--n must be an integer in [1, inf); got 0" in capsys.readouterr().err


def test_bench_beta_prints_its_table(tmp_path, capsys):
    from training.cli import main

    report = tmp_path / "beta.md"
    assert main(["bench", "beta", "--inputs", "2", "--seed", "6000", "--report", str(report)]) == 0
    printed = capsys.readouterr().out
    assert report.read_text() == printed
    assert "| requests | method | beta | eF mean raw |" in printed and "seed 6000" in printed
    rows = [ln for ln in printed.splitlines() if ln.startswith("| t_max in range |")]
    assert [ln.split("|")[3].strip() for ln in rows] == ["0", "0.25", "0.5", "0.75", "1"]
    compare = [ln for ln in printed.splitlines() if ln.startswith("| t_max 2 s |")]
    assert len(compare) == 3 and any("neural_100x25" in ln for ln in compare) and any("CM-k-NN" in ln for ln in compare)
