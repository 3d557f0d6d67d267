"""Databases, predictors and the neural regressor of a trajectory family (the quintic, the spline)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hfm_env.trajectory import make_family
from planners import database as dbm
from planners.domain import domain_of
from planners.evaluate import refine_prediction
from planners.online import DEFAULT_DB, OnlinePlanner
from planners.optimal import OptimalPlanner
from planners.predictors.neural import DEFAULT_MODEL, NeuralPredictor
from planners.predictors.regression import CMLWR, CMkNN, K0KcNN
from planners.problem import PlannerConfig, Problem
from training.cli import main
from training.data import grid

#: two requests off the database grid (rest to rest, the databases' beta, alpha and t_max)
Q0 = np.array([[-0.3, -0.2, -1.7], [0.2, 0.1, -1.4]])
QC = np.array([[0.3, 0.2, -1.2], [-0.4, 0.3, -1.0]])


@pytest.fixture(scope="module")
def spline_planner():
    return OptimalPlanner(config=PlannerConfig(family="spline"))


@pytest.fixture(scope="module")
def spline_db(tmp_path_factory):
    out = tmp_path_factory.mktemp("db") / "spline.npz"
    return grid.build(out, 3, 2, seed=3, workers=1, progress=False, family="spline")


def test_spline_database_build_and_round_trip(spline_db, tmp_path):
    assert spline_db.params.shape == (3, 2, 16) and spline_db.valid.all()
    assert spline_db.family == "spline" == spline_db.meta["planner"]["family"]
    assert make_family(spline_db.family).name == "spline4"
    back = dbm.load(spline_db.path)
    copy = dbm.load(spline_db.save(tmp_path / "copy.npz"))
    for db in (back, copy):
        assert db.family == "spline" and db.meta == spline_db.meta
        for key in ("q0", "qc", "params", "cost", "tf", "power", "status"):
            np.testing.assert_array_equal(getattr(db, key), getattr(spline_db, key), err_msg=key)
    # the entries are the spline planner's global optima: tf last, never worse than the quintic's
    quintic = grid.build(tmp_path / "quintic.npz", 3, 2, seed=3, workers=1, progress=False)
    assert quintic.family == "quintic" and quintic.params.shape == (3, 2, 7)
    np.testing.assert_array_equal(spline_db.params[..., -1], spline_db.tf)
    assert np.all(spline_db.cost <= quintic.cost * (1 + 1e-9))


def test_config_family_and_resume_under_another_family(tmp_path):
    (tmp_path / "x.npz.parts").mkdir()
    (tmp_path / "x.npz.parts" / "meta.json").write_text(json.dumps(dbm.make_meta(2, 2, seed=0)))
    with pytest.raises(ValueError, match=r"unfinished build with other settings \(planner: .*'family': 'quintic'"):
        grid.build(tmp_path / "x.npz", 2, 2, seed=0, workers=1, progress=False, family="spline")
    # the family is a planner setting of the metadata; family= overrides config.family
    cfg = PlannerConfig(family="spline")
    assert dbm.make_meta(2, 2, 0, config=cfg)["planner"]["family"] == "spline"
    assert dbm.make_meta(2, 2, 0)["planner"]["family"] == "quintic"
    by_config = grid.build(tmp_path / "c.npz", 2, 1, workers=1, progress=False, config=cfg)
    assert by_config.family == "spline" and by_config.params.shape == (2, 1, 16)
    overridden = grid.build(tmp_path / "o.npz", 2, 1, workers=1, progress=False, config=cfg, family="quintic")
    assert overridden.family == "quintic" and overridden.params.shape == (2, 1, 7)
    assert overridden.meta == dbm.make_meta(2, 1, 0)


@pytest.mark.parametrize(("family", "width"), [("spline", 7), ("quintic", 16), (None, 16)])
def test_params_of_another_width_are_refused(tmp_path, family, width):
    meta = dbm.make_meta(2, 3, seed=0, config=PlannerConfig(family=family or "quintic"))
    if family is None:
        del meta["planner"]["family"]  # as in files written before families: the quintic
    n = 7 if width == 16 else 16
    db = dbm.Database(
        q0=np.zeros((2, 3)),
        qc=np.ones((3, 3)),
        params=np.zeros((2, 3, width)),
        cost=np.zeros((2, 3)),
        tf=np.ones((2, 3)),
        power=np.zeros((2, 3)),
        status=np.zeros((2, 3), dtype=np.int8),
        solve_ms=np.zeros((2, 3), dtype=np.float32),
        meta=meta,
    )
    path = db.save(tmp_path / "w.npz")
    with pytest.raises(ValueError, match=rf"params has shape \(2, 3, {width}\), expected \(2, 3, {n}\)$"):
        dbm.load(path)
    rdb = dbm.ReplanDatabase(
        q0=np.zeros((2, 3)),
        qd0=np.zeros((2, 3)),
        qc=np.ones((2, 3)),
        t_max=np.ones(2),
        beta=np.full(2, 0.5),
        keep_out=np.zeros(2, dtype=bool),
        params=np.zeros((2, width)),
        cost=np.zeros(2),
        tf=np.ones(2),
        status=np.zeros(2, dtype=np.int8),
        solve_ms=np.zeros(2, dtype=np.float32),
        meta={**meta, "format": dbm.REPLAN_FORMAT},
    )
    with pytest.raises(ValueError, match=rf"params has shape \(2, {width}\), expected \(2, {n}\)$"):
        dbm.load_replan(rdb.save(tmp_path / "r.npz"))
    meta["planner"]["family"] = "nurbs"
    with pytest.raises(ValueError, match=r"w2.npz'.*family must be one of \['quintic', 'spline'\]; got 'nurbs'"):
        dbm.load(db.save(tmp_path / "w2.npz"))


def test_shipped_databases_are_quintic():
    db = dbm.load(DEFAULT_DB)
    assert db.params.shape == (100, 25, 7) and db.family == "quintic"
    assert "family" not in db.meta["planner"]  # the shipped files predate families: the default
    dom = domain_of(CMkNN(3).fit(db))
    assert dom.family == "quintic" and "family" not in dom.describe()
    rdb = dbm.load_replan(DEFAULT_DB.parent / "db_replan.npz")
    assert rdb.family == "quintic" and rdb.params.shape == (len(rdb), 7)


def test_regressions_on_a_spline_database_predict_its_parameters(spline_db, spline_planner):
    for pred in (CMkNN(2), K0KcNN(2, 1), CMLWR(0.5)):
        pred.fit(spline_db)
        assert pred.family == "spline"
        batch = pred.predict(Q0, QC)
        assert batch.shape == (2, 16) and np.all(np.isfinite(batch)) and np.all(batch[:, -1] > 0)
        for i in range(2):
            np.testing.assert_allclose(pred.predict(Q0[i], QC[i]), batch[i], rtol=1e-12, atol=1e-12)
        # a database pair returns its entry exactly
        np.testing.assert_array_equal(pred.predict(spline_db.q0[1], spline_db.qc[0]), spline_db.params[1, 0])
    knn = CMkNN(2).fit(spline_db)
    pb = Problem.make(Q0[0], QC[0])
    res = refine_prediction(spline_planner, pb, knn.predict(pb.q0, pb.qc), "feasibility")
    assert res is not None and res.feasible and res.family == "spline4" and len(res.params) == 16


def test_online_planner_checks_the_families(spline_db, spline_planner, planner):
    spline_knn = CMkNN(2).fit(spline_db)
    with pytest.raises(ValueError, match=r"'spline' family \(spline.npz: .*, spline family\).*'quintic' family"):
        OnlinePlanner(spline_knn, planner=planner)
    with pytest.raises(ValueError, match=r"'spline' family .* 'quintic' family"):
        OnlinePlanner(spline_knn, planner=planner, strict=False)  # not a question of the objective
    pb = Problem.make(Q0[1], QC[1])
    res = OnlinePlanner(spline_knn, planner=spline_planner).plan(pb)
    assert res.feasible and res.path == "refine" and res.family == "spline4"
    quintic_knn = CMkNN(3).fit(dbm.load(DEFAULT_DB))
    res = OnlinePlanner(quintic_knn, planner=spline_planner).plan(pb)  # a quintic C, adopted
    assert res.feasible and res.path == "refine" and res.family == "spline4"
    assert OnlinePlanner(quintic_knn, planner=planner).plan(pb).feasible


def test_neural_outputs_follow_the_family(spline_db, spline_planner, planner):
    rng = np.random.default_rng(0)
    w = [(rng.normal(size=(6, 8)), rng.normal(size=8)), (0.01 * rng.normal(size=(8, 16)), np.zeros(16))]
    kw = {"x_mean": np.zeros(6), "x_std": np.ones(6), "y_std": np.ones(16)}
    y_mean = np.r_[spline_db.params[0, 0, :-1], 0.9]
    nn = NeuralPredictor(weights=w, y_mean=y_mean, meta={"family": "spline", "beta": 0.5, "alpha": 10.0}, **kw)
    assert nn.family == "spline" and domain_of(nn).family == "spline"
    assert nn.predict(Q0[0], QC[0]).shape == (16,) and nn.predict(Q0, QC).shape == (2, 16)
    assert nn.predict(Q0[0], QC[0], t_max=0.5)[-1] == 0.5  # tf, the last, clipped to t_max
    with pytest.raises(ValueError, match=r"'spline' family .* 'quintic' family"):
        OnlinePlanner(nn, planner=planner)
    assert OnlinePlanner(nn, planner=spline_planner).domain.family == "spline"
    msg = r"^the network maps 6 features to 16 outputs; inputs 'q0,qc' need 6 features to 7 outputs$"
    with pytest.raises(ValueError, match=msg):
        NeuralPredictor(weights=w, y_mean=y_mean, **kw)  # no family: the quintic's 7
    shipped = NeuralPredictor.load(DEFAULT_MODEL)
    assert shipped.family == "quintic" and "family" not in shipped.meta
    assert shipped.predict(Q0, QC).shape == (2, 7) and domain_of(shipped).family == "quintic"


def test_train_regressor_on_a_spline_database(tmp_path, spline_planner):
    from training.train_regressor import RegressorConfig, train

    path = tmp_path / "s.npz"
    grid.build(path, 4, 3, seed=5, workers=1, progress=False, family="spline")
    nn, _ = train(
        RegressorConfig(path, tmp_path / "s.safetensors", epochs=20, hidden=(8,), patience=20, batch=4, progress=False)
    )
    back = NeuralPredictor.load(tmp_path / "s.safetensors")
    assert nn.meta["family"] == back.family == "spline" and back.weights[-1][0].shape == (8, 16)
    np.testing.assert_array_equal(back.predict(Q0, QC), nn.predict(Q0, QC))
    assert OnlinePlanner(back, planner=spline_planner).plan(Problem.make(Q0[0], QC[0])).feasible


def test_build_db_family_option(tmp_path, capsys):
    out = tmp_path / "c.npz"
    assert main(["build-db", "--n0", "2", "--nc", "1", "--out", str(out), "--workers", "1", "--family", "spline"]) == 0
    assert "2 x 1 entries of the spline family" in capsys.readouterr().out
    assert dbm.load(out).params.shape == (2, 1, 16)
    with pytest.raises(SystemExit):
        main(["build-db", "--out", str(out), "--family", "cubic"])
