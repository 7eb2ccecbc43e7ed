"""``main.py prepare``: convert a dataset release once into a cache folder (`core.data.cache`).

``prepare --dataset ntu120|babel|humanact12|gta|bvh --source DIR --out DIR [--persons P]
[--split ...]`` (and per-dataset options, ``--help``). Each dataset is an adapter that
yields `Clip` objects or `Skipped` notes; `prepare` streams them into a `CacheWriter`
under a tqdm progress bar. Files that fail to load are skipped and listed with their reason
at the end (and in the manifest); an interrupted or failed run leaves the previous cache.
"""

from __future__ import annotations

import os
import re
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch

from core.data.cache import CacheWriter, Clip, file_sha256
from core.representations import joints_to_limbs
from core.skeleton import BUILTIN_SKELETONS, NTU25, SMPL24, SMPL24_WITH_TRANSLATION_EDGES, Skeleton

DATASETS = ("ntu120", "babel", "humanact12", "gta", "bvh")
# Frame rates recorded for the pickles (not resampled; uncertain for HumanAct12, see
# docs/datasets.md); --fps overrides.
ACTION_PICKLE_FPS = {"humanact12": 20.0, "ntu13": 30.0}


class PrepareError(ValueError):
    """Bad ``prepare`` arguments or a source that cannot be used at all."""


@dataclass
class Skipped:
    path: str
    reason: str


@dataclass
class Adapter:
    """What a dataset tells the driver: the cache's identity, the work, and the files."""

    dataset: str
    name: str
    skeleton: Skeleton | None  # None: known only after running (BVH: the folder's rig)
    representation: str
    persons: int
    fps: float
    total: int
    unit: str
    run: Callable[[Callable[[int], None]], Iterator[Clip | Skipped]]
    source_files: Callable[[], list[Path]]
    class_names: tuple[str, ...] | None = None
    options: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)


def limb_clip(motion, name: str, split: str, label: str) -> Clip:
    """A joint-position `Motion` → a limb-representation `Clip`."""
    rep = joints_to_limbs(torch.from_numpy(motion.joints.astype(np.float32)), motion.skeleton)
    return Clip(
        name=name,
        split=split,
        label=label,
        data=rep.tensor.numpy(),
        joints=motion.joints,
        bone_lengths=rep.bone_lengths.numpy(),
        origin=rep.origin.numpy(),
    )


def _rot6d_extra(rest_joints: np.ndarray) -> dict:
    return {
        "rest_joints": np.asarray(rest_joints).tolist(),
        "graph_edges": [list(e) for e in SMPL24_WITH_TRANSLATION_EDGES],
        "translation_vertex": SMPL24.num_joints,
    }


# --- NTU RGB+D 120 ----------------------------------------------------------------------------


def ntu_adapter(source: Path, persons: int | None, split: str | None, *, subset: str | None = None,
                missing: str | None = None, smooth_sigma: float = 3.0, **_) -> Adapter:  # fmt: skip
    from core.data.ntu import (
        MISSING_SKELETONS_FILE,
        NTU_FPS,
        NTU_SUBSETS,
        SPLIT_PROTOCOLS,
        NTUError,
        ntu_files,
        ntu_split,
        parse_sample_name,
        read_missing_list,
        read_skeleton,
        sequence_to_motion,
    )

    if subset is None:
        subset = {None: "1p", 1: "1p", 2: "2p"}.get(persons)
        if subset is None:
            raise PrepareError(f"ntu120: --persons must be 1 or 2, got {persons}")
    if subset not in NTU_SUBSETS:
        raise PrepareError(f"ntu120: --subset must be one of {', '.join(NTU_SUBSETS)}")
    chosen = NTU_SUBSETS[subset]
    persons = persons or chosen.persons
    protocol = split or "xsub"
    if protocol not in SPLIT_PROTOCOLS:
        raise PrepareError(
            f"ntu120: --split must be one of {', '.join(SPLIT_PROTOCOLS)}, got {protocol!r}"
        )
    if missing is None and (source / MISSING_SKELETONS_FILE).is_file():
        missing = str(source / MISSING_SKELETONS_FILE)
    missing_names = read_missing_list(missing) if missing else set()
    all_files = ntu_files(source)
    if not all_files:
        raise PrepareError(f"{source}: no .skeleton files found (searched recursively)")
    files = []
    for path in all_files:
        try:
            name = parse_sample_name(path)
        except NTUError:
            files.append((path, None))
            continue
        if chosen.label_of(name.action) is not None:
            files.append((path, name))

    def run(tick) -> Iterator[Clip | Skipped]:
        for path, name in files:
            tick(1)
            if name is None:
                yield Skipped(str(path), "file name is not an NTU sample name SsssCcccPpppRrrrAaaa")
                continue
            if str(name) in missing_names:
                yield Skipped(
                    str(path), f"listed in the missing-skeleton list {Path(missing).name}"
                )
                continue
            label = chosen.class_names[chosen.label_of(name.action)]
            try:
                motion = sequence_to_motion(read_skeleton(path), persons, smooth_sigma, label)
            except (ValueError, OSError) as exc:
                yield Skipped(str(path), str(exc))
                continue
            yield limb_clip(motion, str(name), ntu_split(name, protocol), label)

    return Adapter(
        dataset="ntu120", name=chosen.name if persons == chosen.persons else f"{chosen.name}-{persons}p",
        skeleton=NTU25, representation="limbs", persons=persons, fps=NTU_FPS,
        total=len(files), unit="file", run=run,
        source_files=lambda: [p for p, _ in files] + ([Path(missing)] if missing else []),
        class_names=chosen.class_names,
        options={"subset": subset, "split": protocol, "smooth_sigma": smooth_sigma,
                 "missing_list": missing, "actions": list(chosen.actions)},
    )  # fmt: skip


# --- BABEL + AMASS -------------------------------------------------------------------------------


def babel_adapter(source: Path, persons: int | None, split: str | None, *, amass: str | None = None,
                  categories: str | None = None, top_k: int = 120, fps: float | None = None,
                  rest_joints: str | None = None, multi_label: str = "first", min_frames: int = 1,
                  **_) -> Adapter:  # fmt: skip
    from core.data.amass import (
        TARGET_FPS,
        amass_features,
        bone_lengths_of,
        load_rest_joints,
        read_amass_npz,
        read_babel_json,
        read_category_file,
        resample_smpl,
        resolve_feat_path,
        segment_frames,
        top_categories,
    )

    if persons not in (None, 1):
        raise PrepareError("babel: one person per clip; --persons must be 1")
    if multi_label not in ("first", "all"):
        raise PrepareError("babel: --multi-label must be 'first' or 'all'")
    fps = fps or TARGET_FPS
    splits = (
        split.split(",")
        if split
        else [s for s in ("train", "val") if (source / f"{s}.json").is_file()]
    )
    if not splits:
        raise PrepareError(f"{source}: no BABEL train.json / val.json; name the files with --split")
    label_files = [source / f"{s}.json" for s in splits]
    for f in label_files:
        if not f.is_file():
            raise PrepareError(f"{f}: BABEL label file not found")
    per_split = {s: read_babel_json(f) for s, f in zip(splits, label_files, strict=True)}
    if categories:
        class_names = read_category_file(categories)
        how = f"from {categories}"
    else:
        ranking = per_split.get("train") or [q for seqs in per_split.values() for q in seqs]
        class_names = top_categories(ranking, top_k)
        how = f"the {top_k} most frequent in {'train' if 'train' in per_split else 'all'} segments"
    wanted = set(class_names)
    rest = load_rest_joints(rest_joints)
    amass_root = Path(amass) if amass else source
    work = [(s, q) for s in splits for q in per_split[s]]
    used_files: list[Path] = []

    def run(tick) -> Iterator[Clip | Skipped]:
        for split_name, seq in work:
            tick(1)
            segments = []
            for i, seg in enumerate(seq.segments):
                cats = [c for c in seg.categories if c in wanted]
                for c in cats if multi_label == "all" else cats[:1]:
                    segments.append((i, seg, c))
            if not segments:
                continue
            try:
                path = resolve_feat_path(seq.feat_p, amass_root)
                used_files.append(path)
                smpl = resample_smpl(read_amass_npz(path), fps)
            except (ValueError, OSError) as exc:
                yield Skipped(f"{seq.source}#{seq.babel_sid}", str(exc))
                continue
            for i, seg, cat in segments:
                start, stop = segment_frames(seg, fps, smpl.num_frames)
                if stop - start < max(1, min_frames):
                    yield Skipped(f"{seq.source}#{seq.babel_sid}/{i}",
                                  f"segment {seg.start_t:g}-{seg.end_t:g} s has {stop - start} "
                                  f"frames at {fps:g} fps (< {max(1, min_frames)})")  # fmt: skip
                    continue
                part = type(smpl)(smpl.poses[start:stop], smpl.trans[start:stop], fps, smpl.source)
                rep, joints, origin = amass_features(part, rest)
                yield Clip(
                    name=f"{seq.babel_sid}/{i}/{cat}", split=split_name, label=cat,
                    data=rep[None], joints=joints[None],
                    bone_lengths=bone_lengths_of(joints[None]), origin=origin,
                )  # fmt: skip

    return Adapter(
        dataset="babel", name=f"babel-{len(class_names)}", skeleton=SMPL24,
        representation="rot6d", persons=1, fps=fps, total=len(work), unit="seq", run=run,
        source_files=lambda: label_files + sorted(set(used_files))
        + ([Path(categories)] if categories else []),
        class_names=class_names,
        options={"splits": splits, "categories": how, "multi_label": multi_label,
                 "min_frames": min_frames, "amass_root": str(amass_root),
                 "rotation_resampling": "slerp"},
        extra=_rot6d_extra(rest),
    )  # fmt: skip


# --- HumanAct12 / NTU-13 pickles --------------------------------------------------------------


def humanact12_adapter(source: Path, persons: int | None, split: str | None, *,
                       trust_pickle: bool = False, layout: str = "humanact12",
                       rest_joints: str | None = None, up_axis: str = "auto",
                       fps: float | None = None, **_) -> Adapter:  # fmt: skip
    from core.data.amass import bone_lengths_of, load_rest_joints
    from core.data.humanact12 import LAYOUTS, action_pickle_clips, read_action_pickle

    if persons not in (None, 1):
        raise PrepareError("humanact12: one person per clip; --persons must be 1")
    if source.is_dir():
        raise PrepareError(f"{source}: name the pickle file itself (e.g. humanact12poses.pkl): "
                           "pickles are read only from a file named on the command line")  # fmt: skip
    if layout not in LAYOUTS:
        raise PrepareError(f"--layout must be one of {', '.join(LAYOUTS)}")
    data = read_action_pickle(source, trust_pickle=trust_pickle)
    rest = load_rest_joints(rest_joints)
    classes = LAYOUTS[layout]

    def run(tick) -> Iterator[Clip | Skipped]:
        for i, rep, joints, origin, label in action_pickle_clips(
            data, layout, rest, up_axis, str(source)
        ):
            tick(1)
            yield Clip(f"{source.stem}/{i}", split or "train", classes[label], rep[None],
                       joints[None], bone_lengths_of(joints[None]), origin)  # fmt: skip

    return Adapter(
        dataset="humanact12", name=layout, skeleton=SMPL24, representation="rot6d",
        persons=1, fps=fps or ACTION_PICKLE_FPS[layout], total=len(data["poses"]),
        unit="clip", run=run, source_files=lambda: [source], class_names=classes,
        options={"layout": layout, "up_axis": up_axis}, extra=_rot6d_extra(rest),
    )  # fmt: skip


# --- GTA Combat ----------------------------------------------------------------------------------


def gta_adapter(source: Path, persons: int | None, split: str | None, *,
                trust_pickle: bool = False, up_axis: str = "auto", **_) -> Adapter:  # fmt: skip
    from core.data.gta import (
        GTA22,
        gta_files,
        gta_motion,
        label_name,
        read_class_list,
        read_gta_sample,
    )

    if persons is None or not 2 <= persons <= 5:
        raise PrepareError("gta: pass --persons 2..5 (a cache holds one person count)")
    files = gta_files(source, with_pickles=True)
    if not files:
        raise PrepareError(f"{source}: no .npz or .pkl sample files found")
    classes = read_class_list(source)
    fps_seen: list[float] = []

    def split_of(path: Path) -> str:
        rel = path.relative_to(source).parts
        return rel[0] if len(rel) > 1 and rel[0] in ("train", "test", "val") else "train"

    def run(tick) -> Iterator[Clip | Skipped]:
        for path in files:
            tick(1)
            try:
                joints, label, fps = read_gta_sample(path, trust_pickle=trust_pickle)
                if joints.shape[0] != persons:
                    yield Skipped(str(path), f"{joints.shape[0]} persons (this cache: {persons})")
                    continue
                name = label_name(label, classes, path)
                if fps_seen and abs(fps - fps_seen[0]) > 1e-6:
                    raise ValueError(f"{path}: {fps:g} fps, other samples have {fps_seen[0]:g}")
                fps_seen.append(fps)
                motion = gta_motion(joints, fps, name, up_axis, path)
            except (ValueError, OSError) as exc:
                yield Skipped(str(path), str(exc))
                continue
            yield limb_clip(
                motion, str(path.relative_to(source).with_suffix("")), split_of(path), name
            )

    return Adapter(
        dataset="gta", name=f"gta-{persons}p", skeleton=GTA22, representation="limbs",
        persons=persons, fps=30.0, total=len(files), unit="file", run=run,
        source_files=lambda: files + ([source / "classes.txt"] if classes else []),
        class_names=None, options={"up_axis": up_axis, "layout": "assumed (see docs/datasets.md)"},
    )  # fmt: skip


# --- BVH folders -----------------------------------------------------------------------------------


def _bvh_labeler(labels: str):
    from core.data.bvh import CSVLabels, label_from_filename, label_from_sidecar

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
    from core.data.bvh import load_bvh_folder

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
    from core.data.ntu_mapping import MappingError, map_motion_to_ntu25

    kept, labels = [], []
    for m, label in zip(motions, label_ids, strict=True):
        try:
            kept.append(map_motion_to_ntu25(m)[0])
            labels.append(label)
        except MappingError as exc:
            yield Skipped(str(m.metadata.get("source", "")), str(exc))
    return kept, labels


ADAPTERS = {
    "ntu120": ntu_adapter,
    "babel": babel_adapter,
    "humanact12": humanact12_adapter,
    "gta": gta_adapter,
    "bvh": bvh_adapter,
}


# --- the driver ------------------------------------------------------------------------------------


@dataclass
class PrepareResult:
    out: Path
    manifest: dict
    skipped: list[Skipped]


class _LazyWriter:
    """Opens the `CacheWriter` at the first clip (the BVH rig is known only then)."""

    def __init__(self, out: Path, adapter: Adapter) -> None:
        self.out, self.adapter, self.writer = out, adapter, None

    def add(self, clip: Clip) -> None:
        if self.writer is None:
            a = self.adapter
            skeleton = a.skeleton or a.extra["skeleton"]
            fps = a.fps or a.extra.get("fps", 30.0)
            self.writer = CacheWriter(self.out, dataset=a.dataset, name=a.name, skeleton=skeleton,
                                      representation=a.representation, persons=a.persons, fps=fps)  # fmt: skip
            self.writer.__enter__()
        self.writer.add(clip)

    def close(self) -> None:
        if self.writer is not None:
            self.writer.__exit__(None, None, None)


def prepare(
    dataset: str,
    source: str | os.PathLike,
    out: str | os.PathLike,
    persons: int | None = None,
    split: str | None = None,
    progress: bool = True,
    **options,
) -> PrepareResult:
    """Convert ``source`` into a cache at ``out`` (see the module docstring)."""
    from tqdm import tqdm

    from core.data.cache import check_output_folder, recover_interrupted_swap

    if dataset not in ADAPTERS:
        raise PrepareError(f"unknown dataset {dataset!r}; expected one of {', '.join(DATASETS)}")
    source, out = Path(source), Path(out)
    if not source.exists():
        raise PrepareError(f"{source}: source not found")
    recover_interrupted_swap(out)
    check_output_folder(out)
    adapter = ADAPTERS[dataset](source, persons, split, **options)
    skipped: list[Skipped] = []
    lazy = _LazyWriter(out, adapter)
    try:
        with tqdm(total=adapter.total, desc=f"prepare {dataset}", unit=adapter.unit,
                  disable=not progress, dynamic_ncols=True, file=sys.stderr) as bar:  # fmt: skip
            for item in adapter.run(bar.update):
                if isinstance(item, Skipped):
                    skipped.append(item)
                else:
                    lazy.add(item)
        if lazy.writer is None:
            reasons = "; ".join(f"{s.path}: {s.reason}" for s in skipped[:3])
            raise PrepareError(f"{source}: no clip could be prepared ({len(skipped)} skipped"
                               f"{': ' + reasons if reasons else ''})")  # fmt: skip
        files = adapter.source_files()
        base = (source if source.is_dir() else source.parent).resolve()
        hashes = {}
        for path in tqdm(files, desc="hashing sources", unit="file", disable=not progress,
                         dynamic_ncols=True, file=sys.stderr):  # fmt: skip
            try:
                key = str(Path(path).resolve().relative_to(base))
            except ValueError:
                key = str(path)
            hashes[key] = file_sha256(path)
        extra = {k: v for k, v in adapter.extra.items() if k not in ("skeleton", "fps")}
        manifest = lazy.writer.commit(
            adapter.class_names,
            source=str(source.resolve()),
            source_files=hashes,
            skipped=[(s.path, s.reason) for s in skipped],
            options={"persons": persons, "split": split, **adapter.options},
            extra=extra,
        )
    finally:
        lazy.close()
    return PrepareResult(out, manifest, skipped)
