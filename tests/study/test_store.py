"""Results on disk (store.py): atomic writes, provenance, refusing to overwrite a store."""

import json
import math

import pytest

from mjx_regrasp.config import ConfigError
from mjx_regrasp.study import store


def test_atomic_write_leaves_only_the_finished_file(tmp_path):
    path = tmp_path / "a.json"
    store.write_json(path, {"x": math.nan, "y": [1, 2]})
    assert [p.name for p in tmp_path.iterdir()] == ["a.json"]
    doc = json.loads(path.read_text())
    assert math.isnan(doc["x"]) and doc["y"] == [1, 2]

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
