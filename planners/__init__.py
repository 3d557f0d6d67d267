"""planners: trajectory optimisation (casadi NLP), the database of optima and the
regression / neural predictors. Uses :mod:`hfm_env`'s robot model only."""
