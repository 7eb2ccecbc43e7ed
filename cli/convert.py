"""``main.py convert``: BVH ↔ the project's ``.npz`` motion file.

``convert IN [IN ...] --out OUT [--fps F] [--unit-scale S] [--rotation-order ZXY]``

* ``.bvh`` inputs: one file → a one-person clip; several files → one multi-person clip of
  one take (same skeleton, one shared world frame, cut to the shortest file).
* ``.npz`` input: one project motion file.
* ``OUT``: ``.npz`` (`Motion.save_npz`) or ``.bvh`` (`core.export.bvh.save_bvh`; several
  persons give ``OUT_p0.bvh``, ``OUT_p1.bvh`` ...).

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


class ConvertError(ValueError):
    """Bad ``convert`` arguments or input."""


def add_convert_subcommand(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    c = subparsers.add_parser(
        "convert",
        help="convert between .bvh and the project's .npz motion file",
        description="Convert motion files. Several .bvh inputs of one take (one performer "
        "each, shared world frame) become one multi-person clip.",
    )
    c.add_argument("inputs", nargs="+", metavar="IN", help=".bvh file(s) or one .npz")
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
    c.add_argument("--action", default=None, help="action label stored in a .npz output")
    c.add_argument(
        "--to-ntu25",
        action="store_true",
        help="map a BVH rig onto the NTU-25 skeleton by joint names (docs/datasets.md)",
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


def _read_inputs(inputs: list[Path], fps, unit_scale, keep_end_sites: bool = False) -> Motion:
    from core.data.bvh import load_bvh_take, resample_motion

    for p in inputs:
        if p.suffix.lower() == ".skeleton":
            raise ConvertError(f"{p}: NTU .skeleton input is not supported yet")
    kinds = {p.suffix.lower() for p in inputs}
    unknown = kinds - {".bvh", ".npz"}
    if unknown:
        bad = next(p for p in inputs if p.suffix.lower() in unknown)
        raise ConvertError(f"{bad}: unsupported input format; expected .bvh or .npz")
    for p in inputs:
        if not p.is_file():
            raise ConvertError(f"{p}: file not found")
    if kinds == {".bvh"}:
        return load_bvh_take(inputs, fps=fps, unit_scale=unit_scale, keep_end_sites=keep_end_sites)
    if len(inputs) > 1:
        raise ConvertError(
            "expected several .bvh files of one take or a single .npz file, got "
            + ", ".join(str(p) for p in inputs)
        )
    if unit_scale is not None:
        raise ConvertError("--unit-scale applies to .bvh input only")
    motion = Motion.load_npz(inputs[0])
    return motion if fps is None else resample_motion(motion, fps)


def cmd_convert(args: argparse.Namespace) -> int:
    inputs = [Path(p) for p in args.inputs]
    out = Path(args.out)
    for name, value in (("--fps", args.fps), ("--unit-scale", args.unit_scale)):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise ConvertError(f"{name} must be a positive number, got {value:g}")
    _check_output(out)
    order = getattr(args, "rotation_order", "ZXY") or "ZXY"
    from core.export.bvh import ROTATION_ORDERS, save_bvh

    if out.suffix.lower() == ".bvh" and order.upper() not in ROTATION_ORDERS:
        raise ConvertError(
            f"--rotation-order must be one of {', '.join(ROTATION_ORDERS)}, got {order!r}"
        )
    to_ntu25 = getattr(args, "to_ntu25", False)
    motion = _read_inputs(inputs, args.fps, args.unit_scale, keep_end_sites=to_ntu25)
    if to_ntu25:
        from core.data.ntu_mapping import MappingError, map_motion_to_ntu25

        try:
            motion, _ = map_motion_to_ntu25(motion)
        except MappingError as exc:
            raise ConvertError(f"{inputs[0]}: {exc}") from exc
    action = getattr(args, "action", None)
    if action:
        motion.action = action
    if out.suffix.lower() == ".npz":
        motion.save_npz(out)
        written = [out]
    else:
        written = save_bvh(motion, out, rotation_order=order)
    print(
        f"wrote {', '.join(str(p) for p in written)}: {motion.num_persons} person(s), "
        f"{motion.num_frames} frames at {motion.fps:g} fps, {motion.skeleton.num_joints} joints"
    )
    return 0
