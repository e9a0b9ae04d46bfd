"""Results on disk: atomic writes (a reader never sees half a file), JSON documents, the
run's provenance (package, git commit, versions, device) and the sweep store's manifest."""

from __future__ import annotations

import datetime
import importlib.metadata
import json
import os
import subprocess
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import mujoco

from mjx_regrasp import __version__
from mjx_regrasp.config import ConfigError


def git_commit() -> str | None:
    """HEAD of the checkout this package runs from, "+dirty" if it has uncommitted changes;
    None outside a git checkout (an installed wheel)."""
    here = Path(__file__).resolve().parent

    def git(*args):
        return subprocess.run(["git", *args], capture_output=True, text=True, check=True, cwd=here).stdout.strip()

    try:
        head = git("rev-parse", "HEAD")
        return head + ("+dirty" if git("status", "--porcelain", "--untracked-files=no") else "")
    except Exception:
        return None


def library_versions() -> dict[str, str | None]:
    """The physics stack's versions (None: not installed). Read from the installed metadata,
    so the C MuJoCo path records them without importing MJX or warp."""

    def version(dist):
        try:
            return importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            return None

    return {"jax": jax.__version__, "mujoco": mujoco.__version__, "mujoco_mjx": version("mujoco-mjx"),
            "warp": version("warp-lang")}


def provenance() -> dict[str, Any]:
    """What produced a result: package, commit, library versions, device."""
    return {"package_version": __version__, "git_commit": git_commit(), **library_versions(),
            "device": str(jax.devices()[0].device_kind), "backend": jax.default_backend(),
            "devices": len(jax.devices())}


def now() -> str:
    return datetime.datetime.now(datetime.UTC).isoformat()


def write_atomic(path: Path, write: Callable[[Path], Any]) -> None:
    """`write(tmp)` then fsync and rename over `path`."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    write(tmp)
    with open(tmp, "rb") as f:
        os.fsync(f.fileno())
    tmp.replace(path)


def write_json(path: Path, doc: dict) -> None:
    write_atomic(path, lambda p: p.write_text(json.dumps(doc, indent=1, default=str, allow_nan=True)))


def read_manifest(out: Path) -> dict:
    return json.loads((Path(out) / "manifest.json").read_text())


def prepare_dir(out: Path, resume: bool, spec_doc: dict) -> dict:
    """Refuse to overwrite; on resume, check that the store belongs to the same sweep.
    Returns the existing manifest ({} for a new store)."""
    out = Path(out)
    if out.exists() and any(out.iterdir()):
        if not resume:
            raise ConfigError(f"{out} exists; pass --resume to continue it, or choose a new directory")
        if not (out / "manifest.json").is_file():
            raise ConfigError(f"{out} is not a sweep store (no manifest.json)")
        manifest = read_manifest(out)
        if manifest["spec"] != json.loads(json.dumps(spec_doc)):
            raise ConfigError(f"{out} holds a different sweep; --resume needs the same sweep file and overrides")
        return manifest
    return {}


def fresh_dir(path: str | Path) -> Path:
    """An output folder that does not exist yet or is empty."""
    out = Path(path)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise ConfigError(f"--out {out} exists and is not empty; choose a new directory")
    return out


def publish(tmp: Path, out: Path) -> None:
    """Results appear in `out` only once complete (an interrupted run leaves `out.partial`)."""
    if out.exists():
        out.rmdir()  # empty: checked by fresh_dir
    tmp.replace(out)
