"""Results on disk (store.py): atomic writes, strict JSON, provenance, refusing to overwrite a
store, its lock, chunk digests, and staging folders that are never shared or reused."""

import json
import math
import subprocess
import sys

import pandas as pd
import pytest

from mjx_regrasp.config import ConfigError
from mjx_regrasp.study import store


def test_atomic_write_leaves_only_the_finished_file(tmp_path):
    path = tmp_path / "a.json"
    store.write_json(path, {"x": math.nan, "y": [1, 2], "z": [math.inf, 0.5]})
    assert [p.name for p in tmp_path.iterdir()] == ["a.json"]

    def strict(token):
        raise AssertionError(f"non-standard JSON token {token}")

    doc = json.loads(path.read_text(), parse_constant=strict)  # strict JSON: no NaN or Infinity tokens
    assert doc == {"x": None, "y": [1, 2], "z": [None, 0.5]}

    def broken(p):
        p.write_text("half")
        raise OSError("disk full")

    with pytest.raises(OSError):
        store.write_atomic(path, broken)
    assert json.loads(path.read_text())["y"] == [1, 2]  # the old file is untouched


def test_provenance_names_the_code_and_the_machine():
    doc = store.provenance()
    assert {"package_version", "git_commit", "jax", "mujoco", "mujoco_mjx", "warp", "device", "backend"} <= set(doc)
    assert doc["mujoco_mjx"] is not None  # a dependency: always installed
    commit = store.git_commit()
    assert commit is None or len(commit.split("+")[0]) == 40


def test_a_store_is_not_overwritten_and_resumes_only_the_same_sweep(tmp_path):
    out = tmp_path / "s"
    assert store.prepare_dir(out, False, {"a": 1}) == {}
    out.mkdir()
    (out / "manifest.json").write_text(json.dumps({"spec": {"a": 1}}))
    with pytest.raises(ConfigError, match="--resume"):
        store.prepare_dir(out, False, {"a": 1})
    assert store.prepare_dir(out, True, {"a": 1}) == {"spec": {"a": 1}}
    with pytest.raises(ConfigError, match="different sweep"):
        store.prepare_dir(out, True, {"a": 2})


def test_a_store_has_one_writer_and_names_the_holder(tmp_path):
    """flock on DIR/.lock: a second writer (here another process) is refused with the holder's
    pid; the lock goes with its holder, so the next writer gets it."""
    out = tmp_path / "s"
    code = ("import sys; from mjx_regrasp.study import store; from mjx_regrasp.config import ConfigError\n"
            "try:\n    with store.locked(sys.argv[1]): print('got it')\nexcept ConfigError as e: print(e)")
    with store.locked(out):
        held = subprocess.run([sys.executable, "-c", code, str(out)], capture_output=True, text=True, check=True)
        assert "is being written by pid" in held.stdout and "since" in held.stdout
        assert store.prepare_dir(out, False, {"a": 1}) == {}  # the lock file alone is an empty store
    free = subprocess.run([sys.executable, "-c", code, str(out)], capture_output=True, text=True, check=True)
    assert free.stdout.strip() == "got it"
    (tmp_path / "f").write_text("x")
    with pytest.raises(ConfigError, match="is a file"):
        with store.locked(tmp_path / "f"):
            pass


def test_a_chunk_is_intact_only_as_recorded(tmp_path):
    path = tmp_path / "c.parquet"
    pd.DataFrame({"point": [0, 0, 1], "x": [1.0, 2.0, 3.0]}).to_parquet(path, index=False)
    rec = store.chunk_record(path, 3, ["point", "x"])
    assert store.chunk_is_intact(path, rec, 3)
    assert not store.chunk_is_intact(path, rec, 4)  # the plan wants another count
    assert not store.chunk_is_intact(path, None, 3)  # never recorded (killed before the manifest)
    assert not store.chunk_is_intact(path, rec | {"columns": ["point"]}, 3)
    path.write_bytes(path.read_bytes()[:-20])  # truncated
    assert not store.chunk_is_intact(path, rec, 3)
    assert not store.chunk_is_intact(tmp_path / "gone.parquet", rec, 3)


def test_a_truncated_manifest_is_a_clear_error(tmp_path):
    (tmp_path / "manifest.json").write_text('{"spec": {"a"')
    with pytest.raises(ConfigError, match="unreadable .* new --out"):
        store.read_manifest(tmp_path)


def test_staging_folders_are_never_shared_nor_reused_and_vanish_on_failure(tmp_path):
    out = tmp_path / "run"
    old = tmp_path / "run.partial"  # a killed run's leftover (any name) is not looked at
    old.mkdir()
    (old / "log.npz").write_text("stale")
    with pytest.raises(ConfigError, match="another run published there meanwhile"):
        with store.staging(out) as a:  # two runs into one --out: each has its own folder
            with store.staging(out) as b:
                assert a != b and a.parent == b.parent == tmp_path
                (a / "metrics.json").write_text("a")
                (b / "metrics.json").write_text("b")
            # b finished first and published; a's results are not mixed in
    assert (out / "metrics.json").read_text() == "b" and not (out / "log.npz").exists()
    with pytest.raises(ConfigError, match="exists and is not empty"):
        with store.staging(out):
            pass
    with pytest.raises(RuntimeError):
        with store.staging(tmp_path / "failed") as c:
            (c / "half.json").write_text("x")
            raise RuntimeError("boom")
    assert not (tmp_path / "failed").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run", "run.partial"]
