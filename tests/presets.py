"""Tiny-episode presets shared by the tests: the same programs as full episodes (one finger
visit, short phases), so behaviour is checked at a fraction of the compile and run time."""

import numpy as np

from mjx_regrasp.config import merge_overrides
from mjx_regrasp.study.sweep_spec import parse_sweep

# the default sim.impl is "auto" (C MuJoCo on a CPU): tests of MJX pin its backend
MJX_JAX = "sim.impl=jax"

# one finger visit of 110 control cycles, as config overrides (`load_config(overrides=...)`), on
# the paper's gait (R first, no RETURN): the machinery's tests; the default gait has its own
PAPER_GAIT = "gait.preset=paper"
TINY = [MJX_JAX, PAPER_GAIT, "gait.max_visits=1", "gait.fixed_cycles=10", "gait.settle_cycles=20",
        "gait.relax_cycles=20",
        "gait.move_cycles=20", "gait.regrip_cycles=20", "explore.max_cycles=20"]
TINY_BASE = merge_overrides({}, TINY)  # the same, as a sweep file's [base] table

# programs that tests of different modules share (compiled once: the persistent cache serves
# the second): MJX's batching test (test_rollout) and the CLI's hold job (test_cli) run one
# hold program, the default config's scene on MJX-JAX ...
HOLD_BATCH, HOLD_FIXED_CYCLES, HOLD_CYCLES, HOLD_SEED = 4, 5, 10, 3
# ... and the mirrored-task test (test_episode) and the CLI's episode command (test_cli,
# test_robustness) this many finger visits of the default gait
SHARED_VISITS = 2

# the paper's bounds and what a held, rotated episode must show (tests of whole episodes)
POSITION_BOUND_M = 1e-3  # the paper: < 0.1 cm
ORIENTATION_BOUND_RAD = 0.01  # the paper: < 0.01 rad
ROTATION_TOL_RAD = 0.00873  # 0.5 deg: achieved vs commanded 4 x 5 deg
FORCE_RMS_MAX_N = 0.2  # planned vs true normal force of the passive fingers


# the same on C MuJoCo (the CPU default): sweep machinery that does not depend on the
# physics backend is tested here, at a fraction of an MJX compile (the controller alone)
TINY_C_BASE = merge_overrides(TINY_BASE, ["sim.impl=mujoco"])


REFERENCE_KP_POS = 0.8  # one of the reference sweep's two gains: the point the MJX backends run again


def tiny_spec(**kw):
    """The tests' reference sweep: TINY episodes on C MuJoCo, 2 kp_pos points x 3 episodes,
    chunks of 2 (`base=TINY_BASE` for MJX-JAX)."""
    d = {"name": "t", "base": TINY_C_BASE, "episodes_per_point": 3, "seed": 1, "chunk_size": 2,
         "grid": [{"key": "controller.kp_pos", "values": [0.5, REFERENCE_KP_POS]}]}
    return parse_sweep(d | kw)


# Different vmap batch sizes reorder float32 sums in the contact solve and the dynamics
# amplifies that (measured: 2.5e-3 rad in the achieved rotation, i.e. 3 % of one 5 deg step, and
# 0.02 N in one episode's force-error RMS, for another chunk size and for a 2-device mesh alike).
# Per-episode values are therefore equal only to these tolerances in float32. Tolerances by unit:
# stability_branch_fraction counts exploring cycles below a threshold: where phi_s grazes it,
# float32 rounding moves the crossing by a few cycles (measured: 2 to 14 of an episode's 20
# between backends and device counts, every other value within its tolerance; MJX-Warp
# against C MuJoCo at the default friction, 0.3 against 1.0 in one episode of six). A
# per-episode count that flips where phi_s grazes the threshold is not an episode-by-episode
# quantity in float32, so only the batch's mean, which is what a sweep reports, is compared:
# within BRANCH_MEAN_ATOL (3 of 20 cycles; measured at most 0.12)
CHUNK_ATOL = {"_rad": 5e-3, "_m": 2e-4, "_n": 5e-2}
# explore_gain_time_i is when a noisy objective's best value arrived: a best that two cycles
# nearly share, or a gain near 0 (NaN where phi never rose), moves it by several cycles with
# float32 rounding (measured on the tiny reference sweep: 5.7 against 4.9 cycles for a 2-device
# mesh, 9.9 against 4.9 and a NaN against 18.3 for MJX-Warp). It is not an episode-by-episode
# quantity across backends or batch shapes; its definition is tested in tests/world/test_scoring.py
# and its batch invariance on C MuJoCo (bit for bit) in tests/study/test_sweep.py
NOT_PER_EPISODE = ("explore_gain_time_",)
BRANCH_MEAN_ATOL = 0.15
CHUNK_RTOL_OTHER = 0.1  # explore_phi_gain: finite differences of a noisy objective


def mj_held_rollout(scene, cycles, fixed_cycles=None):
    """C MuJoCo's reference of scene.open_loop at scene.held_targets: the grasp's servo
    targets (MjData's own after mj_reset) for `cycles` control cycles, the fixture's weld on
    for the first `fixed_cycles` (all by default). The final MjData."""
    import mujoco

    from mjx_regrasp.world import scene as scene_mod

    d = scene_mod.mj_reset(scene)
    fixed_cycles = cycles if fixed_cycles is None else fixed_cycles
    for t in range(cycles):
        d.eq_active[scene.index.hold_weld] = int(t < fixed_cycles)
        for _ in range(scene.cfg.sim.substeps):
            mujoco.mj_step(scene.mj_model, d)
    return d


def assert_equivalent(got, ref):
    """Same episodes; flags and counts equal, values within the float32 tolerances above.
    Every column is checked and every mismatch reported at once."""
    failures = []
    for c in ref.columns:
        if c.startswith(NOT_PER_EPISODE):
            assert c in got, c
            continue
        try:
            if ref[c].dtype == bool or np.issubdtype(ref[c].dtype, np.integer):
                assert (got[c] == ref[c]).all(), f"{c}: {got[c].tolist()} != {ref[c].tolist()}"
            elif c.endswith("branch_fraction"):
                assert abs(got[c].mean() - ref[c].mean()) <= BRANCH_MEAN_ATOL, \
                    f"{c}: batch mean {got[c].mean():.3f} against {ref[c].mean():.3f}"
            else:
                atol = next((v for k, v in CHUNK_ATOL.items() if c.endswith(k)), None)
                if atol is None:
                    np.testing.assert_allclose(got[c], ref[c], rtol=CHUNK_RTOL_OTHER, atol=0.05, err_msg=c)
                else:
                    np.testing.assert_allclose(got[c], ref[c], atol=atol, err_msg=c)
        except AssertionError as e:
            failures.append(str(e))
    assert not failures, "\n".join(failures)
