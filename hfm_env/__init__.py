"""hfm_env: the HFM robot model, its kinematics and dynamics, safety limits,
workspace regions and (later) the MuJoCo Gymnasium environment.

This package knows nothing of :mod:`planners` or :mod:`training`.
"""

from hfm_env.model import ROBOT_XML, SCENE_XML, HFMParams, default_params, load_model

__all__ = ["ROBOT_XML", "SCENE_XML", "HFMParams", "default_params", "load_model"]
__version__ = "0.1.0"
