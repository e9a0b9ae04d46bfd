"""How fast the released sphere slides in a grasp held with FIXED servo targets (no
controller), in C MuJoCo: MuJoCo's friction is soft, so a sustained tangential load (here
the weight) makes a slow slip. Prints the object's vertical displacement and each contact's
angle out of the grasp plane once a second.

    python tools/hold_creep.py [--seconds 10] [--set sim.timestep_s=0.001 ...]
"""

from __future__ import annotations

import argparse

import mujoco
import numpy as np

from mjx_regrasp.backends.c_mujoco import MjView
from mjx_regrasp.config import load_config
from mjx_regrasp.world import scene as scene_mod
from mjx_regrasp.world.sensors import true_contacts


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=int, default=10)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    a = ap.parse_args(argv)
    cfg = load_config(overrides=a.set)
    sc = scene_mod.make_scene(cfg)
    m, d = sc.mj_model, scene_mod.mj_reset(sc)
    d.eq_active[sc.index.hold_weld] = 0
    y0 = None
    for second in range(a.seconds + 1):
        view = MjView.of(d)
        pos, _ = scene_mod.object_pose_palm(sc, view)
        c = true_contacts(sc, view)
        force, cpos = c.force_n, c.pos_m
        rel = np.asarray(cpos) - np.asarray(pos)
        elev = np.degrees(np.arcsin(np.clip(rel[:, 1] / np.maximum(np.linalg.norm(rel, axis=1), 1e-9), -1, 1)))
        y = float(pos[1])
        y0 = y if y0 is None else y0
        forces = np.array2string(np.asarray(force), precision=2)
        print(f"t {second:3d} s  object dy {1e3 * (y - y0):7.3f} mm  contact elevation (deg) "
              f"{np.array2string(elev, precision=2)}  normal force (N) {forces}")
        for _ in range(round(1.0 / cfg.sim.timestep_s)):
            mujoco.mj_step(m, d)


if __name__ == "__main__":
    main()
