"""The notebooks are stored as a user opens them: no outputs, no execution counts, each with
its one line to change for a full-size run (nbmake executes them in the full suite)."""

import json
from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parent.parent / "notebooks").glob("*.ipynb"))


def test_the_three_notebooks_of_the_guide_are_there():
    assert {"tutorial.ipynb", "estimator.ipynb", "benchmark.ipynb"} <= {p.name for p in NOTEBOOKS}


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_stored_without_outputs(path):
    cells = [c for c in json.loads(path.read_text())["cells"] if c["cell_type"] == "code"]
    assert cells and all(c["outputs"] == [] and c["execution_count"] is None for c in cells)


@pytest.mark.parametrize("name, line", [("tutorial.ipynb", "FULL = False"), ("estimator.ipynb", "FULL = False"),
                                        ("benchmark.ipynb", "STORE = None")])
def test_one_line_gives_the_full_size(name, line):
    first = json.loads(next(p for p in NOTEBOOKS if p.name == name).read_text())["cells"][1]
    assert "".join(first["source"]).startswith(line)
