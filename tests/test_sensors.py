"""Tactile, vision and joint readings against C MuJoCo, and the noise model's statistics."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from mjx_regrasp import scene as scene_mod
from mjx_regrasp.config import FINGERS, NoiseConfig
from mjx_regrasp.params import section_from_config
from mjx_regrasp.sensors import observe

NO_NOISE = section_from_config(NoiseConfig(contact_pos_std_m=0.0, force_std_n=0.0))
DEFAULT_NOISE = section_from_config(NoiseConfig())
FORCE_TOL_N = 2e-3  # MJX float32 contact sensor vs mj_contactForce on the same state
POS_TOL_M = 2e-5
NORMAL_TOL = 1e-3  # sphere-sphere contact: the normal is the line of centres
N_KEYS = 4000


@pytest.fixture(scope="module")
def held_state(scene):
    """A C MuJoCo state 0.3 s after release (a real, loaded grasp)."""
    m = scene.mj_model
    md = scene_mod.mj_reset(scene)
    for _ in range(100):
        mujoco.mj_step(m, md)
    md.eq_active[scene.index.hold_weld] = 0
    for _ in range(150):
        mujoco.mj_step(m, md)
    mujoco.mj_forward(m, md)
    return md


@pytest.fixture(scope="module")
def mjx_state(scene, held_state):
    d = mjx.put_data(scene.mj_model, held_state)
    return jax.jit(mjx.forward)(scene.model, d)


@pytest.fixture(scope="module")
def observe_fn(scene):
    return jax.jit(lambda d, k, n: observe(scene, d, k, n))


def _c_contacts(scene, md):
    """Per finger: normal force (mj_contactForce), position and normal (tip -> object), world."""
    m = scene.mj_model
    obj = m.geom(scene_mod.OBJECT_GEOM).id
    out = {}
    for i in range(md.ncon):
        c = md.contact[i]
        for f in FINGERS:
            tip = m.geom(f"{f}_tip").id
            if {c.geom1, c.geom2} == {tip, obj}:
                f6 = np.zeros(6)
                mujoco.mj_contactForce(m, md, i, f6)
                n = c.frame[:3] * (1 if c.geom1 == tip else -1)
                out[f] = (f6[0], c.pos.copy(), n)
    return out


def _to_palm(scene, p):
    return scene.index.palm_rot.T @ (p - scene.index.palm_pos)


def test_readings_match_c_mujoco(scene, held_state, mjx_state, observe_fn):
    obs = observe_fn(mjx_state, jax.random.PRNGKey(0), NO_NOISE)
    ref = _c_contacts(scene, held_state)
    assert set(ref) == set(FINGERS)
    assert bool(jnp.all(obs.in_contact))
    for i, f in enumerate(FINGERS):
        force, pos, normal = ref[f]
        assert float(obs.normal_force_n[i]) == pytest.approx(force, abs=FORCE_TOL_N)
        np.testing.assert_allclose(np.asarray(obs.contact_pos_m[i]), _to_palm(scene, pos), atol=POS_TOL_M)
        np.testing.assert_allclose(np.asarray(obs.contact_normal[i]), scene.index.palm_rot.T @ normal, atol=NORMAL_TOL)
    b = scene.index.object_body
    np.testing.assert_allclose(np.asarray(obs.object_pos_m), _to_palm(scene, held_state.xpos[b]), atol=1e-6)
    palm_q = np.zeros(4)
    mujoco.mju_mat2Quat(palm_q, scene.index.palm_rot.reshape(-1))
    ref_q = np.zeros(4)
    mujoco.mju_mulQuat(ref_q, palm_q * np.array([1, -1, -1, -1]), held_state.xquat[b])
    np.testing.assert_allclose(np.abs(np.dot(np.asarray(obs.object_quat), ref_q)), 1.0, atol=1e-6)
    np.testing.assert_allclose(np.asarray(obs.joint_pos_rad), held_state.qpos[scene.index.hand_qpos], atol=1e-6)


def test_no_contact_reads_zero(scene, held_state, observe_fn):
    md = mujoco.MjData(scene.mj_model)
    md.qpos[:] = held_state.qpos
    md.qpos[scene.index.object_qpos[2]] -= 0.1  # object 10 cm lower: nothing touches
    mujoco.mj_forward(scene.mj_model, md)
    d = jax.jit(mjx.forward)(scene.model, mjx.put_data(scene.mj_model, md))
    obs = observe_fn(d, jax.random.PRNGKey(1), DEFAULT_NOISE)
    assert not bool(jnp.any(obs.in_contact))
    assert float(jnp.abs(obs.contact_pos_m).max()) == 0.0
    assert float(jnp.abs(obs.normal_force_n).max()) == 0.0


def _noise_batch(scene, d, noise, n=N_KEYS, seed=0):
    keys = jax.random.split(jax.random.PRNGKey(seed), n)
    return jax.jit(jax.vmap(lambda k: observe(scene, d, k, noise)))(keys)


def test_noise_has_configured_mean_and_sigma(scene, mjx_state, observe_fn):
    noise = NoiseConfig(contact_pos_std_m=0.003, force_std_n=0.1, object_pos_std_m=0.002,
                        object_rot_std_rad=0.01, joint_angle_std_rad=0.004)
    clean = observe_fn(mjx_state, jax.random.PRNGKey(0), NO_NOISE)
    batch = _noise_batch(scene, mjx_state, section_from_config(noise))
    checks = [
        (batch.contact_pos_m - clean.contact_pos_m, noise.contact_pos_std_m),
        (batch.normal_force_n - clean.normal_force_n, noise.force_std_n),
        (batch.object_pos_m - clean.object_pos_m, noise.object_pos_std_m),
        (batch.joint_pos_rad - clean.joint_pos_rad, noise.joint_angle_std_rad),
    ]
    for err, sigma in checks:
        err = np.asarray(err).reshape(N_KEYS, -1)
        # per component: mean within 4 standard errors, sigma within 6 % (chi^2, n = 4000: ~1.1 % sd)
        assert np.all(np.abs(err.mean(0)) < 4 * sigma / np.sqrt(N_KEYS))
        np.testing.assert_allclose(err.std(0), sigma, rtol=0.06)
    # orientation noise: rotation angle of q_clean^-1 q_noisy has mean sigma*sqrt(8/pi) (Maxwell)
    dots = np.abs(np.asarray(batch.object_quat) @ np.asarray(clean.object_quat))
    angles = 2 * np.arccos(np.clip(dots, -1, 1))
    assert angles.mean() == pytest.approx(noise.object_rot_std_rad * np.sqrt(8 / np.pi), rel=0.05)


def test_same_key_same_noise_and_keys_differ(scene, mjx_state, observe_fn):
    a = observe_fn(mjx_state, jax.random.PRNGKey(7), DEFAULT_NOISE)
    b = observe_fn(mjx_state, jax.random.PRNGKey(7), DEFAULT_NOISE)
    c = observe_fn(mjx_state, jax.random.PRNGKey(8), DEFAULT_NOISE)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    assert not np.array_equal(np.asarray(a.contact_pos_m), np.asarray(c.contact_pos_m))


def test_both_backends_read_the_same(scene, warp_scene):
    """Same state, both MJX backends: the readings the controller sees agree."""
    md = scene_mod.mj_reset(scene)
    for _ in range(200):
        mujoco.mj_step(scene.mj_model, md)
    readings = []
    for sc in (scene, warp_scene):
        d = scene_mod.reset(sc, 1)
        d = d.replace(qpos=jnp.asarray(md.qpos)[None], qvel=jnp.asarray(md.qvel)[None])
        d = jax.jit(jax.vmap(mjx.forward, in_axes=(None, 0)))(sc.model, d)
        readings.append(jax.vmap(lambda dd, sc=sc: observe(sc, dd, jax.random.PRNGKey(0), NO_NOISE))(d))
    jx, wp = readings
    np.testing.assert_array_equal(np.asarray(jx.in_contact), np.asarray(wp.in_contact))
    np.testing.assert_allclose(np.asarray(jx.normal_force_n), np.asarray(wp.normal_force_n), atol=0.02)
    np.testing.assert_allclose(np.asarray(jx.contact_pos_m), np.asarray(wp.contact_pos_m), atol=1e-5)
    np.testing.assert_allclose(np.asarray(jx.contact_normal), np.asarray(wp.contact_normal), atol=1e-3)
