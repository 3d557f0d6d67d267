"""Peer trajectory generators (training/bench/peers.py): Ruckig, verified Ruckig, TOPP-RA, lower bound."""

from __future__ import annotations

import numpy as np
import pytest
import ruckig

from hfm_env.workspace import sample_initial_configurations, sample_objective_configurations
from planners.optimal import default_planner
from planners.problem import Problem
from training.bench import peers

JERK = 1000.0  # rad/s^3


def _requests() -> list[Problem]:
    """Three seeded SE -> SC requests at beta = 1, the last one moving (0.3 qd_max)."""
    q0, qc = sample_initial_configurations(3, seed=7), sample_objective_configurations(3, seed=8)
    out = [Problem.make(a, b, beta=1.0) for a, b in zip(q0, qc, strict=True)]
    out[-1] = out[-1].replace(qd0=0.3 * out[-1].params.qd_max * np.array([1.0, -1.0, 0.5]))
    return out


REQUESTS = _requests()


@pytest.fixture(scope="module")
def planner():
    return default_planner()


def _ruckig_reference(pb: Problem, scale: float) -> ruckig.Trajectory:
    prm = pb.params
    inp = ruckig.InputParameter(3)
    inp.current_position, inp.current_velocity, inp.current_acceleration = list(pb.q0), list(pb.qd0), [0.0] * 3
    inp.target_position, inp.target_velocity, inp.target_acceleration = list(pb.qc), [0.0] * 3, [0.0] * 3
    inp.max_velocity, inp.max_acceleration = list(scale * prm.qd_max), list(scale * prm.qdd_max)
    inp.max_jerk = [scale * JERK] * 3
    out = ruckig.Trajectory(3)
    assert ruckig.Ruckig(3).calculate(inp, out) in (ruckig.Result.Working, ruckig.Result.Finished)
    return out


# a moving start under a small scale exceeds the scaled speed limit: Ruckig's brake pre-profile
@pytest.mark.parametrize(("i", "scale"), [(0, 1.0), (1, 1.0), (2, 1.0), (2, 0.2)])
def test_ruckig_polynomial_equals_at_time(i, scale):
    pb = REQUESTS[i]
    traj = peers.ruckig_trajectory(pb, JERK, scale)
    ref = _ruckig_reference(pb, scale)
    assert traj is not None and traj.coeffs.shape[-1] == 4
    assert traj.tf == pytest.approx(ref.duration, abs=1e-12)
    ts = np.random.default_rng(i).uniform(0.0, traj.tf, 200)
    ts[:2] = 0.0, traj.tf
    want = np.array([ref.at_time(float(t)) for t in ts])  # (200, 3: p v a, 3 joints)
    got = np.stack(traj.state(ts), axis=1)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
    if scale < 1.0:
        assert any(p.brake.duration > 0 for p in ref.profiles[0])


@pytest.mark.parametrize("i", range(3))
def test_ruckig_boundary_conditions(i):
    pb = REQUESTS[i]
    traj = peers.ruckig_trajectory(pb, JERK)
    q, qd, qdd = traj.state(np.array([0.0, traj.tf]))
    np.testing.assert_allclose(q, [pb.q0, pb.qc], atol=1e-9)
    np.testing.assert_allclose(qd, [pb.qd0, np.zeros(3)], atol=1e-9)
    np.testing.assert_allclose(qdd, np.zeros((2, 3)), atol=1e-9)


@pytest.mark.parametrize("i", range(3))
def test_ruckig_scaled_is_verified_and_above_the_bound(planner, i):
    pb = REQUESTS[i]
    traj, scale, ver = peers.ruckig_scaled(pb, planner, JERK)
    assert traj is not None and 0 < scale <= 1.0
    assert ver.feasible and planner.verifier.check(traj, pb).feasible
    assert traj.tf >= peers.lower_bound(pb, pb.params)


def test_ruckig_scaled_slows_down_a_tip_speed_violation(planner):
    """A request whose unscaled Ruckig motion exceeds the tip speed: the verified one is slower."""
    q0, qc = sample_initial_configurations(200, seed=0)[24], sample_objective_configurations(200, seed=1)[24]
    pb = Problem.make(q0, qc, beta=1.0)
    raw = peers.ruckig_trajectory(pb, JERK)
    assert "v_ee" in planner.verifier.check(raw, pb).failed()
    traj, scale, ver = peers.ruckig_scaled(pb, planner, JERK, tol=1e-3)
    assert ver.feasible and planner.verifier.check(traj, pb).feasible
    assert 0.5 < scale < 1.0 and traj.tf > raw.tf >= peers.lower_bound(pb)
    assert not planner.verifier.check(peers.ruckig_trajectory(pb, JERK, min(scale + 2e-3, 1.0)), pb).feasible


def test_hermite_quintic_reproduces_a_quintic():
    rng = np.random.default_rng(3)
    c = rng.normal(size=(2, 6))
    ts = np.array([0.0, 0.3, 0.35, 1.0])
    basis = [np.polynomial.polynomial.polyval(ts, np.polynomial.polynomial.polyder(c.T, o)).T for o in range(3)]
    traj = peers.hermite_quintic(ts, *basis)
    t = np.linspace(0, 1, 57)
    for o in range(3):
        want = np.polynomial.polynomial.polyval(t, np.polynomial.polynomial.polyder(c.T, o)).T
        np.testing.assert_allclose(traj.evaluate(t, o), want, atol=1e-9)


def test_toppra_straight_row(planner):
    pb = REQUESTS[0]
    info: dict = {}
    traj = peers.toppra_trajectory(pb, peers.straight_path(pb.q0, pb.qc), n_grid=100, report=info)
    assert traj is not None and traj.coeffs.shape[-1] == 6
    assert traj.tf >= peers.lower_bound(pb)
    assert traj.tf == pytest.approx(info["toppra_tf"], abs=1e-12)
    assert info["dev_q"] < 1e-9 and info["dev_qd"] < 1e-9 and info["dev_qdd"] < 1e-6  # exact on a segment
    ver = planner.verifier.check(traj, pb)
    assert ver.boundary_error < 1e-9 and ver.feasible, ver.violations
    # the joint path is the segment
    q = traj.evaluate(np.linspace(0, traj.tf, 50))
    s = (q - pb.q0) @ (pb.qc - pb.q0) / np.sum((pb.qc - pb.q0) ** 2)
    np.testing.assert_allclose(q, pb.q0 + s[:, None] * (pb.qc - pb.q0), atol=1e-9)


def test_toppra_along_the_quintic_optimum_is_not_slower(planner):
    pb = REQUESTS[1]
    res = planner.solve(pb)
    assert res.feasible
    traj = peers.toppra_trajectory(pb, res.trajectory, n_grid=100)
    assert traj is not None
    assert peers.lower_bound(pb) <= traj.tf <= res.tf
    assert planner.verifier.check(traj, pb).boundary_error < 1e-9


def test_toppra_refuses_a_moving_start():
    pb = REQUESTS[2]
    assert peers.toppra_trajectory(pb, peers.straight_path(pb.q0, pb.qc)) is None


def test_every_peer_is_above_the_lower_bound(planner):
    for pb in REQUESTS:
        lb = peers.lower_bound(pb, pb.params)
        assert 0 < lb <= planner.solve(pb).tf
        for scale in (1.0, 0.5):
            assert peers.ruckig_trajectory(pb, JERK, scale).tf >= lb
        assert peers.ruckig_trajectory(pb, 1e6).tf >= lb  # nearly unbounded jerk: still bang-bang at best


def test_bench_time_prints_every_row(capsys):
    from training.cli import main

    assert main(["bench", "time", "--inputs", "2", "--toppra-inputs", "1"]) == 0
    out = capsys.readouterr().out
    for row in ("quintic, global", "spline, global", "spline, warm full refine", "Ruckig", "TOPP-RA, straight"):
        assert f"| {row}" in out
    assert "spline worse on 0" in out  # F at beta 0.5: never worse than the quintic


def test_bench_compare_peer_rows(planner):
    """Every peer row of ``hfm bench compare`` runs, through the verifier, on the same requests."""
    from planners.optimal import OptimalPlanner
    from training.bench import peer_rows

    spline = OptimalPlanner(config=planner.config.replace(family="spline"))
    pbs = [pb.replace(beta=0.5) for pb in REQUESTS]
    fa = np.array([planner.solve(pb).cost for pb in pbs])
    rows = {r["method"]: r for r in peer_rows.score("set", pbs, fa, planner, spline, toppra_inputs=5)}
    assert set(rows) == set(peer_rows.METHODS)
    for name in (peer_rows.QUINTIC, peer_rows.SPLINE, peer_rows.RUCKIG, peer_rows.RUCKIG_SCALED):
        assert rows[name]["n"] == len(pbs)  # Ruckig handles the moving start
    for name in (peer_rows.TOPPRA_STRAIGHT, peer_rows.TOPPRA_QUINTIC):
        assert rows[name]["n"] == 2  # rest to rest only: the moving request is left out
    assert all(rows[peer_rows.RUCKIG_SCALED]["verified"])
    # the same request gives the same answer: the quintic's own F against Fa is exactly 0
    assert rows[peer_rows.QUINTIC]["rel_f"] == [0.0] * len(pbs)
    assert max(rows[peer_rows.SPLINE]["rel_f"]) <= 1e-9  # the spline contains the quintic
    lbs = [peers.lower_bound(pb.replace(beta=1.0)) for pb in pbs]
    for r in rows.values():
        assert len(r["ratio"]) == sum(r["verified"])
        assert min(r["ratio"]) >= 1.0 - 1e-9 and len(r["ms"]) == r["n"]
    assert min(lbs) > 0
    text = peer_rows.markdown(list(rows.values()), 5)
    for name in peer_rows.METHODS:
        assert f"| set | {name} |" in text


def test_bench_reach_bounds_are_ordered(capsys):
    """Nothing beats the bang-bang bound, and the spline (which contains the quintic) fits at least as often."""
    from training.bench.reach import ReachConfig, bench_reach

    out = bench_reach(ReachConfig(episodes=3, seed=600000, difficulties=(3,)))
    text = capsys.readouterr().out
    assert "| bang-bang time" in text and "| spline, verified time-optimal" in text
    bb, q, s = (out[(3, r)] for r in ("bang-bang", "quintic", "spline"))
    assert bb["ok"] >= s["ok"] >= q["ok"]
    assert bb["slack"] >= s["slack"] - 1e-9 and s["slack"] >= q["slack"] - 1e-9
