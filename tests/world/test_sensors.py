"""Tactile, vision and joint readings against C MuJoCo, and the noise model's statistics."""

import functools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from mjx_regrasp.config import FINGERS, MAX_VISION_LATENCY_CYCLES, NoiseConfig
from mjx_regrasp.world import scene as scene_mod
from mjx_regrasp.world import sensors
from mjx_regrasp.world.params import section_from_config
from mjx_regrasp.world.sensors import read

pytestmark = pytest.mark.slow  # MuJoCo scenes and episode programs: the full suite only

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


STATE_FIELDS = ("qpos", "qvel", "act", "ctrl", "eq_active", "qacc_warmstart", "time")


def _put_state(d, md):
    """MJX data `d` (from scene.reset, batched or not) with C MuJoCo's state `md` put in."""
    return d.replace(**{k: jnp.broadcast_to(jnp.asarray(getattr(md, k), getattr(d, k).dtype), getattr(d, k).shape)
                        for k in STATE_FIELDS})


def _mjx_at(scene, md):
    """The MJX-JAX state at `md` through the shared jitted forward (mjx.put_data's data has
    other array types, which would compile forward once more)."""
    return scene_mod.forward(scene.model, _put_state(scene_mod.reset(scene), md))


@pytest.fixture(scope="module")
def mjx_state(scene, held_state):
    return _mjx_at(scene, held_state)


@pytest.fixture(scope="module")
def observe_fn(scene):
    return jax.jit(lambda d, k, n: read(scene, d, k, n))


@pytest.fixture(scope="module")
def observe_step(scene, mjx_state):
    """One cycle of the sensors at the held state, the noise an argument: one compile for the
    tests of calibration and of vision's rate and latency."""
    return jax.jit(lambda s, k, t, noise: sensors.observe(scene, s, mjx_state, k, noise, t))


def _c_contacts(scene, md):
    """Per finger: normal force (mj_contactForce), position, normal (tip -> object) and the
    whole force on the object, world."""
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
                sign = 1 if c.geom1 == tip else -1  # the frame's normal points from geom1 to geom2
                out[f] = (f6[0], c.pos.copy(), sign * c.frame[:3], sign * (f6[:3] @ c.frame.reshape(3, 3)))
    return out


def _to_palm(scene, p):
    return scene.index.palm_rot.T @ (p - scene.index.palm_pos)


def test_readings_match_c_mujoco(scene, held_state, mjx_state, observe_fn):
    obs = observe_fn(mjx_state, jax.random.PRNGKey(0), NO_NOISE)
    ref = _c_contacts(scene, held_state)
    assert set(ref) == set(FINGERS)
    assert bool(jnp.all(obs.in_contact))
    for i, f in enumerate(FINGERS):
        force, pos, normal, vector = ref[f]
        assert float(obs.normal_force_n[i]) == pytest.approx(force, abs=FORCE_TOL_N)
        np.testing.assert_allclose(np.asarray(obs.contact_force_n[i]), scene.index.palm_rot.T @ vector,
                                   atol=FORCE_TOL_N)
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
    # the fingertips' forces carry the object's weight (palm -y is down; 0.5 s after release)
    weight = scene.mj_model.body_subtreemass[b] * np.linalg.norm(scene.mj_model.opt.gravity)
    np.testing.assert_allclose(np.asarray(obs.contact_force_n).sum(0), [0.0, weight, 0.0], atol=0.03)


@pytest.fixture(scope="module")
def free_state(scene, held_state):
    """The held state with the object 10 cm lower: nothing touches."""
    md = mujoco.MjData(scene.mj_model)
    md.qpos[:] = held_state.qpos
    md.qpos[scene.index.object_qpos[2]] -= 0.1
    mujoco.mj_forward(scene.mj_model, md)
    return _mjx_at(scene, md)


def test_no_contact_without_noise_reads_zero(free_state, observe_fn):
    obs = observe_fn(free_state, jax.random.PRNGKey(1), NO_NOISE)
    assert not bool(jnp.any(obs.in_contact))
    assert float(jnp.abs(obs.contact_pos_m).max()) == 0.0
    assert float(jnp.abs(obs.normal_force_n).max()) == 0.0
    assert float(jnp.abs(obs.contact_force_n).max()) == 0.0


@functools.cache
def _batch_fn(scene):
    """read over a batch of keys, the state and noise as arguments: one compile for every call."""
    return jax.jit(jax.vmap(lambda d, k, noise: read(scene, d, k, noise), in_axes=(None, 0, None)))


def _noise_batch(scene, d, noise):
    return _batch_fn(scene)(d, jax.random.split(jax.random.PRNGKey(0), N_KEYS), noise)


def test_contact_presence_comes_from_the_measured_force(scene, free_state, mjx_state):
    """Out of contact the force reading is noise (mean 0, the configured sigma) and a contact
    is reported where that reading passes the threshold: P(N(0, 0.1) > 0.2) = 2.28 %; in a
    2 N grasp every reading passes. A reported contact gives a position, none gives zeros."""
    noise = NoiseConfig()  # force_std_n 0.1, touch_threshold_n 0.2
    free = _noise_batch(scene, free_state, section_from_config(noise))
    f = np.asarray(free.normal_force_n)
    assert abs(f.mean()) < 4 * noise.force_std_n / np.sqrt(f.size)
    np.testing.assert_allclose(f.std(), noise.force_std_n, rtol=0.03)
    on = np.asarray(free.in_contact)
    np.testing.assert_array_equal(on, f > noise.touch_threshold_n)
    p = 0.0228  # 1 - Phi(2)
    assert abs(on.mean() - p) < 4 * np.sqrt(p * (1 - p) / on.size)
    pos = np.asarray(free.contact_pos_m)
    assert np.all(np.abs(pos[~on]) == 0.0) and np.all(np.linalg.norm(pos[on], axis=-1) > 0)
    held = _noise_batch(scene, mjx_state, section_from_config(noise))
    assert bool(jnp.all(held.in_contact))


def test_calibration_biases_are_constant_per_episode_and_of_the_configured_size(scene, mjx_state, observe_fn,
                                                                              observe_step):
    """A bias is drawn once from the episode key: the same in every cycle of an episode, its
    magnitude as configured (pose and tactile offsets), +- the joint bias on every encoder."""
    noise = section_from_config(NoiseConfig(contact_pos_std_m=0.0, force_std_n=0.0, object_pos_bias_m=0.002,
                                            object_rot_bias_rad=0.02, joint_angle_bias_rad=0.02,
                                            contact_pos_bias_m=0.001))
    clean = observe_fn(mjx_state, jax.random.PRNGKey(0), NO_NOISE)
    s0 = sensors.init(scene, mjx_state, jax.random.PRNGKey(5), noise)
    readings = []
    s = s0
    for t in range(3):
        s, o = observe_step(s, jax.random.PRNGKey(100 + t), jnp.asarray(t), noise)
        readings.append(o)
    for o in readings:
        assert np.linalg.norm(np.asarray(o.object_pos_m - clean.object_pos_m)) == pytest.approx(0.002, abs=1e-6)
        dq = np.abs(np.dot(np.asarray(o.object_quat), np.asarray(clean.object_quat)))
        assert 2 * np.arccos(min(dq, 1.0)) == pytest.approx(0.02, abs=1e-4)
        np.testing.assert_allclose(np.abs(np.asarray(o.joint_pos_rad - clean.joint_pos_rad)), 0.02, atol=1e-6)
        np.testing.assert_allclose(np.linalg.norm(np.asarray(o.contact_pos_m - clean.contact_pos_m), axis=-1),
                                   0.001, atol=1e-6)
        np.testing.assert_array_equal(np.asarray(o.joint_pos_rad), np.asarray(readings[0].joint_pos_rad))
    other = sensors.init(scene, mjx_state, jax.random.PRNGKey(6), noise).calibration
    assert not np.allclose(np.asarray(other.object_pos_m), np.asarray(s0.calibration.object_pos_m))


def test_vision_arrives_at_its_rate_and_latency(scene, mjx_state, observe_step):
    """30 Hz against 100 Hz control, 3 cycles of latency: a frame is captured in cycles
    0, 4, 7, 10, ... (t * 0.01 s * 30 crosses an integer) and delivered 3 cycles later;
    between deliveries the observation repeats the last frame. The latency is traced: 0, 3 and
    the longest run one compiled program, and the delivered frames are the same, shifted."""
    captured = [t for t in range(20) if t == 0 or np.floor(t * 0.3 + 1e-6) > np.floor((t - 1) * 0.3 + 1e-6)]
    seen = {}
    for late in (0, 3, MAX_VISION_LATENCY_CYCLES):
        noise = section_from_config(NoiseConfig(object_pos_std_m=0.001, vision_rate_hz=30.0,
                                                vision_latency_cycles=late))
        s = sensors.init(scene, mjx_state, jax.random.PRNGKey(0), noise)
        fresh, pos = [], []
        for t in range(20):
            s, o = observe_step(s, jax.random.PRNGKey(t), jnp.asarray(t), noise)
            fresh.append(bool(o.vision_fresh))
            pos.append(np.asarray(o.object_pos_m))
        assert [t for t in range(20) if fresh[t]] == [t + late for t in captured if t + late < 20]
        for t in range(1, 20):
            if not fresh[t]:
                np.testing.assert_array_equal(pos[t], pos[t - 1])
        seen[late] = pos
        if late == 0:
            compiled = observe_step._cache_size()  # the first latency's programs
    np.testing.assert_array_equal(seen[3][3:], seen[0][:-3])  # the same frames, 3 cycles later
    assert observe_step._cache_size() == compiled  # other latencies: no new compile


def test_noise_has_configured_mean_and_sigma(scene, mjx_state, observe_fn):
    noise = NoiseConfig(contact_pos_std_m=0.003, force_std_n=0.1, object_pos_std_m=0.002,
                        object_rot_std_rad=0.01, joint_angle_std_rad=0.004)
    clean = observe_fn(mjx_state, jax.random.PRNGKey(0), NO_NOISE)
    batch = _noise_batch(scene, mjx_state, section_from_config(noise))
    checks = [
        (batch.contact_pos_m - clean.contact_pos_m, noise.contact_pos_std_m),
        (batch.normal_force_n - clean.normal_force_n, noise.force_std_n),
        (batch.contact_force_n - clean.contact_force_n, noise.force_std_n),  # isotropic: every palm axis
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
    jx = read(scene, _mjx_at(scene, md), jax.random.PRNGKey(0), NO_NOISE)
    d = _put_state(scene_mod.reset(warp_scene, 1), md)  # warp runs batched
    d = jax.jit(jax.vmap(mjx.forward, in_axes=(None, 0)))(warp_scene.model, d)
    wp = jax.tree.map(lambda x: x[0], jax.vmap(lambda dd: read(warp_scene, dd, jax.random.PRNGKey(0), NO_NOISE))(d))
    np.testing.assert_array_equal(np.asarray(jx.in_contact), np.asarray(wp.in_contact))
    np.testing.assert_allclose(np.asarray(jx.normal_force_n), np.asarray(wp.normal_force_n), atol=0.02)
    np.testing.assert_allclose(np.asarray(jx.contact_force_n), np.asarray(wp.contact_force_n), atol=0.02)
    np.testing.assert_allclose(np.asarray(jx.contact_pos_m), np.asarray(wp.contact_pos_m), atol=1e-5)
    np.testing.assert_allclose(np.asarray(jx.contact_normal), np.asarray(wp.contact_normal), atol=1e-3)
