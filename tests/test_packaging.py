"""A wheel carries the models: an installed package finds them without the source tree."""

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # MuJoCo scenes and episode programs: the full suite only

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    pytest.importorskip("hatchling", reason="needs the dev extra (hatchling) to build a wheel offline")
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(out), str(ROOT)],
        check=True,
    )
    (whl,) = out.glob("mjx_regrasp-*.whl")
    return whl


def test_wheel_contains_models_and_entry_point(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    assert "mjx_regrasp/models/scene.xml" in names
    assert "mjx_regrasp/models/shadow_e3m5_right.xml" in names
    entry = [n for n in names if n.endswith("entry_points.txt")]
    assert entry and "mjx-regrasp = mjx_regrasp.study.cli:main" in zipfile.ZipFile(wheel).read(entry[0]).decode()


def test_installed_wheel_loads_models_outside_the_source_tree(wheel, tmp_path):
    site = tmp_path / "site"
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(site), str(wheel)], check=True
    )
    code = (
        "import mjx_regrasp.world.scene as s, mjx_regrasp.config as c;"
        "m = s.build_mj_model(c.load_config()); print(s.models_dir()); print(m.ngeom)"
    )
    res = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, env={"PYTHONPATH": str(site), "PATH": "/usr/bin:/bin"},
        capture_output=True, text=True, check=True,
    )
    where, ngeom = res.stdout.split()
    assert Path(where).resolve().is_relative_to(site.resolve())
    assert int(ngeom) > 10
