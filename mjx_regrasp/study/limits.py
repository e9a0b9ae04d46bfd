"""Sizes refused up front: a batch or a sweep plan that would not fit in this machine's
memory is a ConfigError (exit 2) naming what it needs, the limit and how to split it,
before anything is allocated or written.

The estimates are per episode, from what a run holds at its peak: the physics state, the
controller's and scorer's state, and with a log its rows (measured peak resident memory:
C MuJoCo 1.4 MiB an episode of one finger visit with its log on the 2-core CPU, between
batches of 8 and 64; MJX-Warp 118 KiB an episode without a log on an H100, 65536 episodes in
7.4 GiB). A log row is counted by its fields (`world.episode.LogRow`) and the logged cycles.
"""

from __future__ import annotations

import os

import jax

from mjx_regrasp.config import Config, ConfigError
from mjx_regrasp.controller import gait
from mjx_regrasp.world.episode import LogRow, controller_spec

MIB = 2**20
# peak resident bytes per episode without its log, with a margin of about 2x over the measured
STATE_BYTES = {"mujoco": 2 * MIB, "jax": 4 * MIB, "warp": 1 * MIB}
ROW_BYTES = 4 * len(LogRow._fields) * 8  # a log row: its fields at up to 8 float32 each
STORE_ROW_BYTES = 4096  # one episode of a sweep: its plan entry, its table row, pandas' copies
USABLE = 0.8  # of the memory available now


def available_bytes() -> int:
    """Memory this process can still use: the host's MemAvailable (Linux), else its
    physical memory; on a GPU the device's limit."""
    dev = jax.devices()[0]
    if dev.platform != "cpu":
        stats = dev.memory_stats() or {}
        if "bytes_limit" in stats:
            return int(stats["bytes_limit"])
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")


def episode_bytes(cfg: Config, with_log: bool, n_logs: int) -> int:
    """Estimated peak bytes of one episode of `cfg` (impl resolved)."""
    impl = cfg.sim.impl if cfg.sim.impl in STATE_BYTES else "jax"
    qpos = 4 * 64 if cfg.episode.log_qpos else 0
    return STATE_BYTES[impl] + (n_logs * (ROW_BYTES + qpos) if with_log else 0)


def _gib(b: float) -> str:
    return f"{b / 2**30:.1f} GiB"


def check_batch(n: int, cfg: Config, with_log: bool, what: str, n_logs: int | None = None) -> None:
    """Refuse `n` episodes of cfg in one call where they would not fit."""
    if n_logs is None:
        n_logs = -(-gait.schedule(controller_spec(cfg)).total // cfg.episode.log_every)
    per = episode_bytes(cfg, with_log, n_logs)
    need, have = n * per, USABLE * available_bytes()
    if need > have:
        most = max(int(have // per), 1)
        raise ConfigError(f"{what}={n}: {n} episodes at once need about {_gib(need)} ({per / MIB:.1f} MiB each), "
                          f"more than the {_gib(have)} this machine can use; run at most {most} at a time (a sweep "
                          f"file with episodes_per_point and chunk_size <= {most} splits any number into chunks)")


def check_plan(total_episodes: int) -> None:
    """Refuse a sweep whose plan and episode table alone would not fit."""
    need, have = total_episodes * STORE_ROW_BYTES, USABLE * available_bytes()
    if need > have:
        raise ConfigError(f"the sweep has {total_episodes:,} episodes; its plan and episode table need about "
                          f"{_gib(need)}, more than the {_gib(have)} this machine can use; fewer points or "
                          f"episodes_per_point (at most {int(have // STORE_ROW_BYTES):,} episodes in one store)")
