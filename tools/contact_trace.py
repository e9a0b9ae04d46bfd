"""Cycle by cycle through an episode: each finger's planned, measured and true normal force,
its true tangential against normal force, true contact, and the object's error against its
target (position, and orientation as a rotation vector in the object's own frame), on C MuJoCo
with every cycle logged. Shows which finger lets go and about which axis the object turns
away, where tools/limit_check.py finds no joint at a limit.

  .venv/bin/python tools/contact_trace.py --set object.shape=cylinder \\
      --set "object.half_extents_m=[0.02,0.02,0.025]" --every 20
"""

import argparse

import jax.numpy as jnp
import numpy as np

from mjx_regrasp.backends.xla import enable_compilation_cache
from mjx_regrasp.config import FINGERS, load_config
from mjx_regrasp.controller import gait
from mjx_regrasp.controller.spatial import quat_conj, quat_mul, quat_to_rotvec
from mjx_regrasp.study import experiments
from mjx_regrasp.world.episode import controller_spec


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episode", type=int, default=0)
    ap.add_argument("--every", type=int, default=10, help="print every this many cycles")
    ap.add_argument("--start", type=int, default=None, help="first cycle printed (default: the gait's start)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args()
    enable_compilation_cache()
    cfg = load_config(None, ["sim.impl=mujoco", *args.set, "episode.log_every=1"])
    m, log, _ = experiments.run_batch(cfg, episodes=[args.episode])
    s = gait.schedule(controller_spec(cfg))
    q, qt = jnp.asarray(log["object_quat"][0]), jnp.asarray(log["target_quat"][0])
    err_obj = np.asarray(quat_to_rotvec(quat_mul(quat_conj(qt), q)))  # the target's (object) frame
    touching = log["in_contact"][0].any(axis=1)
    t = np.arange(len(touching))
    lost = t[(t >= s.fixed) & ~touching]
    end = int(lost[0]) + 1 if lost.size else len(t)
    print(f"episode {args.episode}: held {not bool(m['dropped'][0])}, regrasps {int(m['regrasps_completed'][0])}, "
          f"no finger in contact from cycle {end - 1 if lost.size else '-'}; forces in FINGERS order {FINGERS}")
    for c in range(s.fixed + s.settle if args.start is None else args.start, end, args.every):
        r = {k: v[0][c] for k, v in log.items()}
        active = FINGERS[r["active"]] if r["active"] >= 0 else "-"
        print(f"{c:5d} {gait.PHASES[r['phase']]:7s} active {active} planned {np.round(r['planned_force_n'], 2)}"
              f" measured {np.round(r['measured_force_n'], 2)} true {np.round(r['true_force_n'], 2)}"
              f" tangential/normal {np.round(r['true_tangential_n'] / np.maximum(r['true_force_n'], 1e-9), 2)}"
              f" contact {r['in_contact'].astype(int)}"
              f" pos err mm {np.round((r['object_pos_m'] - r['target_pos_m']) * 1e3, 2)}"
              f" rot err (object frame) mrad {np.round(err_obj[c] * 1e3, 1)}")

if __name__ == "__main__":
    main()
