"""``main.py prepare``: the command line of `core.data.prepare.prepare`."""

from __future__ import annotations

import argparse

from core.data.prepare import DATASETS, prepare


def add_prepare_subcommand(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "prepare",
        help="convert a dataset release once into a training cache",
        description="Convert a dataset release into a cache folder (one .npz per split + "
        "manifest.json); see docs/datasets.md for the layouts read.",
    )
    p.add_argument("--dataset", required=True, choices=DATASETS)
    p.add_argument("--source", required=True,
                   help="release folder (humanact12: the .pkl file itself)")  # fmt: skip
    p.add_argument("--out", required=True, help="cache folder to create or replace")
    p.add_argument("--persons", type=int, default=None,
                   help="ntu120: 1 or 2 (subset 1p / 2p); gta: 2..5 (required)")  # fmt: skip
    p.add_argument("--split", default=None,
                   help="ntu120: xsub (default), xset, xview, none; babel: comma-separated "
                   "label files (default train,val)")  # fmt: skip
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    g = p.add_argument_group("ntu120")
    g.add_argument("--subset", choices=("1p", "2p", "ntu13", "all"), default=None)
    g.add_argument("--missing", default=None, metavar="FILE",
                   help="missing-skeleton list (default: NTU_RGBD120_samples_with_missing_"
                   "skeletons.txt in the source folder, if present)")  # fmt: skip
    g.add_argument("--smooth-sigma", type=float, default=3.0,
                   help="Gaussian smoothing along time in frames (0: none; default 3)")  # fmt: skip
    g = p.add_argument_group("babel")
    g.add_argument("--amass", default=None, metavar="DIR", help="AMASS root (default: --source)")
    g.add_argument("--categories", default=None, metavar="FILE",
                   help="category list (one a line, or a JSON list); default: the --top-k most "
                   "frequent categories")  # fmt: skip
    g.add_argument("--top-k", type=int, default=120)
    g.add_argument("--multi-label", choices=("first", "all"), default="first")
    g.add_argument("--min-frames", type=int, default=1)
    g = p.add_argument_group("babel, bvh, humanact12")
    g.add_argument("--fps", type=float, default=None,
                   help="babel, bvh: resample to this rate (babel default 30); humanact12: the "
                   "rate recorded in the cache (default 20, ntu13 layout 30)")  # fmt: skip
    g = p.add_argument_group("humanact12, gta")
    g.add_argument("--trust-pickle", action="store_true",
                   help="allow reading pickles (restricted unpickler: numpy arrays and plain "
                   "containers only)")  # fmt: skip
    g.add_argument("--layout", choices=("humanact12", "ntu13"), default="humanact12")
    g.add_argument("--up-axis", choices=("auto", "y", "-y", "z", "-z"), default="auto")
    g.add_argument("--rest-joints", default=None, metavar="JSON",
                   help="SMPL rest skeleton (default resources/smpl_rest_joints.json)")  # fmt: skip
    g = p.add_argument_group("bvh")
    g.add_argument("--labels", default="filename",
                   help="filename (Bandai pattern), sidecar, a .csv index, or a regex with "
                   "(?P<action>...)")  # fmt: skip
    g.add_argument("--unit-scale", type=float, default=None)
    g.add_argument("--test-pattern", default=None, metavar="REGEX",
                   help="files whose name matches go to the 'test' split (for example "
                   "'_(happy|old|tired)_' holds out three Bandai styles)")  # fmt: skip
    g.add_argument("--min-clips", type=int, default=1, metavar="N",
                   help="skip actions with fewer than N files")  # fmt: skip
    g.add_argument("--to-ntu25", action="store_true",
                   help="map the rig onto NTU-25 by joint names (to mix with NTU-shaped data)")  # fmt: skip
    p.set_defaults(func=cmd_prepare)
    return p


_OPTIONS = {
    "ntu120": ("subset", "missing", "smooth_sigma"),
    "babel": ("amass", "categories", "top_k", "multi_label", "min_frames", "fps", "rest_joints"),
    "humanact12": ("trust_pickle", "layout", "rest_joints", "up_axis", "fps"),
    "gta": ("trust_pickle", "up_axis"),
    "bvh": ("labels", "fps", "unit_scale", "test_pattern", "min_clips", "to_ntu25"),
}


def cmd_prepare(args: argparse.Namespace) -> int:
    options = {k: getattr(args, k) for k in _OPTIONS[args.dataset]}
    result = prepare(args.dataset, args.source, args.out, args.persons, args.split,
                     progress=not args.no_progress, **options)  # fmt: skip
    m = result.manifest
    for name, info in m["splits"].items():
        print(f"{name}: {info['clips']} clips, {info['frames']} frames")
    print(f"wrote {result.out}: {m['name']}, {len(m['classes'])} classes, {m['persons']} "
          f"person(s), {m['representation']} (V={m['vertices']}, C={m['channels']}) at {m['fps']:g} fps")  # fmt: skip
    if result.skipped:
        print(f"skipped {len(result.skipped)} file(s):")
        for s in result.skipped:
            print(f"  {s.path}: {s.reason}")
    return 0
