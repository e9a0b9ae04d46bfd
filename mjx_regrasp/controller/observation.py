"""What the controller may know of the world each cycle: the readings of real sensors.

This module imports JAX alone: the controller side of the package (kinematics, grasp
quality, force planner, local controller, exploration, gait, reposition, controller)
depends on it, never on the simulator (tests/test_architecture.py checks that importing
the controller does not load mujoco).
"""

from __future__ import annotations

from typing import NamedTuple

import jax


class Observation(NamedTuple):
    """Per fingertip in FINGERS order (T, F, M, R), palm frame. The force is read every
    cycle (noise included), as its normal part and as a vector; a contact is reported
    (in_contact) where the normal reading exceeds the touch threshold, and only then are its
    position and normal given (else zeros). The object pose is the last vision frame
    delivered (`vision_fresh`: a new one this cycle)."""

    in_contact: jax.Array  # (4,) bool, from the measured force
    contact_pos_m: jax.Array  # (4, 3) tactile array
    contact_normal: jax.Array  # (4, 3) unit, tip centre -> contact point
    normal_force_n: jax.Array  # (4,) scalar normal force reading
    contact_force_n: jax.Array  # (4, 3) force on the object (3-axis tip sensor; normal part: normal_force_n)
    object_pos_m: jax.Array  # (3,) visual tracking (latest delivered frame)
    object_quat: jax.Array  # (4,) visual tracking, w x y z
    vision_fresh: jax.Array  # () bool: the vision frame was delivered this cycle
    joint_pos_rad: jax.Array  # (17,) encoders, kinematics.HAND_JOINTS order
