"""``main.py convert``: BVH / NTU ``.skeleton`` ↔ the project's ``.npz`` motion file.

``convert IN [IN ...] --out OUT [--fps F] [--unit-scale S] [--rotation-order ZXY]
[--rig exact|plain] [--persons P] [--smooth-sigma S]``

* ``.bvh`` inputs: one file → a one-person clip; several files → one multi-person clip of
  one take (same skeleton, one shared world frame, cut to the shortest file).
* ``.skeleton`` input: one NTU RGB+D file (`core.data.ntu`), read as ``prepare --dataset
  ntu120`` reads it: ``--persons`` bodies (default: 2 for the two-person classes of the NTU
  sample name, else 1), gaps filled, smoothed with σ = ``--smooth-sigma`` frames (default 3;
  0: none); the action is the sample name's class.
* ``.npz`` input: one project motion file.
* ``OUT``: ``.npz`` (`Motion.save_npz`) or ``.bvh`` (`core.export.bvh.save_bvh`; several
  persons give ``OUT_p0.bvh``, ``OUT_p1.bvh`` ...). ``--rig exact`` (default) adds helper
  joints so the file reproduces every joint position; ``--rig plain`` writes the skeleton's
  joints only. Either way the joint position error of the file, read back, is printed.

Bad input raises `ConvertError` (a ``ValueError``), which `cli.commands.run_subcommand` prints
as one line with exit status 2; nothing is written then (outputs are written atomically,
after all input has been read).
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

from core.motion import Motion

DEFAULT_SMOOTH_SIGMA = 3.0  # frames, as ``prepare --dataset ntu120``


class ConvertError(ValueError):
    """Bad ``convert`` arguments or input."""


def add_convert_subcommand(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    c = subparsers.add_parser(
        "convert",
        help="convert .bvh or NTU .skeleton files to and from the project's .npz motion file",
        description="Convert motion files. Several .bvh inputs of one take (one performer "
        "each, shared world frame) become one multi-person clip.",
    )
    c.add_argument("inputs", nargs="+", metavar="IN", help=".bvh file(s), one .skeleton or .npz")
    c.add_argument("--out", required=True, help="output .npz or .bvh")
    c.add_argument("--fps", type=float, default=None, help="resample to this frame rate")
    c.add_argument(
        "--unit-scale",
        type=float,
        default=None,
        help="metres per unit of the input BVH (default: inferred from the figure's height)",
    )
    c.add_argument(
        "--rotation-order",
        default="ZXY",
        help="Euler order of a BVH output (ZXY, XYZ, ...; default ZXY)",
    )
    c.add_argument(
        "--rig",
        choices=("exact", "plain"),
        default="exact",
        help="BVH output: 'exact' (default) adds a helper joint <Parent>_to_<Child> per child "
        "bone of a joint with several children, so every joint position is reproduced; "
        "'plain' writes the skeleton's joints only and reports its error",
    )
    c.add_argument("--action", default=None, help="action label stored in a .npz output")
    c.add_argument(
        "--to-ntu25",
        action="store_true",
        help="map a BVH rig onto the NTU-25 skeleton by joint names (docs/datasets.md)",
    )
    c.add_argument(
        "--persons",
        type=int,
        default=None,
        help=".skeleton input: bodies to keep (default: 2 for NTU's two-person classes, else 1)",
    )
    c.add_argument(
        "--smooth-sigma",
        type=float,
        default=None,
        help=f".skeleton input: Gaussian smoothing along time in frames (default "
        f"{DEFAULT_SMOOTH_SIGMA:g}; 0: none)",
    )
    c.set_defaults(func=cmd_convert)
    return c


def _check_output(out: Path) -> None:
    if out.suffix.lower() not in (".npz", ".bvh"):
        raise ConvertError(f"{out}: output must be a .npz or .bvh file")
    folder = out.parent if str(out.parent) else Path(".")
    if not folder.is_dir():
        raise ConvertError(f"{out}: output folder {folder} does not exist")
    if not os.access(folder, os.W_OK):
        raise ConvertError(f"{out}: output folder {folder} is not writable")


def _read_skeleton(path: Path, persons: int | None, smooth_sigma: float | None) -> Motion:
    """One NTU ``.skeleton`` file → a `Motion` (see the module notes)."""
    from core.data.ntu import (
        NTU_SUBSETS,
        NTUError,
        action_class_name,
        parse_sample_name,
        read_skeleton,
        sequence_to_motion,
    )

    try:
        name = parse_sample_name(path)
    except NTUError:
        name = None
    known = name is not None and 1 <= name.action <= len(NTU_SUBSETS["all"].actions)
    if persons is None:
        persons = 2 if known and NTU_SUBSETS["2p"].label_of(name.action) is not None else 1
    sigma = DEFAULT_SMOOTH_SIGMA if smooth_sigma is None else smooth_sigma
    label = action_class_name(name.action) if known else None
    motion = sequence_to_motion(read_skeleton(path), persons, sigma or None, label)
    if name is not None:
        motion.metadata["ntu_sample"] = str(name)
    return motion


def _read_inputs(args: argparse.Namespace, inputs: list[Path], keep_end_sites: bool) -> Motion:
    from core.data.bvh import load_bvh_take, resample_motion

    fps, unit_scale = args.fps, args.unit_scale
    persons, sigma = getattr(args, "persons", None), getattr(args, "smooth_sigma", None)
    kinds = {p.suffix.lower() for p in inputs}
    unknown = kinds - {".bvh", ".npz", ".skeleton"}
    if unknown:
        bad = next(p for p in inputs if p.suffix.lower() in unknown)
        raise ConvertError(f"{bad}: unsupported input format; expected .bvh, .skeleton or .npz")
    for p in inputs:
        if not p.is_file():
            raise ConvertError(f"{p}: file not found")
    if kinds != {".skeleton"}:
        for flag, value in (("--persons", persons), ("--smooth-sigma", sigma)):
            if value is not None:
                raise ConvertError(f"{flag} applies to NTU .skeleton input only")
    if kinds == {".bvh"}:
        return load_bvh_take(inputs, fps=fps, unit_scale=unit_scale, keep_end_sites=keep_end_sites)
    if len(inputs) > 1:
        raise ConvertError(
            "expected several .bvh files of one take, or a single .skeleton or .npz file, got "
            + ", ".join(str(p) for p in inputs)
        )
    if unit_scale is not None:
        raise ConvertError("--unit-scale applies to .bvh input only")
    if kinds == {".skeleton"}:
        motion = _read_skeleton(inputs[0], persons, sigma)
    else:
        motion = Motion.load_npz(inputs[0])
    return motion if fps is None else resample_motion(motion, fps)


def cmd_convert(args: argparse.Namespace) -> int:
    inputs = [Path(p) for p in args.inputs]
    out = Path(args.out)
    for name, value in (("--fps", args.fps), ("--unit-scale", args.unit_scale)):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise ConvertError(f"{name} must be a positive number, got {value:g}")
    persons, sigma = getattr(args, "persons", None), getattr(args, "smooth_sigma", None)
    if persons is not None and persons < 1:
        raise ConvertError(f"--persons must be 1 or more, got {persons}")
    if sigma is not None and not (math.isfinite(sigma) and sigma >= 0):
        raise ConvertError(f"--smooth-sigma must be 0 or a positive number, got {sigma:g}")
    _check_output(out)
    order = getattr(args, "rotation_order", "ZXY") or "ZXY"
    from core.export.bvh import ROTATION_ORDERS, bvh_texts, export_error, export_rig, save_bvh

    if out.suffix.lower() == ".bvh" and order.upper() not in ROTATION_ORDERS:
        raise ConvertError(
            f"--rotation-order must be one of {', '.join(ROTATION_ORDERS)}, got {order!r}"
        )
    to_ntu25 = getattr(args, "to_ntu25", False)
    motion = _read_inputs(args, inputs, keep_end_sites=to_ntu25)
    if to_ntu25:
        from core.data.ntu_mapping import MappingError, map_motion_to_ntu25

        try:
            motion, _ = map_motion_to_ntu25(motion)
        except MappingError as exc:
            raise ConvertError(f"{inputs[0]}: {exc}") from exc
    action = getattr(args, "action", None)
    if action:
        motion.action = action
    report = ""
    if out.suffix.lower() == ".npz":
        motion.save_npz(out)
        written = [out]
    else:
        rig = getattr(args, "rig", "exact") or "exact"
        texts = bvh_texts(motion, order, rig=rig)
        written = save_bvh(motion, out, rotation_order=order, rig=rig, texts=texts)
        helpers = export_rig(motion.skeleton, rig).helpers
        what = (
            f"exact rig, {helpers} helper joints <Parent>_to_<Child>" if helpers else f"{rig} rig"
        )
        error = export_error(motion, order, rig=rig, texts=texts)
        report = f"\n{what}: joint positions read back from the BVH are off by {error}"
    print(
        f"wrote {', '.join(str(p) for p in written)}: {motion.num_persons} person(s), "
        f"{motion.num_frames} frames at {motion.fps:g} fps, {motion.skeleton.num_joints} joints"
        + report
    )
    return 0
