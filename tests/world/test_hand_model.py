"""The hand's MJCF read into the controller's model (world.hand_model) against C MuJoCo
(mj_kinematics, mj_jac), and the stored copy the controller's tests use."""

import os

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from mjx_regrasp.config import FINGERS
from mjx_regrasp.controller import kinematics as K
from mjx_regrasp.world import hand_model
from mjx_regrasp.world import scene as scene_mod
from mjx_regrasp.world.params import section_from_config
from mjx_regrasp.world.scene import build_hand_model
from mjx_regrasp.world.sensors import read

pytestmark = pytest.mark.slow  # MuJoCo scenes and episode programs: the full suite only

POS_TOL_M = 1e-5  # float32 forward kinematics of a ~10 cm chain: ~1e-7 relative
JAC_TOL_M = 1e-4  # per radian; float32 hinge axes and anchors after five rotations
# the grasp's normal forces come from MJX's iterative float32 constraint solve, whose sums XLA
# may order by the CPU's vector width: a host of another CPU read them 2.5e-4 N off the stored ones
SOLVER_FORCE_TOL_N = 1e-3


@pytest.fixture(scope="module")
def hand():
    m = build_hand_model()
    return m, hand_model.from_mj_model(m)


def _random_q(kin, rng):
    lo, hi = np.asarray(kin.joint_lower), np.asarray(kin.joint_upper)
    return lo + (hi - lo) * rng.uniform(size=lo.shape)


def _mj_at(m, q):
    d = mujoco.MjData(m)
    d.qpos[hand_model.hand_joint_qpos_adr(m)] = q
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    return d


def _palm(m, d):
    b = m.body(K.PALM_BODY).id
    return d.xpos[b], d.xmat[b].reshape(3, 3)


def test_tip_centres_match_c_mujoco(hand):
    m, kin = hand
    fk = jax.jit(K.tip_centres)
    rng = np.random.default_rng(0)
    for _ in range(10):
        q = _random_q(kin, rng)
        d = _mj_at(m, q)
        p0, r0 = _palm(m, d)
        ref = np.stack([r0.T @ (d.site(f"{f}_tip_centre").xpos - p0) for f in FINGERS])
        np.testing.assert_allclose(np.asarray(fk(kin, jnp.asarray(q))), ref, atol=POS_TOL_M)


def test_contact_point_jacobians_match_mj_jac(hand):
    m, kin = hand
    jac_fn = jax.jit(K.point_jacobians)
    rng = np.random.default_rng(1)
    dof = np.array([m.joint(j).dofadr[0] for j in K.HAND_JOINTS])
    for _ in range(5):
        q = _random_q(kin, rng)
        d = _mj_at(m, q)
        p0, r0 = _palm(m, d)
        # a point on each fingertip surface, as a contact would be
        normals = rng.normal(size=(4, 3))
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        pts_palm = np.asarray(K.contact_points(kin, jnp.asarray(q), jnp.asarray(normals)))
        ours = np.asarray(jac_fn(kin, jnp.asarray(q), jnp.asarray(pts_palm)))
        for i, f in enumerate(FINGERS):
            jp = np.zeros((3, m.nv))
            body = m.site(f"{f}_tip_centre").bodyid[0]
            mujoco.mj_jac(m, d, jp, None, p0 + r0 @ pts_palm[i], body)
            ref = r0.T @ jp[:, dof]
            np.testing.assert_allclose(ours[i], ref, atol=JAC_TOL_M)
            other = [k for k, j in enumerate(K.HAND_JOINTS) if j not in K.FINGER_JOINTS[f]]
            assert np.all(ours[i][:, other] == 0)  # uncoupled fingers: block diagonal


def test_the_controller_tests_hand_is_the_mjcf_hand_and_its_grasp(cfg):
    """tests/controller/hand_fixture.py's arrays are this MJCF's hand model and a clean
    reading of the default grasp on MJX-JAX (the controller's tests need no simulator)."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "controller"))
    import hand_fixture

    sc = scene_mod.make_scene(cfg)
    clean = section_from_config(cfg.noise)._replace(contact_pos_std_m=jnp.asarray(0.0),
                                                    force_std_n=jnp.asarray(0.0))
    obs = read(sc, scene_mod.reset(sc), jax.random.PRNGKey(0), clean)
    now = hand_fixture.arrays(sc.kin, sc.ctrl0, obs)
    if os.environ.get("MJX_REGRASP_WRITE_FIXTURES") == "1":
        np.savez_compressed(hand_fixture.PATH, **now)
    with np.load(hand_fixture.PATH) as stored:
        assert sorted(stored.files) == sorted(now), "rewrite it: MJX_REGRASP_WRITE_FIXTURES=1 pytest -k fixture"
        for k, v in now.items():
            tol = SOLVER_FORCE_TOL_N if k in ("obs.normal_force_n", "obs.contact_force_n") else 1e-6
            np.testing.assert_allclose(stored[k], v, atol=tol,
                                       err_msg=f"{k}: MJX_REGRASP_WRITE_FIXTURES=1 writes it")
