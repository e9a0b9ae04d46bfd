"""The scene renders headless (EGL/OSMesa from Debian) to a PNG that shows hand and sphere."""

import numpy as np
from matplotlib import image

from mjx_regrasp.render import render_scene


def test_render_scene_png(tmp_path, cfg):
    path = render_scene(cfg, tmp_path / "scene.png", width=320, height=240)
    img = image.imread(path)
    assert img.shape[:2] == (240, 320)
    # the sphere is the blue object: a visible patch of strongly blue pixels
    blue = (img[..., 2] > 0.6) & (img[..., 0] < 0.45)
    assert blue.mean() > 0.01
    assert np.ptp(img[..., :3]) > 0.5
