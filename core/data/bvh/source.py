"""The ``bvh`` data source: a folder of single-person BVH files → `Clip` objects for
``prepare`` (one clip per file; the folder's most common rig wins), registered in
`core.data.sources`."""

from __future__ import annotations

import re
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import numpy as np

from core.data.bvh.labels import CSVLabels, label_from_filename, label_from_sidecar
from core.data.bvh.loading import load_bvh_folder
from core.data.cache import Clip
from core.data.ntu_mapping import MappingError, map_motion_to_ntu25
from core.data.sources import (
    Adapter,
    DataSource,
    Option,
    PrepareError,
    Skipped,
    limb_clip,
    register,
)
from core.skeleton import BUILTIN_SKELETONS


def _bvh_labeler(labels: str):
    """The ``--labels`` value → a labeler (`PrepareError` for anything else)."""
    if labels == "filename":
        return label_from_filename
    if labels == "sidecar":
        return label_from_sidecar
    if labels.endswith(".csv"):
        return CSVLabels(labels)
    if "(?P<action>" in labels:
        return lambda p: label_from_filename(p, labels)
    raise PrepareError(f"--labels must be 'filename', 'sidecar', a .csv index or a regex with "
                       f"(?P<action>...), got {labels!r}")  # fmt: skip


def bvh_adapter(source: Path, persons: int | None, split: str | None, *, labels: str = "filename",
                fps: float | None = None, unit_scale: float | None = None,
                test_pattern: str | None = None, min_clips: int = 1, to_ntu25: bool = False,
                **_) -> Adapter:  # fmt: skip
    """One clip per file; ``test_pattern`` (a regex searched in the file name) picks the
    files of the ``test`` split, the others go to ``split`` (default ``train``); actions with
    fewer than ``min_clips`` files are skipped (long tails a recogniser cannot hold out);
    ``to_ntu25`` maps every rig onto NTU-25 by joint names (`core.data.ntu_mapping`)."""
    test_re = None
    if test_pattern:
        try:
            test_re = re.compile(test_pattern)
        except re.error as exc:
            raise PrepareError(f"--test-pattern {test_pattern!r}: not a regex ({exc})") from exc
    if persons not in (None, 1):
        raise PrepareError("bvh: one person per file; --persons must be 1")
    if not source.is_dir():
        raise PrepareError(f"{source}: folder not found")
    files = sorted(source.glob("*.bvh"))
    if not files:
        raise PrepareError(f"{source}: no .bvh files found")
    inner = _bvh_labeler(labels)
    info: dict = {}

    def run(tick) -> Iterator[Clip | Skipped]:
        def labeler(path):  # called once per file, before it is loaded: drives the bar
            tick(1)
            return inner(path)

        motions, label_ids, class_names, skipped = load_bvh_folder(
            source, labels=labeler, fps=fps, unit_scale=unit_scale, keep_end_sites=to_ntu25
        )
        for path, reason in skipped:
            yield Skipped(str(path), reason)
        if to_ntu25:
            motions, label_ids = yield from _mapped_to_ntu25(motions, label_ids)
        if not motions:
            return
        # The most common rig (joint names + parents) wins; clips on other rigs are skipped.
        keys = [(m.skeleton.joint_names, m.skeleton.parents) for m in motions]
        main = max(set(keys), key=lambda k: (keys.count(k), -keys.index(k)))
        first = motions[keys.index(main)].skeleton
        rig = (
            first if first.name in BUILTIN_SKELETONS else replace(first, name=f"bvh-{source.name}")
        )
        counts = np.bincount(np.asarray(label_ids, dtype=np.int64), minlength=len(class_names))
        rates = [m.fps for m in motions]
        info.update(skeleton=rig, fps=max(set(rates), key=rates.count))
        for m, label, key in zip(motions, label_ids, keys, strict=True):
            source_name = m.metadata.get("source", "")
            if key != main:
                yield Skipped(str(source_name), f"its skeleton ({len(key[0])} joints) differs from "
                                                f"the folder's main rig ({len(main[0])} joints)")  # fmt: skip
                continue
            if counts[label] < min_clips:
                yield Skipped(str(source_name), f"action {class_names[label]!r} has "
                                                f"{counts[label]} file(s), fewer than --min-clips "
                                                f"{min_clips}")  # fmt: skip
                continue
            m.skeleton = rig
            if abs(m.fps - info["fps"]) > 1e-6:
                yield Skipped(str(source_name), f"{m.fps:g} fps, the folder's clips have "
                                                f"{info['fps']:g} (pass --fps)")  # fmt: skip
                continue
            stem = Path(str(source_name)).stem
            held_out = test_re is not None and test_re.search(Path(str(source_name)).name)
            clip_split = "test" if held_out else split or "train"
            yield limb_clip(m, stem, clip_split, class_names[label])

    adapter = Adapter(
        dataset="bvh", name=f"bvh-{source.name}", skeleton=None, representation="limbs",
        persons=1, fps=fps or 0.0, total=len(files), unit="file", run=run,
        source_files=lambda: files,
        options={"labels": labels, "fps": fps, "unit_scale": unit_scale, "test_pattern": test_pattern,
                 "min_clips": min_clips, "to_ntu25": to_ntu25},
    )  # fmt: skip
    adapter.extra = info  # filled while running: the rig and frame rate are known only then
    return adapter


def _mapped_to_ntu25(motions, label_ids):
    """Map each motion onto NTU-25; yields `Skipped` for rigs the rules cannot map and
    returns the mapped ``(motions, label_ids)``."""
    kept, labels = [], []
    for m, label in zip(motions, label_ids, strict=True):
        try:
            kept.append(map_motion_to_ntu25(m)[0])
            labels.append(label)
        except MappingError as exc:
            yield Skipped(str(m.metadata.get("source", "")), str(exc))
    return kept, labels


register(
    DataSource(
        name="bvh",
        description="a folder of single-person BVH files, one clip per file",
        options=(
            Option(
                "labels",
                default="filename",
                help="filename (Bandai pattern), sidecar, a .csv index, or a regex with "
                "(?P<action>...)",
            ),  # fmt: skip
            Option("fps", float, help="resample to this rate"),
            Option(
                "unit_scale",
                float,
                help="metres per file unit (default: inferred from the figure's height)",
            ),  # fmt: skip
            Option(
                "test_pattern",
                metavar="REGEX",
                help="files whose name matches go to the 'test' split (for example "
                "'_(happy|old|tired)_' holds out three Bandai styles)",
            ),  # fmt: skip
            Option("min_clips", int, 1, metavar="N", help="skip actions with fewer than N files"),
            Option(
                "to_ntu25",
                bool,
                help="map the rig onto NTU-25 by joint names (to mix with NTU-shaped data)",
            ),  # fmt: skip
        ),
        adapter=bvh_adapter,
        persons_help="1",
        split_help="the split of the files --test-pattern does not pick (default train)",
    )
)
