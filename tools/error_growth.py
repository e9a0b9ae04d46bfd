"""How the task's errors grow gait cycle by gait cycle, with and without a constant vision
bias, on C MuJoCo: per step sign and bias setting, the errors at the end of each gait cycle
(the object's position and orientation against the target, and the estimate's against the
truth), their least-squares growth per cycle over the held episodes, and the orientation
error that the rotation bias alone explains. A rotation bias tilts the axis the controller
turns the object about: turning by theta about an axis tilted by beta ends 2 sin(theta/2)
sin(beta) away from the turn it was asked for, and the controller cannot see it (its belief
is tilted by the same bias). With the bias about a uniformly random axis, beta = b |sin a|
(a the angle between that axis and the turn axis), mean b pi / 4.

  .venv/bin/python tools/error_growth.py --cycles 6 --step-deg 5 -5 --episodes 8
"""

import argparse
import math

import numpy as np

from mjx_regrasp.backends.xla import enable_compilation_cache
from mjx_regrasp.config import load_config
from mjx_regrasp.study import experiments

FIELDS = ("position_error_m", "orientation_error_rad", "estimate_pos_error_m", "estimate_rot_error_rad")


def cycle_ends(target_rot: np.ndarray, step_rad: float, cycles: int) -> list[int]:
    """Per gait cycle k = 1..cycles, the last logged row at which the target has turned by
    4 k steps (the last visit's MOVE done, the next cycle's not begun); -1 where never reached."""
    out = []
    for k in range(1, cycles + 1):
        rows = np.flatnonzero(np.abs(target_rot - 4 * k * step_rad) < 1e-4)
        out.append(int(rows[-1]) if rows.size else -1)
    return out


def growth(values: np.ndarray) -> float:
    """Least-squares slope per gait cycle of (episodes, cycles) values, over the episodes."""
    k = np.arange(1, values.shape[1] + 1)
    return float(np.mean([np.polyfit(k, v, 1)[0] for v in values]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=6)
    ap.add_argument("--step-deg", type=float, nargs="+", default=[5.0, -5.0])
    ap.add_argument("--episodes", type=int, default=8)
    ap.add_argument("--pos-bias-m", type=float, default=0.002)
    ap.add_argument("--rot-bias-rad", type=float, default=0.02)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args()
    enable_compilation_cache()
    programs: dict = {}
    settings = {"no bias": [], f"bias {args.pos_bias_m * 1e3:g} mm, {args.rot_bias_rad:g} rad": [
        f"noise.object_pos_bias_m={args.pos_bias_m}", f"noise.object_rot_bias_rad={args.rot_bias_rad}"]}
    for step_deg in args.step_deg:
        step = math.radians(step_deg)
        for name, extra in settings.items():
            cfg = load_config(overrides=["sim.impl=mujoco", f"gait.cycles={args.cycles}",
                                         f"gait.rotation_step_rad={step}", f"episode.batch={args.episodes}",
                                         *extra, *args.set])
            m, log, wall = experiments.run_batch(cfg, programs=programs)
            held = ~(m["dropped"] | m["diverged"])
            ends = np.array([cycle_ends(log["target_rotation_rad"][e], step, args.cycles)
                             for e in range(len(held))])
            ok = held & (ends >= 0).all(axis=1)
            print(f"\n{step_deg:+g} deg x {args.cycles} gait cycles, {name}: held {int(held.sum())}/{len(held)}, "
                  f"within both bounds {int(m['meets_bounds'].sum())}/{len(held)} ({wall:.0f} s)")
            if not ok.any():
                continue
            at = {f: np.array([log[f][e][ends[e]] for e in np.flatnonzero(ok)]) for f in FIELDS}
            for f in FIELDS:
                unit = "mm" if f.endswith("_m") else "mrad"
                v = at[f] * 1e3  # m -> mm, rad -> mrad
                print(f"  {f:24s} mean at cycle ends [{unit}] {np.round(v.mean(0), 2)}"
                      f"  growth {growth(v):+.3f} {unit}/cycle")
            theta = 4 * np.arange(1, args.cycles + 1) * abs(step)
            tilt = 2 * np.sin(theta / 2) * math.sin(float(cfg.noise.object_rot_bias_rad) * math.pi / 4)
            print(f"  the tilt a rotation bias explains [mrad] {np.round(tilt * 1e3, 2)}"
                  f"  growth {growth(tilt[None] * 1e3):+.3f} mrad/cycle")


if __name__ == "__main__":
    main()
