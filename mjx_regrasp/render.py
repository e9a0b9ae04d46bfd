"""Headless pictures of the scene (MuJoCo's renderer via EGL or OSMesa)."""

from __future__ import annotations

from pathlib import Path

import mujoco
from matplotlib import image

from . import scene
from .config import Config


def render_scene(cfg: Config, out: Path, width: int = 960, height: int = 720, camera: str = "overview") -> Path:
    """Render the initial grasp (C MuJoCo state) to a PNG; returns the path."""
    sc = scene.make_scene(cfg)
    d = scene.mj_reset(sc)
    m = sc.mj_model
    m.vis.global_.offwidth = max(m.vis.global_.offwidth, width)
    m.vis.global_.offheight = max(m.vis.global_.offheight, height)
    with mujoco.Renderer(m, height=height, width=width) as r:
        r.update_scene(d, camera=camera)
        pixels = r.render()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    image.imsave(out, pixels)
    return out
