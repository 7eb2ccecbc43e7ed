"""Frame montages: rows of evenly spaced frames of clips, rendered off-screen into one PNG.

Used for the docs (what each action of a model looks like, next to real clips) and for
checking a checkpoint by eye.
"""

from __future__ import annotations

import os

import numpy as np
import pyvista as pv
from PIL import Image, ImageDraw

from core.atomic import atomic_path
from core.motion import Motion
from viewers.skeleton_scene import SkeletonScene

LABEL_WIDTH = 190


def render_frames(
    motion: Motion, frames: int = 6, size: tuple[int, int] = (220, 220), camera: str = "follow"
) -> list[np.ndarray]:
    """``frames`` evenly spaced frames of ``motion`` as ``(H, W, 3)`` uint8 images."""
    plotter = pv.Plotter(off_screen=True, window_size=list(size))
    try:
        scene = SkeletonScene(plotter, motion, camera=camera, bone_width=4, joint_size=7)
        plotter.remove_actor(scene.caption)
        images = []
        for i in np.linspace(0, motion.num_frames - 1, frames).round().astype(int):
            scene.set_frame(int(i))
            images.append(np.asarray(plotter.screenshot(return_img=True))[..., :3])
        return images
    finally:
        plotter.close()


def montage(
    rows: list[tuple[str, list[Motion]]], frames: int = 6, tile: int = 200, gap: int = 24
) -> Image.Image:
    """One labelled row per ``(label, motions)``: each motion's frames side by side."""
    per_row = max(len(motions) for _, motions in rows)
    width = LABEL_WIDTH + per_row * (frames * tile + gap)
    sheet = Image.new("RGB", (width, len(rows) * tile), "white")
    draw = ImageDraw.Draw(sheet)
    for r, (label, motions) in enumerate(rows):
        for m, motion in enumerate(motions):
            x0 = LABEL_WIDTH + m * (frames * tile + gap)
            for c, image in enumerate(render_frames(motion, frames, (tile, tile))):
                sheet.paste(Image.fromarray(image), (x0 + c * tile, r * tile))
        draw.text((10, r * tile + tile // 2 - 10), label, fill="black")
        draw.line([(0, r * tile), (sheet.width, r * tile)], fill="#DDDDDD")
    return sheet


def save_png(image: Image.Image, path: str | os.PathLike) -> None:
    with atomic_path(path) as tmp:
        image.save(tmp, format="PNG")
