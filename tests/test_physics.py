"""MJX physics of the scene against C MuJoCo, and the fixed/released phases of the paper."""

import functools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from mjx_regrasp import scene as scene_mod

CYCLES = 60  # 300 physics steps of 2 ms
QPOS_TOL_X64 = 1e-5  # same algorithms in float64: agreement to solver tolerance
SENSOR_TOL_X64_N = 1e-3
QPOS_TOL_F32 = 2e-3  # float32 constraint solve on stiff contacts: measured 5e-4 over 300 steps
SENSOR_TOL_F32_N = 0.02  # after release; measured 3e-3 N
QPOS_TOL_WARP = 2e-4  # warp float32: measured ~1e-5
SENSOR_TOL_WARP_N = 5e-3


def _mj_rollout(scene, cycles, fixed_cycles=None):
    m = scene.mj_model
    d = scene_mod.mj_reset(scene)
    fixed_cycles = cycles if fixed_cycles is None else fixed_cycles
    for t in range(cycles):
        d.eq_active[scene.index.hold_weld] = int(t < fixed_cycles)
        for _ in range(scene.cfg.sim.substeps):
            mujoco.mj_step(m, d)
    return d


@functools.cache
def _scan_fn(scene):
    """jit(scan over cycles) with per-cycle servo targets and weld switch."""

    def run(d, zs, fixed):
        def body(dd, x):
            z, f = x
            dd = scene_mod.set_object_fixed(scene, dd, f)
            return scene_mod.step(scene, dd, z), None

        return jax.lax.scan(body, d, (zs, fixed))[0]

    return jax.jit(run)


def _hold_targets(scene, n):
    return jnp.tile(jnp.asarray(scene.ctrl0), (n, 1)), jnp.ones(n, bool)


def test_mjx_jax_matches_c_mujoco_in_float64(scene64):
    with jax.enable_x64(True):
        d = scene_mod.reset(scene64)
        zs, fixed = _hold_targets(scene64, CYCLES)
        d = _scan_fn(scene64)(d, zs, fixed)
        ref = _mj_rollout(scene64, CYCLES)
        np.testing.assert_allclose(np.asarray(d.qpos), ref.qpos, atol=QPOS_TOL_X64)
        np.testing.assert_allclose(np.asarray(d.sensordata), ref.sensordata, atol=SENSOR_TOL_X64_N)


def test_mjx_jax_float32_stays_close_to_c_mujoco(scene):
    """20 cycles welded, 40 released. While the object is welded the contact forces are
    statically indeterminate (weld + four contacts), so float32 and float64 solves pick
    different (equally valid) distributions, up to 1 N apart; the float64 test above checks
    that phase. Released, the forces are determined and float32 agrees to ~3e-3 N."""
    d = scene_mod.reset(scene)
    zs, _ = _hold_targets(scene, CYCLES)
    fixed = jnp.arange(CYCLES) < 20
    d = _scan_fn(scene)(d, zs, fixed)
    ref = _mj_rollout(scene, CYCLES, fixed_cycles=20)
    np.testing.assert_allclose(np.asarray(d.qpos), ref.qpos, atol=QPOS_TOL_F32)
    np.testing.assert_allclose(np.asarray(d.sensordata), ref.sensordata, atol=SENSOR_TOL_F32_N)


def test_mjx_warp_matches_c_mujoco(warp_scene):
    d = scene_mod.reset(warp_scene, 1)
    zs, fixed = _hold_targets(warp_scene, CYCLES)
    d = jax.vmap(_scan_fn(warp_scene), in_axes=(0, None, None))(d, zs, fixed)
    ref = _mj_rollout(warp_scene, CYCLES)
    np.testing.assert_allclose(np.asarray(d.qpos[0]), ref.qpos, atol=QPOS_TOL_WARP)
    np.testing.assert_allclose(np.asarray(d.sensordata[0]), ref.sensordata, atol=SENSOR_TOL_WARP_N)


def _object_world(scene, d):
    return np.asarray(d.xpos[scene.index.object_body])


def test_object_stays_put_while_fixed_and_is_held_after_release(scene):
    """Phase 1 then release: fingertips alone carry the sphere (no palm under it)."""
    d0 = scene_mod.reset(scene)
    start = _object_world(scene, d0)
    zs, fixed = _hold_targets(scene, CYCLES)
    d_fixed = _scan_fn(scene)(d0, zs, fixed)
    assert np.linalg.norm(_object_world(scene, d_fixed) - start) < 1e-3  # soft weld: ~0.4 mm
    d_rel = _scan_fn(scene)(d_fixed, zs, jnp.zeros(CYCLES, bool))
    assert np.linalg.norm(_object_world(scene, d_rel) - start) < 5e-3  # slow slip, no drop
    found = np.asarray(d_rel.sensordata[scene.index.touch_adr])
    assert (found > 0).all()


def test_object_falls_once_released_with_fingers_opened(scene):
    d0 = scene_mod.reset(scene)
    start = _object_world(scene, d0)
    kin = scene.kin
    open_z = jnp.where(jnp.asarray(kin.ctrl_lower) < 0, 0.0, kin.ctrl_lower)  # J3 = J2 = J1 = 0: fingers straight
    zs = jnp.concatenate([jnp.tile(jnp.asarray(scene.ctrl0), (10, 1)), jnp.tile(open_z, (CYCLES - 10, 1))])
    fixed = jnp.arange(CYCLES) < 10
    d = _scan_fn(scene)(d0, zs, fixed)
    fall = start[2] - _object_world(scene, d)[2]
    t = (CYCLES - 10) * scene.cfg.sim.control_dt_s
    assert fall > 0.25 * 9.81 * t**2  # at least half of free fall from rest
    assert (np.asarray(d.sensordata[scene.index.touch_adr]) == 0).all()


@pytest.mark.parametrize("batch", [3])
def test_batched_reset_is_identical_per_episode(scene, batch):
    d = scene_mod.reset(scene, batch)
    single = scene_mod.reset(scene)
    for i in range(batch):
        np.testing.assert_array_equal(np.asarray(d.qpos[i]), np.asarray(single.qpos))
