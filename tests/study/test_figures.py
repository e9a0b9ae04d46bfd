"""Figures from results (figures.py): one sweep plot per swept axis."""

import pytest
from presets import tiny_spec

from mjx_regrasp.study import figures, sweep

pytestmark = pytest.mark.slow  # MuJoCo scenes and episode programs: the full suite only


@pytest.fixture(scope="module")
def store(tmp_path_factory, programs):
    out = tmp_path_factory.mktemp("fig") / "store"
    sweep.run_sweep(tiny_spec(), out, progress=False, programs=programs)
    return out


def test_plot_writes_one_figure_per_axis(store, tmp_path):
    paths = figures.plot_sweep(store, tmp_path)
    assert [p.name for p in paths] == ["vs_controller_kp_pos.png"] and paths[0].stat().st_size > 20_000
