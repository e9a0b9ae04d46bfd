"""The controller: pure JAX over Observations and its own spec; it never loads the simulator
and never reads the world's config (tests/test_architecture.py).

    observation       what the controller may know each cycle
    spec, params      its static structure; its traced numbers
    spatial           quaternions, rotations, small vector helpers
    kinematics        the hand's own model: FK, Jacobians, DLS IK, HandState per cycle
    grasp_quality     phi_s, sigma_min, phi_m, the objectives
    force_planner     forces through the passive contacts' centroid
    estimation        object-state estimation: grasp odometry + vision, a Kalman filter
    exploration       Algorithm 1 (an optax gradient transformation)
    gait              the finger gait as a schedule over control cycles
    reposition        RETURN (gait.reposition, beyond the paper)
    local_controller  contact/force filters, eq. 1, composite command, IK
    core              the whole controller as one init/step
"""
