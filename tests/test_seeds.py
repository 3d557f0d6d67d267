"""Evaluation seeds never touch a seed that built, trained or tuned anything."""

from __future__ import annotations

from training import seeds


def _sampler(seed: int, n: int = 3) -> set[int]:
    return set(range(seed, seed + n))


def test_request_draws_are_disjoint():
    build = _sampler(seeds.GRID_DB_SEED, 2)  # hfm build-db: q0 from s, qc from s + 1
    tune = set(seeds.sampler_seeds(seeds.VALIDATION_SEED))
    test = set(seeds.sampler_seeds(seeds.TEST_SEED))
    timing = set(seeds.sampler_seeds(seeds.TIME_SEED))
    spline_tuning = set(seeds.sampler_seeds(seeds.SPLINE_TUNING_SEED))
    assert not timing & (spline_tuning | tune | test | _sampler(seeds.GRID_DB_SEED, 2))
    assert not spline_tuning & (tune | test)
    assert tune == {2000, 2001, 2002} and test == {1000, 1001, 1002}
    assert not build & tune and not build & test and not tune & test
    # the beta database (q0, qc, beta and t_max) and the test draw of hfm bench beta (q0, qc, t_max)
    beta_build = set(seeds.sampler_seeds(seeds.BETA_DB_SEED))
    beta_test = set(seeds.sampler_seeds(seeds.BETA_TEST_SEED))
    beta_tune = set(seeds.sampler_seeds(seeds.BETA_TUNING_SEED))
    others = build | tune | test | timing | spline_tuning
    assert not beta_build & (others | beta_test | beta_tune) and not beta_test & (others | beta_tune)
    assert not beta_tune & others
    # the validation draw of the beta network's conservative output (hfm calibrate-stretch)
    beta_cal = set(seeds.sampler_seeds(seeds.BETA_CALIBRATION_SEED))
    assert not beta_cal & (others | beta_build | beta_test | beta_tune)
    # the generator of the re-planning database over beta draws beta only (one seed)
    replan_beta = {seeds.REPLAN_BETA_DB_SEED}
    assert not replan_beta & (others | beta_build | beta_test | beta_tune)


def test_env_episode_ranges_are_disjoint():
    used = set(seeds.REPLAN_DB_EPISODES)
    for r in seeds.SB3_TRAIN_EPISODES:
        used |= set(r)
    assert len(used) == 800 + 8 + 1 + 500 - 8  # SB3's envs 0-7 lie inside the replan database's 0-799
    evaluation = set(range(seeds.REPLAN_TEST_SEED, seeds.REPLAN_TEST_SEED + 1000)) | set(
        range(seeds.ENV_TEST_SEED, seeds.ENV_TEST_SEED + 10_000)
    )
    assert not used & evaluation
    # the re-planning database over beta: its own range (it contains the re-planning database's episodes)
    over_beta = set(seeds.REPLAN_BETA_DB_EPISODES)
    assert set(seeds.REPLAN_DB_EPISODES) <= over_beta and not over_beta & evaluation
    # the validation episodes of the re-planning beta network's conservative output: neither built nor tested on
    calibration = set(range(seeds.REPLAN_CALIBRATION_SEED, seeds.REPLAN_CALIBRATION_SEED + 1000))
    assert not calibration & (used | over_beta | evaluation)


def test_benches_default_to_the_held_out_seeds():
    import inspect

    from training.bench.compare import bench_compare, replanning_requests
    from training.bench.paper import bench_paper

    sig_p, sig_c = inspect.signature(bench_paper), inspect.signature(bench_compare)
    assert sig_p.parameters["seed"].default == seeds.TEST_SEED
    assert sig_p.parameters["val_seed"].default == seeds.VALIDATION_SEED
    assert sig_c.parameters["seed"].default == seeds.TEST_SEED
    assert sig_c.parameters["env_seed"].default == seeds.ENV_TEST_SEED
    assert sig_c.parameters["replan_seed"].default == seeds.REPLAN_TEST_SEED
    assert inspect.signature(replanning_requests).parameters["seed"].default == seeds.REPLAN_TEST_SEED
    from training.bench.beta import bench_beta
    from training.data.beta import build, sample_requests

    assert inspect.signature(bench_beta).parameters["seed"].default == seeds.BETA_TEST_SEED
    assert inspect.signature(build).parameters["seed"].default == seeds.BETA_DB_SEED
    assert inspect.signature(sample_requests).parameters["seed"].default == seeds.BETA_DB_SEED
    from training.bench.beta import bench_beta_replan
    from training.data import replan

    assert inspect.signature(bench_beta_replan).parameters["seed"].default == seeds.REPLAN_TEST_SEED
    for fn in (replan.build, replan.sample_requests):
        assert inspect.signature(fn).parameters["beta_seed"].default == seeds.REPLAN_BETA_DB_SEED
