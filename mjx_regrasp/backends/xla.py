"""Devices and XLA: the persistent compilation cache, several processes, sharding the
episode axis, and the compiler options of an episode's programs."""

from __future__ import annotations

import os
from pathlib import Path

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from mjx_regrasp.config import ConfigError, SimConfig

# several processes: the shortest compile kept (see enable_compilation_cache)
MULTI_PROCESS_MIN_COMPILE_S = 2.0


def enable_compilation_cache() -> None:
    """JAX's persistent cache (MJX_REGRASP_JAX_CACHE, default ~/.cache/mjx_regrasp/jax):
    a second run skips the slow CPU compiles. Every compile is kept: the grasp synthesis's IK
    programs (0.2-0.9 s each, about 3 s together on a 2-core CPU) fall under JAX's default
    1 s threshold. In a run of several processes only programs of over MULTI_PROCESS_MIN_COMPILE_S
    are kept: the episode programs, which run on each process's own devices; not the small
    programs whose collectives span the processes (the sweep's gathers, compiled in well under
    that), since a process that loaded a cached executable with such collectives waited for
    ever in its first one (a two-process sweep on one host)."""
    path = os.environ.get("MJX_REGRASP_JAX_CACHE", str(Path.home() / ".cache" / "mjx_regrasp" / "jax"))
    jax.config.update("jax_compilation_cache_dir", path)
    min_s = MULTI_PROCESS_MIN_COMPILE_S if jax.process_count() > 1 else 0.0
    jax.config.update("jax_persistent_cache_min_compile_time_secs", min_s)


def init_distributed(coordinator: str, num_processes: int, process_id: int) -> None:
    """Join a run of several processes (before any other JAX call). Arrays made without a
    device (mjx.put_model, jnp.asarray) then stay on this process's own first device: by
    default JAX would put them on the first device of all, which belongs to process 0."""
    jax.distributed.initialize(coordinator, num_processes=num_processes, process_id=process_id)
    jax.config.update("jax_default_device", jax.local_devices()[0])


def compiler_options(sim: SimConfig) -> dict[str, int] | None:
    """jax.jit's compiler_options for an episode's programs on this process's backend
    (`sim.cpu_opt_level` on a CPU; XLA's own elsewhere)."""
    return {"xla_backend_optimization_level": sim.cpu_opt_level} if jax.default_backend() == "cpu" else None


def episode_sharding(impl: str) -> NamedSharding | None:
    """Shard the episode (leading) axis over this process's devices: one Mesh axis,
    NamedSharding under jit (not pmap). None on a single device. Several processes each
    run their own part of a chunk on their own devices (study.sweep gathers them)."""
    devices = jax.local_devices()
    if len(devices) == 1:
        return None
    if impl == "warp":
        raise ConfigError("sim.impl='warp' runs on one device per process here; run one process per GPU")
    return NamedSharding(Mesh(np.array(devices), ("episodes",)), PartitionSpec("episodes"))


def padded_size(n: int, n_devices: int | None = None) -> int:
    """n rounded up to a multiple of this process's device count (every device gets as many
    episodes)."""
    d = jax.local_device_count() if n_devices is None else n_devices
    return -(-max(n, 1) // d) * d
