"""mjx_regrasp: batched MJX simulation of in-hand regrasping of unknown objects.

Block diagram (one module per concept of the paper):
    scene       the world: hand + sphere, MJX model, grasp, weld, physics substeps
    sensors     tactile / vision / joint readings with noise -> Observation
    kinematics  the hand's own model: fingertip FK, Jacobians, damped-least-squares IK
"""

import ctypes.util as _ctypes_util
import os as _os

# Headless rendering by default (no display on CI or GPU machines); a user's choice wins.
# Only where libEGL exists: `import mujoco` itself fails with MUJOCO_GL=egl and no libEGL.
if _ctypes_util.find_library("EGL"):
    _os.environ.setdefault("MUJOCO_GL", "egl")

from .config import FINGERS, Config, ConfigError, load_config  # noqa: E402
from .kinematics import HandKinematics  # noqa: E402
from .scene import ModelError, Scene, make_scene, mj_reset, reset, set_object_fixed, step  # noqa: E402
from .sensors import NoiseParams, Observation, observe  # noqa: E402

__version__ = "0.1.0"
__all__ = [
    "FINGERS", "Config", "ConfigError", "load_config", "HandKinematics", "ModelError", "Scene",
    "make_scene", "mj_reset", "reset", "set_object_fixed", "step", "NoiseParams", "Observation", "observe",
]
