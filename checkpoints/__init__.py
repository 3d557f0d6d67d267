"""The shipped defaults: databases of optima, neural regressors and the RL agent.

Installed as the package ``hfm_checkpoints`` (package data, so that a plain
``pip install`` keeps them); :func:`path` finds a file, or in the folder named by the
environment variable ``HFM_CHECKPOINTS`` when it is set.

==============================  ====================================================
file                            what
==============================  ====================================================
``db_100x25.npz``               the paper's database, 100 x 25 (beta 0.5, t_max 2 s)
``db_60x15.npz``, ``db_20x5``   the paper's smaller databases
``db_replan.npz``               re-planning optima of HFM-v0 (moving starts)
``neural_100x25.safetensors``   MLP regressor fitted to ``db_100x25.npz``
``neural_replan.safetensors``   MLP regressor fitted to ``db_replan.npz``
``neural_beta.safetensors``     MLP regressor for every beta in [0, 1] (inputs q0, qd0, qc,
                                t_max, beta), fitted to the database of
                                ``hfm build-beta-db --n 50000 --workers 1 --out beta_50k.npz``
                                (seed 5000; 6.7 MB, not shipped: rebuild it with that command)
                                by ``hfm train-regressor --hidden 128,128,128 --epochs 2000``
``neural_replan_beta``          (``.safetensors``) re-planning MLP regressor for every beta in
                                [0, 1] (inputs q0, qd0, qc, t_max, beta; moving starts, t_max in
                                [0.1, 3] s), fitted
                                to ``hfm build-replan-db --episodes 2000 --beta-range 0,1
                                --workers 1 --out db_replan_beta.npz`` (episodes 0-1999, beta
                                seed 5100; 56,040 requests, 6.2 MB, not shipped) by
                                ``hfm train-regressor --hidden 128,128,128 --epochs 1500``
``ppo_hfm.zip``                 stable-baselines3 PPO agent on HFM-v0
==============================  ====================================================
"""

from __future__ import annotations

import os
import pathlib
from importlib import resources

#: environment variable naming a folder that replaces the shipped checkpoints
ENV_VAR = "HFM_CHECKPOINTS"


def path(name: str) -> pathlib.Path:
    """The path of the checkpoint file ``name`` (``$HFM_CHECKPOINTS/name`` when that is set).

    Examples
    --------
    >>> path("db_100x25.npz").name
    'db_100x25.npz'
    """
    root = os.environ.get(ENV_VAR)
    if root:
        return pathlib.Path(root) / name
    return pathlib.Path(str(resources.files(__name__).joinpath(name)))
