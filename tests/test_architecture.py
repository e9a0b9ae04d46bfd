"""The package's shape: four wings over the config, each importing only the ones before it
(config -> controller -> world -> backends -> study), the controller never loads the simulator
nor reads the experiment's config, and no import hides inside a function."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "mjx_regrasp"
WINGS = ("config", "controller", "world", "backends", "study")  # each may import the ones before it
MODULES = sorted(p.relative_to(PACKAGE).with_suffix("").as_posix().replace("/", ".")
                 for p in PACKAGE.rglob("*.py") if p.parent != PACKAGE)
CONTROLLER = [m for m in MODULES if m.startswith("controller.")]
# the controller's own sections of the schema (its spec holds them) and the finger names: never Config
CONTROLLER_MAY_TAKE_FROM_CONFIG = {"ControllerConfig", "ExplorationConfig", "EstimatorConfig", "GaitConfig",
                                   "FINGERS", "MAX_VISION_LATENCY_CYCLES", "traced_fields"}
# sim.impl='warp' checks that warp-lang is installed; mujoco.mjx is imported by the MJX
# backends alone (it loads mujoco_warp's kernels: 4-5 s that sim.impl='mujoco' never needs)
OPTIONAL_IMPORTS = {("world.scene", "warp"), ("world.scene", "mjx")}


def _tree(module: str) -> ast.Module:
    return ast.parse((PACKAGE / (module.replace(".", "/") + ".py")).read_text())


def _package_imports(module: str) -> list[tuple[str, list[str]]]:
    """(imported mjx_regrasp module path without the prefix, names) for each import."""
    out = []
    for node in ast.walk(_tree(module)):
        if isinstance(node, ast.ImportFrom):
            assert node.level == 0, f"{module}: relative import (the wings read better absolute)"
            if node.module and node.module.split(".")[0] == "mjx_regrasp":
                out.append((node.module.partition(".")[2], [a.name for a in node.names]))
        elif isinstance(node, ast.Import):
            out += [(a.name.partition(".")[2], []) for a in node.names if a.name.split(".")[0] == "mjx_regrasp"]
    return out


def test_every_module_lives_in_a_wing():
    top = sorted(p.stem for p in PACKAGE.glob("*.py"))
    assert top == ["__init__", "__main__"], f"modules belong in a wing ({WINGS}), found {top}"
    assert {m.split(".")[0] for m in MODULES} == set(WINGS)


@pytest.mark.parametrize("name", MODULES)
def test_imports_run_one_way(name):
    rank = WINGS.index(name.split(".")[0])
    for mod, names in _package_imports(name):
        wing = mod.split(".")[0] if mod else ""
        assert wing in WINGS or (not mod and names == ["__version__"]), f"{name} imports mjx_regrasp.{mod}"
        if wing:
            assert WINGS.index(wing) <= rank, f"{name} ({WINGS[rank]}) imports mjx_regrasp.{mod} ({wing})"


@pytest.mark.parametrize("name", MODULES)
def test_no_import_hides_in_a_function(name):
    hidden = [ast.unparse(sub) for node in ast.walk(_tree(name)) if isinstance(node, ast.FunctionDef)
              for sub in ast.walk(node) if isinstance(sub, (ast.Import, ast.ImportFrom))]
    hidden = [h for h in hidden if (name, h.split()[-1]) not in OPTIONAL_IMPORTS]
    assert not hidden, hidden


@pytest.mark.parametrize("name", CONTROLLER)
def test_the_controller_takes_its_own_spec_never_the_config(name):
    """The controller knows Observations and its ControllerSpec: from the config package it may
    take its own sections' types alone, never Config (the world's object, grasp, noise, physics)."""
    for mod, names in _package_imports(name):
        if mod.split(".")[0] == "config":
            assert set(names) <= CONTROLLER_MAY_TAKE_FROM_CONFIG, f"{name} takes {names} from {mod}"
    reads = sorted({ast.unparse(node) for node in ast.walk(_tree(name))
                    if isinstance(node, ast.Attribute) and node.attr in ("object", "grasp", "noise", "sim")
                    and isinstance(node.value, (ast.Name, ast.Attribute))})
    assert not reads, f"{name} reads {reads}"


def test_the_controller_never_loads_the_simulator():
    """Importing every controller module (and so the package's __init__) in a fresh
    interpreter loads neither mujoco nor warp."""
    code = (f"import sys; import {', '.join('mjx_regrasp.' + m for m in CONTROLLER)}; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('mujoco', 'warp')))")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert res.stdout.strip() == "[]", f"the controller loaded {res.stdout.strip()}"


def test_the_c_mujoco_path_never_loads_mjx():
    """sim.impl='mujoco' (the CPU default) builds its scene without importing mujoco.mjx;
    the MJX backends import it where they first use it."""
    code = ("import sys; from mjx_regrasp import config; from mjx_regrasp.world import scene; "
            "cfg = config.config_from_dict({}, ['sim.impl=mujoco', 'grasp.object_pos_palm_m=[0.01, -0.04, 0.126]']); "
            "sc = scene.make_scene(cfg); print('mujoco.mjx' in sys.modules, sc.model is None)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert res.stdout.split() == ["False", "True"], res.stdout + res.stderr


def test_controller_tests_need_no_simulator():
    """The fast tier's controller tests run on synthetic Observations and the stored hand
    model (tests/controller/hand_fixture.py): none imports mujoco or the world's wings."""
    for path in sorted((ROOT / "tests" / "controller").glob("*.py")):
        tree = ast.parse(path.read_text())
        mods = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
        mods |= {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        bad = sorted(m for m in mods if m.split(".")[0] == "mujoco"
                     or m.split(".")[:2] in (["mjx_regrasp", w] for w in ("world", "backends", "study")))
        assert not bad, f"{path.name} imports {bad}"


def test_public_api_is_re_exported():
    import mjx_regrasp

    for name in mjx_regrasp.__all__:
        assert getattr(mjx_regrasp, name) is not None
