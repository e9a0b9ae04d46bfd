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
