"""training: data generation, training, benchmarks, paper experiments, figures and the ``hfm`` CLI.

Uses :mod:`hfm_env` and :mod:`planners`: :mod:`training.data` (databases), :mod:`training.requests`
(request sets), :mod:`training.episode` (the episode loop), :mod:`training.policies`,
:mod:`training.train_regressor`, :mod:`training.train_rl`, :mod:`training.rollout`, :mod:`training.bench`,
:mod:`training.experiments`, :mod:`training.figures` and :mod:`training.cli`.
"""
