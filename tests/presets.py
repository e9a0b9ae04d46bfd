"""Tiny-episode presets shared by the tests: the same programs as full episodes (one finger
visit, short phases), so behaviour is checked at a fraction of the compile and run time."""

from mjx_regrasp.config import merge_overrides
from mjx_regrasp.sweep_spec import parse_sweep

# the default sim.impl is "auto" (C MuJoCo on a CPU): tests of MJX pin its backend
MJX_JAX = "sim.impl=jax"

# one finger visit of 110 control cycles, as config overrides (`load_config(overrides=...)`)
TINY = [MJX_JAX, "gait.max_visits=1", "gait.fixed_cycles=10", "gait.settle_cycles=20", "gait.relax_cycles=20",
        "gait.move_cycles=20", "gait.regrip_cycles=20", "explore.max_cycles=20"]
TINY_BASE = merge_overrides({}, TINY)  # the same, as a sweep file's [base] table

# a notebook-sized episode: one visit with a longer move and exploration (150 cycles)
SHORT = [MJX_JAX, "episode.batch=2", "gait.max_visits=1", "gait.fixed_cycles=10", "gait.settle_cycles=20",
         "gait.relax_cycles=20", "gait.move_cycles=30", "explore.max_cycles=40", "gait.regrip_cycles=20"]

# the paper's bounds and what a held, rotated episode must show (tests of whole episodes)
POSITION_BOUND_M = 1e-3  # the paper: < 0.1 cm
ORIENTATION_BOUND_RAD = 0.01  # the paper: < 0.01 rad
ROTATION_TOL_RAD = 0.00873  # 0.5 deg: achieved vs commanded 4 x 5 deg
FORCE_RMS_MAX_N = 0.2  # planned vs true normal force of the passive fingers


# the same on C MuJoCo (the CPU default): sweep machinery that does not depend on the
# physics backend is tested here, at a fraction of an MJX compile (the controller alone)
TINY_C_BASE = merge_overrides(TINY_BASE, ["sim.impl=mujoco"])


def tiny_spec(**kw):
    """The tests' reference sweep: TINY episodes on C MuJoCo, 2 kp_pos points x 3 episodes,
    chunks of 2 (`base=TINY_BASE` for MJX-JAX)."""
    d = {"name": "t", "base": TINY_C_BASE, "episodes_per_point": 3, "seed": 1, "chunk_size": 2,
         "grid": [{"key": "controller.kp_pos", "values": [0.5, 0.8]}]}
    return parse_sweep(d | kw)
