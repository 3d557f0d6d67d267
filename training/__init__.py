"""training: data generation, learned predictors and benchmarks over :mod:`hfm_env`
and :mod:`planners`, and the ``hfm`` command line (:mod:`training.cli`)."""
