"""Physics backends behind one protocol: an episode batch compiled for MJX-JAX (model
variants stacked), MJX on one model (warp), or C MuJoCo on all host cores around the same
batched controller.

    xla       devices, sharding, the compilation cache, compiler options
    models    batched MJX model variants (object and grasp values per episode)
    c_mujoco  the C MuJoCo driver
    runtime   the one compiled, cached batch program
"""
