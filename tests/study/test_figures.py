"""Figures from results (figures.py): one sweep plot per swept axis; the estimator's trace
from a log, its rotation read back from quaternions."""

import numpy as np
import pytest
from presets import tiny_spec

from mjx_regrasp.config import load_config
from mjx_regrasp.controller import gait
from mjx_regrasp.study import figures, sweep


@pytest.fixture(scope="module")
def store(tmp_path_factory, programs):
    out = tmp_path_factory.mktemp("fig") / "store"
    sweep.run_sweep(tiny_spec(), out, progress=False, programs=programs)
    return out


@pytest.mark.slow  # a sweep of episode programs: the full suite only
def test_plot_writes_one_figure_per_axis(store, tmp_path):
    paths = figures.plot_sweep(store, tmp_path)
    assert [p.name for p in paths] == ["vs_controller_kp_pos.png"] and paths[0].stat().st_size > 20_000


def _quat_x(angle_rad):
    """w x y z of a turn about x, composed on a tilted start pose (the turn is about the object's own x)."""
    tilt = np.array([np.cos(0.2), 0.0, np.sin(0.2), 0.0])
    half = np.asarray(angle_rad)[:, None] / 2
    turn = np.concatenate([np.cos(half), np.sin(half), np.zeros_like(half), np.zeros_like(half)], 1)
    w1, v1 = tilt[0], tilt[1:]
    w2, v2 = turn[:, 0], turn[:, 1:]
    return np.concatenate([(w1 * w2 - v2 @ v1)[:, None], w1 * v2 + w2[:, None] * v1 + np.cross(v1, v2)], 1)


def test_rotation_about_x_is_read_back_unwrapped():
    angle = np.linspace(0.0, 4.0, 50)  # past pi: unwrapped
    q = _quat_x(angle)
    assert figures._rotation_about_x_rad(q, q[0]) == pytest.approx(angle, abs=1e-9)


def test_estimator_trace_draws_a_log(tmp_path):
    """A synthetic two-episode log with every field the figure reads: a PNG with its six panels."""
    n = 40
    angle = np.linspace(0.0, 0.3, n)
    pos = np.stack([np.linspace(0, 1e-3, n), np.zeros(n), np.zeros(n)], 1)
    ep = lambda x: np.stack([x, x])  # noqa: E731
    log = {"t": ep(np.arange(n)), "phase": ep(np.full(n, gait.MOVE)), "vision_fresh": ep(np.arange(n) % 3 == 0),
           "object_pos_m": ep(pos), "believed_pos_m": ep(pos + 1e-4), "vision_pos_m": ep(pos + 5e-4),
           "object_quat": ep(_quat_x(angle)), "believed_quat": ep(_quat_x(angle + 0.01)),
           "vision_quat": ep(_quat_x(angle - 0.02)), "target_rotation_rad": ep(angle),
           "estimate_pos_error_m": ep(np.full(n, 1e-4)), "vision_pos_error_m": ep(np.full(n, 5e-4)),
           "estimate_rot_error_rad": ep(np.full(n, 0.01)), "vision_rot_error_rad": ep(np.full(n, 0.02))}
    path = figures.estimator_trace(log, load_config(), tmp_path / "est.png", episode=1, title="synthetic")
    assert path.stat().st_size > 20_000


def test_the_gradient_study_table_counts_drops_and_averages_visits_over_held_episodes(tmp_path):
    import pandas as pd

    from mjx_regrasp.study.stats import wilson_interval

    episodes = pd.DataFrame({
        "explore.estimator": ["per_axis"] * 3 + ["least_squares"] * 3, "explore.filter": ["paper"] * 6,
        "dropped": [False, False, True, False, False, False], "diverged": [False] * 6,
        "meets_bounds": [True, False, True, True, True, False],
        "explore_cycles_0": [100, 100, 3, 40, 60, 50], "explore_cycles_1": [100, 100, 3, 60, 40, 50],
        "explore_gain_time_0": [30.0, 20.0, 0.0, 10.0, np.nan, 10.0], "explore_gain_time_1": [10.0, 20.0, 0.0] * 2,
        "explore_phi_gain_0": [1.0, 2.0, 9.0, 3.0, 3.0, 3.0], "explore_phi_gain_1": [1.0, 2.0, 9.0, 1.0, 1.0, 1.0],
        "slide_distance_m": [1e-3, 2e-3, 1.0, 4e-3, 4e-3, 4e-3]})
    t = figures.gradient_study(episodes).set_index("estimator")
    assert list(t.index) == ["per_axis", "least_squares"]  # the sweep's order
    assert t.loc["per_axis", "dropped"] == 1 and t.loc["per_axis", "n"] == 3
    assert (t.loc["per_axis", "dropped_ci_low"], t.loc["per_axis", "dropped_ci_high"]) == pytest.approx(
        wilson_interval(1, 3))
    assert t.loc["per_axis", "within_bounds"] == 1 and t.loc["least_squares", "within_bounds"] == 2  # held ones
    assert t.loc["per_axis", "explore_cycles_mean"] == 100  # the dropped episode is not averaged in
    assert t.loc["per_axis", "explore_gain_time_mean"] == pytest.approx(20.0)
    assert t.loc["least_squares", "explore_gain_time_mean"] == pytest.approx(35.0 / 3)  # NaN left out
    assert t.loc["per_axis", "slide_distance_m_mean"] == pytest.approx(1.5)  # mm
    path = figures.gradient_estimators(t.reset_index(), tmp_path / "e.png")
    assert path.stat().st_size > 10_000
