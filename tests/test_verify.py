"""The verifier catches what a grid misses, and checks every constraint."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from planners.nlp import ROWS
from planners.optimal import OptimalPlanner
from planners.problem import Problem
from planners.verify import LIMIT_KEYS, Verifier


def _wavy(planner, seed: int = 0):
    """A seeded trajectory with interior extrema (some fall between the NLP's grid points)."""
    rng = np.random.default_rng(seed)
    pb = Problem.make([-0.3, -0.2, -1.7], [0.6, 0.3, -1.1], beta=0.5)
    z = planner.start_guesses(pb, 1)[0]
    z[:-1] += rng.normal(0.0, 1.0, 6)
    z[-1] = rng.uniform(1.2, 2.0)
    return pb, z


@pytest.fixture(scope="module")
def wavy(planner):
    return _wavy(planner)


def _grid_and_true_max(planner, pb, z, row):
    """Max over the NLP grid and the true (dense) max of one per-point row, in physical units."""
    prm = pb.params
    ng = planner.config.n_grid
    rows = planner.nlp.grid_values(pb, z)[:, :ng]
    tr = planner.family.trajectory(z, pb.q0, pb.qd0, pb.qc)
    t = np.linspace(0, tr.tf, 200_001)
    q, qd, qdd = tr.state(t)
    if row == "qd":
        return np.max(np.abs(rows[ROWS["qd"]]) * prm.qd_max[:, None]), np.max(np.abs(qd))
    if row == "qdd":
        return np.max(np.abs(rows[ROWS["qdd"]]) * prm.qdd_max[:, None]), np.max(np.abs(qdd))
    if row == "q":
        return np.max(rows[ROWS["q"]]), np.max(q)
    from hfm_env.dynamics import dynamics
    from hfm_env.kinematics import tip_velocity

    if row == "tau":
        tau = dynamics(prm).inverse_dynamics(q[::20], qd[::20], qdd[::20])
        return np.max(np.abs(rows[ROWS["tau"]]) * prm.tau_max[:, None]), np.max(np.abs(tau))
    v = np.linalg.norm(tip_velocity(q[::20], qd[::20], prm), axis=1)
    return np.sqrt(np.max(rows[ROWS["v2"]])) * prm.v_max_ee, np.max(v)


@pytest.mark.parametrize("key", ["q", "qd", "qdd", "tau", "v_ee"])
def test_violation_between_grid_points_is_caught(planner, key):
    for seed in range(40):  # first seeded trajectory whose maximum lies between grid points
        pb, z = _wavy(planner, seed)
        grid_max, true_max = _grid_and_true_max(planner, pb, z, key)
        if true_max > grid_max * (1 + 1e-4):
            break
    else:
        pytest.fail(f"no seeded trajectory has its {key} maximum between grid points")
    limit = 0.5 * (grid_max + true_max)  # the grid says fine, the truth violates
    prm = pb.params
    n = prm.n_joints
    changes = {
        "q": {"q_max": np.full(n, limit)},
        "qd": {"qd_max": np.full(n, limit)},
        "qdd": {"qdd_max": np.full(n, limit)},
        "tau": {"tau_max": np.full(n, limit)},
        "v_ee": {"v_max_ee": limit},
    }[key]
    tight = dataclasses.replace(prm, **changes)
    ver = Verifier(tight, planner.config)
    problem = dataclasses.replace(pb, params=tight)
    res = ver.check(planner.family.trajectory(z, pb.q0, pb.qd0, pb.qc), problem)
    assert not res.feasible
    assert key in res.failed()
    assert res.violations[key] == pytest.approx(true_max - limit, rel=0.05, abs=1e-6)


def test_end_acceleration_and_time_are_checked(planner, wavy):
    pb, z = wavy
    tr = planner.family.trajectory(z, pb.q0, pb.qd0, pb.qc)
    qdd_end = np.max(np.abs(tr.evaluate(tr.tf, 2)))
    ver = Verifier(pb.params, planner.config.replace(a_s=0.5 * qdd_end)).check(tr, pb)
    assert "qdd_end" in ver.failed()
    assert ver.violations["qdd_end"] == pytest.approx(0.5 * qdd_end, rel=1e-9)
    late = dataclasses.replace(pb, t_max=tr.tf - 0.1)
    assert "tf" in Verifier(pb.params, planner.config).check(tr, late).failed()


def test_boundary_conditions_are_checked(planner, wavy):
    pb, z = wavy
    tr = planner.family.trajectory(z, pb.q0, pb.qd0, pb.qc)
    other = dataclasses.replace(pb, qc=pb.qc + 0.01)
    res = planner.verifier.check(tr, other)
    assert not res.feasible and res.boundary_error == pytest.approx(0.01, rel=1e-6)


def test_optimal_results_pass_and_report_all_keys(planner):
    res = planner.solve(Problem.make([-0.3, -0.2, -1.7], [1.3, 0.5, -0.9], beta=0.6))
    assert res.feasible
    assert set(res.violations) == set(LIMIT_KEYS)
    assert all(v <= 1e-9 for v in res.violations.values())
    # a 20x denser independent check agrees
    assert Verifier(res.problem.params, planner.config, n_dense=20001).check(res.trajectory, res.problem).feasible


def test_verifier_rejects_too_few_points():
    with pytest.raises(ValueError, match="n_dense"):
        Verifier(n_dense=999)


def test_unverified_results_are_never_marked_feasible(planner):
    """A planner whose verifier is stricter than its NLP margin reports infeasible, not 'safe'."""
    strict = OptimalPlanner(planner.params, planner.config.replace(margin=0.0))
    strict.verifier.tol = -0.05  # demand 5 % slack below every limit: the optimum cannot have it
    res = strict.solve(Problem.make([-0.3, -0.2, -1.7], [1.3, 0.5, -0.9], beta=1.0))
    assert not res.feasible
    assert res.status.value == "infeasible"
    assert "violates" in res.reason


def test_multi_piece_trajectory_equals_the_single_piece(planner, wavy):
    """Splitting a quintic into two pieces at t1 changes nothing the verifier reports."""
    from planners.trajectory import PolynomialTrajectory

    pb, z = wavy
    tr = planner.family.trajectory(z, pb.q0, pb.qd0, pb.qc)
    t1 = 0.37 * tr.tf
    c = tr.coeffs[0]
    # re-expand the polynomial around t1: coefficients of q(t1 + s) in s
    shifted = np.array(
        [
            np.polynomial.polynomial.polyval(t1, np.polynomial.polynomial.polyder(cj, m)) / np.prod(np.arange(1, m + 1))
            for cj in c
            for m in range(6)
        ]
    ).reshape(3, 6)
    two = PolynomialTrajectory(np.array([0.0, t1, tr.tf]), np.stack([c, shifted]))
    a, b = planner.verifier.check(tr, pb), planner.verifier.check(two, pb)
    for key in a.violations:
        assert b.violations[key] == pytest.approx(a.violations[key], rel=1e-6, abs=1e-9), key
    assert b.power == pytest.approx(a.power, rel=1e-9)


def test_keep_out_plans_stay_in_se_and_the_verifier_catches_intrusions(planner, params):
    """The unconstrained optimum of some requests crosses the panel plane into SP; with
    ``keep_out`` the plan stays behind it (dense check, independent of the NLP grid), and
    the verifier refuses the unconstrained plan for a keep-out request."""
    from hfm_env.kinematics import forward_kinematics
    from hfm_env.model import SP_TOLERANCE
    from hfm_env.workspace import sample_initial_configurations, sample_objective_configurations

    panel = params.panel
    q0s = sample_initial_configurations(40, 5, params)
    qcs = sample_objective_configurations(40, 6, params)

    def intrusion(res):
        ts = np.linspace(0.0, res.tf, 2001)
        tips = forward_kinematics(res.trajectory.evaluate(ts), params)
        return float(((tips - panel.center) @ panel.normal).max())

    crossing = 0
    for q0, qc in zip(q0s, qcs, strict=True):
        free = planner.solve(Problem.make(q0, qc, params=params))
        if not free.feasible or intrusion(free) < 0.01:
            continue
        crossing += 1
        kept = planner.solve(Problem.make(q0, qc, params=params, keep_out=True))
        assert kept.feasible and intrusion(kept) <= SP_TOLERANCE
        tips = forward_kinematics(kept.trajectory.evaluate(np.linspace(0, kept.tf, 2001)), params)
        assert not panel.in_prohibited(tips).any()
        # violations are the amount beyond SP (<= 0 when out of it), as for every other limit
        assert kept.violations["sp"] <= 0.0 and "sp" not in free.violations
        check = planner.verifier.check(free.trajectory, Problem.make(q0, qc, params=params, keep_out=True))
        assert not check.feasible and check.violations["sp"] >= 0.01 - SP_TOLERANCE - 1e-9
        if crossing == 3:
            break
    assert crossing == 3
