"""Rendering subcommands of ``main.py``: ``montage``, ``plot-training`` and ``render``.

Bad input raises ValueError, which ``cli.commands.run_subcommand`` prints as one line on stderr
with exit status 2.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from cli.arguments import check_model_spec, seed_argument


def add_subcommands(sub: argparse._SubParsersAction) -> None:
    m = sub.add_parser("montage", help="PNG of frames per action (generated, optionally real)")
    m.add_argument("--checkpoint", default="default")
    m.add_argument("--persons", type=int, default=1)
    m.add_argument("--seed", type=seed_argument, default=0, help="0..2^31-1 (row i: seed + i)")
    m.add_argument("--frames", type=int, default=6, help="frames per row")
    m.add_argument("--real", action="store_true", help="add a real clip next to each row")
    m.add_argument(
        "--data",
        default="synthetic",
        help="where --real clips come from: 'synthetic' or a prepared cache (DIR or DIR:SPLIT)",
    )
    m.add_argument("--out", required=True)
    m.set_defaults(func=cmd_montage)

    p = sub.add_parser("plot-training", help="PNG of training curves from run folders")
    p.add_argument("runs", nargs="+", help="run folders or metrics.jsonl files (NAME=PATH ok)")
    p.add_argument("--window", type=int, default=10, help="moving-average window (log rows)")
    p.add_argument("--until", type=int, default=None, help="last iteration to plot")
    p.add_argument("--out", required=True)
    p.set_defaults(func=cmd_plot_training)

    r = sub.add_parser("render", help="render a generated clip to an MP4 (H.264) or GIF video")
    r.add_argument("--checkpoint", default="default", help="'default' or a model .safetensors")
    r.add_argument("--action", required=True, help="action name or index (see 'actions')")
    r.add_argument("--persons", type=int, default=None, help="persons (picks the default model)")
    r.add_argument("--seed", type=seed_argument, default=0, help="0..2^31-1")
    r.add_argument("--frames", type=int, default=None, help="clip length (default: the model's)")
    r.add_argument("--size", default="640x480", help="WIDTHxHEIGHT in pixels")
    r.add_argument("--fps", type=float, default=None, help="playback rate (default: the clip's)")
    r.add_argument("--camera", default="front", help="front, side, top or follow")
    r.add_argument("--no-antialias", action="store_true", help="faster, jagged edges")
    r.add_argument("--out", required=True, help="output .mp4 or .gif")
    r.set_defaults(func=cmd_render)


def quiet_headless_vtk() -> None:
    """Before VTK is imported: without a display, render through EGL at once (instead of
    VTK trying X first and warning "bad X server connection"), and keep VTK's warnings off
    stderr (errors still show)."""
    if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    from vtkmodules.vtkCommonCore import vtkLogger

    vtkLogger.SetStderrVerbosity(vtkLogger.VERBOSITY_ERROR)


def _check_output(out: Path, suffixes: tuple[str, ...], expected: str) -> None:
    """Before any heavy import: the output's suffix and folder, or ValueError naming it."""
    if out.suffix.lower() not in suffixes:
        raise ValueError(f"{out}: {expected}")
    folder = out.parent if str(out.parent) else Path(".")
    if not folder.is_dir():
        raise ValueError(f"{out}: output folder {folder} does not exist")


def cmd_montage(args: argparse.Namespace) -> int:
    _check_output(Path(args.out), (".png",), "the montage must be a .png file")
    check_model_spec(args.checkpoint, args.persons)
    quiet_headless_vtk()
    import numpy as np

    from core.sampling import MotionSampler, SampleRequest
    from viewers.montage import montage, save_png

    sampler = MotionSampler.from_spec(args.checkpoint, args.persons)
    real_clip = _real_clips(args.data, sampler) if args.real else None
    rows = []
    for index, action in enumerate(sampler.class_names):
        motions = sampler.serve(SampleRequest(action, (args.seed + index,)))
        if real_clip is not None:
            motions.append(real_clip(action, np.random.default_rng((args.seed, index, 10_000))))
        rows.append((action, motions))
    if args.real:
        print(f"left: generated, right: real ({args.data})")
    save_png(montage(rows, frames=args.frames), args.out)
    print(f"wrote {args.out}: {len(rows)} rows")
    return 0


def _real_clips(data: str, sampler):
    """``(action, rng) -> Motion``: a real clip of the action (a random one of the data set),
    the model's length."""
    from dataclasses import replace

    if data == "synthetic":
        from core.data.dataset import SYNTHETIC_CLIPS_PER_ACTION
        from core.data.synthetic import synthetic_clip

        return lambda action, rng: synthetic_clip(
            action, sampler.persons, int(rng.integers(SYNTHETIC_CLIPS_PER_ACTION))
        )
    from core.data.cache import load_cache_motions, resolve_cache_spec

    cache = resolve_cache_spec(data)
    if cache is None:
        raise ValueError(f"--data {data!r}: expected 'synthetic' or a prepared cache folder")
    by_action: dict[str, list] = {}
    for motion in load_cache_motions(*cache):
        by_action.setdefault(motion.action, []).append(motion)
    missing = [a for a in sampler.class_names if a not in by_action]
    if missing:
        raise ValueError(f"{data}: no clip of {', '.join(missing)} in the cache")

    def pick(action, rng):
        clips = by_action[action]
        motion = clips[int(rng.integers(len(clips)))]
        return replace(motion, joints=motion.joints[:, : sampler.config.frames])

    return pick


def cmd_plot_training(args: argparse.Namespace) -> int:
    for spec in args.runs:  # before matplotlib is imported
        path = Path(spec.rpartition("=")[2])
        if not (path / "metrics.jsonl" if path.is_dir() else path).is_file():
            raise ValueError(f"{path}: neither a run folder with metrics.jsonl nor such a file")
    from viewers.training_plot import plot_runs, read_metrics

    runs = {}
    for spec in args.runs:
        name, _, path = spec.rpartition("=")
        rows = read_metrics(path)
        if args.until is not None:
            rows = [r for r in rows if r["iteration"] <= args.until]
        runs[name or Path(path).name] = rows
    plot_runs(runs, args.out, window=args.window)
    print(f"wrote {args.out}")
    return 0


def cmd_render(args: argparse.Namespace) -> int:
    _check_output(Path(args.out), (".mp4", ".gif"), "the video must be a .mp4 or .gif file")
    check_model_spec(args.checkpoint, args.persons)
    quiet_headless_vtk()
    from core.sampling import MotionSampler, SampleRequest
    from viewers.video import VideoSettings, check_settings, parse_size, video_format, write_video

    out = Path(args.out)
    fmt = video_format(out)
    width, height = parse_size(args.size)
    settings = VideoSettings(width, height, args.fps, args.camera, not args.no_antialias)
    check_settings(settings, fmt)
    folder = out.parent if str(out.parent) else Path(".")
    if not folder.is_dir():
        raise ValueError(f"{out}: output folder {folder} does not exist")
    request = SampleRequest(args.action, (args.seed,), frames=args.frames, persons=args.persons)
    sampler = MotionSampler.from_spec(args.checkpoint, args.persons)
    (motion,) = sampler.serve(request)
    write_video(motion, out, settings)
    fps = settings.fps or motion.fps
    print(f"wrote {out}: {motion.num_frames} frames, {width}x{height}, {fps:g} fps, "
          f"action {motion.action}, seed {motion.seed}")  # fmt: skip
    return 0
