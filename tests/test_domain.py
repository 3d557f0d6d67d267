"""A predictor knows what it was built for, and refuses another objective."""

from __future__ import annotations

import numpy as np
import pytest

from planners.predictors.min_jerk import MinJerkPredictor
from planners.database import load
from planners.domain import Domain, domain_of
from planners.predictors.neural import DEFAULT_MODEL, REPLAN_MODEL, NeuralPredictor
from planners.online import DEFAULT_DB, OnlinePlanner
from planners.problem import Problem
from planners.predictors.regression import CMLWR, CMkNN

Q0, QC = [-0.3, -0.2, -1.7], [0.3, 0.2, -1.0]


@pytest.fixture(scope="module")
def db20():
    return load(DEFAULT_DB.with_name("db_20x5.npz"))


def test_regression_domain_is_the_database_metadata(db20):
    dom = domain_of(CMkNN(2).fit(db20))
    assert dom == Domain(source="db_20x5.npz", beta=0.5, alpha=10.0, t_max=2.0, moving=False)
    assert domain_of(CMLWR(0.5).fit(db20)) == dom
    assert dom.describe() == "db_20x5.npz: beta 0.5, alpha 10, t_max 2 s, at rest"


def test_neural_domains_from_checkpoint_metadata():
    grid = domain_of(NeuralPredictor.load(DEFAULT_MODEL))
    replan = domain_of(NeuralPredictor.load(REPLAN_MODEL))
    assert (grid.beta, grid.alpha, grid.t_max, grid.moving) == (0.5, 10.0, 2.0, False)
    assert (replan.beta, replan.alpha, replan.t_max, replan.moving) == (0.5, 10.0, None, True)
    assert grid.source == "db_100x25.npz" and replan.source == "db_replan.npz"


def test_no_database_no_domain():
    assert domain_of(MinJerkPredictor()) is None


def test_checkpoint_without_objective_is_refused():
    nn = NeuralPredictor.load(DEFAULT_MODEL)
    nn.meta.pop("beta")
    with pytest.raises(ValueError, match="does not record beta"):
        domain_of(nn)


def test_check_names_value_and_allowed_setting(db20):
    dom = domain_of(CMkNN(2).fit(db20))
    dom.check(Problem.make(Q0, QC, beta=0.5))  # inside: no error
    with pytest.raises(ValueError, match=r"beta = 0\.3 is outside .*allowed beta: 0\.5"):
        dom.check(Problem.make(Q0, QC, beta=0.3))
    with pytest.raises(ValueError, match=r"alpha = 5\.0 is outside .*allowed alpha: 10\.0"):
        dom.check(Problem.make(Q0, QC, beta=0.5, alpha=5.0))
    # 1e-12 away is the same setting (JSON round trips), 1e-6 is not
    dom.check(Problem.make(Q0, QC, beta=0.5 + 1e-12))
    with pytest.raises(ValueError):
        dom.check(Problem.make(Q0, QC, beta=0.5 + 1e-6))


def test_outside_lists_each_input_the_database_never_held(db20):
    dom = domain_of(CMkNN(2).fit(db20))
    assert dom.outside(Problem.make(Q0, QC, beta=0.5)) == []
    assert dom.outside(Problem.make(Q0, QC, beta=0.5, t_max=1.0)) == ["t_max"]
    moving = Problem.make(Q0, QC, beta=0.5, qd0=[0.1, 0.0, 0.0])
    assert dom.outside(moving) == ["qd0"]
    assert dom.outside(moving.replace(beta=0.2, t_max=1.5)) == ["beta", "t_max", "qd0"]
    replan = domain_of(NeuralPredictor.load(REPLAN_MODEL))
    assert replan.outside(moving.replace(t_max=0.7)) == []


def test_online_planner_refuses_another_beta_unless_told(planner, db20):
    strict = OnlinePlanner(CMkNN(2).fit(db20), planner=planner)
    pb = Problem.make(Q0, QC, beta=0.3)
    with pytest.raises(ValueError, match=r"beta = 0\.3 is outside"):
        strict.plan(pb)
    loose = OnlinePlanner(CMkNN(2).fit(db20), planner=planner, strict=False)
    res = loose.plan(pb)
    assert res.feasible and res.problem.beta == 0.3
    assert strict.plan(pb.replace(beta=0.5)).feasible


def test_reference_policy_refuses_an_env_of_another_objective():
    import gymnasium as gym

    import hfm_env  # noqa: F401
    from planners.reference import ReferencePolicy

    env = gym.make("hfm_env/HFM-v0", beta=0.3)
    with pytest.raises(ValueError, match=r"beta = 0\.3 is outside .*db_100x25\.npz"):
        ReferencePolicy.for_env(env)
    env.close()


def test_plan_cli_refuses_another_beta(capsys):
    from training.cli import main

    assert main(["plan", "--method", "knn", "--beta", "0.3", "--q0", "-0.3,-0.2,-1.7", "--qc", "0.3,0.2,-1.0"]) == 2
    assert "beta = 0.3 is outside what the predictor was built for" in capsys.readouterr().err


def test_fixed_beta_draw_keeps_the_rest_of_the_draw():
    from training.requests import random_problems

    free = random_problems(6, 77, moving=0.5)
    fixed = random_problems(6, 77, moving=0.5, beta=0.5, alpha=10.0)
    assert [p.beta for p in fixed] == [0.5] * 6
    for a, b in zip(free, fixed, strict=True):
        np.testing.assert_array_equal(a.q0, b.q0)
        np.testing.assert_array_equal(a.qc, b.qc)
        np.testing.assert_array_equal(a.qd0, b.qd0)
    assert len({p.beta for p in free}) == 6
