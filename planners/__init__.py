"""planners: trajectory optimisation (casadi NLP), the database of optima and the
regression / neural predictors. Uses :mod:`hfm_env`'s robot model only."""


def __getattr__(name: str):  # lazy: ``planners.ReferencePolicy`` without importing casadi eagerly
    if name == "ReferencePolicy":
        from planners.reference import ReferencePolicy

        return ReferencePolicy
    raise AttributeError(name)
