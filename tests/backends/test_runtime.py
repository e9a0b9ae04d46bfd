"""The compiled batch program (runtime.py): reuse only for the same program, with the same
results as a fresh compile."""

import os
import subprocess
import sys

import numpy as np
import pytest
from presets import TINY, TINY_BASE

from mjx_regrasp.backends import runtime
from mjx_regrasp.config import load_config
from mjx_regrasp.study import experiments, sweep_spec

pytestmark = pytest.mark.slow  # MuJoCo scenes and episode programs: the full suite only


def test_run_batch_reuses_its_program_for_traced_changes_with_the_same_results():
    """A notebook changing a gain, or the seed (a tune's iterations), keeps the compiled
    program; the reused program computes exactly what a fresh compile for that gain or seed
    computes. On C MuJoCo, a notebook's default on a CPU (runtime's cache does not depend on
    the backend; the MJX programs' reuse is test_sweep's one-compile and resume tests)."""
    programs = {}
    tiny = TINY + ["sim.impl=mujoco"]  # the reference sweep's program (tests/conftest.py)
    m_a, _, _ = experiments.run_batch(load_config(overrides=tiny), 2, programs=programs)
    for change in ("controller.kp_pos=0.4", "episode.seed=5"):
        other = load_config(overrides=[*tiny, change])
        m_b, _, _ = experiments.run_batch(other, 2, programs=programs)
        assert len(programs) == 1, change
        m_fresh, _, _ = experiments.run_batch(other, 2)
        for k in m_b:
            np.testing.assert_array_equal(m_b[k], m_fresh[k], err_msg=f"{change}: {k}")
        assert not np.array_equal(m_a["orientation_error_max_rad"], m_b["orientation_error_max_rad"]), change


def test_program_key_changes_with_the_program_only():
    """Reused programs must be the same program: traced values (the seed among them) do not
    change the key; a static key, a model variant (and its order), the batch shape, the log or
    the device count do."""

    def key(padded=2, n_dev=1, with_log=False, **kw):
        d = {"name": "t", "base": TINY_BASE, "episodes_per_point": 3, "seed": 1, "chunk_size": 2,
             "grid": [{"key": "controller.kp_pos", "values": [0.5, 0.8]}]} | kw
        spec = sweep_spec.parse_sweep(d)
        pts = sweep_spec.points(spec)
        cfgs = [sweep_spec.point_config(spec, p) for p in pts]
        variants, _ = sweep_spec.group_variants(pts, cfgs, list(range(len(pts))))
        return runtime.program_key(variants, padded, with_log, n_dev)

    ref = key()
    assert key(grid=[{"key": "controller.kp_pos", "values": [0.3, 0.9]}]) == ref  # traced
    assert key(grid=[{"key": "noise.force_std_n", "values": [0.0, 0.2]}]) == ref  # traced
    assert key(grid=[{"key": "explore.objective", "values": ["manipulability", "stability"]}]) == ref  # traced
    assert key(base=TINY_BASE | {"gait": TINY_BASE["gait"] | {"move_cycles": 21}}) != ref
    assert key(base=TINY_BASE | {"explore": {"max_cycles": 21}}) != ref  # explore, but static
    assert key(grid=[{"key": "object.mass_kg", "values": [0.04, 0.05]}]) != ref  # model variants
    assert key(grid=[{"key": "object.mass_kg", "values": [0.05, 0.04]}]) != key(
        grid=[{"key": "object.mass_kg", "values": [0.04, 0.05]}])  # their order (stack rows)
    assert key(seed=3) == ref  # traced: the episodes' keys are folded from it inside the program
    assert key(padded=4) != ref and key(n_dev=2) != ref and key(with_log=True) != ref


def test_the_persistent_cache_keeps_the_grasp_ik(tmp_path):
    """A second run loads the grasp synthesis's IK programs (0.2-0.9 s compiles each, under
    JAX's default 1 s threshold) from the persistent cache instead of compiling them again:
    even the smallest of them is kept."""
    code = ("from mjx_regrasp import config; from mjx_regrasp.backends import xla; "
            "from mjx_regrasp.world import scene; "
            "xla.enable_compilation_cache(); "
            "scene.grasp_for(config.load_config(overrides=['sim.impl=mujoco']), None)")
    env = {**os.environ, "MJX_REGRASP_JAX_CACHE": str(tmp_path / "cache"), "MJX_REGRASP_GRASP_CACHE": "off"}
    subprocess.run([sys.executable, "-c", code], env=env, check=True, capture_output=True)
    names = os.listdir(tmp_path / "cache")
    for program in ("jit__solve_batch", "jit__tips_batch", "jit__set_closure"):
        assert any(n.startswith(program) for n in names), (program, names)


def test_a_program_cache_keeps_the_most_recently_used_few(monkeypatch):
    """A notebook, a tune or its validation over many static values (latencies, cycle counts)
    keeps at most runtime.MAX_KEPT programs, the least recently used going first: each
    compiled program holds about 1,600 memory mappings and a process may have 65,530, so a
    cache that kept every program stopped the process near 40. A hit keeps its program (no
    new build) and makes it the newest."""
    built = []

    def build(variants, padded, with_log, randomized=()):
        built.append(variants[0].gait.cycles)
        return object()

    monkeypatch.setitem(runtime.BUILDERS, "mujoco", build)
    cfgs = [load_config(overrides=["sim.impl=mujoco", f"gait.cycles={n}"]) for n in range(1, runtime.MAX_KEPT + 4)]
    programs = {}
    first = runtime.program([cfgs[0]], 8, False, programs)
    for c in cfgs[1:runtime.MAX_KEPT]:
        runtime.program([c], 8, False, programs)
    assert len(programs) == runtime.MAX_KEPT
    assert runtime.program([cfgs[0]], 8, False, programs) is first  # a hit: no build, now the newest
    for c in cfgs[runtime.MAX_KEPT:]:
        runtime.program([c], 8, False, programs)
    assert len(programs) == runtime.MAX_KEPT and len(built) == len(cfgs)
    assert runtime.program([cfgs[0]], 8, False, programs) is first  # kept: it was used recently
    runtime.program([cfgs[1]], 8, False, programs)  # the oldest unused: built again
    assert built[-1] == 2 and len(built) == len(cfgs) + 1
