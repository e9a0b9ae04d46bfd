"""mjx_regrasp: batched MJX simulation of in-hand regrasping of unknown objects.

Four wings, each importing only the ones before it (tests/test_architecture.py):

  config/      the experiment's description: frozen, validated sections (pure Python)
  controller/  the regrasp controller: pure JAX over Observations and its own spec
  world/       the hand and the object, grasp synthesis, the sensors' error model, episodes
  backends/    physics behind one protocol: MJX-JAX, MJX-Warp, C MuJoCo
  study/       sweeps, the results store, statistics, figures, the benchmark, the CLI

Names below are loaded on first use, so `import mjx_regrasp.controller` does not import
the simulator.
"""

import ctypes.util as _ctypes_util
import importlib as _importlib
import os as _os

# Headless rendering by default (no display on CI or GPU machines); a user's choice wins.
# Only where libEGL exists: `import mujoco` itself fails with MUJOCO_GL=egl and no libEGL.
if _ctypes_util.find_library("EGL"):
    _os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"

_EXPORTS = {
    "FINGERS": "config", "Config": "config", "ConfigError": "config", "load_config": "config",
    "fastest_impl": "world.scene", "resolve_impl": "world.scene",
    "Params": "world.params", "Observation": "controller.observation", "HandKinematics": "controller.kinematics",
    "Controller": "controller.core", "ControllerSpec": "controller.spec", "ModelError": "world.scene",
    "Scene": "world.scene", "make_scene": "world.scene", "mj_reset": "world.scene", "reset": "world.scene",
    "set_object_fixed": "world.scene", "step": "world.scene", "observe": "world.sensors",
    "Episode": "world.episode", "controller_spec": "world.episode", "metrics": "world.episode",
    "run_batch": "study.experiments", "reproduce": "study.experiments", "run_sweep": "study.sweep",
    "load_sweep": "study.sweep_spec",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        value = getattr(_importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
