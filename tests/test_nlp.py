"""The NLP's objective against an independent quadrature; compiled and VM solvers agree."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.integrate import quad

from hfm_env.dynamics import dynamics
from planners import codegen
from planners.nlp import TrajectoryNLP
from planners.problem import Problem


def _reference_power(tr, params) -> float:
    """P of Eq. (9) by adaptive quadrature of the numeric dynamics (independent of the NLP)."""
    dyn = dynamics(params)

    def integrand(t: float) -> float:
        q, qd, qdd = tr.state(t)
        tau = dyn.inverse_dynamics(q, qd, qdd)
        return float(np.sum((qd * tau) ** 2))

    val, _ = quad(integrand, 0.0, tr.tf, epsabs=0, epsrel=1e-11, limit=200)
    return float(np.sqrt(val))


def test_objective_and_power_equal_dense_quadrature(planner, rng):
    nlp = planner.nlp
    for _ in range(10):
        pb = Problem.make(rng.uniform(-0.6, 0.6, 3) * [1, 1, 0] + [0, 0, -1.2], [0.3, 0.2, -0.9], beta=rng.uniform())
        z = planner.start_guesses(pb, 1)[0]
        z[:-1] += rng.normal(0, 0.3, 6)
        z[-1] = rng.uniform(0.8, 2.0)
        tr = planner.family.trajectory(z, pb.q0, pb.qd0, pb.qc)
        ref = _reference_power(tr, pb.params)
        f, p_nlp = nlp.objective(pb, z)
        assert p_nlp == pytest.approx(ref, rel=1e-4)  # the NLP's 10-node Gauss-Legendre rule
        assert f == pytest.approx(pb.beta * 10.0 * z[-1] + (1 - pb.beta) * p_nlp, rel=1e-12)
        # F of Eq. (8) from the independent quadrature (not from the NLP's own P)
        assert f == pytest.approx(pb.beta * pb.alpha * tr.tf + (1 - pb.beta) * ref, rel=1e-4)
        ver = planner.verifier.check(tr, pb)
        assert ver.power == pytest.approx(ref, rel=1e-6)  # the verifier's dense Simpson rule


def test_virtual_machine_solver_matches_compiled(planner):
    pb = Problem.make([-0.3, -0.2, -1.7], [1.3, 0.5, -0.9], beta=0.5)
    vm = TrajectoryNLP(planner.params, planner.config, compile=False)
    assert not vm.compiled
    z0 = planner.start_guesses(pb, 1)[0]
    a, b = vm.solve(pb, z0), planner.nlp.solve(pb, z0)
    assert a.success and b.success
    np.testing.assert_allclose(a.z, b.z, rtol=1e-6, atol=1e-8)


def test_no_compiler_falls_back_with_a_warning(planner, monkeypatch, tmp_path):
    monkeypatch.setenv("HFM_CACHE_DIR", str(tmp_path))
    from hfm_env import codegen as shared  # the cache's home (planners.codegen re-exports it)

    monkeypatch.setattr(shared, "compiler", lambda: None)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        nlp = TrajectoryNLP(planner.params, planner.config)
    assert not nlp.compiled
    assert any("no C compiler" in str(w.message) for w in caught)
    assert not list(tmp_path.iterdir())


def test_compiled_code_is_cached_on_disk(planner):
    if not planner.nlp.compiled:
        pytest.skip("no C compiler on this machine")
    libs = list(codegen.cache_dir().glob("hfm_nlp-*.so"))
    assert libs
    again = TrajectoryNLP(planner.params, planner.config)  # loads, does not compile
    assert again.compiled


def test_cache_key_changes_with_the_model(planner):
    k1 = codegen.cache_key(model=planner.params.digest, n_grid=21)
    assert k1 == codegen.cache_key(model=planner.params.digest, n_grid=21)
    assert k1 != codegen.cache_key(model="other", n_grid=21)
    assert k1 != codegen.cache_key(model=planner.params.digest, n_grid=31)


@pytest.mark.parametrize("qpsol", ["daqp", "qpoases"])
def test_a_failed_solve_leaves_no_trace(qpsol):
    """After a failed run the next run equals a fresh solver's, bit for bit (qpOASES kept a
    broken working set, and later runs then failed at once; DAQP keeps no state).
    The two requests are re-planning states recorded from HFM-v0."""
    from planners.problem import PlannerConfig

    cfg = PlannerConfig(qpsol=qpsol)
    ok = Problem.make(
        [-0.7907898426055908, 0.567590057849884, -0.5252369046211243],
        [-0.15149760246276855, 0.09584985673427582, -1.4570841789245605],
        qd0=[0.7598484754562378, -0.4676857590675354, -0.9920513033866882],
        t_max=0.8499999880790711,
    )
    bad = Problem.make(
        [-0.775393009185791, 0.5580920577049255, -0.5455992221832275],
        [-0.07597698271274567, 0.13541565835475922, -1.4635975360870361],
        qd0=[0.7776947021484375, -0.48055166006088257, -1.0391345024108887],
        t_max=0.6300000190734864,
    )
    # the start z of each request
    z_ok = [0.3450338873721146, -0.5589995098638831, -0.2846775336325649, 0.5282530604114987]
    z_ok += [-0.9403023755609561, 0.5731746290333518, 0.8499999880790711]
    z_bad = [0.168497880674811, -0.18413788349138696, -0.12106496436156312, 0.13591784369562565]
    z_bad += [-0.4620465522568158, 0.1645628090203434, 0.6300000190734864]
    fresh = TrajectoryNLP(config=cfg).solve(ok, np.array(z_ok))
    nlp = TrajectoryNLP(config=cfg)
    failed = nlp.solve(bad, np.array(z_bad))
    after = nlp.solve(ok, np.array(z_ok))
    assert fresh.success and not failed.success
    np.testing.assert_array_equal(after.z, fresh.z)


def test_iteration_limit_is_a_validated_setting():
    from planners.problem import PlannerConfig

    with pytest.raises(ValueError, match="max_iter must be an integer"):
        PlannerConfig(max_iter=0)
    nlp = TrajectoryNLP(config=PlannerConfig(max_iter=2))
    bad = Problem.make([-0.3, -0.2, -1.7], [1.3, 0.5, -0.9], t_max=0.5)
    raw = nlp.solve(bad, np.array([0, 0, 0, 0, 0, 0, 0.5]))
    assert raw.iterations <= 2 and not raw.success


def test_merit_is_zero_violation_for_an_optimum_and_positive_for_a_bad_guess(planner):
    pb = Problem.make([-0.3, -0.2, -1.7], [1.3, 0.5, -0.9])
    res = planner.solve(pb)
    viol, f = planner.nlp.merit(pb, res.z)
    assert viol == 0.0
    # F of Eq. (8), beta alpha tf + (1 - beta) P, with P by independent adaptive quadrature
    # (the NLP's 10-node Gauss-Legendre rule agrees to ~1e-4), not the NLP's objective again
    p_ref = _reference_power(res.trajectory, pb.params)
    assert f == pytest.approx(pb.beta * pb.alpha * res.tf + (1 - pb.beta) * p_ref, rel=1e-4)
    assert f == planner.nlp.objective(pb, res.z)[0]  # merit and objective report the same F
    fast = planner.family.from_params(np.r_[0, 0, 0, 0, 0, 0, 0.3])  # far too fast for the limits
    assert planner.nlp.merit(pb, fast)[0] > 0.5
