"""Per finger visit: where each true contact sits on the sphere and how close each finger's
actuators are to their limits, over several gait cycles, with C MuJoCo (sequential, ~15 s).

    python scripts/gait_drift.py [--set gait.cycles=6] [--set gait.rotation_step_rad=0] ...
    python scripts/gait_drift.py --gravity 0 --set gait.rotation_step_rad=0   # no weight at all
    python scripts/gait_drift.py --impratio 10  # the softer friction of the default before 717f908
    python scripts/gait_drift.py --set gait.reposition=true --set gait.cycles=5  # 100 deg, no drop

Angles are measured about the object centre in the palm frame: `plane` is the angle in the
grasp plane (palm x-z, about the rotation axis, palm y), `elev` the angle out of it (palm y is
up: gravity is -y). `margin` is each actuator's target in [0, 1] of its range. This is the
evidence behind issue 3's note on multi-cycle drift: with the paper's gait the fingers ride
round with the object (and creep even at zero rotation) until the grasp fails after 7
regrasps; with `gait.reposition` each finger's angles come back every cycle.
`--gravity`, `--impratio` and `--noslip` change the C MuJoCo model of this diagnostic only
(the physics questions behind that note: is it the weight, is it MuJoCo's soft friction?).
"""

from __future__ import annotations

import argparse

import numpy as np

from mjx_regrasp.backends.c_mujoco import MjView, run_episode
from mjx_regrasp.backends.runtime import enable_compilation_cache
from mjx_regrasp.config import FINGERS, load_config
from mjx_regrasp.world import episode as episode_mod
from mjx_regrasp.world import params
from mjx_regrasp.world import scene as scene_mod
from mjx_regrasp.world.sensors import true_contacts


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--gravity", type=float, help="gravity magnitude, m/s^2 (the scene: 9.81)")
    ap.add_argument("--impratio", type=float, help="friction-to-normal impedance ratio (the scene: sim.impratio)")
    ap.add_argument("--noslip", type=int, help="C MuJoCo noslip iterations (MJX-JAX has none)")
    a = ap.parse_args(argv)
    enable_compilation_cache()
    cfg = load_config(overrides=["gait.cycles=6", *a.set])
    sc = scene_mod.make_scene(cfg)
    ep = episode_mod.Episode(sc)
    m = sc.mj_model
    if a.gravity is not None:
        m.opt.gravity[:] = [0.0, 0.0, -a.gravity]
    if a.impratio is not None:
        m.opt.impratio = a.impratio
    if a.noslip is not None:
        m.opt.noslip_iterations = a.noslip
    sch = ep.schedule
    lo, hi = np.asarray(sc.kin.ctrl_lower), np.asarray(sc.kin.ctrl_upper)
    mask = np.asarray(sc.kin.act_mask)

    def report(tag, s, md):
        view = MjView.of(md)
        pos, _ = scene_mod.object_pose_palm(sc, view)
        _, force, cpos, _ = true_contacts(sc, view)
        rel = np.asarray(cpos) - np.asarray(pos)
        plane = np.degrees(np.arctan2(rel[:, 2], rel[:, 0]))
        elev = np.degrees(np.arcsin(np.clip(rel[:, 1] / np.maximum(np.linalg.norm(rel, axis=1), 1e-9), -1, 1)))
        z01 = (np.asarray(s.ctrl.local.z) - lo) / (hi - lo)
        print(f"{tag:8s} rot {np.degrees(float(s.acc.rotation_achieved_rad)):6.1f} deg  "
              + "  ".join(f"{FINGERS[f]} {plane[f]:7.1f}/{elev[f]:5.1f} {float(force[f]):4.2f}N" for f in range(4))
              + "\n         margin " + "  ".join(f"{FINGERS[f]}:" + ",".join(f"{v:.2f}" for v in z01[mask[f]])
                                          for f in range(4)), flush=True)

    print("per finger: plane/elev angle (deg), true normal force")

    def on_cycle(t, state, data):
        u = t - sch.fixed - sch.settle
        if u == -1:
            report("start", state, data)
        elif u >= 0 and u % sch.visit_len == sch.visit_len - 1 and u < sch.visits * sch.visit_len:
            v = u // sch.visit_len
            report(f"v{v} {FINGERS[sch.order[v % len(sch.order)]]}", state, data)
        if bool(state.acc.dropped):
            report("DROPPED", state, data)
            return True
        return False

    s, _ = run_episode(ep, 0, params.from_config(cfg), model=m, on_cycle=on_cycle)
    print(f"dropped={bool(s.acc.dropped)} rotation={np.degrees(float(s.acc.rotation_achieved_rad)):.1f} deg "
          f"regrasps={int(s.acc.regrasps_completed)}")


if __name__ == "__main__":
    main()
