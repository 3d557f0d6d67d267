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
    from hfm_env.trajectory import PolynomialTrajectory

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


# ---------------------------------------------------------------------------------------------
# Exact references for every number the verifier reports (mutation-testing gaps, issue 11)
# ---------------------------------------------------------------------------------------------
from hfm_env.dynamics import dynamics as _dynamics  # noqa: E402
from hfm_env.kinematics import forward_kinematics as _fk  # noqa: E402
from hfm_env.kinematics import tip_velocity as _tip_velocity  # noqa: E402
from hfm_env.trajectory import PolynomialTrajectory  # noqa: E402
from planners.verify import SP_KEY, SP_TOL, Verification, limit_scales  # noqa: E402

P = np.polynomial.polynomial


@pytest.fixture(scope="module")
def optimum(planner):
    """A verified optimum of a default request (every limit holds with the NLP's margin)."""
    res = planner.solve(Problem.make([-0.3, -0.2, -1.7], [1.3, 0.5, -0.9], beta=0.6))
    assert res.feasible
    return res


def _brute(tr, n=400_001):
    """Dense samples (t, q, qd, qdd) of every piece, evaluated with numpy's polyval (not the verifier)."""
    ts, vals = [], []
    for p in range(len(tr.breaks) - 1):
        a, b = tr.breaks[p], tr.breaks[p + 1]
        s = np.linspace(0.0, b - a, n)
        c = tr.coeffs[p]  # (J, K)
        vals.append(np.stack([[P.polyval(s, P.polyder(cj, o)) for cj in c] for o in range(3)]))
        ts.append(s + a)
    return np.concatenate(ts), np.concatenate(vals, axis=-1)  # (T,), (3 orders, J, T)


def _random_traj(seed, pieces=1, top_zero=None):
    rng = np.random.default_rng(seed)
    breaks = np.linspace(0.0, 1.0, pieces + 1) if pieces > 1 else np.array([0.0, 1.0])
    if pieces > 1:
        breaks[1:-1] = np.sort(rng.uniform(0.25, 0.75, pieces - 1))
    coeffs = rng.normal(0.0, 1.0, (pieces, 3, 6)) * np.array([0.3, 1.0, 2.0, 3.0, 4.0, 3.0])
    if top_zero is not None:
        coeffs[:, top_zero, 5] = 0.0  # a degenerate leading term: the generic root finder
    return PolynomialTrajectory(breaks, coeffs)


def _wide(params, **changes):
    """Params with every kinematic limit far away, then ``changes``."""
    big = np.full(3, 1e6)
    base = {"q_min": -big, "q_max": big, "qd_max": big, "qdd_max": big, "tau_max": big, "v_max_ee": 1e6}
    return dataclasses.replace(params, **{**base, **changes})


def _request(params, t_max=1e6, keep_out=False):
    pb = Problem.make([-0.3, -0.2, -1.7], [0.6, 0.3, -1.1])  # boundary conditions play no part here
    return dataclasses.replace(pb, t_max=t_max, keep_out=keep_out, params=params)


@pytest.mark.parametrize(
    ("seed", "pieces", "top_zero", "negate"),
    [(1, 1, None, False), (1, 1, None, True), (2, 2, None, False), (3, 3, None, True), (4, 1, 1, False)],
)
def test_kinematic_extrema_of_each_joint_and_side_equal_dense_sampling(planner, params, seed, pieces, top_zero, negate):
    """q, qd, qdd: the reported violation is exactly the worst value beyond the limit, on the
    upper and on the lower/negative side, for every joint, for one or several pieces."""
    tr = _random_traj(seed, pieces, top_zero)
    if negate:
        tr = PolynomialTrajectory(tr.breaks, -tr.coeffs)
    t, v = _brute(tr)
    vmax, vmin = v.max(axis=-1), v.min(axis=-1)
    absmax, at = np.abs(v).max(axis=-1), t[np.abs(v).argmax(axis=-1)]
    ver = Verifier(params, planner.config)
    d = 0.01
    negative_side_won = 0
    for j in range(3):
        # q: only joint j's upper bound, then only its lower bound, is d too tight
        for side in ("upper", "lower"):
            q_min, q_max = vmin[0] - 1.0, vmax[0] + 1.0
            if side == "upper":
                q_max[j] = vmax[0, j] - d
            else:
                q_min[j] = vmin[0, j] + d
            ver.params = _wide(params, q_min=q_min, q_max=q_max)
            res = ver.check(tr, _request(ver.params))
            assert res.violations["q"] == pytest.approx(d, abs=1e-7), (j, side)
            assert "q" in res.failed() and not res.feasible
        for row, key in ((1, "qd"), (2, "qdd")):
            lim = absmax[row] + 1.0
            lim[j] = absmax[row, j] - d
            ver.params = _wide(params, **{f"{key}_max": lim})
            res = ver.check(tr, _request(ver.params))
            assert res.violations[key] == pytest.approx(d, abs=1e-7), (j, key)
            assert res.worst_time[key] == pytest.approx(at[row, j], abs=1e-5), (j, key)
            negative_side_won += -vmin[row, j] > vmax[row, j]
    assert negative_side_won >= 1  # the negative side decides at least once in each case


def test_kinematic_violations_of_a_degenerate_joint(planner, params):
    """A joint that does not move (constant polynomial) and a cubic piece: exact extrema too."""
    c = np.zeros((1, 3, 4))
    c[0, 0] = [0.2, 0.0, 0.0, 0.0]  # constant
    c[0, 1] = [0.0, 1.0, -3.0, 1.5]  # a cubic with an interior extremum of q and of qd
    c[0, 2] = [-1.0, 1.0, -1.0, 0.0]  # a quadratic: a linear derivative, q max -0.75 at t = 0.5
    tr = PolynomialTrajectory(np.array([0.0, 1.5]), c)
    t, v = _brute(tr)
    ver = Verifier(_wide(params, q_max=np.array([1e6, 1e6, -0.76])), planner.config)
    assert ver.check(tr, _request(ver.params)).violations["q"] == pytest.approx(0.01, abs=1e-12)
    ver = Verifier(_wide(params, q_max=np.array([0.19, 1e6, 1e6])), planner.config)
    assert ver.check(tr, _request(ver.params)).violations["q"] == pytest.approx(0.01, abs=1e-9)
    ver.params = _wide(params, q_min=np.array([-1e6, v[0, 1].min() + 0.02, -1e6]))
    assert ver.check(tr, _request(ver.params)).violations["q"] == pytest.approx(0.02, abs=1e-9)
    ver.params = _wide(params, qd_max=np.array([1e6, np.abs(v[1, 1]).max() - 0.03, 1e6]))
    res = ver.check(tr, _request(ver.params))
    assert res.violations["qd"] == pytest.approx(0.03, abs=1e-9)
    assert res.worst_time["qd"] == pytest.approx(t[np.abs(v[1, 1]).argmax()], abs=1e-5)


def _dense_reference(tr, params, n=1001):
    """The verifier's sample grid and tau, |v|^2 and button signed distance on it, from the
    numeric dynamics and kinematics of hfm_env (independent of the verifier's casadi code)."""
    ts = np.linspace(0.0, 1.0, n) * tr.tf
    piece = np.clip(np.searchsorted(tr.breaks, ts, side="right") - 1, 0, len(tr.breaks) - 2)
    q, qd, qdd = (np.empty((n, 3)) for _ in range(3))
    for p in range(len(tr.breaks) - 1):
        m = piece == p
        s = ts[m] - tr.breaks[p]
        for j in range(3):
            c = tr.coeffs[p, j]
            q[m, j], qd[m, j], qdd[m, j] = P.polyval(s, c), P.polyval(s, P.polyder(c)), P.polyval(s, P.polyder(c, 2))
    tau = _dynamics(params).inverse_dynamics(q, qd, qdd).T  # (3, n)
    v2 = (np.linalg.norm(_tip_velocity(q, qd, params), axis=1) ** 2)[None]
    dist = params.panel.signed_distance(_fk(q, params))
    return ts, np.vstack([tau, v2]), dist, (q, qd, qdd)


def _between_samples_bound(sig):
    """The module docstring's bound: largest sample plus h^2/8 max|f''| (f'' by second differences)."""
    slack = np.abs(np.diff(sig, 2, axis=-1)).max(axis=-1) / 8.0
    return sig.max(axis=-1) + slack, sig.min(axis=-1) - slack


@pytest.mark.parametrize("which", ["optimum", "two_pieces"])
def test_torque_and_tip_speed_use_the_between_samples_bound(planner, params, optimum, which):
    """tau and v_ee: worst sample plus h^2/8 max|f''|, on both signs of tau, for every joint; and
    that bound is not below the truth of a 100x denser sampling."""
    tr = optimum.trajectory
    if which == "two_pieces":  # a jump in qd at a sample time: the piece of each sample matters
        ts = np.linspace(0.0, 1.0, 1001) * tr.tf
        c2 = tr.coeffs[0].copy()
        c2[:, 0] = P.polyval(ts[400], tr.coeffs[0].T)
        c2[:, 1:] *= 0.8
        tr = PolynomialTrajectory(np.array([0.0, ts[400], tr.tf]), np.stack([tr.coeffs[0], c2]))
    ts, sig, _, _ = _dense_reference(tr, params)
    hi, lo = _between_samples_bound(sig)
    assert np.all(hi - sig.max(axis=1) > 1e-7)  # the slack is far above the tolerances below
    ver = Verifier(params, planner.config)
    d = 0.02
    negative = 0
    for j in range(3):
        bound = np.maximum(hi[:3], -lo[:3])
        lim = bound + 1.0
        lim[j] = bound[j] - d
        ver.params = dataclasses.replace(params, tau_max=lim)
        res = ver.check(tr, dataclasses.replace(optimum.problem, params=ver.params))
        assert res.violations["tau"] == pytest.approx(d, abs=1e-9), j
        i = sig[j].argmax() if hi[j] >= -lo[j] else sig[j].argmin()
        assert res.worst_time["tau"] == pytest.approx(ts[i], abs=1e-12)
        negative += hi[j] < -lo[j]
    assert negative >= 1  # a joint whose worst torque is negative
    res = Verifier(params, planner.config).check(tr, dataclasses.replace(optimum.problem, t_max=10.0))
    assert res.violations["v_ee"] == pytest.approx(np.sqrt(hi[3]) - params.v_max_ee, abs=1e-10)
    assert res.worst_time["v_ee"] == pytest.approx(ts[sig[3].argmax()], abs=1e-12)
    if which == "optimum":  # the bound holds against 100x denser samples
        fine = np.linspace(0.0, tr.tf, 100_001)
        q, qd, qdd = tr.state(fine)
        tau = _dynamics(params).inverse_dynamics(q, qd, qdd)
        over = np.abs(tau).max(axis=0) - params.tau_max
        assert res.violations["tau"] >= over.max() - 1e-12
        v = np.linalg.norm(_tip_velocity(q, qd, params), axis=1).max() - params.v_max_ee
        assert v - 1e-12 <= res.violations["v_ee"] <= v + 1e-4


def test_keep_out_violation_is_the_bound_on_the_signed_distance(planner, params, optimum):
    """SP: worst signed distance plus h^2/8 max|d''| minus SP_TOL; feasible exactly when <= 0."""
    tr = optimum.trajectory
    ts, _, dist, _ = _dense_reference(tr, params)
    slack = np.abs(np.diff(dist, 2)).max() / 8.0
    assert slack > 1e-8
    worst = dist.max() + slack
    ver = Verifier(params, planner.config)
    pb = dataclasses.replace(optimum.problem, keep_out=True)
    for shift, feasible in ((worst - SP_TOL - 1e-6, False), (worst - SP_TOL + 1e-6, True)):
        panel = dataclasses.replace(params.panel, center=params.panel.center + shift * params.panel.normal)
        ver.params = dataclasses.replace(params, panel=panel)
        res = ver.check(tr, pb)
        assert res.violations[SP_KEY] == pytest.approx(worst - shift - SP_TOL, abs=1e-12)
        assert res.worst_time[SP_KEY] == pytest.approx(ts[dist.argmax()], abs=1e-12)
        assert res.feasible is feasible
        assert ("sp" in res.failed()) is not feasible
        assert set(res.violations) == {*LIMIT_KEYS, SP_KEY}
        # the same plan for a request without keep-out: no SP key, feasible whatever the panel
        free = ver.check(tr, optimum.problem)
        assert free.feasible and set(free.violations) == set(LIMIT_KEYS) and SP_KEY not in free.worst_time


def test_limit_scales_are_the_limits(params):
    prm = dataclasses.replace(
        params, qd_max=np.array([1.0, 3.0, 2.0]), qdd_max=np.array([9.0, 4.0, 5.0]), tau_max=np.array([0.5, 0.7, 0.6])
    )
    assert limit_scales(prm, 1.7, 5.6, q_scale=0.3) == {
        "q": 0.3,
        "qd": 3.0,
        "qdd": 9.0,
        "tau": 0.7,
        "tf": 1.7,
        "qdd_end": 5.6,
        "v_ee": params.v_max_ee,
    }
    assert limit_scales(prm, 2.0, 1.0)["q"] == 1.0


def _stretched(tr, factor):
    """The same path, ``factor`` times slower (q(t / factor))."""
    k = np.arange(tr.coeffs.shape[-1])
    return PolynomialTrajectory(tr.breaks * factor, tr.coeffs / factor**k)


@pytest.mark.parametrize("key", LIMIT_KEYS)
@pytest.mark.parametrize("frac", [0.5, 1.5])
def test_feasible_means_every_violation_within_tol_times_its_scale(planner, params, optimum, key, frac):
    """Each limit (end acceleration included) decides ``feasible`` on its own, at tol * scale."""
    tol = 1e-3
    tr, pb, cfg = optimum.trajectory, optimum.problem, planner.config
    if key == "qdd_end":  # a_s < 1 rad/s^2: the scale is 1; a_s > 1: it is a_s
        tr = _stretched(tr, 3.0)
        pb = dataclasses.replace(pb, t_max=10.0)
    base = Verifier(params, cfg).check(tr, pb)
    assert base.feasible and all(v < -1e-3 for v in base.violations.values())
    v0 = base.violations[key]
    prm = params
    if key == "tf":
        pb = dataclasses.replace(pb, t_max=tr.tf / (1.0 + frac * tol))
        target = frac * tol * pb.t_max
    elif key == "qdd_end":
        qe = v0 + cfg.a_s
        assert 0.1 < qe < 1.0 - 2e-3
        cfg = cfg.replace(a_s=qe - frac * tol)
        target = frac * tol
    else:  # the scale is the largest (moved) limit: solve target = frac tol (scale + v0 - target)
        scale = limit_scales(params, pb.t_max, cfg.a_s)[key]
        target = frac * tol * scale if key == "q" else frac * tol * (scale + v0) / (1.0 + frac * tol)
        s = v0 - target  # every joint's limit moved by s: the violation moves by -s
        changes = {
            "q": {"q_max": params.q_max + s, "q_min": params.q_min - s},
            "qd": {"qd_max": params.qd_max + s},
            "qdd": {"qdd_max": params.qdd_max + s},
            "tau": {"tau_max": params.tau_max + s},
            "v_ee": {"v_max_ee": params.v_max_ee + s},
        }[key]
        prm = dataclasses.replace(params, **changes)
    res = Verifier(prm, cfg, tol=tol).check(tr, dataclasses.replace(pb, params=prm))
    assert res.violations[key] == pytest.approx(target, rel=1e-6)
    assert res.feasible is (frac < 1)
    assert res.failed() == [key]


def test_end_acceleration_scale_above_one(planner, params, optimum):
    """|qdd(tf)| just over a_s (> 1 rad/s^2) by less than tol * a_s is feasible, by more is not."""
    tr = optimum.trajectory
    qe = float(np.abs(tr.evaluate(tr.tf, 2)).max())
    assert qe > 2.0
    for frac, ok in ((0.5, True), (1.5, False)):
        a_s = qe / (1.0 + frac * 1e-3)
        res = Verifier(params, planner.config.replace(a_s=a_s), tol=1e-3).check(tr, optimum.problem)
        assert res.violations["qdd_end"] == pytest.approx(qe - a_s, rel=1e-9)
        assert res.feasible is ok


def test_every_boundary_condition_counts(planner, params, optimum):
    tr, pb = optimum.trajectory, optimum.problem
    ver = planner.verifier
    assert ver.check(tr, pb).boundary_error <= 1e-9
    assert ver.check(tr, pb.replace(q0=pb.q0 + np.array([0, 0.02, 0]))).boundary_error == pytest.approx(0.02, rel=1e-6)
    moving = dataclasses.replace(pb, qd0=np.array([0.0, 0.0, -0.03]))
    assert ver.check(tr, moving).boundary_error == pytest.approx(0.03, rel=1e-6)
    # qd(tf) != 0: add d t^2 (t - tf) / tf^2 to one joint (q(0), qd(0), q(tf) unchanged)
    for d, ok in ((5e-8, True), (2e-7, False), (-2e-7, False)):
        c = tr.coeffs.copy()
        c[0, 1, 2:4] += d * np.array([-tr.tf, 1.0]) / tr.tf**2
        res = ver.check(PolynomialTrajectory(tr.breaks, c), pb)
        assert res.boundary_error == pytest.approx(abs(d), rel=1e-3)
        assert res.feasible is ok
        assert res.failed() == []  # only the boundary conditions decide


def test_a_short_feasible_motion(planner):
    """tf well under 1 s is feasible (the check is tf > 0)."""
    res = planner.solve(Problem.make([0.0, 0.1, -1.2], [0.02, 0.12, -1.18], beta=1.0))
    assert res.feasible and res.tf < 0.5
    assert planner.verifier.check(res.trajectory, res.problem).feasible


def test_n_dense_must_be_odd_and_at_least_1001(params):
    for bad in (1000, 1002, 999, 2000):
        with pytest.raises(ValueError, match=rf"n_dense must be an odd integer in \[1001, inf\); got {bad}$"):
            Verifier(params, n_dense=bad, compile=False)
    assert Verifier(params, n_dense=1001, compile=False).n_dense == 1001
    assert Verifier(params, n_dense=1003, compile=False).n_dense == 1003


def test_wrong_trajectory_shapes_are_refused(planner, optimum):
    tr = optimum.trajectory
    seven = PolynomialTrajectory(tr.breaks, np.concatenate([tr.coeffs, np.zeros((1, 3, 1))], axis=-1))
    with pytest.raises(ValueError, match=r"the verifier handles 3 joints and degree <= 5; got 3 joints, degree 6$"):
        planner.verifier.check(seven, optimum.problem)
    quartic = PolynomialTrajectory(tr.breaks, tr.coeffs[..., :5])  # degree <= 5 is fine
    assert np.isfinite(planner.verifier.check(quartic, optimum.problem).power)


def test_failed_lists_exactly_the_positive_violations():
    viol = {"a": 0.0, "b": 1e-300, "c": -1.0, "d": 2.0}
    ver = Verification(feasible=False, violations=viol, boundary_error=0.0, power=1.0)
    assert ver.failed() == ["b", "d"]
    assert ver.worst_time == {}


def test_default_settings(params):
    ver = Verifier(params)
    assert ver.n_dense == 1001 and ver.tol == 1e-9
    assert ver.config.a_s == 5.6
    assert Verifier().params.digest == params.digest


def test_uncompiled_dense_evaluation_equals_the_references(params, optimum):
    """The casadi virtual machine path (no compiled cache): tau, tip speed, SP and P agree with
    hfm_env's numeric dynamics and kinematics and with adaptive quadrature."""
    from scipy.integrate import quad

    tr = optimum.trajectory
    pb = dataclasses.replace(optimum.problem, keep_out=True)
    ts, sig, dist, (q, qd, qdd) = _dense_reference(tr, params)
    hi, lo = _between_samples_bound(sig)
    vm = Verifier(params, compile=False)
    compiled = Verifier(params)
    res, ref = vm.check(tr, pb), compiled.check(tr, pb)
    bound = np.maximum(hi[:3], -lo[:3]) - params.tau_max
    assert res.violations["tau"] == pytest.approx(bound.max(), abs=1e-10)
    assert res.violations["v_ee"] == pytest.approx(np.sqrt(hi[3]) - params.v_max_ee, abs=1e-10)
    sp = dist.max() + np.abs(np.diff(dist, 2)).max() / 8.0 - SP_TOL
    assert res.violations[SP_KEY] == pytest.approx(sp, abs=1e-12)
    for key in res.violations:
        assert res.violations[key] == pytest.approx(ref.violations[key], rel=1e-12, abs=1e-12), key
    dyn = _dynamics(params)

    def p2(t):
        a, b, c = tr.state(t)
        return float(np.sum((b * dyn.inverse_dynamics(a, b, c)) ** 2))

    exact = np.sqrt(quad(p2, 0.0, tr.tf, epsabs=0, epsrel=1e-11, limit=200)[0])
    assert res.power == pytest.approx(exact, rel=1e-6)
    assert ref.power == pytest.approx(exact, rel=1e-6)
    # Simpson on the samples, exactly
    y = np.sum((qd * dyn.inverse_dynamics(q, qd, qdd)) ** 2, axis=1)
    h = ts[1] - ts[0]
    simpson = h / 3 * (y[0] + y[-1] + 4 * y[1:-1:2].sum() + 2 * y[2:-1:2].sum())
    assert res.power == pytest.approx(np.sqrt(simpson), rel=1e-12)
    assert ref.power == pytest.approx(np.sqrt(simpson), rel=1e-12)


def test_uncompiled_dense_evaluation_uses_the_given_model(params, optimum):
    """Another model (gravity, link lengths) and a piece with non-zero start speed, through the
    virtual machine path (a hand-changed model must not reuse the shipped model's compiled code)."""
    other = dataclasses.replace(
        params, gravity=params.gravity * 1.3, l2=params.l2 * 1.1, l3=params.l3 * 0.9, digest="test-variant"
    )
    tr = optimum.trajectory
    c = tr.coeffs[0].copy()
    c[:, 1] = [0.4, -0.3, 0.2]  # qd(0) != 0: the c1 terms of q, qd and qdd all matter
    tr = PolynomialTrajectory(tr.breaks, c[None])
    ts, sig, dist, _ = _dense_reference(tr, other)
    hi, lo = _between_samples_bound(sig)
    res = Verifier(other, compile=False).check(tr, dataclasses.replace(optimum.problem, keep_out=True))
    assert res.violations["tau"] == pytest.approx((np.maximum(hi[:3], -lo[:3]) - other.tau_max).max(), abs=1e-10)
    assert res.violations["v_ee"] == pytest.approx(np.sqrt(hi[3]) - other.v_max_ee, abs=1e-10)
    sp = dist.max() + np.abs(np.diff(dist, 2)).max() / 8.0 - SP_TOL
    assert res.violations[SP_KEY] == pytest.approx(sp, abs=1e-12)
    # P with qd(tf) != 0 (the last Simpson sample counts)
    dyn = _dynamics(other)
    q, qd, qdd = tr.state(ts)
    y = np.sum((qd * dyn.inverse_dynamics(q, qd, qdd)) ** 2, axis=1)
    assert y[-1] > 1e-3 * y.max()
    h = ts[1] - ts[0]
    simpson = h / 3 * (y[0] + y[-1] + 4 * y[1:-1:2].sum() + 2 * y[2:-1:2].sum())
    assert res.power == pytest.approx(np.sqrt(simpson), rel=1e-12)


def test_power_below_one_and_zero_duration(planner, params, optimum):
    """P < 1 is reported as it is; a zero-duration trajectory is never feasible."""
    from scipy.integrate import quad

    c = np.zeros((1, 3, 6))
    c[0, :, 0] = optimum.problem.q0
    c[0, :, 3:] = np.outer([0.01, -0.01, 0.02], [10.0, -15.0, 6.0])  # a small minimum-jerk move in 1 s
    slow = PolynomialTrajectory(np.array([0.0, 1.0]), c)
    dyn = _dynamics(params)

    def p2(t):
        a, b, c = slow.state(t)
        return float(np.sum((b * dyn.inverse_dynamics(a, b, c)) ** 2))

    exact = np.sqrt(quad(p2, 0.0, slow.tf, epsabs=0, epsrel=1e-11, limit=200)[0])
    assert exact < 0.9  # P^2 < 1 too
    res = planner.verifier.check(slow, dataclasses.replace(optimum.problem, t_max=10.0))
    assert res.power == pytest.approx(exact, rel=1e-6)
    q0 = np.array([-0.3, -0.2, -1.7])
    c = np.zeros((1, 3, 6))
    c[0, :, 0] = q0
    still = PolynomialTrajectory(np.array([0.0, 0.0]), c)
    res = planner.verifier.check(still, Problem.make(q0, q0))
    assert res.boundary_error == 0.0 and res.failed() == []
    assert not res.feasible


def test_start_speed_boundary_condition(planner, optimum):
    """qd(0) = qd0 for a moving start: add d t (t - tf)^2 / tf^2 to one joint (qd(0) = d)."""
    tr, pb = optimum.trajectory, optimum.problem
    d = 0.05
    c = tr.coeffs.copy()
    c[0, 1, 1:4] += d * np.array([tr.tf**2, -2 * tr.tf, 1.0]) / tr.tf**2
    moving = PolynomialTrajectory(tr.breaks, c)
    assert moving.evaluate(0.0, 1)[1] == pytest.approx(d, abs=1e-12)
    assert moving.evaluate(tr.tf, 1)[1] == pytest.approx(0.0, abs=1e-9)
    ok = planner.verifier.check(moving, dataclasses.replace(pb, qd0=np.array([0.0, d, 0.0])))
    assert ok.boundary_error <= 1e-9
    assert planner.verifier.check(moving, pb).boundary_error == pytest.approx(d, rel=1e-9)


def test_uncompiled_verifier_compiles_nothing(params, monkeypatch, tmp_path):
    monkeypatch.setenv("HFM_CACHE_DIR", str(tmp_path))
    ver = Verifier(params, compile=False)
    assert list(tmp_path.iterdir()) == []
    assert ver._dense.name() == "hfm_dense"


def test_dense_code_is_cached_under_what_shapes_it(monkeypatch, params, tmp_path, planner):
    """The compiled dense evaluator's cache key covers the model, the grid and the row layout;
    without a compiled library the verifier falls back to casadi's VM with the same rows."""
    from planners import codegen
    from planners import verify as vmod

    seen = []

    def fake_compile(name, key, write_c, flags="-O2"):
        seen.append((name, key))
        write_c(tmp_path / f"{name}.c")
        return None  # no compiler: the VM function is used

    monkeypatch.setattr(codegen, "compile_cached", fake_compile)
    vm = Verifier(params, planner.config)
    want = codegen.cache_key(model=params.digest, n_dense=1001, what="dense", rows=vmod.N_DENSE_ROWS)
    assert seen == [("hfm_dense", want)]
    assert "hfm_dense" in (tmp_path / "hfm_dense.c").read_text()
    assert want != codegen.cache_key(model=params.digest, n_dense=1003, what="dense", rows=vmod.N_DENSE_ROWS)
    assert want != codegen.cache_key(model="another", n_dense=1001, what="dense", rows=vmod.N_DENSE_ROWS)
    assert vm._dense.name() == "hfm_dense" and vm._dense.class_name() != "External"
    pb = Problem.make([-0.3, -0.2, -1.7], [1.3, 0.5, -0.9])
    res = planner.solve(pb)
    monkeypatch.undo()
    real = planner.verifier  # the compiled library from the cache
    assert real._dense.class_name() == "External"
    a, b = vm.check(res.trajectory, pb), real.check(res.trajectory, pb)
    assert a.feasible and b.feasible
    for k in a.violations:
        assert a.violations[k] == pytest.approx(b.violations[k], rel=1e-9, abs=1e-12), k


def test_servo_margin_keeps_room_under_the_acceleration_limit(planner, params):
    """With ``servo_margin`` the time-optimal plan keeps |qdd| <= (1 - m) qdd_max in continuous time (the NLP and
    the verifier); the model-limit plan rides qdd_max, and the stricter verifier rejects it."""
    from planners.problem import PlannerConfig

    pb = Problem.make([0.0, -0.3, -1.2], [0.3, -0.3, -1.2], beta=1.0)  # a short move: acceleration-bound
    m = 0.05
    tight = OptimalPlanner(params, planner.config.replace(servo_margin=m))
    assert np.allclose(tight.config.qdd_limit(params), (1 - m) * params.qdd_max)
    loose, strict = planner.solve(pb), tight.solve(pb)
    assert loose.feasible and strict.feasible
    for res, limit in ((loose, params.qdd_max), (strict, (1 - m) * params.qdd_max)):
        t = np.linspace(0.0, res.trajectory.tf, 100_001)
        _, _, qdd = res.trajectory.state(t)
        ratio = np.abs(qdd).max(axis=0) / limit
        assert ratio.max() <= 1.0 + 1e-9
        assert ratio.max() >= 0.97  # time-optimal: some joint near its (planned) limit
    assert strict.trajectory.tf > loose.trajectory.tf  # less acceleration takes longer
    check = tight.verifier.check(loose.trajectory, pb)
    assert not check.feasible and check.violations["qdd"] > 0.0
    assert tight.verifier.check(strict.trajectory, pb).feasible
    with pytest.raises(ValueError, match=r"servo_margin must be in \[0, 0.2\); got 0.3"):
        PlannerConfig(servo_margin=0.3)
