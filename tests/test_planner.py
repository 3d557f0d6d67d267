"""The planner: verified global optima, Table 5 trends, refinement, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from planners.optimal import OptimalPlanner, Status
from planners.problem import Problem
from training.experiments.table5 import PAPER, table5
from training.requests import random_problems


def test_optima_are_verified_and_no_worse_than_random_starts(planner):
    problems = random_problems(50, seed=123)
    rng = np.random.default_rng(99)
    feasible = 0
    for pb in problems:
        res = planner.solve(pb)
        if not res.feasible:
            assert res.status is Status.INFEASIBLE and res.reason
            continue
        feasible += 1
        assert res.status is Status.OPTIMAL
        assert planner.verify(pb, res.z).feasible
        d = pb.qc - pb.q0
        best_random = np.inf
        for _ in range(20):
            z0 = np.empty(7)
            z0[-1] = rng.uniform(0.5, pb.t_max)
            z0[0:-1:2] = rng.normal(0.0, 3.0, 3) * d
            z0[1:-1:2] = rng.normal(0.0, 3.0, 3) * d
            raw = planner.nlp.solve(pb, z0)
            if raw.success:
                ver = planner.verify(pb, raw.z)
                if ver.feasible:
                    best_random = min(best_random, pb.beta * pb.alpha * raw.z[-1] + (1 - pb.beta) * ver.power)
        assert res.cost <= best_random * (1 + 1e-6) + 1e-9
    assert feasible >= 45


def test_table5_trend(planner):
    rows = table5(planner)
    assert [r.beta for r in rows] == sorted(PAPER)
    tf = np.array([r.result.tf for r in rows])
    power = np.array([r.result.power for r in rows])
    assert all(r.result.feasible for r in rows)
    assert np.all(np.diff(tf) <= 1e-6), tf  # motion time non-increasing in beta
    assert np.all(np.diff(power) >= -1e-6), power  # power non-decreasing in beta
    assert tf[0] == pytest.approx(2.0)  # the t_max bound at beta = 0, as in the paper
    # calibrated: the P column within 2 % where the paper's optimum is unambiguous (beta < 1)
    for r in rows[:-1]:
        assert r.result.power == pytest.approx(r.p_paper, rel=0.02), r.beta


def test_beta_one_tie_break_gives_least_power(planner):
    pb = Problem.make([-0.3, -0.2, -1.7], [1.3, 0.5, -0.9], beta=1.0)
    res = planner.solve(pb)
    assert res.feasible and "tie-break" in res.method
    # any other minimum-time start found by the NLP alone has at least this power
    compared = 0
    for z0 in planner.start_guesses(pb, 6):
        raw = planner.nlp.solve(pb, z0)
        if raw.success and abs(raw.z[-1] - res.tf) < 1e-6 * res.tf:
            ver = planner.verify(pb, raw.z)
            if ver.feasible:
                compared += 1
                assert res.power <= ver.power + 1e-6
    assert compared >= 1, "no start reached the minimum time: nothing was compared"


def test_single_start_and_moving_start(planner):
    pb = Problem.make([-0.3, -0.2, -1.7], [0.8, 0.3, -1.0], qd0=[0.5, -0.2, 0.3], beta=0.5)
    one = planner.solve(pb, starts=1)
    many = planner.solve(pb)
    assert one.feasible and many.feasible
    assert many.cost <= one.cost + 1e-9
    np.testing.assert_allclose(many.trajectory.evaluate(0.0, 1), [0.5, -0.2, 0.3], atol=1e-12)


def test_refinement_from_a_neighbour(planner):
    pb = Problem.make([-0.3, -0.2, -1.7], [1.3, 0.5, -0.9], beta=0.5)
    nb = planner.solve(pb.replace(qc=[1.25, 0.45, -0.95]))
    glob = planner.solve(pb)
    feas = planner.refine(pb, nb.params, mode="feasibility", lam_g=nb.lam_g, lam_x=nb.lam_x)
    warm = planner.refine(pb, nb.params, mode="full", lam_g=nb.lam_g, lam_x=nb.lam_x)
    assert feas.feasible and feas.status is Status.FEASIBLE
    assert warm.feasible and warm.status is Status.OPTIMAL
    assert warm.cost == pytest.approx(glob.cost, rel=1e-6)
    assert feas.cost >= glob.cost - 1e-9  # a feasible point is no better than the optimum
    cold = planner.refine(pb, nb.params, mode="full")  # multipliers are optional
    assert cold.cost == pytest.approx(glob.cost, rel=1e-6)


def test_infeasible_request_is_a_result_not_an_exception(planner):
    res = planner.solve(Problem.make([-1.5, 0.0, -1.0], [1.5, 0.0, -1.0], t_max=0.3))
    assert not res.feasible
    assert res.status is Status.INFEASIBLE
    assert "t_max" in res.reason or "violates" in res.reason
    out = res.to_json()
    assert out["feasible"] is False and out["status"].startswith("infeasible")


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"q0": [0.0, 1.0, -1.0]}, r"q0 = \[0, 1, -1\] rad is outside the allowed range"),
        ({"qc": [0.0, 0.0, 0.5]}, r"qc = .* is outside the allowed range .*\[-2.35619, 0\]"),
        ({"q0": [0.0, np.nan, -1.0]}, "q0 must be finite"),
        ({"t_max": 0.0}, r"t_max must be in \(0, inf\) s; got 0.0"),
        ({"t_max": -1.0}, "t_max must be in"),
        ({"beta": 1.5}, r"beta must be in \[0, 1\]; got 1.5"),
        ({"beta": float("inf")}, "beta must be a finite number"),
        ({"qd0": [5.0, 0.0, 0.0]}, r"qd0\[0\] = 5 rad/s is outside the allowed range \[-1.74533, 1.74533\]"),
        ({"q0": [0.0, 0.0]}, r"q0 must have shape \(3,\)"),
    ],
)
def test_bad_requests_raise(kwargs, match):
    args = {"q0": [-0.3, -0.2, -1.7], "qc": [1.3, 0.5, -0.9], **kwargs}
    with pytest.raises(ValueError, match=match):
        Problem.make(**args)


def test_bad_refinement_inputs(planner):
    pb = Problem.make([-0.3, -0.2, -1.7], [1.3, 0.5, -0.9])
    with pytest.raises(ValueError, match="mode must be one of"):
        planner.refine(pb, np.ones(7), mode="fast")
    with pytest.raises(ValueError, match="guess must be 7 finite numbers"):
        planner.refine(pb, np.ones(6))
    with pytest.raises(ValueError, match=r"guess tf = -1.0 s must be in \(0, inf\)"):
        planner.refine(pb, np.r_[np.ones(6), -1.0])
    with pytest.raises(ValueError, match="starts must be"):
        planner.solve(pb, starts=0)
    with pytest.raises(ValueError, match=r"starts must be an integer in \[1, 1000\]; got 1001"):
        planner.solve(pb, starts=1001)  # refused before any solve (1,000,000 starts ran past 120 s)
    with pytest.raises(ValueError, match=r"n_starts must be an integer in \[1, 1000\]; got 0"):
        OptimalPlanner(n_starts=0)


def test_shipped_model_is_the_calibration_fixed_point():
    """Re-running the Table 5 fit on the shipped MJCF returns the shipped values."""
    from training.experiments.calibrate import calibrate, min_time_a_s

    a_s = min_time_a_s(iters=10)
    assert 5.0 < a_s <= 5.6 + 1e-9  # the shipped a_s is the smallest reaching 1.33 s, rounded up
    fit = calibrate(armatures=np.array([2.7, 3.4, 4.1]), a_s=5.6)
    assert fit.armature == pytest.approx(3.4)
    assert fit.scale == pytest.approx(1.0, abs=0.02)
    assert fit.ratios[1] == pytest.approx(fit.target_ratios[1], rel=0.01)


def test_min_time_bound_bounds_the_fastest_verified_motion(planner, params):
    """The bang-bang bound never exceeds the minimum time the NLP finds (beta = 1), from
    rest and in motion, and equals closed-form cases."""
    from planners.problem import min_time_bound

    assert min_time_bound([0.0], [0.25], [0.0], [1.0], [1.0]) == pytest.approx(1.0)  # triangle
    assert min_time_bound([0.0], [3.0], [0.0], [1.0], [1.0]) == pytest.approx(4.0)  # with a coast
    assert min_time_bound([0.0], [0.0], [1.0], [1.0], [1.0]) == pytest.approx(1 + np.sqrt(2))  # overshoot
    rng = np.random.default_rng(11)
    from hfm_env.workspace import sample_initial_configurations, sample_objective_configurations

    q0s = sample_initial_configurations(20, 3, params)
    qcs = sample_objective_configurations(20, 4, params)
    checked = 0
    for q0, qc in zip(q0s, qcs, strict=True):
        qd0 = rng.uniform(-0.5, 0.5, 3) if checked % 2 else np.zeros(3)
        res = planner.solve(Problem.make(q0, qc, qd0=qd0, beta=1.0, t_max=3.0, params=params))
        if res.feasible:
            checked += 1
            assert min_time_bound(q0, qc, qd0, params.qd_max, params.qdd_max) <= res.tf + 1e-9
    assert checked >= 15


def test_keep_out_flag_is_validated_and_kept_by_replace(params):
    pb = Problem.make([-0.3, -0.2, -1.7], [1.3, 0.5, -0.9], keep_out=True)
    assert pb.keep_out and pb.replace(beta=1.0).keep_out and pb.as_dict()["keep_out"] is True
    with pytest.raises(ValueError, match="keep_out must be True or False"):
        Problem.make([-0.3, -0.2, -1.7], [1.3, 0.5, -0.9], keep_out="yes")


def test_stopped_warm_refinement_is_feasible_not_optimal():
    """A warm refinement at the iteration limit whose iterate passes verification is not an optimum.

    A settle request of the reference policy (beta 0, 0.3 s horizon, the button nearly at rest)
    from a minimum-jerk start: the SQP stops at its iteration limit at tf = 0.1 s, 13x the
    global optimum's cost (it was labelled optimal before).
    """
    from planners.predictors.min_jerk import MinJerkPredictor
    from planners.problem import PlannerConfig

    pl = OptimalPlanner(config=PlannerConfig(tf_min=0.1))
    pb = Problem.make(
        [-0.4587887227535248, 0.15423861145973206, -1.2467305660247803],
        [-0.45836493372917175, 0.15388064086437225, -1.2470275163650513],
        qd0=[0.009572913870215416, -0.003435242222622037, -0.002043715212494135],
        beta=0.0,
        t_max=0.3,
        keep_out=True,
    )
    c = MinJerkPredictor().predict(pb.q0, pb.qc, qd0=pb.qd0, t_max=pb.t_max)
    warm, glob = pl.refine(pb, c, mode="full"), pl.solve(pb)
    assert warm.feasible and warm.status is Status.FEASIBLE and "Maximum_Iterations_Exceeded" in warm.method
    assert glob.status is Status.OPTIMAL and warm.cost > 5 * glob.cost


def test_one_refinement_vocabulary(planner):
    """refine(mode=...) takes the project's words only ("warm", the old name of "full", is gone)."""
    from planners.problem import REFINE_MODES

    assert REFINE_MODES == ("none", "feasibility", "full")
    pb = Problem.make([-0.3, -0.2, -1.7], [1.3, 0.5, -0.9])
    guess = planner.solve(pb.replace(qc=[1.25, 0.45, -0.95])).params
    full = planner.refine(pb, guess, mode="full")
    with pytest.raises(ValueError, match=r"mode must be one of \['feasibility', 'full'\]; got 'warm'"):
        planner.refine(pb, guess, mode="warm")
    assert full.method == "refine (full)" and full.status is Status.OPTIMAL
    with pytest.raises(ValueError, match=r"mode must be one of \['feasibility', 'full'\]; got 'none'"):
        planner.refine(pb, guess, mode="none")
