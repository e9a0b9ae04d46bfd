"""Grasp synthesis results kept on disk, so that a benchmark run again, or a sweep of
controller settings over the same drawn objects, does not synthesise every object again
(the benchmark's 512 objects: about 40 minutes on a 2-core CPU, a third of its run).

The folder is MJX_REGRASP_GRASP_CACHE (default ~/.cache/mjx_regrasp/grasps; "off": no disk
cache). An entry's key is the grasp's inputs (the config that `scene.grasp_for` keys on, and
the scene file) together with everything that computes it: the source of every module of
the package that the scene and grasp synthesis import, directly or not (the config, the
hand's kinematics, the force planner, the grasp quality, the objects), the model files, the
versions of the libraries that the search calls and JAX's platform. So code that differs
there in any byte gets keys of its own, and an entry is read only by the code that wrote it;
a change to the controller's loop alone (its gait, estimator, local control) keeps them.
An object without a grasp is kept too (its GraspError message): refusals are the slowest
searches. Entries are written whole (a temporary file, then a rename), so a run that is
killed or a second process writing the same key leaves no torn entry."""

from __future__ import annotations

import ast
import functools
import hashlib
import json
import os
import tempfile
import zipfile
from pathlib import Path

import jax
import mujoco
import numpy as np
import scipy

from mjx_regrasp.world.grasp_synthesis import Grasp, GraspError

ARRAYS = ("object_pos_palm_m", "object_quat_palm", "azimuth_rad", "z_touch", "z_press", "contacts_palm_m",
          "normals_palm")
FORMAT = 1  # the entry layout below
ROOTS = ("world.scene", "world.grasp_synthesis")  # what grasp_for runs
PACKAGE = Path(__file__).resolve().parents[1]


def folder() -> Path | None:
    """The cache folder, or None where MJX_REGRASP_GRASP_CACHE is "off"."""
    value = os.environ.get("MJX_REGRASP_GRASP_CACHE", str(Path.home() / ".cache" / "mjx_regrasp" / "grasps"))
    return None if value.strip().lower() == "off" else Path(value)


def sources(roots=ROOTS) -> list[Path]:
    """The files of `roots` and of every package module they import, directly or not."""
    seen: dict[str, Path] = {}
    todo = list(roots)
    while todo:
        mod = todo.pop()
        if mod in seen:
            continue
        base = PACKAGE / mod.replace(".", "/") if mod else PACKAGE
        f = base.with_suffix(".py") if base.with_suffix(".py").is_file() else base / "__init__.py"
        if not f.is_file():
            continue  # a name imported from a module, not a module
        seen[mod] = f
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "mjx_regrasp":
                sub = node.module.partition(".")[2]
                todo += [sub] + [f"{sub}.{a.name}" if sub else a.name for a in node.names]
            elif isinstance(node, ast.Import):
                todo += [a.name.partition(".")[2] for a in node.names if a.name.split(".")[0] == "mjx_regrasp"]
    return sorted(seen.values())


@functools.cache
def code_fingerprint() -> str:
    """sha256 over the sources grasp synthesis runs (`sources`), the library versions and
    JAX's platform (the IK runs in JAX on its default device)."""
    h = hashlib.sha256(f"format {FORMAT}".encode())
    for f in sources():
        h.update(str(f.relative_to(PACKAGE)).encode() + b"\0" + f.read_bytes())
    versions = (jax.__version__, mujoco.__version__, np.__version__, scipy.__version__, jax.default_backend())
    h.update(repr(versions).encode())
    return h.hexdigest()


def key(inputs: dict, scene_files: list[Path]) -> str:
    """The entry's name: the grasp's inputs (a config's dict), the scene's model files (the
    scene file and those it may include), JAX's float width and the code."""
    h = hashlib.sha256(code_fingerprint().encode())
    h.update(json.dumps(inputs, sort_keys=True).encode())
    h.update(f"x64 {bool(jax.config.jax_enable_x64)}".encode())
    for f in sorted(set(scene_files)):
        h.update(f.name.encode() + b"\0" + f.read_bytes())
    return h.hexdigest()


def load(name: str) -> Grasp | GraspError | None:
    """The kept result (a Grasp, or the GraspError the search raised), None where there is
    none or it cannot be read (it is then computed again and written anew)."""
    where = folder()
    if where is None:
        return None
    try:
        with np.load(where / f"{name}.npz", allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            if meta.get("format") != FORMAT:
                return None
            if "error" in meta:
                return GraspError(meta["error"])
            return Grasp(**{a: np.array(z[a]) for a in ARRAYS}, margins=meta["margins"])
    except (OSError, EOFError, ValueError, KeyError, TypeError, zipfile.BadZipFile):
        return None


def save(name: str, result: Grasp | GraspError) -> None:
    """Keep `result` under `name` (nothing where the cache is off or cannot be written: the
    cache only saves time)."""
    where = folder()
    if where is None:
        return
    if isinstance(result, GraspError):
        meta, arrays = {"format": FORMAT, "error": str(result)}, {}
    else:
        meta, arrays = {"format": FORMAT, "margins": result.margins}, {a: getattr(result, a) for a in ARRAYS}
    try:
        where.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=where, prefix=f".{name}.", suffix=".npz")
        try:
            with os.fdopen(fd, "wb") as f:
                np.savez(f, meta=np.array(json.dumps(meta, default=float)), **arrays)
            os.replace(tmp, where / f"{name}.npz")
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    except OSError:
        return
