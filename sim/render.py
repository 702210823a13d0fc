"""Offscreen rendering of a simulated scene to MP4 (or GIF / PNG).

Headless rendering needs MUJOCO_GL=egl (or osmesa) before mujoco is first imported: the
`reactor` command sets it (controller/cli/__init__.py), a script of yours sets it itself.
"""

from __future__ import annotations

import os
from collections.abc import Iterator

import imageio.v2 as imageio
import mujoco
import numpy as np
from PIL import Image, ImageDraw

from sim.errors import SimError
from sim.physics import Physics
from sim.scene import Scene


def camera_for(points: np.ndarray, azimuth: float = 125.0, elevation: float = -12.0,
               distance: float | None = None, per_extent: float = 1.35, least: float = 0.2,
               ) -> mujoco.MjvCamera:
    """A free camera looking at the centre of `points (..., 3)` [m, MuJoCo world] from the
    given angles [deg], at `distance` or `per_extent` times their largest extent (at least
    `least` [m]). Proportional to the extent: a fixed margin left the 0.5 m OP3 small."""
    pts = np.asarray(points).reshape(-1, 3)
    lo, hi = pts.min(0), pts.max(0)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = (lo + hi) / 2
    cam.azimuth, cam.elevation = azimuth, elevation
    cam.distance = distance or max(per_extent * float(np.max(hi - lo)), least)
    return cam


def tile(images: list[np.ndarray], cols: int = 4) -> np.ndarray:
    """Images (H, W, 3) of one size tiled row by row, `cols` across, blanks after the last."""
    cols = min(cols, len(images))
    rows = -(-len(images) // cols)
    cells = list(images) + [np.zeros_like(images[0])] * (rows * cols - len(images))
    return np.concatenate([np.concatenate(cells[r * cols:(r + 1) * cols], 1) for r in range(rows)], 0)


def scene_points(scene: Scene, qpos: np.ndarray, actor: np.ndarray | None) -> np.ndarray:
    """Points the camera must see: robot root and head over time, and the actor."""
    root = qpos[:, :3]
    top = root + np.array([0, 0, 0.6 * scene.robot.height])
    low = root - np.array([0, 0, 0.6 * scene.robot.height])
    pts = [root, top, low]
    if actor is not None:
        pts.append(actor.reshape(-1, 3))
    return np.concatenate(pts)


def frames(scene: Scene, qpos: np.ndarray, actor: np.ndarray | None = None,
           width: int = 960, height: int = 540, camera: mujoco.MjvCamera | None = None
           ) -> Iterator[np.ndarray]:
    """RGB frames (H, W, 3) uint8 of configurations (T, nq) and actor positions (T, 55, 3)."""
    physics = Physics(scene.model, scene.robot)
    cam = camera or camera_for(scene_points(scene, qpos, actor))
    try:
        renderer = mujoco.Renderer(scene.model, height, width)
    except Exception as e:  # no GL context: name the fix
        raise SimError(f"offscreen rendering failed ({e}); headless, set MUJOCO_GL=egl (Mesa EGL: "
                       "make sysdeps) or MUJOCO_GL=osmesa before mujoco is first imported") from None
    with renderer:
        for t in range(len(qpos)):
            physics.data.qpos[:] = qpos[t]
            if actor is not None and scene.has_actor:
                physics.set_mocap(*scene.actor_mocap(actor[t]))
            physics.forward()
            renderer.update_scene(physics.data, camera=cam)
            yield renderer.render().copy()


def write_video(path: str | os.PathLike, images, fps: float = 30.0) -> str:
    """MP4 (H.264), GIF or a single PNG by the suffix; returns the path."""

    path = str(path)
    low = path.lower()
    if low.endswith(".png"):
        imageio.imwrite(path, next(iter(images)))
    elif low.endswith(".gif"):
        imageio.mimsave(path, list(images), duration=1000.0 / fps, loop=0)
    else:
        with imageio.get_writer(path, fps=fps, codec="libx264", quality=7,
                                macro_block_size=8, ffmpeg_log_level="error") as w:
            for f in images:
                w.append_data(f)
    return path


def contact_sheet(tiles: list[np.ndarray], labels: list[str], cols: int = 4) -> np.ndarray:
    """Equal-sized RGB tiles (H, W, 3) in a grid of `cols` columns, each labelled at its
    top left; returns the sheet (rows * H, cols * W, 3) uint8."""

    if not tiles or len(tiles) != len(labels):
        raise SimError(f"a contact sheet needs one label per tile, got {len(tiles)} tiles "
                       f"and {len(labels)} labels")
    h, w = tiles[0].shape[:2]
    rows = -(-len(tiles) // cols)
    sheet = Image.new("RGB", (cols * w, rows * h), (255, 255, 255))
    draw = ImageDraw.Draw(sheet)
    for i, (tile, label) in enumerate(zip(tiles, labels, strict=True)):
        x, y = (i % cols) * w, (i // cols) * h
        sheet.paste(Image.fromarray(np.asarray(tile, dtype=np.uint8)), (x, y))
        draw.rectangle([x, y, x + 7 * len(label) + 8, y + 16], fill=(255, 255, 255))
        draw.text((x + 4, y + 3), label, fill=(0, 0, 0))
    return np.asarray(sheet)
