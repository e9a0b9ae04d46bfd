"""Where chosen episodes reach their worst orientation error: per episode, the logged cycle,
gait phase, visit and active finger of the maximum over the manipulation phases, and the
visits ranked by their maxima (C MuJoCo, the batched controller).

  .venv/bin/python tools/worst_visits.py --episodes 47,14,63 --set gait.cycles=36 \
      --set gait.reposition=true --set episode.log_every=5 [--out log.npz]

The episode indices are the sweep's (their noise keys fold from the seed and the index), so
the worst episodes of a 64-episode run can be replayed alone.
"""

import argparse

import numpy as np

from mjx_regrasp.backends.xla import enable_compilation_cache
from mjx_regrasp.config import FINGERS, load_config
from mjx_regrasp.controller import gait
from mjx_regrasp.study import experiments
from mjx_regrasp.world.episode import controller_spec

FIELDS = ("t", "phase", "active", "orientation_error_rad", "position_error_m", "true_force_n", "planned_force_n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", required=True, help="comma-separated episode indices")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--out", help="npz of the logged fields")
    args = ap.parse_args()
    enable_compilation_cache()
    eps = [int(x) for x in args.episodes.split(",")]
    cfg = load_config(None, ["sim.impl=mujoco", *args.set])
    m, log, wall = experiments.run_batch(cfg, episodes=eps)
    if args.out:
        np.savez_compressed(args.out, **{k: log[k] for k in FIELDS})
    s = gait.schedule(controller_spec(cfg))
    t = log["t"][0]
    # the schedule's own visit index of each logged cycle
    visit = np.asarray(gait.at(s, t, cfg.gait.rotation_step_rad).visit)
    print(f"{len(eps)} episodes in {wall:.0f} s; the metric is over every cycle, the log every {cfg.episode.log_every}")
    for i, e in enumerate(eps):
        manip = log["phase"][i] >= gait.RELAX
        oe = np.where(manip, log["orientation_error_rad"][i], 0.0)
        j = int(np.argmax(oe))
        per_visit = np.array([oe[visit == k].max() for k in range(s.visits)])
        top = np.argsort(-per_visit)[:4]
        print(f"episode {e}: worst {m['orientation_error_max_rad'][i]:.4f} rad (logged {oe[j]:.4f} at cycle {t[j]}, "
              f"visit {visit[j]}, {gait.PHASES[log['phase'][i][j]]}, active {FINGERS[log['active'][i][j]]}), "
              f"held {not m['dropped'][i]}; next visits: "
              + ", ".join(f"{k} ({FINGERS[s.order[k % len(s.order)]]}) {per_visit[k]:.4f}" for k in top[1:]))


if __name__ == "__main__":
    main()
