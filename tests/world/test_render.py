"""The scene renders headless (EGL/OSMesa from Debian) to a PNG that shows hand and sphere, and a
logged episode replays to a video."""

import imageio.v3 as iio
import numpy as np
import pytest
from matplotlib import image
from PIL import Image

from mjx_regrasp.config import ConfigError, load_config
from mjx_regrasp.study import experiments
from mjx_regrasp.world import render
from mjx_regrasp.world.episode import Episode
from mjx_regrasp.world.render import render_scene, replay
from mjx_regrasp.world.scene import make_scene

pytestmark = pytest.mark.slow  # MuJoCo scenes and episode programs: the full suite only

# the small run of notebooks/tutorial.ipynb (the default gait, one visit, short phases; on C
# MuJoCo): with the qpos log it is the tutorial's program, compiled once for both
TUTORIAL_SMALL = ["gait.max_visits=1", "gait.fixed_cycles=10", "gait.settle_cycles=20", "gait.relax_cycles=20",
                  "gait.move_cycles=30", "gait.return_cycles=20", "explore.max_cycles=40", "gait.regrip_cycles=20"]


def test_render_scene_png(tmp_path, cfg):
    path = render_scene(cfg, tmp_path / "scene.png", width=320, height=240)
    img = image.imread(path)
    assert img.shape[:2] == (240, 320)
    # the sphere is the blue object: a visible patch of strongly blue pixels
    blue = (img[..., 2] > 0.6) & (img[..., 0] < 0.45)
    assert blue.mean() > 0.01
    assert np.ptp(img[..., :3]) > 0.5


@pytest.mark.parametrize("shape, half", [("ellipsoid", [0.016, 0.02, 0.017]), ("capsule", [0.0175, 0.0175, 0.025]),
                                         ("cylinder", [0.016, 0.016, 0.02]), ("egg", [0.0228, 0.0228, 0.03])])
def test_every_shape_renders(tmp_path, shape, half):
    """`mjx-regrasp render --set object.shape=...`: the object is drawn (its blue patch: the
    4-5 cm objects behind the fingers fill 0.5-0.9 % of the picture, measured; nothing else in
    the scene is that blue)."""
    cfg = load_config(overrides=["sim.impl=mujoco", f"object.shape={shape}", f"object.half_extents_m={half}"])
    img = image.imread(render_scene(cfg, tmp_path / f"{shape}.png", width=320, height=240))
    blue = (img[..., 2] > 0.6) & (img[..., 0] < 0.45)
    assert blue.mean() > 0.003
    hidden = load_config(overrides=["sim.impl=mujoco", "object.half_extents_m=[0.005, 0.005, 0.005]"])
    img0 = image.imread(render_scene(hidden, tmp_path / "tiny.png", width=320, height=240))
    assert ((img0[..., 2] > 0.6) & (img0[..., 0] < 0.45)).mean() < blue.mean() / 3


def test_replay_writes_one_frame_per_log_row(tmp_path):
    """An episode run with episode.log_qpos keeps its physics state; replay draws it
    at the log rate, to mp4 (the [video] extra) and to GIF, one frame per logged cycle."""
    cfg = load_config(overrides=[*TUTORIAL_SMALL, "sim.impl=mujoco", "episode.batch=1", "episode.log_qpos=true",
                                 "object.shape=egg", "object.half_extents_m=[0.0228, 0.0228, 0.03]"])
    experiments.run_episodes(cfg, tmp_path)
    n_logs = Episode(make_scene(cfg), cfg).n_logs
    mp4, n = render.replay(tmp_path, 0, tmp_path / "ep.mp4", width=160, height=120)
    assert n == n_logs and iio.imread(mp4).shape[0] == n_logs
    gif, n = render.replay(tmp_path, 0, tmp_path / "ep.gif", width=160, height=120)
    with Image.open(gif) as im:
        assert im.n_frames == n_logs  # the fingers move: no two frames merge
    with pytest.raises(ConfigError, match="is not in the run"):
        render.replay(tmp_path, 3, tmp_path / "x.gif")


def test_replay_without_a_qpos_log_says_how_to_get_one(tmp_path):
    (tmp_path / "metrics.json").write_text("{}")
    with pytest.raises(ConfigError, match="episode.log_qpos=true"):
        replay(tmp_path, 0, tmp_path / "x.mp4")
