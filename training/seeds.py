"""Every seed that builds, trains, tunes or evaluates, in one place.

Held-out means held out: the evaluation draws below share no seed with anything that
built a database, trained a network or an agent, or tuned a hyper-parameter.
``tests/test_seeds.py`` checks that the ranges are disjoint.

Samplers: :func:`training.bench.nlp.random_problems` with seed ``s`` draws q0 from
``s``, qc from ``s + 1`` and the rest from ``s + 2``; ``hfm build-db --seed s`` draws
q0 from ``s`` and qc from ``s + 1``. Env episodes are ``env.reset(seed=s)``.
"""

from __future__ import annotations

#: ``hfm build-db`` (the shipped 100 x 25, 60 x 15, 20 x 5 grids): sampler seeds 0 and 1
GRID_DB_SEED = 0
#: ``hfm build-beta-db`` (:mod:`training.data.beta`): q0 from 5000, qc from 5001, beta and t_max from 5002
BETA_DB_SEED = 5000
#: ``hfm build-replan-db``: HFM-v0 episodes 0-799 (difficulty 1)
REPLAN_DB_EPISODES = range(0, 800)
#: ``hfm build-replan-db --beta-range 0,1`` (the re-planning database over beta): HFM-v0 episodes
#: 0-1999 (difficulty 1; the first 800 are the re-planning database's)
REPLAN_BETA_DB_EPISODES = range(0, 2000)
#: ``hfm build-replan-db --beta-range``: the generator of the requests' beta (one draw per request)
REPLAN_BETA_DB_SEED = 5100
#: ``hfm train-rl``: training envs seeded 0-7 (``--n-envs`` up to 8; their later episodes continue those
#: streams), the EvalCallback env 10000, behaviour-cloning episodes 20000-20499 (``--bc-episodes`` up to 500)
SB3_TRAIN_EPISODES = (range(0, 8), range(10_000, 10_001), range(20_000, 20_500))
#: ``hfm train-rl --dagger-iterations K --dagger-episodes M``: the agent's labelled episodes 30000-39999
#: (iteration i >= 1 runs 30000 + (i - 1) M ...; K x M up to 10,000), each iteration evaluated on
#: episodes 40000-40999 (the first ``--eval-episodes``)
SB3_DAGGER_EPISODES = (range(30_000, 40_000), range(40_000, 41_000))
#: held-out HFM-v0 episodes of the SB3 agents' figures (``hfm rollout --policy sb3 --seed 600000 --episodes 200``)
SB3_TEST_EPISODES = range(600_000, 600_200)
#: tuning draw of ``hfm bench paper``: k and lambda are chosen on it (sampler seeds 2000-2002)
VALIDATION_SEED = 2000
#: test draw of ``hfm bench paper`` and the paper set of ``hfm bench compare`` (sampler seeds 1000-1002)
TEST_SEED = 1000
#: requests of ``hfm bench time`` (sampler seeds 3000-3001: q0, qc)
TIME_SEED = 3000
#: the draw on which the spline's number of pieces was chosen (30 pairs, sampler seeds 4100-4101)
SPLINE_TUNING_SEED = 4100
#: test draw of ``hfm bench beta`` (sampler seeds 6000-6002: q0, qc, t_max)
BETA_TEST_SEED = 6000
#: the draw on which the beta network's size and training were chosen (``hfm bench beta --seed 7000``;
#: sampler seeds 7000-7002), never the test draw
BETA_TUNING_SEED = 7000
#: the validation draw of the beta network's conservative output (``hfm calibrate-stretch``; sampler
#: seeds 7100-7102: q0, qc, t_max), never the test draw
BETA_CALIBRATION_SEED = 7100
#: the validation episodes of the re-planning beta network's conservative output
#: (``hfm calibrate-stretch --replan``: HFM-v0 episodes 200000 on), held out from building and testing
REPLAN_CALIBRATION_SEED = 200_000
#: held-out HFM-v0 episodes whose reference-policy requests form the re-planning set of ``hfm bench compare``
REPLAN_TEST_SEED = 100_000
#: held-out HFM-v0 episodes of the env columns of ``hfm bench compare``
ENV_TEST_SEED = 900_000


def sampler_seeds(seed: int) -> range:
    """The sampler seeds a :func:`training.bench.nlp.random_problems` draw with ``seed`` uses."""
    return range(seed, seed + 3)
