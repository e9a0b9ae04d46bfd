"""Which hand joints sit at an end of their range, and how hard each finger presses, at the
start, the end of RELAX, mid-MOVE and the end of MOVE of every finger visit (C MuJoCo, the
batched controller, logged qpos). Why a finger cannot relax or carry a turn shows here: a
relaxed finger that still presses its grip force with a joint at a limit.

  .venv/bin/python tools/limit_check.py --episodes 0,2,7 --set gait.rotation_step_rad=0.174533 \
      --set gait.move_speed_rad_s=0.1090830782496456 --set gait.reposition=true
"""

import argparse

import mujoco
import numpy as np

from mjx_regrasp.backends.xla import enable_compilation_cache
from mjx_regrasp.config import FINGERS, load_config
from mjx_regrasp.controller import gait
from mjx_regrasp.study import experiments
from mjx_regrasp.world import scene as scene_mod
from mjx_regrasp.world.episode import controller_spec


def hinge_table(model: mujoco.MjModel):
    """The hinge joints' names, qpos addresses and lower and upper limits."""
    hinges = [j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in hinges]
    lo, hi = model.jnt_range[hinges].T
    return names, model.jnt_qposadr[hinges], lo, hi


def at_limit(table, qpos: np.ndarray, margin: float) -> list[str]:
    """"NAME:f" for each hinge of `table` within `margin` of its range's ends (f: where in its
    range, 0 = lower, 1 = upper)."""
    names, adr, lo, hi = table
    frac = (qpos[adr] - lo) / (hi - lo)
    return [f"{n}:{f:.2f}" for n, f in zip(names, frac) if f < margin or f > 1 - margin]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", default="0,1,2", help="comma-separated episode indices")
    ap.add_argument("--margin", type=float, default=0.03, help="fraction of a joint's range counted as 'at a limit'")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args()
    enable_compilation_cache()
    eps = [int(x) for x in args.episodes.split(",")]
    cfg = load_config(None, ["sim.impl=mujoco", *args.set, "episode.log_every=1", "episode.log_qpos=true"])
    m, log, _ = experiments.run_batch(cfg, episodes=eps)
    table = hinge_table(scene_mod.make_scene(cfg).mj_model)
    s = gait.schedule(controller_spec(cfg))
    print(f"forces in FINGERS order {FINGERS}; joints within {args.margin:.0%} of a range end (0 = lower, 1 = upper)")
    for i, e in enumerate(eps):
        print(f"episode {e}: worst orientation error {m['orientation_error_max_rad'][i]:.4f} rad, "
              f"held {not m['dropped'][i]}")
        for v in range(s.visits):
            start = s.fixed + s.settle + v * s.visit_len
            marks = {"start": start, "relax end": start + s.relax - 1, "mid-move": start + s.relax + s.move // 2,
                     "move end": start + s.relax + s.move - 1}
            for label, c in marks.items():
                at = at_limit(table, log["qpos"][i][c], args.margin)
                print(f"  visit {v} ({FINGERS[s.order[v % len(s.order)]]}) {label:9s} cycle {c:5d}: force "
                      f"{np.round(log['true_force_n'][i][c], 2)} N, orientation error "
                      f"{log['orientation_error_rad'][i][c]:.4f} rad; at a limit: {', '.join(at) or '-'}")


if __name__ == "__main__":
    main()
