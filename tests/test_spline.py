"""The quintic B-spline family: it contains the quintic, the verifier checks every piece, and the
planner's spline optimum is never worse than the quintic optimum."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hfm_env.trajectory import QUINTIC, PolynomialTrajectory, QuinticSpline, make_family
from hfm_env.workspace import sample_initial_configurations, sample_objective_configurations
from planners.problem import PlannerConfig, Problem
from planners.verify import Verifier


@pytest.fixture(scope="module")
def spline_planner():
    from planners.optimal import OptimalPlanner

    return OptimalPlanner(config=PlannerConfig(family="spline"))


@pytest.mark.parametrize("segments", [1, 2, 4, 7])
def test_the_spline_reproduces_a_quintic_exactly(segments):
    rng = np.random.default_rng(segments)
    fam = QuinticSpline(3, segments)
    for _ in range(20):
        q0, qd0, qc = rng.normal(0.0, 1.0, (3, 3))
        zq = QUINTIC.guesses(q0, qd0, qc, [rng.uniform(0.3, 2.5)])[1]
        zq[:-1] += rng.normal(0.0, 0.5, 6)
        quintic = QUINTIC.trajectory(zq, q0, qd0, qc)
        spline = fam.trajectory(fam.from_quintic(zq, q0, qd0, qc), q0, qd0, qc)
        t = np.linspace(0.0, quintic.tf, 301)
        for order in range(3):
            np.testing.assert_allclose(spline.evaluate(t, order), quintic.evaluate(t, order), atol=1e-11)
        assert len(spline.breaks) == segments + 1 and spline.tf == pytest.approx(quintic.tf, abs=1e-15)
    assert QuinticSpline(3, 1).n_vars == QUINTIC.n_vars  # K = 1 is the quintic itself


def test_boundary_conditions_and_c4_continuity_of_a_random_spline():
    rng = np.random.default_rng(3)
    fam = QuinticSpline(3, 4)
    q0, qd0, qc = rng.normal(0.0, 1.0, (3, 3))
    tr = fam.trajectory(np.r_[rng.normal(0.0, 1.0, 15), 1.7], q0, qd0, qc)
    np.testing.assert_allclose(tr.evaluate(0.0), q0, atol=1e-14)
    np.testing.assert_allclose(tr.evaluate(0.0, 1), qd0, atol=1e-13)
    np.testing.assert_allclose(tr.evaluate(tr.tf), qc, atol=1e-13)
    np.testing.assert_allclose(tr.evaluate(tr.tf, 1), 0.0, atol=1e-12)
    for b in tr.breaks[1:-1]:  # the pieces meet with equal derivatives up to the fourth
        k = int(np.searchsorted(tr.breaks, b)) - 1
        left = tr.coeffs[k]  # evaluate the left piece at its end, the right one at its start
        dt = b - tr.breaks[k]
        for order in range(5):
            lc = tr.derivative_coeffs(order)[k]
            value_left = lc @ (dt ** np.arange(lc.shape[-1]))
            value_right = tr.derivative_coeffs(order)[k + 1][:, 0]
            np.testing.assert_allclose(value_left, value_right, rtol=1e-9, atol=1e-9 * 10**order)
        assert left.shape == (3, 6)


def test_symbolic_and_numeric_evaluations_agree():
    import casadi as ca

    fam = QuinticSpline(3, 4)
    rng = np.random.default_rng(4)
    q0, qd0, qc = rng.normal(0.0, 1.0, (3, 3))
    z = np.r_[rng.normal(0.0, 1.0, 15), 1.3]
    tr = fam.trajectory(z, q0, qd0, qc)
    sz, sq0, sqd0, sqc, ss = (ca.SX.sym(n, k) for n, k in (("z", 16), ("q0", 3), ("qd0", 3), ("qc", 3), ("s", 1)))
    f = ca.Function("f", [sz, sq0, sqd0, sqc, ss], list(fam.symbolic(sz, sq0, sqd0, sqc, ss)))
    for s in (0.0, 0.1, 0.25, 0.4, 0.5, 0.9, 1.0):
        numeric_s = [np.asarray(x).ravel() for x in f(z, q0, qd0, qc, s)]
        const_s = fam.symbolic(ca.DM(z), ca.DM(q0), ca.DM(qd0), ca.DM(qc), s)
        for order in range(3):
            expect = tr.evaluate(s * tr.tf, order)
            np.testing.assert_allclose(numeric_s[order], expect, atol=1e-11)
            np.testing.assert_allclose(np.asarray(const_s[order]).ravel(), expect, atol=1e-11)


def _speed_limited(tr: PolynomialTrajectory, limit: np.ndarray, grid: np.ndarray) -> PolynomialTrajectory:
    """``tr`` run slower, so that its peak joint speed lies halfway between its peak on ``grid`` and
    its true (dense) peak, relative to ``limit``: a violation only a continuous check sees."""
    dense = np.linspace(0.0, tr.tf, 200_001)
    ratio_dense = (np.abs(tr.evaluate(dense, 1)) / limit).max()
    ratio_grid = (np.abs(tr.evaluate(grid * tr.tf, 1)) / limit).max()
    assert ratio_dense > ratio_grid
    k = 2.0 / (ratio_dense + ratio_grid)  # speeds scale by 1 / stretch
    stretch = 1.0 / k
    coeffs = tr.coeffs / stretch ** np.arange(tr.coeffs.shape[-1])
    return PolynomialTrajectory(breaks=tr.breaks * stretch, coeffs=coeffs)


def test_the_verifier_catches_a_speed_violation_between_grid_points_inside_a_segment(params):
    fam = QuinticSpline(3, 4)
    q0 = np.array([-0.3, -0.2, -1.7])
    qc = np.array([0.3, 0.2, -1.0])
    z = np.r_[np.linspace(q0, qc, 7)[1:6].T.ravel() + 0.08 * np.sin(np.arange(15)), 1.0]
    tr = fam.trajectory(z, q0, np.zeros(3), qc)
    grid = np.linspace(0.0, 1.0, PlannerConfig().n_grid)  # the NLP's nodes
    slow = _speed_limited(tr, params.qd_max, grid)
    on_grid = (np.abs(slow.evaluate(grid * slow.tf, 1)) / params.qd_max).max()
    assert on_grid < 1.0  # every node within the limit ...
    pb = Problem.make(q0, qc, t_max=10.0, params=params)
    ver = Verifier(params).check(slow, pb)
    dense = np.abs(slow.evaluate(np.linspace(0.0, slow.tf, 400_001), 1)) - params.qd_max
    assert ver.violations["qd"] > 0 and not ver.feasible  # ... and the continuous check finds the peak
    assert ver.violations["qd"] == pytest.approx(dense.max(), abs=1e-7)
    peak = np.linspace(0.0, slow.tf, 400_001)[np.unravel_index(dense.argmax(), dense.shape)[0]]
    assert np.min(np.abs(peak - grid * slow.tf)) > 1e-3  # the peak lies between nodes
    assert np.min(np.abs(peak - slow.breaks)) > 1e-3  # inside a segment


def test_the_verifier_catches_a_speed_violation_at_a_break(params):
    """A symmetric rest-to-rest spline peaks in speed at s = 1/2, a break of the 4 pieces."""
    fam = QuinticSpline(3, 4)
    q0, qc = np.array([-0.3, -0.2, -1.7]), np.array([0.3, 0.2, -1.0])
    mid, d = (q0 + qc) / 2, qc - q0
    free = [q0 + 0.02 * d, mid - 0.3 * d, mid, mid + 0.3 * d, qc - 0.02 * d]
    tr = fam.trajectory(np.r_[np.array(free).T.ravel(), 0.5], q0, np.zeros(3), qc)
    speed_at_break = np.abs(tr.evaluate(tr.breaks[2], 1))
    dense = np.abs(tr.evaluate(np.linspace(0.0, tr.tf, 200_001), 1))
    np.testing.assert_allclose(dense.max(axis=0), speed_at_break, rtol=1e-9)  # the peak is at the break
    pb = Problem.make(q0, qc, t_max=10.0, params=params)
    ver = Verifier(params).check(tr, pb)
    assert ver.violations["qd"] == pytest.approx(float((speed_at_break - params.qd_max).max()), abs=1e-9)
    assert ver.violations["qd"] > 0 and not ver.feasible


def test_make_family_names_and_errors():
    assert make_family("quintic").name == "quintic" and make_family("spline").name.startswith("spline")
    with pytest.raises(ValueError, match=r"family must be one of \['quintic', 'spline'\]; got 'bspline'"):
        make_family("bspline")
    with pytest.raises(ValueError, match="family must be one of"):
        PlannerConfig(family="cubic")
    with pytest.raises(ValueError, match="segments must be an integer"):
        QuinticSpline(3, 0)


def _pairs(n: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    q0 = sample_initial_configurations(n, seed)
    qc = sample_objective_configurations(n, seed + 1)
    return list(zip(q0, qc, strict=True))


def test_the_spline_optimum_is_never_worse_than_the_quintic_optimum(spline_planner):
    from planners.optimal import default_planner

    quintic = default_planner()
    for beta in (0.5, 1.0):
        for q0, qc in _pairs(3, 77):
            pb = Problem.make(q0, qc, beta=beta, t_max=3.0)
            rq, rs = quintic.solve(pb), spline_planner.solve(pb)
            assert rq.feasible and rs.feasible and rs.family == "spline4"
            assert rs.cost <= rq.cost * (1 + 1e-9)
            if beta == 1.0:
                assert rs.tf <= rq.tf * (1 + 1e-9)


def test_json_pieces_evaluated_independently_match_the_trajectory(spline_planner, capsys):
    from training.cli import main

    assert main(["solve", "--q0", "-0.3,-0.2,-1.7", "--qc", "1.3,0.5,-0.9", "--family", "spline", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["family"] == "spline4" and out["coeffs"] is None
    breaks, pieces = np.array(out["breaks"]), np.array(out["pieces"])
    assert pieces.shape == (len(breaks) - 1, 3, 6) and breaks[0] == 0.0 and breaks[-1] == pytest.approx(out["tf"])
    pb = Problem.make([-0.3, -0.2, -1.7], [1.3, 0.5, -0.9])
    traj = spline_planner.solve(pb).trajectory
    for t in np.linspace(0.0, out["tf"], 97):  # a plain loop over the JSON fields alone
        k = min(int(np.searchsorted(breaks, t, side="right")) - 1, len(pieces) - 1)
        q = [sum(pieces[k][j][i] * (t - breaks[k]) ** i for i in range(6)) for j in range(3)]
        np.testing.assert_allclose(q, traj.evaluate(t), atol=1e-12)
    quintic = json.loads(json.dumps(default_json()))
    assert quintic["family"] == "quintic" and quintic["pieces"][0] == quintic["coeffs"]


def default_json() -> dict:
    from planners.optimal import default_planner

    return default_planner().solve(Problem.make([-0.3, -0.2, -1.7], [1.3, 0.5, -0.9])).to_json()


def test_a_quintic_prediction_is_refined_as_the_same_spline_motion(spline_planner):
    from planners.evaluate import refine_prediction
    from planners.optimal import default_planner

    pb = Problem.make([-0.3, -0.2, -1.7], [0.3, 0.2, -1.0])
    c = default_planner().solve(pb).params  # a quintic C, as a predictor gives
    as_is = refine_prediction(spline_planner, pb, c, "none")
    assert as_is.feasible and as_is.family == "spline4"
    t = np.linspace(0.0, as_is.tf, 50)
    quintic = QUINTIC.trajectory(QUINTIC.from_params(c), pb.q0, pb.qd0, pb.qc)
    np.testing.assert_allclose(as_is.trajectory.evaluate(t), quintic.evaluate(t), atol=1e-11)
    full = refine_prediction(spline_planner, pb, c, "full")
    assert full.feasible and full.cost <= as_is.cost + 1e-9


def test_the_quintic_shadow_of_an_adopted_quintic_is_that_quintic():
    fam = make_family("spline")
    rng = np.random.default_rng(5)
    for _ in range(20):
        q0, qc, qd0 = rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3), rng.uniform(-0.5, 0.5, 3)
        c = np.r_[rng.uniform(-5, 5, 6), rng.uniform(0.2, 2.5)]
        shadow = fam.quintic_shadow(fam.from_params(fam.adopt(c, q0, qd0, qc)), q0, qd0, qc)
        np.testing.assert_allclose(shadow, c, rtol=1e-9, atol=1e-9)


# a re-planning request (HFM-v0, difficulty 2) on which the spline's own SQP, warm-started from the
# predictor's quintic exactly represented, diverges (tf and q far off) while the quintic's converges
DIVERGING = {
    "q0": [0.594473659992218, -0.2882142961025238, -1.3365519046783447],
    "qd0": [-0.45417508482933044, 0.02941828779876232, 0.42495566606521606],
    "qc": [0.582714319229126, -0.30955222249031067, -1.2306647300720215],
    "t_max": 1.040000009536743,
    "guess": [-1.0865255862, 2.2635350278, 1.1531976885, -2.5351044206, -0.0921133537, 0.5809433213, 0.9319387158],
}


def test_a_diverging_spline_refinement_falls_back_on_the_quintic_refinement():
    from planners.optimal import OptimalPlanner

    d = DIVERGING
    pb = Problem.make(d["q0"], d["qc"], qd0=d["qd0"], t_max=d["t_max"], beta=0.5, keep_out=True)
    spline = OptimalPlanner(config=PlannerConfig(max_iter=20, tf_min=0.1, family="spline"))
    quintic = OptimalPlanner(config=PlannerConfig(max_iter=20, tf_min=0.1))
    guess = spline.family.adopt(np.array(d["guess"]), pb.q0, pb.qd0, pb.qc)
    own = spline.nlp.solve(pb, spline.family.from_params(guess), objective=True)
    assert not spline.verify(pb, own.z).feasible  # the spline's own SQP alone fails here
    res = spline.refine(pb, guess, mode="full")
    rq = quintic.refine(pb, np.array(d["guess"]), mode="full")
    assert res.feasible and rq.feasible and "the quintic's refine (full)" in res.method
    assert Verifier().check(res.trajectory, pb).feasible  # verified in continuous time, independently
    assert res.cost == pytest.approx(rq.cost, rel=1e-9)  # the same motion as the quintic's result
    t = np.linspace(0.0, rq.tf, 101)
    np.testing.assert_allclose(res.trajectory.evaluate(t), rq.trajectory.evaluate(t), atol=1e-9)


def test_refine_as_quintic_is_the_quintics_refinement_in_spline_parameters():
    from planners.optimal import OptimalPlanner

    d = DIVERGING
    pb = Problem.make(d["q0"], d["qc"], qd0=d["qd0"], t_max=0.3, beta=0.0, keep_out=True)  # a settle request
    spline = OptimalPlanner(config=PlannerConfig(max_iter=20, tf_min=0.1, family="spline"))
    quintic = OptimalPlanner(config=PlannerConfig(max_iter=20, tf_min=0.1))
    c = np.array(d["guess"])
    c[-1] = 0.3
    res = spline.refine_as_quintic(pb, spline.family.adopt(c, pb.q0, pb.qd0, pb.qc), mode="full")
    rq = quintic.refine(pb, c, mode="full")
    assert res.feasible and rq.feasible and res.params.shape == (16,)
    t = np.linspace(0.0, rq.tf, 51)
    np.testing.assert_allclose(res.trajectory.evaluate(t), rq.trajectory.evaluate(t), atol=1e-9)
    same = quintic.refine_as_quintic(pb, c, mode="full")  # the quintic itself: its refinement
    np.testing.assert_array_equal(same.params, rq.params)
    with pytest.raises(ValueError, match="guess must be 16 finite numbers"):
        spline.refine_as_quintic(pb, c)
