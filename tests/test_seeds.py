"""Held-out means held out: every validation and test draw shares no seed with any other use,
and the functions and the command line default to the seeds of :mod:`training.seeds`."""

from __future__ import annotations

import inspect
import itertools

import pytest

from training import seeds

EVALUATION = ("validation", "test")
KINDS = ("build", "training", "development", *EVALUATION)


def _union(*ranges: range) -> set[int]:
    return set(itertools.chain.from_iterable(ranges))


def _env_uses() -> dict[str, tuple[str, set[int]]]:
    """Every use of HFM-v0 episode seeds: name -> (kind, seeds)."""
    s = seeds
    every_sb3_seed = range(s.SB3_SEEDS.start, s.SB3_SEEDS.stop)
    return {
        "re-planning database": ("build", set(s.REPLAN_DB_EPISODES)),
        "re-planning database over beta": ("build", set(s.REPLAN_BETA_DB_EPISODES)),
        "train-rl envs and cloning (seed 0)": ("training", _union(*s.SB3_TRAIN_EPISODES)),
        # the training envs seed, seed + 1, ... (up to 8); the cloning SB3_BC_SEED + seed .. (up to 500)
        "train-rl envs, every seed": ("training", set(range(every_sb3_seed.start, every_sb3_seed.stop + 8))),
        "train-rl cloning, every seed": (
            "training",
            set(range(s.SB3_BC_SEED + every_sb3_seed.start, s.SB3_BC_SEED + every_sb3_seed.stop + 500)),
        ),
        "DAgger labelling": ("training", set(s.SB3_DAGGER_EPISODES[0])),
        "development range": ("development", set(s.ENV_DEV_EPISODES)),
        "former held-out episodes": ("development", set(s.FORMER_HELD_OUT_EPISODES)),
        "issue 21 repro episodes": ("development", _union(*s.REPRO_EPISODES)),
        "policy and tracker tuning": ("development", _union(*s.POLICY_TUNING_EPISODES)),
        "tracker tuning reaches": ("development", set(s.TRACKER_TUNING_REACHES)),
        "reach statistics": ("development", set(s.REACH_STATISTICS_REACHES)),
        "hfm rollout default": ("development", set(range(s.ENV_DEV_SEED, s.ENV_DEV_SEED + 10_000))),
        "bench env (up to 2048 sub-envs)": ("development", set(range(s.BENCH_ENV_SEED, s.BENCH_ENV_SEED + 2048))),
        "train-rl evaluation callback": ("validation", set(s.SB3_EVAL_EPISODES)),
        "DAgger evaluation": ("validation", set(s.SB3_DAGGER_EPISODES[1])),
        "agent choice": ("validation", set(s.AGENT_VALIDATION_EPISODES)),
        "re-planning calibration": ("validation", set(s.REPLAN_CALIBRATION_EPISODES)),
        "rollout figures": ("test", set(s.ROLLOUT_TEST_EPISODES)),
        "SB3 agents' figures": ("test", set(s.SB3_TEST_EPISODES)),
        "bench reach": ("test", set(range(s.REACH_TEST_SEED, s.REACH_TEST_SEED + 10_000))),
        "bench compare env columns": ("test", set(s.ENV_COMPARE_TEST_EPISODES)),
        "re-planning set (bench compare, bench beta --replan)": ("test", set(s.REPLAN_TEST_EPISODES)),
        "bench soak policy": ("test", set(s.SOAK_POLICY_EPISODES)),
        # the human-like hand's own reaches: np.random.default_rng(s), the same integers as episodes
        "hand model calibration": ("development", set(s.HAND_DEV_REACHES)),
        "bench hand": ("test", set(s.HAND_TEST_REACHES)),
        "example reach file": ("build", set(s.HAND_EXAMPLE_REACHES)),
        # goal inference's reaches (one per seed) and HFMCockpit-v0's sessions (reset seeds)
        "goal inference and cockpit tuning": ("development", {*s.GOAL_DEV_REACHES, *s.COCKPIT_DEV_SESSIONS}),
        "goal inference calibration, cockpit selection": (
            "validation",
            {*s.GOAL_VALIDATION_REACHES, *s.COCKPIT_VALIDATION_SESSIONS},
        ),
        "bench goal and bench cockpit": ("test", {*s.GOAL_TEST_REACHES, *s.COCKPIT_TEST_SESSIONS}),
    }


def _sampler_uses() -> dict[str, tuple[str, set[int]]]:
    """Every request draw in sampler seeds: name -> (kind, seeds)."""
    s, three = seeds, seeds.sampler_seeds
    return {
        "grid databases": ("build", set(range(s.GRID_DB_SEED, s.GRID_DB_SEED + 2))),  # q0, qc
        "beta database": ("build", set(three(s.BETA_DB_SEED))),
        "re-planning database's betas": ("build", {s.REPLAN_BETA_DB_SEED}),
        "spline tuning": ("development", set(range(s.SPLINE_TUNING_SEED, s.SPLINE_TUNING_SEED + 2))),
        "beta network tuning": ("development", set(three(s.BETA_TUNING_SEED))),
        "bench nlp": ("development", set(three(s.NLP_SEED)) | {s.NLP_SEED + 5, s.NLP_SEED + 7}),
        "examples and workspace figure": ("development", {s.ILLUSTRATION_SEED}),
        "bench paper tuning (k, lambda)": ("validation", set(three(s.VALIDATION_SEED))),
        "beta calibration": ("validation", set(three(s.BETA_CALIBRATION_SEED))),
        "bench paper and compare paper set": ("test", set(three(s.TEST_SEED))),
        "bench time": ("test", set(range(s.TIME_SEED, s.TIME_SEED + 2))),  # q0, qc
        "bench beta": ("test", set(three(s.BETA_TEST_SEED))),
    }


def _leaks(uses: dict[str, tuple[str, set[int]]]) -> list[tuple[str, str, int]]:
    """Pairs of uses that share a seed although one of them is an evaluation.

    Test draws may share seeds among themselves (the rollout figures, the agents' figures and
    the reach bound are on the same episodes, by design); a validation draw shares none with
    anything else, another validation draw included.
    """
    out = []
    for (a, (ka, sa)), (b, (kb, sb)) in itertools.combinations(uses.items(), 2):
        if ka not in EVALUATION and kb not in EVALUATION:
            continue
        if ka == kb == "test":
            continue
        if sa & sb:
            out.append((a, b, min(sa & sb)))
    return out


def test_every_use_has_a_kind():
    for name, (kind, used) in {**_env_uses(), **_sampler_uses()}.items():
        assert kind in KINDS and used, name


@pytest.mark.parametrize("uses", [_env_uses, _sampler_uses], ids=["env episodes", "sampler seeds"])
def test_evaluation_draws_share_no_seed_with_any_other_use(uses):
    assert _leaks(uses()) == []


def test_the_leak_check_finds_a_planted_overlap():
    uses = _env_uses()
    uses["planted: a build on the rollout figures"] = ("build", {seeds.ROLLOUT_TEST_SEED + 7})
    uses["planted: two selections on one episode"] = ("validation", {seeds.SB3_DAGGER_EPISODES[1].start})
    found = {(a, b) for a, b, _ in _leaks(uses)}
    assert ("rollout figures", "planted: a build on the rollout figures") in found
    assert ("DAgger evaluation", "planted: two selections on one episode") in found


def test_the_three_env_ranges_hold_the_new_uses():
    s = seeds
    dev, val, test = set(s.ENV_DEV_EPISODES), set(s.ENV_VALIDATION_EPISODES), set(s.ENV_TEST_EPISODES)
    assert not dev & val and not dev & test and not val & test
    # the seeds used to find defects, and to choose the shipped SAC agent, are development seeds
    assert {600003, 600027, 600035, 600047, 600109, 600018} <= set(s.FORMER_HELD_OUT_EPISODES) <= dev
    assert {779004} | set(range(781_000, 781_025)) == _union(*s.REPRO_EPISODES) <= dev
    assert s.ENV_DEV_SEED in dev
    for r in (s.SB3_EVAL_EPISODES, s.SB3_DAGGER_EPISODES[1], s.AGENT_VALIDATION_EPISODES):
        assert set(r) <= val, r
    for r in (s.ROLLOUT_TEST_EPISODES, s.SB3_TEST_EPISODES, s.ENV_COMPARE_TEST_EPISODES, s.SOAK_POLICY_EPISODES):
        assert set(r) <= test, r
    assert s.REACH_TEST_SEED in test and s.ENV_TEST_SEED in test
    # the agents are scored on the episodes of the reference policy's figures, the reach bound too
    assert set(s.SB3_TEST_EPISODES) <= set(s.ROLLOUT_TEST_EPISODES) and s.REACH_TEST_SEED == s.ROLLOUT_TEST_SEED
    assert s.SB3_EVAL_SEED == s.SB3_EVAL_EPISODES.start and len(s.SB3_EVAL_EPISODES) == len(s.SB3_SEEDS)
    assert s.SB3_SEED in s.SB3_SEEDS


def _default(fn, name: str = "seed"):
    return inspect.signature(fn).parameters[name].default


def test_functions_default_to_the_seeds_constants():
    from hfm_env.workspace import reachable_set
    from training import requests, rollout, train_regressor, train_rl
    from training.bench import beta_network as beta, compare, env, hand, nlp, paper, reach, soak, time
    from training.data import beta_db
    from training.data import grid, replan
    from training.figures.workspace import plot_workspace

    s = seeds
    # each seed constant, the parameter that takes it, and the functions and configs that default to it
    expected = [
        (s.TEST_SEED, "seed", [paper.PaperConfig, compare.CompareConfig]),
        (s.VALIDATION_SEED, "val_seed", [paper.PaperConfig]),
        (s.ENV_TEST_SEED, "env_seed", [compare.CompareConfig]),
        (s.REPLAN_TEST_SEED, "replan_seed", [compare.CompareConfig]),
        (s.REPLAN_TEST_SEED, "seed", [requests.replanning_requests]),
        (s.NLP_SEED, "seed", [requests.random_problems, nlp.NLPConfig]),
        (s.SOAK_SEED, "seed", [requests.soak_requests, soak.SoakConfig]),
        (s.TIME_SEED, "seed", [time.TimeConfig]),
        (s.REACH_TEST_SEED, "seed", [reach.ReachConfig]),
        (s.HAND_TEST_REACHES.start, "seed", [hand.HandConfig]),
        (s.BENCH_ENV_SEED, "seed", [env.EnvConfig]),
        (s.ENV_DEV_SEED, "seed", [rollout.RolloutConfig]),
        (s.SB3_SEED, "seed", [train_rl.TrainRLConfig, train_rl.behaviour_clone]),
        (s.REGRESSOR_SEED, "seed", [train_regressor.RegressorConfig]),
        (s.GRID_DB_SEED, "seed", [grid.build]),
        (s.BETA_DB_SEED, "seed", [beta_db.BetaDBConfig, requests.beta_requests]),
        (s.REPLAN_DB_EPISODES.start, "seed", [replan.ReplanDBConfig, requests.replan_request_arrays]),
        (s.REPLAN_BETA_DB_SEED, "beta_seed", [replan.ReplanDBConfig, requests.replan_request_arrays]),
        (s.ILLUSTRATION_SEED, "seed", [reachable_set, plot_workspace]),
    ]
    wrong = [
        (f"{fn.__module__}.{fn.__qualname__}", name, _default(fn, name), want)
        for want, name, fns in expected
        for fn in fns
    ]
    assert [w for w in wrong if w[2] != w[3]] == []
    # bench beta's seed depends on its mode: the inputs' seed, or the first episode's with --replan
    assert (beta.BetaConfig().draw_seed, beta.BetaConfig(replan=True).draw_seed) == (
        s.BETA_TEST_SEED,
        s.REPLAN_TEST_SEED,
    )
    assert soak.POLICY_SEED_BASE == s.SOAK_POLICY_SEED_BASE


@pytest.mark.parametrize(
    ("argv", "dest", "want"),
    [
        (["rollout"], "seed", "ENV_DEV_SEED"),
        (["train-rl", "--out", "x.zip"], "seed", "SB3_SEED"),
        (["train-regressor", "--db", "x.npz", "--out", "x.safetensors"], "seed", "REGRESSOR_SEED"),
        (["bench", "nlp"], "seed", "NLP_SEED"),
        (["bench", "paper"], "seed", "TEST_SEED"),
        (["bench", "compare"], "seed", "TEST_SEED"),
        (["bench", "time"], "seed", "TIME_SEED"),
        (["bench", "reach"], "seed", "REACH_TEST_SEED"),
        (["bench", "hand"], "seed", "HAND_TEST_REACHES"),
        (["bench", "env"], "seed", "BENCH_ENV_SEED"),
        (["bench", "soak"], "seed", "SOAK_SEED"),
        (["build-db", "--out", "x.npz"], "seed", "GRID_DB_SEED"),
        (["build-beta-db", "--n", "1", "--out", "x.npz"], "seed", "BETA_DB_SEED"),
        (["build-replan-db", "--out", "x.npz"], "beta_seed", "REPLAN_BETA_DB_SEED"),
        (["sample", "--region", "SE"], "seed", "ILLUSTRATION_SEED"),
        (["workspace", "--out", "x.png"], "seed", "ILLUSTRATION_SEED"),
    ],
)
def test_command_line_defaults_are_the_seeds_constants(argv, dest, want):
    from training.cli import build_parser

    want = getattr(seeds, want)
    assert getattr(build_parser().parse_args(argv), dest) == (want.start if isinstance(want, range) else want)


def test_command_line_seeds_resolved_later_default_to_the_constants():
    from training.cli import build_parser

    parser = build_parser()
    assert parser.parse_args(["build-replan-db", "--out", "x.npz"]).seed == seeds.REPLAN_DB_EPISODES.start
    # None: the command picks the constant of its mode (BetaConfig.draw_seed, training.conservative_output)
    assert parser.parse_args(["bench", "beta"]).seed is None
    assert parser.parse_args(["calibrate-stretch", "--model", "x.safetensors"]).seed is None


class _Stop(Exception):
    pass


def test_train_rl_seeds_its_evaluation_and_cloning_from_the_constants(monkeypatch, tmp_path):
    """``train-rl --seed S``: training envs from S, the evaluation env from SB3_EVAL_SEED + S
    (validation episodes), the cloning episodes from SB3_BC_SEED + S (no agent is built)."""
    import types

    import stable_baselines3.common.env_util as env_util

    from training import train_rl

    made: list[int] = []
    cloned: list[int] = []

    def fake_make_vec_env(env_id, n_envs=1, seed=None, **kwargs):
        made.append(seed)
        return object()

    def fake_demonstrations(demos, episodes, first, difficulty, gamma):
        cloned.append(first)
        raise _Stop

    monkeypatch.setattr(env_util, "make_vec_env", fake_make_vec_env)
    monkeypatch.setattr(train_rl, "algo_class", lambda algo: lambda *a, **k: types.SimpleNamespace(gamma=0.99))
    monkeypatch.setattr(train_rl, "cached_demonstrations", fake_demonstrations)
    with pytest.raises(_Stop):
        train_rl.train_rl(
            train_rl.TrainRLConfig("sac", timesteps=0, out=tmp_path / "a.zip", seed=3, bc_episodes=5, progress=False)
        )
    assert made == [3, seeds.SB3_EVAL_SEED + 3] and cloned == [seeds.SB3_BC_SEED + 3]
    assert made[1] in seeds.ENV_VALIDATION_EPISODES and made[1] in seeds.SB3_EVAL_EPISODES


def test_the_beta_networks_validation_draws_are_held_out():
    """The draws judging the beta networks' constants (docs/results/beta_validation.md) share no seed with any
    other use, and the episodes lie in the validation range."""
    s = seeds
    env = {**_env_uses(), "beta networks' validation episodes": ("validation", set(s.REPLAN_VALIDATION_EPISODES))}
    sampler = {
        **_sampler_uses(),
        "beta network validation": ("validation", set(s.sampler_seeds(s.BETA_VALIDATION_SEED))),
    }
    assert _leaks(env) == [] and _leaks(sampler) == []
    assert set(s.REPLAN_VALIDATION_EPISODES) <= set(s.ENV_VALIDATION_EPISODES)
    for test in (s.REPLAN_TEST_EPISODES, s.ENV_TEST_EPISODES):
        assert not set(s.REPLAN_VALIDATION_EPISODES) & set(test)
    assert not set(s.sampler_seeds(s.BETA_VALIDATION_SEED)) & set(s.sampler_seeds(s.BETA_TEST_SEED))
