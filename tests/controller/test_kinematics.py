"""The controller's hand kinematics: analytic Jacobians against differentiated FK, the
coupling, DLS IK, limits (the stored hand; tests/world/test_hand_model.py holds it against
C MuJoCo)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_regrasp.config import FINGERS
from mjx_regrasp.controller import kinematics as K


def _random_q(kin, rng):
    lo, hi = np.asarray(kin.joint_lower), np.asarray(kin.joint_upper)
    return lo + (hi - lo) * rng.uniform(size=lo.shape)


def test_analytic_jacobians_equal_differentiated_forward_kinematics(hand):
    """The hinge velocity fields (axis x (p - anchor)) against jax.jacfwd of the chains' FK."""
    kin = hand[0]
    rng = np.random.default_rng(7)
    for _ in range(3):
        q = jnp.asarray(_random_q(kin, rng))
        hs = K.hand_state(kin, q)
        pts = hs.centres + jnp.asarray(rng.normal(size=(4, 3)) * 0.008)
        local = jnp.einsum("fji,fj->fi", hs.rot, pts - hs.origin)

        def attached(qq, local=local):
            r, t = K.distal_frames(kin, qq)
            return t + jnp.einsum("fij,fj->fi", r, local)

        ref = np.asarray(jax.jacfwd(attached)(q))  # (4, 3, 17)
        np.testing.assert_allclose(np.asarray(K.point_jacobians(kin, q, pts)), ref, atol=1e-6)
        np.testing.assert_allclose(np.asarray(K.jacobians_at(kin, hs, pts)),
                                   (ref @ np.asarray(kin.coupling)) * np.asarray(kin.act_mask)[:, None, :], atol=1e-6)


def test_finger_jacobian_has_that_fingers_joints_only(hand):
    kin = hand[0]
    q = jnp.asarray(_random_q(kin, np.random.default_rng(2)))
    pt = K.tip_centres(kin, q)
    for f in FINGERS:
        j = K.finger_jacobian(kin, q, f, pt[FINGERS.index(f)])
        assert j.shape == (3, len(K.FINGER_JOINTS[f]))


def test_manipulability_is_product_of_squared_singular_values():
    rng = np.random.default_rng(3)
    for k in (3, 4, 5):
        j = rng.normal(size=(3, k))
        s = np.linalg.svd(j, compute_uv=False)
        assert float(K.manipulability(jnp.asarray(j))) == pytest.approx(np.prod(s**2), rel=1e-4)
    assert float(K.manipulability(jnp.asarray(np.ones((3, 4))))) == pytest.approx(0.0, abs=1e-4)


def test_actuator_jacobian_equals_joint_jacobian_through_the_coupling(hand):
    kin = hand[0]
    q = jnp.asarray(_random_q(kin, np.random.default_rng(4)))
    pts = K.tip_centres(kin, q)
    ja = K.actuator_jacobians(kin, q, pts)
    jq = K.point_jacobians(kin, q, pts)
    # J1 = J2 = J0 / 2: a unit change of the tendon moves the tip like half a unit of each joint
    i = FINGERS.index("ff")
    a = K.HAND_ACTUATORS.index("A_FFJ0")
    j1, j2 = K.HAND_JOINTS.index("FFJ1"), K.HAND_JOINTS.index("FFJ2")
    np.testing.assert_allclose(ja[i][:, a], 0.5 * (jq[i][:, j1] + jq[i][:, j2]), atol=1e-6)


def test_dls_ik_reaches_a_reachable_target_within_limits(hand):
    kin = hand[0]
    rng = np.random.default_rng(5)
    q_goal = _random_q(kin, rng)
    z_goal = K.ctrl_from_joints(kin, jnp.asarray(q_goal))
    z_goal = K.clip_ctrl(kin, z_goal)
    targets = K.tip_centres(kin, K.joints_from_ctrl(kin, z_goal))
    z0 = 0.5 * (kin.ctrl_lower + kin.ctrl_upper)
    z = jax.jit(K.solve_tip_positions)(kin, targets, z0)
    reached = K.tip_centres(kin, K.joints_from_ctrl(kin, z))
    assert float(jnp.max(jnp.linalg.norm(reached - targets, axis=-1))) < 1e-4
    assert bool(jnp.all(z >= kin.ctrl_lower)) and bool(jnp.all(z <= kin.ctrl_upper))


def test_dls_step_is_the_damped_pseudo_inverse():
    rng = np.random.default_rng(6)
    j = np.zeros((4, 3, 14))
    for f in range(4):
        j[f, :, 3 * f : 3 * f + 3] = rng.normal(size=(3, 3))
    dx = rng.normal(size=(4, 3)) * 1e-3
    mu = 0.05
    dz = np.asarray(K.dls_step(jnp.asarray(j), jnp.asarray(dx), mu))
    ref = sum(j[f].T @ np.linalg.solve(j[f] @ j[f].T + mu**2 * np.eye(3), dx[f]) for f in range(4))
    np.testing.assert_allclose(dz, ref, rtol=1e-4, atol=1e-9)


def test_dls_step_within_limits_moves_the_free_joints_where_one_is_at_its_limit(hand):
    """An actuator at the end of its range that the step would drive further is left out,
    so the finger's other actuators make the motion; the plain step's share for it would be
    clipped away, and the tip would move less (the fore finger pinned on the object at its
    abduction limit, lifting off in the 720 deg runs' first RETURN)."""
    kin = hand[0]
    rng = np.random.default_rng(7)
    j = np.zeros((4, 3, 14))
    for f in range(4):
        j[f, :, 3 * f : 3 * f + 3] = rng.normal(size=(3, 3)) * 0.02  # ~2 cm lever arms
    jac = jnp.asarray(j)
    dx = jnp.asarray(rng.normal(size=(4, 3)) * 1e-4)
    mu = 0.01
    plain = K.dls_step(jac, dx, mu)
    mid = 0.5 * (kin.ctrl_lower + kin.ctrl_upper)
    every = jnp.ones(4, bool)
    # within the ranges: the same step as dls_step
    np.testing.assert_allclose(np.asarray(K.dls_step_within_limits(kin, jac, dx, mid, mu, every)), np.asarray(plain),
                               rtol=1e-6, atol=1e-12)
    # actuator 0 at the end its plain step points to: it gets no share, the others more
    at = 0
    z = mid.at[at].set(jnp.where(plain[at] < 0, kin.ctrl_lower[at], kin.ctrl_upper[at]))
    dz = K.dls_step_within_limits(kin, jac, dx, z, mu, every)
    assert float(dz[at]) == 0.0
    reach = lambda step: float(jnp.linalg.norm(jac[0] @ (K.clip_ctrl(kin, z + step) - z) - dx[0]))  # noqa: E731
    assert reach(dz) < reach(plain)
    # the other fingers are not affected
    np.testing.assert_allclose(np.asarray(dz[3:]), np.asarray(plain[3:]), rtol=1e-6, atol=1e-12)
    # a finger not chosen keeps the plain step (the clip then takes the limited share)
    others = jnp.array([False, True, True, True])
    np.testing.assert_allclose(np.asarray(K.dls_step_within_limits(kin, jac, dx, z, mu, others)), np.asarray(plain),
                               rtol=1e-6, atol=1e-12)


def test_hand_state_is_the_forward_kinematics_once(hand):
    """One HandState per cycle carries what FK and the Jacobians would recompute."""
    kin = hand[0]
    q = jnp.asarray(_random_q(kin, np.random.default_rng(5)))
    hs = K.hand_state(kin, q)
    np.testing.assert_allclose(np.asarray(hs.centres), np.asarray(K.tip_centres(kin, q)), atol=1e-7)
    pts = hs.centres + 0.005
    np.testing.assert_allclose(np.asarray(K.jacobians_at(kin, hs, pts)),
                               np.asarray(K.actuator_jacobians(kin, q, pts)), atol=1e-7)
