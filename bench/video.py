"""Video export speed: off-screen rendering + encoding of a generated clip, frames per second.

::

    python -m bench.video [--persons 2] [--size 640x480] [--format mp4|gif] [--frames 60]
        [--runs 3] [--no-antialias] [--camera front]

Samples one clip from the default model for ``--persons`` (not timed), then writes it
``--runs`` times with `viewers.video.write_video` into a temporary folder and times each
write as a whole: building the off-screen scene, rendering every frame, reading it back
and encoding (H.264 through imageio-ffmpeg's ffmpeg, or GIF through Pillow), closing the
file. ``frames_per_s`` is the median over the runs. The load average is reported too: on a
busy machine the figure is lower. The last line of stdout is one JSON object.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
    os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")

import torch  # noqa: E402

from bench.common import emit, log, processor_name  # noqa: E402
from core.sampling import MotionSampler  # noqa: E402
from viewers.video import VideoSettings, parse_size, write_video  # noqa: E402


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m bench.video", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--persons", type=int, default=2)
    parser.add_argument("--size", default="640x480")
    parser.add_argument("--format", choices=("mp4", "gif"), default="mp4")
    parser.add_argument("--frames", type=int, default=None, help="clip length (model's)")
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--camera", default="front")
    parser.add_argument("--no-antialias", action="store_true")
    args = parser.parse_args(argv)
    if args.runs < 1:
        parser.error("--runs must be ≥ 1")
    return args


def main(argv: list[str] | None = None) -> dict:
    args = parse_args(argv)
    width, height = parse_size(args.size)
    torch.set_num_threads(1)
    sampler = MotionSampler.load_default(args.persons)
    motion = sampler.sample(sampler.class_names[0], 0, frames=args.frames)
    settings = VideoSettings(width, height, None, args.camera, not args.no_antialias)
    log(f"rendering {motion.num_frames} frames of {motion.action!r}, {args.persons} person(s)")
    rates, sizes = [], []
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / f"bench.{args.format}"
        for run in range(args.runs):
            start = time.perf_counter()
            write_video(motion, path, settings)
            seconds = time.perf_counter() - start
            rates.append(motion.num_frames / seconds)
            sizes.append(path.stat().st_size)
            log(f"  run {run + 1}: {rates[-1]:.1f} frames/s ({seconds:.2f} s)")
    result = {
        "frames_per_s": round(statistics.median(rates), 1),
        "frames_per_s_max": round(max(rates), 1),
        "width": width,
        "height": height,
        "format": args.format,
        "frames": motion.num_frames,
        "persons": args.persons,
        "runs": args.runs,
        "antialias": settings.antialias,
        "camera": settings.camera,
        "file_bytes": sizes[-1],
        "load_average": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
        "cpus": os.cpu_count(),
        **processor_name(torch.device("cpu")),
    }
    emit(result)
    return result


if __name__ == "__main__":
    main()
