"""MP4 of a trajectory through MuJoCo's offscreen renderer and imageio-ffmpeg.

Headless machines need an offscreen GL: ``MUJOCO_GL=egl`` (libegl1) or
``MUJOCO_GL=osmesa`` (libosmesa6), set before ``mujoco`` is first imported.
"""
from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import imageio.v2 as imageio
import mujoco
import numpy as np

from gait_envs.io import atomic_path


def frame_indices(t: np.ndarray, fps: float) -> np.ndarray:
    """Indices of the samples nearest to a uniform ``fps`` clock over ``t``."""
    t = np.asarray(t, dtype=float)
    clock = np.arange(t[0], t[-1] + 0.5 / fps, 1.0 / fps)
    return np.clip(np.searchsorted(t, clock - 1e-9), 0, len(t) - 1)


def _check_fps(fps: float) -> None:
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive number, got {fps!r}")


def write_frames(path: Path, frames: Iterable[np.ndarray], fps: float) -> Path:
    """Writes RGB frames (H x W x 3 uint8) as an H.264 MP4 atomically: the package's one video writer."""
    _check_fps(fps)
    with atomic_path(Path(path), suffix=".mp4") as tmp:
        writer = imageio.get_writer(tmp, format="FFMPEG", fps=fps, codec="libx264", macro_block_size=8,
                                    ffmpeg_log_level="error")
        try:
            for frame in frames:
                writer.append_data(frame)
        finally:
            writer.close()  # waits for ffmpeg, so that a failed file is removed after ffmpeg is done with it
    return Path(path)


def write_video(path: Path, model: mujoco.MjModel, t: np.ndarray, qpos: np.ndarray, *, fps: float = 40.0,
                width: int = 640, height: int = 360, camera: str | int = "track") -> Path:
    """Renders ``qpos`` (MuJoCo order, at times ``t`` [s]) at ``fps`` frames per second
    from ``camera`` and writes an H.264 MP4 atomically.  Raises ``RuntimeError`` with a hint
    when no offscreen GL context can be made."""
    _check_fps(fps)
    if len(t) != len(qpos):
        raise ValueError(f"t and qpos must have the same length, got {len(t)} and {len(qpos)}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)
    try:
        renderer = mujoco.Renderer(model, height=height, width=width)
    except Exception as err:  # no GL context: say how to get one
        raise RuntimeError(f"cannot render offscreen ({err}); on a headless machine set MUJOCO_GL=egl "
                           "(libegl1) or MUJOCO_GL=osmesa (libosmesa6) before importing mujoco") from err
    data = mujoco.MjData(model)

    def frames():
        for i in frame_indices(t, fps):
            data.qpos[:] = qpos[i]
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera=camera)
            yield renderer.render()

    with renderer:
        return write_frames(path, frames(), fps)
