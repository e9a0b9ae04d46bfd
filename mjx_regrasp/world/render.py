"""Headless pictures and videos of the scene (MuJoCo's renderer via EGL or OSMesa).

`render_scene` (`scene_image`: the array): the initial grasp of any object to a PNG. `replay`
(`episode_frames`: the frames, for a log in memory): one episode of a run made
with `episode.log_qpos = true` (`mjx-regrasp episode ... --set episode.log_qpos=true` writes
log.npz beside metrics.json), drawn from the logged physics state at the log rate, with the
true contact points (red) and the target pose (a green frame; the object's own in colour) on
top, to an mp4 through imageio's ffmpeg plugin (`pip install 'mjx-regrasp[video]'`), or to a
GIF (Pillow, which matplotlib brings) where that is not installed or the name asks for one.
"""

from __future__ import annotations

import json
from pathlib import Path

import mujoco
import numpy as np
from matplotlib import image
from PIL import Image  # matplotlib's own dependency: GIFs

try:  # the optional [video] extra: mp4 through ffmpeg
    import imageio.v3 as iio
    import imageio_ffmpeg  # noqa: F401  (the ffmpeg binary imageio writes mp4 with)
except ImportError:
    iio = None

from mjx_regrasp.config import Config, ConfigError, config_from_dict, to_dict
from mjx_regrasp.world import scene

LOG_FILE = "log.npz"
LOG_FIELDS = ("t", "qpos", "contact_obj_m", "in_contact", "object_pos_m", "target_pos_m", "target_quat")
CONTACT_RADIUS_M = 0.002
FRAME_LENGTH_M = 0.03
FRAME_WIDTH_M = 0.0012
OBJECT_ALPHA = 0.45


def _offscreen(m: mujoco.MjModel, width: int, height: int) -> None:
    m.vis.global_.offwidth = max(m.vis.global_.offwidth, width)
    m.vis.global_.offheight = max(m.vis.global_.offheight, height)


def scene_image(cfg: Config, width: int = 960, height: int = 720, camera: str = "overview") -> np.ndarray:
    """The initial grasp (C MuJoCo state) as an RGB array (height, width, 3): for notebooks."""
    sc = scene.make_scene(cfg)
    d = scene.mj_reset(sc)
    m = sc.mj_model
    _offscreen(m, width, height)
    with mujoco.Renderer(m, height=height, width=width) as r:
        r.update_scene(d, camera=camera)
        return r.render().copy()


def render_scene(cfg: Config, out: Path, width: int = 960, height: int = 720, camera: str = "overview") -> Path:
    """Render the initial grasp to a PNG; returns the path."""
    pixels = scene_image(cfg, width, height, camera)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    image.imsave(out, pixels)
    return out


def _require_qpos(log: dict, who: str) -> None:
    if np.asarray(log["qpos"]).shape[-1] == 0:
        raise ConfigError(f"{who}: the log has no qpos; run with episode.log_qpos = true")


def save_log(path: Path, log: dict) -> None:
    """The fields replay needs (all episodes), from run_batch's log (field -> (B, T, ...))."""
    _require_qpos(log, "save_log")
    np.savez_compressed(path, **{k: np.asarray(log[k]) for k in LOG_FIELDS})


def _add_geom(scn: mujoco.MjvScene, kind, size, pos, mat, rgba) -> None:
    if scn.ngeom >= scn.maxgeom:
        return
    g = scn.geoms[scn.ngeom]
    mujoco.mjv_initGeom(g, kind, np.asarray(size, float), np.asarray(pos, float), np.asarray(mat, float).reshape(-1),
                        np.asarray(rgba, np.float32))
    scn.ngeom += 1


def _add_frame(scn, pos, rot, alpha: float, tint=None) -> None:
    """Three arrows (x red, y green, z blue, or all `tint`) from `pos` along rot's columns."""
    for k in range(3):
        rgba = (tint if tint is not None else np.eye(3)[k]).tolist() + [alpha]
        g = scn.geoms[scn.ngeom] if scn.ngeom < scn.maxgeom else None
        if g is None:
            return
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_ARROW, np.zeros(3), np.zeros(3), np.eye(3).reshape(-1),
                            np.asarray(rgba, np.float32))
        mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_ARROW, FRAME_WIDTH_M, np.asarray(pos, float),
                             np.asarray(pos + FRAME_LENGTH_M * rot[:, k], float))
        scn.ngeom += 1


def _quat_mat(q) -> np.ndarray:
    out = np.zeros(9)
    mujoco.mju_quat2Mat(out, np.asarray(q, float))
    return out.reshape(3, 3)


def replay(run_dir: Path, episode: int, out: Path, width: int = 640, height: int = 480,
           camera: str = "overview") -> tuple[Path, int]:
    """Render episode `episode` of a run folder (metrics.json + log.npz) to `out` (.mp4 or
    .gif); returns (the path written, the number of frames)."""
    run_dir, out = Path(run_dir), Path(out)
    log_path, metrics_path = run_dir / LOG_FILE, run_dir / "metrics.json"
    if not metrics_path.is_file():
        raise ConfigError(f"replay: {metrics_path} does not exist (a folder of `mjx-regrasp episode`)")
    if not log_path.is_file():
        raise ConfigError(f"replay: {log_path} does not exist; run the episodes with --set episode.log_qpos=true")
    if out.suffix.lower() not in (".mp4", ".gif"):
        raise ConfigError(f"replay: --out {out}: expected a .mp4 or .gif file name")
    cfg = config_from_dict(json.loads(metrics_path.read_text())["config"])
    frames, fps = episode_frames(cfg, dict(np.load(log_path)), episode, width, height, camera)
    out.parent.mkdir(parents=True, exist_ok=True)
    return write_video(frames, out, fps), len(frames)


def episode_frames(cfg: Config, log: dict, episode: int, width: int = 640, height: int = 480,
                   camera: str = "overview") -> tuple[list[np.ndarray], float]:
    """(RGB frames, frames per second) of episode `episode` of a log with qpos (run_batch's
    log of a run with episode.log_qpos = true, or a log.npz), drawn from the logged physics
    state at the log rate, the true contacts and the target frame on top."""
    _require_qpos(log, "replay")
    n_ep = log["qpos"].shape[0]
    if not 0 <= episode < n_ep:
        raise ConfigError(f"replay: --episode {episode} is not in the run (0..{n_ep - 1})")
    cfg = config_from_dict(to_dict(cfg), ["sim.impl=mujoco"])  # the C MuJoCo model alone is drawn
    sc = scene.make_scene(cfg)
    m = sc.mj_model
    d = mujoco.MjData(m)
    _offscreen(m, width, height)
    m.geom_rgba[m.geom(scene.OBJECT_GEOM).id, 3] = OBJECT_ALPHA  # the contacts and frames show through
    palm_pos, palm_rot = sc.index.palm_pos, sc.index.palm_rot
    frames = []
    with mujoco.Renderer(m, height=height, width=width, max_geom=m.ngeom + 64) as r:
        for k in range(log["qpos"].shape[1]):
            d.qpos[:] = log["qpos"][episode, k]
            mujoco.mj_kinematics(m, d)
            mujoco.mj_camlight(m, d)  # the cameras follow their bodies
            r.update_scene(d, camera=camera)
            scn = r.scene
            obj_pos = palm_pos + palm_rot @ log["object_pos_m"][episode, k]
            obj_rot = d.xmat[sc.index.object_body].reshape(3, 3)
            for f in np.flatnonzero(log["in_contact"][episode, k]):
                p = obj_pos + obj_rot @ log["contact_obj_m"][episode, k, f]
                _add_geom(scn, mujoco.mjtGeom.mjGEOM_SPHERE, [CONTACT_RADIUS_M] * 3, p, np.eye(3), [1, 0, 0, 1])
            target_pos = palm_pos + palm_rot @ log["target_pos_m"][episode, k]
            target_rot = palm_rot @ _quat_mat(log["target_quat"][episode, k])
            _add_frame(scn, target_pos, target_rot, 0.9, tint=np.array([0.1, 0.8, 0.1]))
            _add_frame(scn, obj_pos, obj_rot, 0.9)
            frames.append(r.render().copy())
    return frames, 1.0 / (cfg.episode.log_every * cfg.sim.control_dt_s)


def write_video(frames: list[np.ndarray], out: Path, fps: float) -> Path:
    """frames to an mp4 (the [video] extra) or a GIF (where that is missing or `out` asks)."""
    if out.suffix.lower() == ".mp4":
        if iio is not None:
            iio.imwrite(out, np.stack(frames), fps=fps, codec="libx264", macro_block_size=1)
            return out
        out = out.with_suffix(".gif")
        print(f"replay: imageio[ffmpeg] is not installed (pip install 'mjx-regrasp[video]'): writing {out}")
    imgs = [Image.fromarray(f) for f in frames]
    imgs[0].save(out, save_all=True, append_images=imgs[1:], duration=int(round(1000 / fps)), loop=0)
    return out
