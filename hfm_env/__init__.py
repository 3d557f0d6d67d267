"""hfm_env: the robot, its world and the env.

The HFM robot model (one MJCF, one parameter object), its kinematics and dynamics, the
ISO/TS 15066 limits, the workspace regions, the user's hand, the trajectory math
(:mod:`hfm_env.trajectory`), the paper's settings (:mod:`hfm_env.settings`) and the MuJoCo
Gymnasium environment ``hfm_env/HFM-v0`` (registered on import).

This package knows nothing of :mod:`planners` or :mod:`training`.
"""

import importlib.metadata

import gymnasium

from hfm_env.model import ROBOT_XML, SCENE_XML, HFMParams, default_params, load_model

#: registered environment ids (``gymnasium.make`` works after ``import hfm_env``)
ENV_IDS = ("hfm_env/HFM-v0", "hfm_env/HFMCockpit-v0")
gymnasium.register(
    id="hfm_env/HFM-v0",
    entry_point="hfm_env.hfm_v0:HFMEnv",
    vector_entry_point="hfm_env.vector:HFMVectorEnv",
    max_episode_steps=300,
)
gymnasium.register(
    id="hfm_env/HFMCockpit-v0",
    entry_point="hfm_env.cockpit:HFMCockpitEnv",
    vector_entry_point="hfm_env.cockpit:HFMCockpitVectorEnv",
    max_episode_steps=3000,
)

__all__ = ["ENV_IDS", "ROBOT_XML", "SCENE_XML", "HFMParams", "default_params", "load_model"]
try:  # one version: the one of pyproject.toml, as installed
    __version__ = importlib.metadata.version("hfm")
except importlib.metadata.PackageNotFoundError:  # pragma: no cover - a source tree that is not installed
    __version__ = "0+unknown"
