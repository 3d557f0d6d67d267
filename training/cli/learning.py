"""``hfm train-regressor``, ``hfm calibrate-stretch``, ``hfm train-rl``, ``hfm rollout``: learned predictors and
policies on HFM-v0. Each sub-command's options are its config's fields (:mod:`training.config`)."""

from __future__ import annotations

import argparse

from training.config import command

#: sub-command -> its one-line help, its config (``module:Class``) and the function run on it
COMMANDS = {
    "train-regressor": (
        "fit the neural regressor (PyTorch MLP) to a database of optima",
        "training.train_regressor:RegressorConfig",
        "training.train_regressor:run",
    ),
    "calibrate-stretch": (
        "fit the conservative output of a network for every beta on a validation draw (checkpoint metadata)",
        "training.conservative_output:CalibrateConfig",
        "training.conservative_output:calibrate",
    ),
    "train-rl": (
        "train a stable-baselines3 agent (PPO or SAC) on HFM-v0",
        "training.train_rl:TrainRLConfig",
        "training.train_rl:run",
    ),
    "rollout": (
        "HFM-v0 episodes under a policy: success, safety, cost, latency",
        "training.rollout:RolloutConfig",
        "training.rollout:run",
    ),
}


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``train-regressor``, ``calibrate-stretch``, ``train-rl`` and ``rollout`` to the ``hfm`` sub-parsers."""
    for name, (help, config, run) in COMMANDS.items():
        command(sub, name, help, config, run)
