"""Every seed that builds, trains, tunes, selects or evaluates, in one place.

Each use has one of five kinds (the comment above each constant says which):

* **build**: draws a database's requests;
* **training**: trains a network or an agent (its envs, its demonstrations, its labels);
* **development**: diagnosis and tuning, by a person: anything looked at while the code
  changed (finding a defect, choosing a constant by measurement). Its figures are
  development figures, never published as held-out results;
* **validation**: model and agent selection by a procedure (a best model, k and lambda, a
  calibration level, the agent to ship). Never published as a result either;
* **test**: the published tables only, run once the code is final. A defect seen on a test
  seed is reproduced and fixed on a development seed with the same failure; the test draw is
  then run again only to produce the tables.

Every validation and test draw shares no seed with a draw of another kind, and the
validation draws none with each other (``tests/test_seeds.py`` checks it; it also checks that
the functions and the command line default to these constants).

Two seed spaces, which share nothing:

* **sampler seeds**: :func:`training.requests.random_problems` with seed ``s`` draws q0 from
  ``s``, qc from ``s + 1`` and the rest from ``s + 2`` (:func:`sampler_seeds`);
  ``hfm build-db --seed s`` draws q0 from ``s`` and qc from ``s + 1``;
* **HFM-v0 episode seeds**: ``env.reset(seed=s)`` (the reach is
  ``sample_reach(np.random.default_rng(s), difficulty)``, so the tracker's tuning reaches are
  episodes too). Three ranges hold everything from issue 21 on: :data:`ENV_DEV_EPISODES`
  (development), :data:`ENV_VALIDATION_EPISODES` (validation) and :data:`ENV_TEST_EPISODES`
  (test). Older uses below 600,000 (builds, training, the tuning of the policy and the
  tracker, the re-planning test set and its calibration) keep their seeds.

``hfm bench soak`` draws its requests from ``np.random.default_rng([seed, i])`` (a third,
separate space). Not a draw, and so not here: the fixed generator of the global solve's extra
start perturbations (``planners.optimal``, part of the solver, the same for every request).

Units: none (seeds and episode indices).
"""

from __future__ import annotations

# ----------------------------------------------------------------------------------------------
# HFM-v0 episode seeds: the three ranges
# ----------------------------------------------------------------------------------------------

#: development episodes: diagnosis and tuning. They hold the former "held-out" episodes
#: 600000-600199 (:data:`FORMER_HELD_OUT_EPISODES`), the repro seeds of issue 21
#: (:data:`REPRO_EPISODES`) and the 2,000 soak episodes 700000-701999 of an earlier soak run
ENV_DEV_EPISODES = range(600_000, 800_000)
#: validation episodes: model and agent selection (``train-rl``'s evaluation callback, DAgger's
#: choice of iteration, the choice among trained agents)
ENV_VALIDATION_EPISODES = range(800_000, 900_000)
#: test episodes: the published env tables only (``hfm rollout`` figures, the env columns of
#: ``hfm bench compare``, ``hfm bench reach``, ``hfm bench soak --target policy``)
ENV_TEST_EPISODES = range(1_000_000, 1_100_000)

# ----------------------------------------------------------------------------------------------
# HFM-v0 episode seeds: build and training
# ----------------------------------------------------------------------------------------------

#: build: ``hfm build-replan-db``, HFM-v0 episodes 0-799 (difficulty 1)
REPLAN_DB_EPISODES = range(0, 800)
#: build: ``hfm build-replan-db --beta-range 0,1`` (the re-planning database over beta), HFM-v0
#: episodes 0-1999 (difficulty 1; the first 800 are the re-planning database's)
REPLAN_BETA_DB_EPISODES = range(0, 2000)
#: training: ``hfm train-rl --seed`` (the agent's initialisation; its training envs are seeded
#: ``seed .. seed + n_envs - 1``, their later episodes continue those streams). The ranges below
#: are laid out for seeds in :data:`SB3_SEEDS`
SB3_SEED = 0
#: training: the ``train-rl --seed`` values for which every ``train-rl`` range below stays disjoint
#: from the evaluation ranges
SB3_SEEDS = range(0, 10_000)
#: training: ``hfm train-rl --bc-episodes M``: behaviour-cloning episodes ``SB3_BC_SEED + seed ..``
#: (20000-20499 for seed 0 and up to 500 episodes)
SB3_BC_SEED = 20_000
#: validation: ``hfm train-rl``'s evaluation callback (it keeps the best model): one env seeded
#: ``SB3_EVAL_SEED + seed``, its later episodes that seed's stream
SB3_EVAL_SEED = ENV_VALIDATION_EPISODES.start
#: validation: every seed the evaluation callback can take (``SB3_EVAL_SEED + seed``, seed in
#: :data:`SB3_SEEDS`)
SB3_EVAL_EPISODES = range(SB3_EVAL_SEED, SB3_EVAL_SEED + len(SB3_SEEDS))
#: training: the training envs (``train-rl --seed`` 0, up to 8 envs) and the behaviour-cloning
#: episodes (up to 500); the evaluation callback's seed is :data:`SB3_EVAL_EPISODES`
SB3_TRAIN_EPISODES = (range(SB3_SEED, SB3_SEED + 8), range(SB3_BC_SEED, SB3_BC_SEED + 500))
#: ``hfm train-rl --dagger-iterations K --dagger-episodes M``: (training) the agent's labelled
#: episodes 30000-39999 (iteration i >= 1 runs 30000 + (i - 1) M ...; K x M up to 10,000) and
#: (validation: DAgger keeps the best iteration) the evaluation episodes of every iteration,
#: 810000-810999 (the first ``--eval-episodes``)
SB3_DAGGER_EPISODES = (range(30_000, 40_000), range(810_000, 811_000))

# ----------------------------------------------------------------------------------------------
# HFM-v0 episode seeds: development
# ----------------------------------------------------------------------------------------------

#: development: ``hfm rollout --seed`` and :func:`training.rollout.rollout` by default (a look
#: at the policy is a development run; published figures name a test seed)
ENV_DEV_SEED = ENV_DEV_EPISODES.start
#: development: the former "held-out" episodes, on which defects were found and fixed (600003,
#: 600027, 600035, 600047, 600109, 600018) and the shipped SAC agent was chosen among four runs
FORMER_HELD_OUT_EPISODES = range(600_000, 600_200)
#: development: the repro seeds of issue 21 (difficulty 2, spline, seed 779004; difficulty 3,
#: spline, ``end="action"``, seeds 781000-781024)
REPRO_EPISODES = (range(779_004, 779_005), range(781_000, 781_025))
#: development: the tuning of the reference policy and the tracker (docs/env.md), HFM-v0
#: episodes 300000-300039, 400000-400199 and 500000-500199
POLICY_TUNING_EPISODES = (range(300_000, 300_040), range(400_000, 400_200), range(500_000, 500_200))
#: development: the tracker's tuning reaches (``sample_reach(np.random.default_rng(seed), d)``,
#: seeds 0-299, N(0, 2 mm) noise; :class:`hfm_env.tracker.Tracker`, docs/env.md), the reaches of
#: episodes 0-299
TRACKER_TUNING_REACHES = range(0, 300)
#: development: the 10,000 reaches over which the difficulty-3 movement times were measured
#: (``hfm_env.reach``'s module docstring and ``FITTS_DURATION_RANGE``), seeds 0-9999
REACH_STATISTICS_REACHES = range(0, 10_000)
#: development: ``hfm bench env`` (steps per second only: no success figure is read from these
#: episodes), env seed 0 and its stream; vector sub-env i seeded ``seed + i``
BENCH_ENV_SEED = 0

# ----------------------------------------------------------------------------------------------
# HFM-v0 episode seeds: validation
# ----------------------------------------------------------------------------------------------

#: validation: the choice among trained agents or policy settings (``hfm rollout --seed 820000``);
#: the chosen one is then scored once on :data:`SB3_TEST_EPISODES`
AGENT_VALIDATION_EPISODES = range(820_000, 830_000)
#: validation: the re-planning beta network's conservative output (``hfm calibrate-stretch
#: --replan``: HFM-v0 episodes 200000 on, up to 1,000), held out from building and testing. (Its
#: episode 200014 also served a diagnosis: planners/reference.py, tests/test_reference_policy.py)
REPLAN_CALIBRATION_SEED = 200_000
REPLAN_CALIBRATION_EPISODES = range(REPLAN_CALIBRATION_SEED, REPLAN_CALIBRATION_SEED + 1000)

# ----------------------------------------------------------------------------------------------
# HFM-v0 episode seeds: test
# ----------------------------------------------------------------------------------------------

#: test: the published ``hfm rollout`` figures (the reference policy at every difficulty and
#: family, the SB3 agents: the same episodes), ``hfm rollout --seed 1000000``; up to 10,000
ROLLOUT_TEST_SEED = ENV_TEST_EPISODES.start
ROLLOUT_TEST_EPISODES = range(ROLLOUT_TEST_SEED, ROLLOUT_TEST_SEED + 10_000)
#: test: the SB3 agents' figures (``hfm rollout --policy sb3 --seed 1000000 --episodes 200``)
SB3_TEST_EPISODES = range(ROLLOUT_TEST_SEED, ROLLOUT_TEST_SEED + 200)
#: test: ``hfm bench reach`` (the oracle's bound on the episodes of the rollout figures)
REACH_TEST_SEED = ROLLOUT_TEST_SEED
#: test: the env columns of ``hfm bench compare`` (``--episodes`` up to 10,000)
ENV_TEST_SEED = ENV_TEST_EPISODES.start + 10_000
ENV_COMPARE_TEST_EPISODES = range(ENV_TEST_SEED, ENV_TEST_SEED + 10_000)
#: test: ``hfm bench soak --target policy``: episode i runs env seed
#: ``SOAK_POLICY_SEED_BASE + seed + i`` (``--seed`` + ``--episodes`` up to 80,000)
SOAK_POLICY_SEED_BASE = ENV_TEST_EPISODES.start + 20_000
SOAK_POLICY_EPISODES = range(SOAK_POLICY_SEED_BASE, ENV_TEST_EPISODES.stop)
#: test: HFM-v0 episodes whose reference-policy requests form the re-planning set of ``hfm bench
#: compare`` and of ``hfm bench beta --replan`` (up to 1,000 episodes)
REPLAN_TEST_SEED = 100_000
REPLAN_TEST_EPISODES = range(REPLAN_TEST_SEED, REPLAN_TEST_SEED + 1000)

# ----------------------------------------------------------------------------------------------
# sampler seeds (request draws)
# ----------------------------------------------------------------------------------------------

#: build: ``hfm build-db`` (the shipped 100 x 25, 60 x 15, 20 x 5 grids), sampler seeds 0 and 1
GRID_DB_SEED = 0
#: build: ``hfm build-beta-db`` (:mod:`training.data.beta_db`): q0 from 5000, qc from 5001, beta and
#: t_max from 5002
BETA_DB_SEED = 5000
#: build: ``hfm build-replan-db --beta-range``, the generator of the requests' beta (one draw per
#: request)
REPLAN_BETA_DB_SEED = 5100
#: training: ``hfm train-regressor --seed`` (the split, the initialisation and the batches)
REGRESSOR_SEED = 0
#: validation: the tuning draw of ``hfm bench paper``: k and lambda are chosen on it (sampler
#: seeds 2000-2002)
VALIDATION_SEED = 2000
#: validation: the beta network's conservative output (``hfm calibrate-stretch``; sampler seeds
#: 7100-7102: q0, qc, t_max), never the test draw
BETA_CALIBRATION_SEED = 7100
#: development: the draw on which the spline's number of pieces was chosen (30 pairs, sampler
#: seeds 4100-4101)
SPLINE_TUNING_SEED = 4100
#: development: the draw on which the beta network's size and training were chosen (``hfm bench
#: beta --seed 7000``; sampler seeds 7000-7002), never the test draw
BETA_TUNING_SEED = 7000
#: development: ``hfm bench nlp`` (sampler seeds 0-2, its start study's generator 5, its
#: neighbours' generator 7). The planner's number of starts (``planners.optimal.DEFAULT_STARTS``)
#: was chosen on this draw, so its tables are development figures
NLP_SEED = 0
#: development: ``hfm sample`` and ``hfm workspace`` (examples and the workspace figure)
ILLUSTRATION_SEED = 0
#: test: the draw of ``hfm bench paper`` and the paper set of ``hfm bench compare`` (sampler
#: seeds 1000-1002)
TEST_SEED = 1000
#: test: the requests of ``hfm bench time`` (sampler seeds 3000-3001: q0, qc)
TIME_SEED = 3000
#: test: the draw of ``hfm bench beta`` (sampler seeds 6000-6002: q0, qc, t_max)
BETA_TEST_SEED = 6000
#: test: ``hfm bench soak``'s request stream (``np.random.default_rng([seed, i])``; planner and
#: online targets), and the offset of the policy target's env seeds from
#: :data:`SOAK_POLICY_SEED_BASE`
SOAK_SEED = 0


def sampler_seeds(seed: int) -> range:
    """The sampler seeds a :func:`training.requests.random_problems` draw with ``seed`` uses.

    Parameters
    ----------
    seed : int
        The draw's seed.

    Returns
    -------
    range
        ``seed .. seed + 2`` (q0, qc, the rest).
    """
    return range(seed, seed + 3)


# ----------------------------------------------------------------------------------------------
# the validation of the beta networks' constants (docs/results/beta_validation.md)
# ----------------------------------------------------------------------------------------------

#: validation: the rest-to-rest draw on which the beta network's conservative output (on or off)
#: is judged (``hfm bench beta --seed 7200 --output both``; sampler seeds 7200-7202: q0, qc,
#: t_max), disjoint from its calibration draw (:data:`BETA_CALIBRATION_SEED`), its tuning draw
#: and the test draw
BETA_VALIDATION_SEED = 7200
#: validation: HFM-v0 episodes whose reference-policy requests judge the re-planning beta network's
#: conservative output and its settle weight (``hfm bench beta --replan --seed 830000``; up to
#: 1,000 episodes), disjoint from its calibration episodes (:data:`REPLAN_CALIBRATION_EPISODES`),
#: from the databases' episodes and from the re-planning test set
REPLAN_VALIDATION_SEED = 830_000
REPLAN_VALIDATION_EPISODES = range(REPLAN_VALIDATION_SEED, REPLAN_VALIDATION_SEED + 1000)

# ----------------------------------------------------------------------------------------------
# The human-like hand model (``hfm_env.human``): one reach per seed, ``np.random.default_rng(s)``
# ----------------------------------------------------------------------------------------------

#: development: the calibration of ``HumanHandParams`` (``training.experiments.hand_calibration``)
HAND_DEV_REACHES = range(1_200_000, 1_210_000)
#: test: ``hfm bench hand``'s published statistics only
HAND_TEST_REACHES = range(1_300_000, 1_310_000)
#: build: the shipped example reach file ``hfm_env/assets/human_reaches.csv``
#: (``python -m training.data.reach_files``)
HAND_EXAMPLE_REACHES = range(1_400_000, 1_400_100)

# ----------------------------------------------------------------------------------------------
# Goal inference over a button layout (``hfm_env.goal``): one reach per seed (a human-like reach
# from an HFM-v0 rest point to a random button of the default layout, ``training.bench.goal``)
# ----------------------------------------------------------------------------------------------

#: development: the inference's path model, its temperature and commitment rule
GOAL_DEV_REACHES = range(1_500_000, 1_510_000)
#: validation: the calibration check (the probabilities' reliability)
GOAL_VALIDATION_REACHES = range(1_510_000, 1_520_000)
#: test: ``hfm bench goal``'s published figures only
GOAL_TEST_REACHES = range(1_600_000, 1_610_000)

# ----------------------------------------------------------------------------------------------
# HFMCockpit-v0 sessions (reset seeds; each session's reaches come from one draw of the seed's stream)
# ----------------------------------------------------------------------------------------------

#: development: diagnosis and tuning of the cockpit policies
COCKPIT_DEV_SESSIONS = range(1_700_000, 1_710_000)
#: validation: the choice among cockpit settings
COCKPIT_VALIDATION_SESSIONS = range(1_710_000, 1_720_000)
#: test: ``hfm bench cockpit``'s published figures only
COCKPIT_TEST_SESSIONS = range(1_800_000, 1_810_000)
