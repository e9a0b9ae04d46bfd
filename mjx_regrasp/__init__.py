"""mjx_regrasp: batched MJX simulation of in-hand regrasping of unknown objects.

Block diagram (one module per concept of the paper), in the order data flows:

  the world (simulator side, imports mujoco)
    scene         hand + object, MJX model, initial grasp, weld, physics substeps
    models        batched model variants (object / grasp values per episode)
    hand_model    the hand's MJCF read into the controller's kinematic model
    sensors       mjx.Data -> Observation: tactile, vision, joints, noise from a key
  the controller (JAX only: never loads the simulator)
    observation   what the controller may know each cycle
    params        the traced numbers of an episode (from config.py's traced fields)
    kinematics    the hand's own model: FK, Jacobians, DLS IK, HandState per cycle
    grasp_quality phi_s, sigma_min, phi_m, the objectives
    force_planner forces through the passive contacts' centroid
    local_controller  contact/force filters, eq. 1, composite command, IK
    exploration   Algorithm 1 (an optax gradient transformation)
    gait          the finger gait as a schedule over control cycles
    reposition    RETURN (gait.reposition, beyond the paper)
    controller    the whole controller as one init/step over Observations
  episodes and drivers
    episode       sensors -> controller -> physics under lax.scan, metrics, logs
    rollout       the grasp-and-hold core job
    mujoco_driver the same episode on C MuJoCo (cross-check, baseline)
    runtime       the compiled, sharded, cached batch program
    store, stats  results on disk; the one summary with intervals
    sweep_spec, sweep, experiments, figures, cli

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
    "fastest_impl": "config",
    "Params": "params", "Observation": "observation", "HandKinematics": "kinematics",
    "Controller": "controller", "ModelError": "scene", "Scene": "scene", "make_scene": "scene",
    "mj_reset": "scene", "reset": "scene", "set_object_fixed": "scene", "step": "scene",
    "observe": "sensors", "Episode": "episode", "metrics": "episode", "run_batch": "experiments",
    "reproduce": "experiments", "run_sweep": "sweep", "load_sweep": "sweep_spec",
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
