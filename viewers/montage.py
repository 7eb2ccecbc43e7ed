"""Frame montages: rows of evenly spaced frames of clips, rendered off-screen into one PNG.

Used for the docs (what each action of a model looks like, next to real clips) and for
checking a checkpoint by eye. Each tile is framed by the views' one rule
(`viewers.framing`, through `SkeletonScene`); a header row names the columns
("generated | real") and holds the legend of persons for 2–5 person clips.
"""

from __future__ import annotations

import os

import numpy as np
import pyvista as pv
from PIL import Image, ImageDraw, ImageFont

from core.atomic import atomic_path
from core.motion import Motion
from viewers.legend import legend_entries
from viewers.skeleton_scene import PERSON_COLOURS, SkeletonScene

LABEL_WIDTH = 190
HEADER_HEIGHT = 34
COLUMN_TITLES = ("generated", "real")
_FONT_SIZE = 15


def render_frames(
    motion: Motion, frames: int = 6, size: tuple[int, int] = (220, 220), camera: str = "follow"
) -> list[np.ndarray]:
    """``frames`` evenly spaced frames of ``motion`` as ``(H, W, 3)`` uint8 images."""
    plotter = pv.Plotter(off_screen=True, window_size=list(size))
    try:
        scene = SkeletonScene(
            plotter, motion, camera=camera, bone_width=4, joint_size=7, legend=False
        )
        plotter.remove_actor(scene.caption)
        images = []
        for i in np.linspace(0, motion.num_frames - 1, frames).round().astype(int):
            scene.set_frame(int(i))
            images.append(np.asarray(plotter.screenshot(return_img=True))[..., :3])
        return images
    finally:
        plotter.close()


def montage(
    rows: list[tuple[str, list[Motion]]],
    frames: int = 6,
    tile: int = 200,
    gap: int = 24,
    titles: tuple[str, ...] = COLUMN_TITLES,
) -> Image.Image:
    """One labelled row per ``(label, motions)``: each motion's frames side by side.

    Above the rows, a header of ``HEADER_HEIGHT`` pixels names the motion columns (first
    ``titles[0]``, then ``titles[1]``: "generated | real") when there are several, and
    shows the legend of persons (colour → "person 1 · actor", …) for 2–5 person clips.
    """
    per_row = max(len(motions) for _, motions in rows)
    first = rows[0][1][0]
    legend = legend_entries(first, first.num_persons, PERSON_COLOURS)
    header = HEADER_HEIGHT if per_row > 1 or legend else 0
    width = LABEL_WIDTH + per_row * (frames * tile + gap)
    sheet = Image.new("RGB", (width, header + len(rows) * tile), "white")
    draw = ImageDraw.Draw(sheet)
    font = ImageFont.load_default(size=_FONT_SIZE)
    for r, (label, motions) in enumerate(rows):
        y0 = header + r * tile
        for m, motion in enumerate(motions):
            x0 = LABEL_WIDTH + m * (frames * tile + gap)
            for c, image in enumerate(render_frames(motion, frames, (tile, tile))):
                sheet.paste(Image.fromarray(image), (x0 + c * tile, y0))
        draw.text((10, y0 + tile // 2 - 10), label, fill="black", font=font)
        draw.line([(0, y0), (sheet.width, y0)], fill="#DDDDDD")
    if header:
        _draw_header(draw, font, per_row, frames * tile, gap, titles, legend)
    return sheet


def _draw_header(draw, font, columns, column_width, gap, titles, legend) -> None:
    """Column titles centred over their motions ("generated | real", a rule between) and,
    from the left edge, the legend of persons (as many entries as fit before the first
    title)."""
    middle = HEADER_HEIGHT // 2
    limit = draw.im.size[0]
    if columns > 1:
        for m in range(columns):
            x0 = LABEL_WIDTH + m * (column_width + gap)
            title = titles[m] if m < len(titles) else ""
            centre = x0 + column_width // 2
            draw.text((centre, middle), title, fill="black", font=font, anchor="mm")
            if m == 0:
                limit = centre - int(draw.textlength(title, font=font)) // 2 - 16
            else:
                x = x0 - gap // 2
                draw.line([(x, 4), (x, HEADER_HEIGHT - 4)], fill="#A0A0A0", width=2)
    x = 10
    for text, colour in legend:
        end = x + 14 + int(draw.textlength(text, font=font))
        if end > limit:
            break
        draw.ellipse([(x, middle - 5), (x + 10, middle + 5)], fill=colour)
        draw.text((x + 14, middle), text, fill=colour, font=font, anchor="lm")
        x = end + 16


def save_png(image: Image.Image, path: str | os.PathLike) -> None:
    with atomic_path(path) as tmp:
        image.save(tmp, format="PNG")
