"""Results on disk: atomic writes (a reader never sees half a file), strict JSON documents,
the run's provenance (package, git commit, versions, device), the sweep store's manifest,
its lock and its chunks' digests, and the staging of a run's folder (published whole or not
at all)."""

from __future__ import annotations

import contextlib
import datetime
import fcntl
import hashlib
import importlib.metadata
import json
import math
import os
import shutil
import socket
import subprocess
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import jax
import mujoco
import pyarrow.parquet as pq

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


def finite(x):
    """x with every non-finite float as None, numpy scalars and arrays as plain Python:
    strict JSON (a NaN is no JSON token)."""
    if isinstance(x, dict):
        return {str(k): finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [finite(v) for v in x]
    if hasattr(x, "tolist"):  # numpy arrays and scalars
        return finite(x.tolist())
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def write_json(path: Path, doc: dict) -> None:
    write_atomic(path, lambda p: p.write_text(json.dumps(finite(doc), indent=1, default=str, allow_nan=False)))


def read_manifest(out: Path, name: str = "manifest.json") -> dict:
    path = Path(out) / name
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ConfigError(f"{path} is unreadable ({e}): this store cannot be resumed; run the sweep into a new "
                          "--out") from None


LOCK_FILE = ".lock"
STORE_FILES_IGNORED = (LOCK_FILE,)  # present in a new store that holds nothing yet


@contextlib.contextmanager
def locked(out: Path) -> Iterator[None]:
    """An exclusive lock on the store `out` while the block runs (flock: released by the
    kernel when the process ends, SIGKILL included). A second writer is refused, naming the
    holder."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} is a file; a sweep store is a folder")
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    f = open(out / LOCK_FILE, "a+")
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        f.seek(0)
        holder = f.read().strip() or "another process"
        f.close()
        raise ConfigError(f"{out} is being written by {holder}; wait for it to finish, or choose another --out") \
            from None
    f.seek(0)
    f.truncate()
    f.write(f"pid {os.getpid()} on {socket.gethostname()} since {now()} ({' '.join(sys.argv[:3])})\n")
    f.flush()
    try:
        yield
    except BaseException:
        if created and [p.name for p in out.iterdir()] == [LOCK_FILE]:  # refused before anything was written
            (out / LOCK_FILE).unlink()
            out.rmdir()
        raise
    finally:
        f.truncate(0)
        fcntl.flock(f, fcntl.LOCK_UN)
        f.close()


def file_digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def chunk_record(path: Path, rows: int, columns: list[str]) -> dict:
    """What the manifest keeps of a written chunk, to verify it on resume."""
    return {"rows": rows, "columns": list(columns), "sha256": file_digest(path)}


def chunk_is_intact(path: Path, record: dict | None, rows: int) -> bool:
    """The chunk file exists and is the one the manifest recorded: its checksum, its row
    count (the plan's) and its columns. A chunk that is not is computed again."""
    if record is None or not path.is_file() or record.get("rows") != rows:
        return False
    if file_digest(path) != record.get("sha256"):
        return False
    try:
        meta = pq.read_metadata(path)
    except Exception:  # noqa: BLE001 (any unreadable file is a bad chunk)
        return False
    return meta.num_rows == rows and list(meta.schema.names) == record.get("columns")


def prepare_dir(out: Path, resume: bool, spec_doc: dict, record: str = "manifest.json", what: str = "sweep",
                kind: str = "sweep store") -> dict:
    """Refuse to overwrite; on resume, check that the folder belongs to the same `what` (its
    `record` file's "spec"). Returns the existing record ({} for a new folder)."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} is a file; a {kind} is a folder")
    if out.exists() and any(p.name not in STORE_FILES_IGNORED for p in out.iterdir()):
        if not resume:
            raise ConfigError(f"{out} exists; pass --resume to continue it, or choose a new directory")
        if not (out / record).is_file():
            raise ConfigError(f"{out} is not a {kind} (no {record})")
        manifest = read_manifest(out, record)
        if manifest["spec"] != json.loads(json.dumps(spec_doc)):
            raise ConfigError(f"{out} holds a different {what}; --resume needs the same {what} file and overrides")
        return manifest
    return {}


def fresh_dir(path: str | Path) -> Path:
    """An output folder that does not exist yet or is empty."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} is a file; choose a new directory")
    if out.exists() and any(out.iterdir()):
        raise ConfigError(f"--out {out} exists and is not empty; choose a new directory")
    return out


@contextlib.contextmanager
def staging(path: str | Path) -> Iterator[Path]:
    """A folder of this run's own (unique, hidden, beside `path`) that becomes `path` when the
    block completes; where the block fails, it is removed and nothing is published. Two runs
    never share one, and a leftover of a killed run is never reused."""
    out = fresh_dir(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    try:
        os.rename(tmp, out)  # atomic; replaces an empty folder, refuses a filled one
    except OSError:
        shutil.rmtree(tmp, ignore_errors=True)
        raise ConfigError(f"--out {out}: another run published there meanwhile; this run's results were not "
                          "written") from None
