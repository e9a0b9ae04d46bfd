"""Thin wrapper: `python benchmarks/bench.py ARGS` is `mjx-regrasp bench ARGS` (mjx_regrasp/bench.py).

    python benchmarks/bench.py --mode closed_loop logged controller ceiling --impl jax warp \
        --batch 1024 4096 16384 [--set gait.max_visits=1] [--out benchmarks/results]
    python benchmarks/bench.py --mode mujoco_rollout sequential --batch 64
"""

import sys

from mjx_regrasp.study.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", *sys.argv[1:]]))
