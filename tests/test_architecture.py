"""The package's shape: dependencies run one way (config -> controller -> simulator ->
episode -> runtime -> sweep/experiments -> cli), the controller never loads the simulator,
and no import hides inside a function."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "mjx_regrasp"

# every module's layer: a module may import only modules of lower layers
LAYER = {
    "config": 0, "spatial": 0, "observation": 0,
    "params": 1,
    "kinematics": 2, "grasp_quality": 2, "gait": 2,
    "force_planner": 3, "exploration": 3, "reposition": 3, "estimation": 3,
    "local_controller": 4,
    "controller": 5,
    # the simulator side (the experimenter's: the object and the initial grasp are here)
    "hand_model": 6, "objects": 6, "grasp_synthesis": 7, "scene": 8,
    "models": 9, "sensors": 9, "render": 9,
    "episode": 10, "randomize": 10, "rollout": 11, "mujoco_driver": 11,
    # drivers
    "store": 11, "stats": 11, "sweep_spec": 11, "runtime": 12, "figures": 12,
    "experiments": 13, "sweep": 13, "bench": 13, "cli": 14,
}
CONTROLLER_SIDE = [m for m, layer in LAYER.items() if layer <= LAYER["controller"]]
# sim.impl='warp' checks that warp-lang is installed; mujoco.mjx is imported by the MJX
# backends alone (it loads mujoco_warp's kernels: 4-5 s that sim.impl='mujoco' never needs)
OPTIONAL_IMPORTS = {("scene", "warp"), ("scene", "mjx")}


def _internal_imports(name: str) -> set[str]:
    tree = ast.parse((PACKAGE / f"{name}.py").read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 1:
            if node.module:
                out.add(node.module.split(".")[0])
            else:
                out |= {a.name for a in node.names if a.name != "__version__"}
    return out


def test_every_module_has_a_layer():
    modules = {p.stem for p in PACKAGE.glob("*.py")} - {"__init__"}
    assert modules == set(LAYER), f"place new modules in LAYER: {sorted(modules ^ set(LAYER))}"


@pytest.mark.parametrize("name", sorted(LAYER))
def test_imports_run_one_way(name):
    upward = {m for m in _internal_imports(name) if LAYER[m] >= LAYER[name]}
    assert not upward, f"{name} (layer {LAYER[name]}) imports {sorted(upward)} of the same or a higher layer"


@pytest.mark.parametrize("name", sorted(LAYER))
def test_no_import_hides_in_a_function(name):
    tree = ast.parse((PACKAGE / f"{name}.py").read_text())
    hidden = [ast.unparse(sub) for node in ast.walk(tree) if isinstance(node, ast.FunctionDef)
              for sub in ast.walk(node) if isinstance(sub, (ast.Import, ast.ImportFrom))]
    hidden = [h for h in hidden if (name, h.split()[-1]) not in OPTIONAL_IMPORTS]
    assert not hidden, hidden


@pytest.mark.parametrize("name", CONTROLLER_SIDE)
def test_the_controller_side_never_loads_the_simulator(name):
    """The controller sees Observations: importing any of its modules (and so the package's
    __init__) in a fresh interpreter must not load mujoco."""
    code = (f"import sys, mjx_regrasp.{name}; "
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('mujoco', 'warp')); print(bad)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert res.stdout.strip() == "[]", f"importing mjx_regrasp.{name} loaded {res.stdout.strip()}"


def test_the_c_mujoco_path_never_loads_mjx():
    """sim.impl='mujoco' (the CPU default) builds its scene without importing mujoco.mjx;
    the MJX backends import it where they first use it."""
    code = ("import sys; from mjx_regrasp import config, scene; "
            "cfg = config.config_from_dict({}, ['sim.impl=mujoco', 'grasp.object_pos_palm_m=[0.01, -0.04, 0.126]']); "
            "sc = scene.make_scene(cfg); print('mujoco.mjx' in sys.modules, sc.model is None)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert res.stdout.split() == ["False", "True"], res.stdout + res.stderr


def test_public_api_is_re_exported():
    import mjx_regrasp

    for name in mjx_regrasp.__all__:
        assert getattr(mjx_regrasp, name) is not None


@pytest.mark.parametrize("name", sorted(m for m in CONTROLLER_SIDE if m != "config"))
def test_the_controller_reads_nothing_of_the_object(name):
    """Issue 13: the controller learns the object by touch and vision alone. No controller-side
    module reads the object's or the grasp's config sections (shape, size, placement, contact
    directions), whatever the object; objects.py and grasp_synthesis.py sit on the simulator
    side (layers above), so no import can bring them in either."""
    tree = ast.parse((PACKAGE / f"{name}.py").read_text())
    reads = sorted({ast.unparse(node) for node in ast.walk(tree)
                    if isinstance(node, ast.Attribute) and node.attr in ("object", "grasp")
                    and isinstance(node.value, (ast.Name, ast.Attribute))})
    assert not reads, f"{name} reads {reads}"
    assert LAYER["objects"] > LAYER["controller"] and LAYER["grasp_synthesis"] > LAYER["controller"]
