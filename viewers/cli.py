"""Rendering subcommands of ``main.py``: ``montage`` and ``plot-training``."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_subcommands(sub: argparse._SubParsersAction) -> None:
    m = sub.add_parser("montage", help="PNG of frames per action (generated, optionally real)")
    m.add_argument("--checkpoint", default="default")
    m.add_argument("--persons", type=int, default=1)
    m.add_argument("--seed", type=int, default=0)
    m.add_argument("--frames", type=int, default=6, help="frames per row")
    m.add_argument("--real", action="store_true", help="add a real (synthetic data) row each")
    m.add_argument("--out", required=True)
    m.set_defaults(func=cmd_montage)

    p = sub.add_parser("plot-training", help="PNG of training curves from run folders")
    p.add_argument("runs", nargs="+", help="run folders or metrics.jsonl files (NAME=PATH ok)")
    p.add_argument("--window", type=int, default=10, help="moving-average window (log rows)")
    p.add_argument("--until", type=int, default=None, help="last iteration to plot")
    p.add_argument("--out", required=True)
    p.set_defaults(func=cmd_plot_training)


def cmd_montage(args: argparse.Namespace) -> int:
    import numpy as np

    from core.sampling import MotionSampler
    from viewers.montage import montage, save_png

    sampler = MotionSampler.from_spec(args.checkpoint, args.persons)
    from core.data.synthetic import synthesize

    rows = []
    for index, action in enumerate(sampler.class_names):
        motions = [sampler.sample(action, args.seed + index)]
        if args.real:
            rng = np.random.default_rng((args.seed, index, 10_000))
            motions.append(synthesize(action, sampler.persons, rng))
        rows.append((action, motions))
    if args.real:
        print("left: generated, right: real (synthetic data)")
    save_png(montage(rows, frames=args.frames), args.out)
    print(f"wrote {args.out}: {len(rows)} rows")
    return 0


def cmd_plot_training(args: argparse.Namespace) -> int:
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
