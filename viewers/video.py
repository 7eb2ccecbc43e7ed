"""Video export: clips rendered off-screen frame by frame into an MP4 (H.264) or a GIF.

Every frame of the clip becomes exactly one video frame (nothing is dropped or repeated);
``fps`` only sets how fast the video plays (by default the clip's own rate, i.e. real time).
Several clips go side by side into one picture (`SideBySideScene`: one subplot each, linked
cameras, one clock; a shorter clip holds its last pose).

MP4 frames are piped to the ffmpeg bundled with imageio-ffmpeg (libx264, yuv420p, so width
and height must be even); GIFs are written by Pillow with one palette made from the first
frame (colours do not flicker) and frame durations that add up to the exact clip length at
GIF's 10 ms resolution. The file is written under a temporary name beside the target and
renamed when complete; a cancelled or failed export leaves no file behind.
"""

from __future__ import annotations

import copy
import os
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyvista as pv
from PIL import Image

from core.atomic import atomic_path
from core.motion import Motion
from viewers.side_by_side import SideBySideScene
from viewers.skeleton_scene import CAMERA_PRESETS

FORMATS = ("mp4", "gif")
MAX_SIDE = 8192
# Called after each frame with (frames written, total); returning False cancels the export.
ProgressCallback = Callable[[int, int], bool | None]

REFERENCE_HEIGHT = 480  # line widths and fonts are sized for this height and scale with it
_X264_OPTIONS = ["-preset", "veryfast", "-crf", "20", "-movflags", "+faststart"]
_GIF_COLOURS = 255


class _Cancelled(Exception):
    """Raised inside the temporary-file block so that the partial file is removed."""


@dataclass(frozen=True)
class VideoSettings:
    """How a video is made: picture size in pixels, frame rate, camera preset, and MSAA
    anti-aliasing (4 samples; off renders faster with jagged edges). Lines, points and
    text scale with the height (`scale`); the camera is fitted to every frame of the clips
    (`viewers.framing.fit_camera`)."""

    width: int = 640
    height: int = 480
    fps: float | None = None  # None: the clip's own frame rate
    camera: str = "front"
    antialias: bool = True

    @property
    def size(self) -> tuple[int, int]:
        return self.width, self.height

    @property
    def scale(self) -> float:
        """Line widths, point and font sizes relative to a 480-pixel-high picture (1080p: 2.25;
        never below 0.5)."""
        return max(self.height / REFERENCE_HEIGHT, 0.5)


def parse_size(text: str) -> tuple[int, int]:
    """``"640x480"`` → ``(640, 480)``; raises ValueError for anything else."""
    match = re.fullmatch(r"\s*(\d+)\s*[xX×]\s*(\d+)\s*", text)
    if not match:
        raise ValueError(f"size must look like 640x480, got {text!r}")
    return int(match.group(1)), int(match.group(2))


def video_format(path: str | os.PathLike) -> str:
    """``"mp4"`` or ``"gif"`` from the file name; raises ValueError for other suffixes."""
    suffix = Path(path).suffix.lower().lstrip(".")
    if suffix not in FORMATS:
        raise ValueError(f"{path}: the video must be a .mp4 or .gif file")
    return suffix


def check_settings(settings: VideoSettings, fmt: str) -> None:
    """Raise ValueError (one line, naming the value) for settings that cannot be rendered."""
    w, h = settings.width, settings.height
    if not (1 <= w <= MAX_SIDE and 1 <= h <= MAX_SIDE):
        raise ValueError(f"video size must be between 1x1 and {MAX_SIDE}x{MAX_SIDE}, got {w}x{h}")
    if fmt == "mp4" and (w % 2 or h % 2):
        raise ValueError(f"MP4 (H.264) needs an even width and height, got {w}x{h}")
    if settings.fps is not None and not 0 < settings.fps <= 240:
        raise ValueError(f"fps must be above 0 and at most 240, got {settings.fps:g}")
    if settings.camera not in CAMERA_PRESETS:
        raise ValueError(
            f"unknown camera {settings.camera!r}; cameras are {', '.join(CAMERA_PRESETS)}"
        )


class OffscreenFrames:
    """The frames of one or several clips (side by side), rendered off-screen on demand.

    ``frame(i)`` is an ``(height, width, 3)`` uint8 image; close the renderer when done (or
    use it as a context manager).
    """

    def __init__(
        self,
        motions: Motion | Sequence[Motion],
        settings: VideoSettings | None = None,
        *,
        titles: Sequence[str] | None = None,
        person_colours: Sequence[Sequence[str] | None] | None = None,
    ) -> None:
        motions = [motions] if isinstance(motions, Motion) else list(motions)
        if not motions:
            raise ValueError("nothing to render: no clips given")
        settings = settings or VideoSettings()
        theme = copy.deepcopy(pv.global_theme)
        theme.multi_samples = 4 if settings.antialias else 0
        self.settings = settings
        self.plotter = pv.Plotter(
            off_screen=True,
            window_size=list(settings.size),
            shape=(1, len(motions)),
            border=len(motions) > 1,
            border_color="#D0D0D0",
            border_width=1.0,
            theme=theme,
        )
        try:
            self.scene = SideBySideScene(
                self.plotter,
                motions,
                titles=titles,
                camera=settings.camera,
                person_colours=person_colours,
                scale=settings.scale,
            )
        except BaseException:
            self.plotter.close()
            raise

    @property
    def num_frames(self) -> int:
        return self.scene.num_frames

    def frame(self, i: int) -> np.ndarray:
        self.scene.set_frame(i, render=True)
        image = self.plotter.screenshot(return_img=True)  # reads the buffer just rendered
        return np.ascontiguousarray(image[..., :3])

    def close(self) -> None:
        self.plotter.close()

    def __enter__(self) -> OffscreenFrames:
        return self

    def __exit__(self, *_exc) -> None:
        self.close()


def write_video(
    motions: Motion | Sequence[Motion],
    path: str | os.PathLike,
    settings: VideoSettings | None = None,
    *,
    titles: Sequence[str] | None = None,
    person_colours: Sequence[Sequence[str] | None] | None = None,
    progress: ProgressCallback | None = None,
) -> bool:
    """Render ``motions`` (one clip, or several side by side) into ``path`` (.mp4 or .gif).

    Returns True when the file was written, False when ``progress`` cancelled (returned
    False); then no file is left at ``path`` (an existing file there is kept as it was).
    Raises ValueError for bad settings or paths, OSError when writing fails.
    """
    settings = settings or VideoSettings()
    fmt = video_format(path)
    check_settings(settings, fmt)
    folder = Path(path).parent if str(Path(path).parent) else Path(".")
    if not folder.is_dir():
        raise ValueError(f"{path}: output folder {folder} does not exist")
    with OffscreenFrames(motions, settings, titles=titles, person_colours=person_colours) as frames:
        fps = settings.fps or frames.scene.motions[0].fps
        try:
            with atomic_path(path) as tmp:
                writer = _write_mp4 if fmt == "mp4" else _write_gif
                writer(frames, tmp, fps, progress)
        except _Cancelled:
            return False
    return True


def _frames(frames: OffscreenFrames, progress: ProgressCallback | None):
    total = frames.num_frames
    for i in range(total):
        yield frames.frame(i)
        if progress is not None and progress(i + 1, total) is False:
            raise _Cancelled


def _write_mp4(frames: OffscreenFrames, tmp: Path, fps: float, progress) -> None:
    import imageio_ffmpeg

    writer = imageio_ffmpeg.write_frames(
        str(tmp),
        frames.settings.size,
        fps=float(fps),
        codec="libx264",
        quality=None,
        macro_block_size=2,
        ffmpeg_log_level="error",
        output_params=list(_X264_OPTIONS),
    )
    writer.send(None)
    try:
        for image in _frames(frames, progress):
            writer.send(image)
    finally:
        writer.close()


def gif_durations(frames: int, fps: float) -> list[int]:
    """Per-frame durations in ms, multiples of 10 (GIF's unit), whose running sums stay within
    5 ms of the exact times ``i / fps`` (so 30 fps alternates 30 and 40 ms)."""
    ticks = [round(i * 100.0 / fps) for i in range(frames + 1)]  # centiseconds
    return [max(1, b - a) * 10 for a, b in zip(ticks, ticks[1:], strict=False)]


def _write_gif(frames: OffscreenFrames, tmp: Path, fps: float, progress) -> None:
    palette: Image.Image | None = None
    images: list[Image.Image] = []
    for image in _frames(frames, progress):
        rgb = Image.fromarray(image)
        if palette is None:
            palette = rgb.quantize(_GIF_COLOURS, method=Image.Quantize.MEDIANCUT)
        images.append(rgb.quantize(palette=palette, dither=Image.Dither.NONE))
    first, rest = images[0], images[1:]
    first.save(
        tmp,
        format="GIF",
        save_all=True,
        append_images=rest,
        duration=gif_durations(len(images), fps),
        loop=0,
        optimize=False,
    )
