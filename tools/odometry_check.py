"""How well the estimator's odometry reads the object's motion: per control cycle, the
rotation the odometry gave (before the creep factors k) against the object's true rotation
in that cycle (from the logged physics state), per gait phase; then how the residual
accumulates over windows of cycles (a white residual grows as sqrt(n), a drift as n).

    .venv/bin/python tools/odometry_check.py --episodes 4 [--set estimator.odometry=tips ...]

C MuJoCo, the batched controller, every cycle logged (episode.log_every=1, log_qpos).
"""

from __future__ import annotations

import argparse

import jax.numpy as jnp
import numpy as np

from mjx_regrasp.backends.xla import enable_compilation_cache
from mjx_regrasp.config import load_config
from mjx_regrasp.controller import gait
from mjx_regrasp.controller.spatial import quat_conj, quat_mul, quat_to_rotvec
from mjx_regrasp.study import experiments
from mjx_regrasp.world import scene as scene_mod
from mjx_regrasp.world.episode import controller_spec

WINDOWS = (10, 100, 400)  # cycles


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    a = ap.parse_args(argv)
    enable_compilation_cache()
    cfg = load_config(None, ["sim.impl=mujoco", *a.set, "episode.log_every=1", "episode.log_qpos=true"])
    idx = scene_mod.make_scene(cfg).index
    m, log, wall = experiments.run_batch(cfg, batch=a.episodes)
    q = jnp.asarray(log["qpos"][..., idx.object_qpos[3:7]])  # world frame
    true = np.asarray(quat_to_rotvec(quat_mul(q[:, 1:], quat_conj(q[:, :-1])))) @ idx.palm_rot  # palm frame
    odom = log["odom_rotvec_rad"][:, 1:]
    phase = log["phase"][0, 1:]
    resid = odom - true
    print(f"odometry {cfg.estimator.odometry}, {a.episodes} episodes, {wall:.0f} s; per cycle, palm frame")
    print("phase     cycles  |true| sum rad  |odom| sum rad  gain  residual rms/cycle rad"
          "  residual mean/cycle (x, y, z)")
    for k in (gait.SETTLE, gait.RELAX, gait.MOVE, gait.RETURN, gait.EXPLORE, gait.REGRIP):
        sel = phase == k
        if not sel.any():
            continue
        t, o, r = true[:, sel], odom[:, sel], resid[:, sel]
        gain = (o * t).sum() / max((t * t).sum(), 1e-30)  # the share of the true motion the odometry reads
        mean = ", ".join(f"{v:+.1e}" for v in r.mean((0, 1)))
        rms = np.sqrt((r ** 2).sum(-1).mean())
        print(f"{gait.PHASES[k]:8s} {sel.sum():7d}  {np.linalg.norm(t, axis=-1).sum(1).mean():14.4f}"
              f"  {np.linalg.norm(o, axis=-1).sum(1).mean():14.4f}  {gain:4.2f}  {rms:22.1e}  ({mean})")
    # per finger visit: the residual summed over each phase of the visit (a slip of the
    # passive fingers over the object reads as a turn that is not there)
    active = log["active"][0, 1:]
    cpt = log["contact_obj_m"][:, 1:]  # true contact points in the object frame
    print("visit (active finger)  phase     cycles  |true| turn rad  |accumulated residual| rad (mean, max over "
          "episodes)  the passive contacts' slide on the object over the phase, mm (per finger, mean)")
    for f in dict.fromkeys(active[active >= 0].tolist()):
        for k in (gait.RELAX, gait.MOVE, gait.RETURN, gait.EXPLORE, gait.REGRIP):
            sel = (phase == k) & (active == f)
            if not sel.any():
                continue
            acc = np.linalg.norm(resid[:, sel].sum(1), axis=-1)
            ts = np.nonzero(sel)[0]
            slide_mm = np.linalg.norm(cpt[:, ts[-1]] - cpt[:, ts[0]], axis=-1).mean(0) * 1e3
            slide = "  ".join("-" if i == f else f"{v:.2f}" for i, v in enumerate(slide_mm))
            turn = np.linalg.norm(true[:, sel].sum(1), axis=-1).mean()
            print(f"{f:21d}  {gait.PHASES[k]:8s} {sel.sum():7d}  {turn:15.4f}  {acc.mean():.4f}, {acc.max():.4f}"
                  f"{'':44s}{slide}")
    sch = gait.schedule(controller_spec(cfg))
    r = resid[:, sch.fixed + sch.settle:]  # from the gait's first visit on
    c = np.cumsum(r, axis=1)
    white = np.sqrt((r ** 2).mean())
    for n in WINDOWS:
        d = c[:, n:] - c[:, :-n]
        print(f"over {n:4d} cycles: accumulated residual {np.sqrt((d ** 2).mean()):.1e} rad per axis "
              f"(white at the same per-cycle rms: {white * np.sqrt(n):.1e})")


if __name__ == "__main__":
    main()
