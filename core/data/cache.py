"""Prepared dataset caches: one folder, one ``.npz`` per split plus ``manifest.json``.

Layout of a cache folder::

    manifest.json      format, version, dataset, skeleton, representation, persons, fps,
                       classes, per-split counts, options, source file hashes, skipped files
    train.npz          one file per split (only the splits that received clips):
        data          (frames_total, P, V, C) float32  model representation, clips end to end
        joints        (frames_total, P, J, 3) float32  joint positions, metres, Y up
        offsets       (clips + 1,) int64               clip i is frames offsets[i]:offsets[i+1]
        labels        (clips,) int64                   indices into manifest "classes"
        bone_lengths  (clips, P, J) float32            mean bone lengths per clip and person
        origins       (clips, 3) float32               position removed from the representation
        names         (clips,) str                     sample identifiers

The representation is ``"limbs"`` (V = J, C = 3: centred root + unit limb vectors, see
`core.representations`) or ``"rot6d"`` (V = J + 1, C = 6: local joint rotations in 6D and
the root translation in the extra vertex). Nothing in a cache is pickled.

`CacheWriter` streams clips into a temporary folder beside the target and moves it into
place only when everything is written: an interrupted or failed prepare leaves the
previous cache as it was. `read_split_arrays` reads a split back as arrays and
`load_cache_motions` as `Motion` clips; `core.data.dataset.load_cache` builds the training
`MotionDataset` from them (this module does not know that type, so imports point one way).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from core import schema
from core.checkpoint import SKELETON_SPEC
from core.motion import Motion
from core.npz import read_npz
from core.skeleton import BUILTIN_SKELETONS, Skeleton

CACHE_FORMAT = "actformer-lab-dataset-cache"
CACHE_VERSION = 1
MANIFEST = "manifest.json"
REPRESENTATIONS = ("limbs", "rot6d")


class CacheError(ValueError):
    """A cache folder is missing, damaged, or cannot be written."""


@dataclass
class Clip:
    """One prepared clip, as loaders hand it to `CacheWriter`.

    Attributes:
        data: ``(P, T, V, C)`` model representation.
        joints: ``(P, T, J, 3)`` positions, metres, Y up.
        bone_lengths: ``(P, J)``.
        origin: ``(3,)`` position removed from ``data`` (see the representation).
    """

    name: str
    split: str
    label: str
    data: np.ndarray
    joints: np.ndarray
    bone_lengths: np.ndarray
    origin: np.ndarray


def file_sha256(path: str | os.PathLike, chunk: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


def _backup_path(out: Path) -> Path:
    return out.parent / f".{out.name}.previous"


def recover_interrupted_swap(out: str | os.PathLike) -> bool:
    """Put back a cache that an interrupted swap left under ``.<name>.previous``."""
    out = Path(out)
    backup = _backup_path(out)
    if not out.exists() and backup.is_dir() and (backup / MANIFEST).is_file():
        os.replace(backup, out)
        return True
    return False


def check_output_folder(out: str | os.PathLike) -> None:
    """Refuse to replace a folder that is neither empty nor a cache (it would be deleted),
    and an output whose missing parent folders cannot be made (the writer makes them)."""
    out = Path(out)
    parent = out.parent if str(out.parent) else Path(".")
    existing = parent
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        raise CacheError(f"{out}: {existing} is not a folder")
    if not os.access(existing, os.W_OK):
        raise CacheError(f"{out}: folder {existing} is not writable")
    if out.exists():
        if not out.is_dir():
            raise CacheError(f"{out}: exists and is not a folder")
        if any(out.iterdir()) and not is_cache(out):
            raise CacheError(
                f"{out}: exists and is not a prepared cache (no {MANIFEST} of this format); "
                "choose a new or empty folder"
            )


def is_cache(folder: str | os.PathLike) -> bool:
    try:
        manifest = schema.read_json_file(Path(folder) / MANIFEST, CacheError, what="manifest")
    except CacheError:
        return False
    return isinstance(manifest, dict) and manifest.get("format") == CACHE_FORMAT


class _SplitStream:
    def __init__(self, folder: Path, split: str) -> None:
        self.split = split
        self.data_path = folder / f".{split}.data.bin"
        self.joints_path = folder / f".{split}.joints.bin"
        self.data_file = open(self.data_path, "wb")  # noqa: SIM115 - closed in close()
        self.joints_file = open(self.joints_path, "wb")  # noqa: SIM115
        self.lengths: list[int] = []
        self.labels: list[str] = []
        self.names: list[str] = []
        self.bone_lengths: list[np.ndarray] = []
        self.origins: list[np.ndarray] = []

    def add(self, clip: Clip) -> None:
        # frames first, so every clip is one contiguous block of the split's arrays
        self.data_file.write(np.ascontiguousarray(clip.data.transpose(1, 0, 2, 3)).tobytes())
        self.joints_file.write(np.ascontiguousarray(clip.joints.transpose(1, 0, 2, 3)).tobytes())
        self.lengths.append(clip.data.shape[1])
        self.labels.append(clip.label)
        self.names.append(clip.name)
        self.bone_lengths.append(clip.bone_lengths.astype(np.float32))
        self.origins.append(np.asarray(clip.origin, dtype=np.float32).reshape(3))

    def close(self) -> None:
        self.data_file.close()
        self.joints_file.close()


class CacheWriter:
    """Writes a cache folder atomically.

    Use as a context manager: `add` clips, then `commit`. Without `commit` (an exception,
    an interrupt) the temporary folder is removed and ``out`` is untouched.
    """

    def __init__(
        self,
        out: str | os.PathLike,
        *,
        dataset: str,
        name: str,
        skeleton: Skeleton,
        representation: str,
        persons: int,
        fps: float,
    ) -> None:
        if representation not in REPRESENTATIONS:
            raise ValueError(
                f"representation must be one of {REPRESENTATIONS}, got {representation!r}"
            )
        self.out = Path(out)
        self.dataset, self.name, self.skeleton = dataset, name, skeleton
        self.representation, self.persons, self.fps = representation, persons, float(fps)
        joints = skeleton.num_joints
        self.data_shape = (
            (persons, joints, 3) if representation == "limbs" else (persons, joints + 1, 6)
        )
        self.joints_shape = (persons, joints, 3)
        self.tmp: Path | None = None
        self.streams: dict[str, _SplitStream] = {}

    def __enter__(self) -> CacheWriter:
        recover_interrupted_swap(self.out)
        check_output_folder(self.out)
        parent = self.out.parent if str(self.out.parent) else Path(".")
        parent.mkdir(parents=True, exist_ok=True)
        self.tmp = Path(tempfile.mkdtemp(prefix=f".{self.out.name}.tmp-", dir=parent))
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        for stream in self.streams.values():
            stream.close()
        if self.tmp is not None and self.tmp.exists():
            shutil.rmtree(self.tmp, ignore_errors=True)
        self.tmp = None

    def add(self, clip: Clip) -> None:
        if self.tmp is None:
            raise RuntimeError("CacheWriter.add outside its 'with' block")
        p, t = clip.data.shape[:2]
        if clip.data.ndim != 4 or (p, *clip.data.shape[2:]) != self.data_shape:
            raise ValueError(
                f"{clip.name}: data has shape {clip.data.shape}, expected "
                f"({self.data_shape[0]}, T, {self.data_shape[1]}, {self.data_shape[2]})"
            )
        if clip.joints.shape != (p, t, *self.joints_shape[1:]):
            raise ValueError(f"{clip.name}: joints have shape {clip.joints.shape}, expected "
                             f"({p}, {t}, {self.joints_shape[1]}, 3)")  # fmt: skip
        if t == 0:
            raise ValueError(f"{clip.name}: no frames")
        stream = self.streams.get(clip.split)
        if stream is None:
            stream = self.streams[clip.split] = _SplitStream(self.tmp, clip.split)
        stream.add(
            Clip(
                clip.name,
                clip.split,
                clip.label,
                np.asarray(clip.data, dtype=np.float32),
                np.asarray(clip.joints, dtype=np.float32),
                np.asarray(clip.bone_lengths, dtype=np.float32),
                np.asarray(clip.origin, dtype=np.float32),
            )
        )

    @property
    def clip_count(self) -> int:
        return sum(len(s.lengths) for s in self.streams.values())

    def commit(
        self,
        class_names: tuple[str, ...] | None = None,
        *,
        source: str = "",
        source_files: dict[str, str] | None = None,
        skipped: list[tuple[str, str]] | None = None,
        options: dict | None = None,
        extra: dict | None = None,
    ) -> dict:
        """Write the split files and the manifest, then move the folder into place.

        Args:
            class_names: the class vocabulary; ``None`` uses the sorted labels present.
        Returns:
            the manifest.
        """
        if self.tmp is None:
            raise RuntimeError("CacheWriter.commit outside its 'with' block")
        if self.clip_count == 0:
            raise CacheError(f"{self.out}: no clips to write (nothing was prepared)")
        if class_names is None:
            class_names = tuple(sorted({lb for s in self.streams.values() for lb in s.labels}))
        index = {c: i for i, c in enumerate(class_names)}
        splits = {}
        for split, stream in sorted(self.streams.items()):
            stream.close()
            unknown = sorted({lb for lb in stream.labels if lb not in index})
            if unknown:
                raise CacheError(f"split {split!r}: labels {unknown[:5]} are not in the class list")
            labels = np.array([index[lb] for lb in stream.labels], dtype=np.int64)
            offsets = np.concatenate([[0], np.cumsum(stream.lengths)]).astype(np.int64)
            total = int(offsets[-1])
            data = np.memmap(stream.data_path, np.float32, "r", shape=(total, *self.data_shape))
            joints = np.memmap(
                stream.joints_path, np.float32, "r", shape=(total, *self.joints_shape)
            )
            file = f"{split}.npz"
            with open(self.tmp / file, "wb") as f:
                np.savez(
                    f,
                    data=data,
                    joints=joints,
                    offsets=offsets,
                    labels=labels,
                    bone_lengths=np.stack(stream.bone_lengths),
                    origins=np.stack(stream.origins),
                    names=np.array(stream.names, dtype=str),
                )
            del data, joints
            stream.data_path.unlink()
            stream.joints_path.unlink()
            splits[split] = {
                "file": file,
                "clips": len(stream.lengths),
                "frames": total,
                "class_counts": np.bincount(labels, minlength=len(class_names)).tolist(),
            }
        manifest = {
            "format": CACHE_FORMAT,
            "version": CACHE_VERSION,
            "dataset": self.dataset,
            "name": self.name,
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "skeleton": self.skeleton.to_dict(),
            "representation": self.representation,
            "persons": self.persons,
            "vertices": self.data_shape[1],
            "channels": self.data_shape[2],
            "fps": self.fps,
            "classes": list(class_names),
            "splits": splits,
            "options": options or {},
            "extra": extra or {},
            "source": source,
            "source_files": source_files or {},
            "skipped": [{"file": f, "reason": r} for f, r in (skipped or [])],
        }
        (self.tmp / MANIFEST).write_text(json.dumps(manifest, indent=1), encoding="utf-8")
        self._swap()
        return manifest

    def _swap(self) -> None:
        assert self.tmp is not None
        backup = _backup_path(self.out)
        if backup.exists() and self.out.exists():
            shutil.rmtree(backup)
        if self.out.exists():
            os.replace(self.out, backup)
        os.replace(self.tmp, self.out)
        self.tmp = None
        shutil.rmtree(backup, ignore_errors=True)


# --- reading --------------------------------------------------------------------------------


_SPLIT_SPEC = schema.Object({
    "file": schema.Field(schema.Str(255, nonempty=True)),
    "clips": schema.Field(schema.Int(0, 1 << 40)),
    "frames": schema.Field(schema.Int(0, 1 << 40)),
    "class_counts": schema.Field(schema.List(schema.Int(0, 1 << 40), 0, 100_000), False),
})  # fmt: skip
_PAIR = schema.List(schema.Int(0, 10_000), 2, 2)
MANIFEST_SPEC = schema.Object({
    "format": schema.Field(schema.Str(64, choices=(CACHE_FORMAT,))),
    "version": schema.Field(schema.Int(0, 1 << 20)),
    "dataset": schema.Field(schema.Str(256)),
    "name": schema.Field(schema.Str(256)),
    "skeleton": schema.Field(SKELETON_SPEC),
    "representation": schema.Field(schema.Str(16, choices=REPRESENTATIONS)),
    "persons": schema.Field(schema.Int(1, 64)),
    "vertices": schema.Field(schema.Int(1, 10_001)),
    "channels": schema.Field(schema.Int(1, 16)),
    "fps": schema.Field(schema.Number(0, 10_000, open_lo=True)),
    "classes": schema.Field(schema.List(schema.Str(1024, nonempty=True), 1, 100_000)),
    "splits": schema.Field(schema.Map(_SPLIT_SPEC, max_keys=64, key_len=64)),
    "options": schema.Field(schema.Map(schema.AnyJSON()), False),
    "extra": schema.Field(schema.Object({
        "rest_joints": schema.Field(schema.List(schema.List(schema.Number(-1e4, 1e4), 3, 3),
                                                1, 10_000), False),
        "graph_edges": schema.Field(schema.List(_PAIR, 0, 100_000), False),
    }, extra=schema.AnyJSON()), False),
    "source": schema.Field(schema.Str(1 << 16), False),
    "source_files": schema.Field(schema.Map(schema.Str(256), max_keys=10_000_000), False),
    "skipped": schema.Field(schema.List(schema.AnyJSON(), 0, 10_000_000), False),
})  # fmt: skip


def read_manifest(folder: str | os.PathLike) -> dict:
    """The manifest of a cache folder, checked (`MANIFEST_SPEC`, and its sizes against its
    skeleton and representation); `CacheError` names the file and the field."""
    folder = Path(folder)
    path = folder / MANIFEST
    if not folder.is_dir():
        backup = _backup_path(folder)
        hint = (f"; an interrupted prepare left the previous cache at {backup}"
                if backup.is_dir() else "")  # fmt: skip
        raise CacheError(f"{folder}: cache folder not found{hint}")
    if not path.is_file():
        raise CacheError(f"{folder}: not a prepared cache ({MANIFEST} not found)")
    manifest = schema.read_json_file(path, CacheError, what="manifest")
    if not isinstance(manifest, dict) or manifest.get("format") != CACHE_FORMAT:
        raise CacheError(f"{path}: expected a manifest with format {CACHE_FORMAT!r}")
    if manifest.get("version") != CACHE_VERSION:
        raise CacheError(f"{path}: cache version {manifest.get('version')!r}, this program "
                         f"reads version {CACHE_VERSION}; prepare the cache again")  # fmt: skip
    schema.check(manifest, MANIFEST_SPEC, str(path), CacheError)
    try:
        skeleton = Skeleton.from_dict(manifest["skeleton"])
    except ValueError as exc:
        raise CacheError(f"{path}: field 'skeleton': {exc}") from None
    joints = skeleton.num_joints
    expected = (joints, 3) if manifest["representation"] == "limbs" else (joints + 1, 6)
    if (manifest["vertices"], manifest["channels"]) != expected:
        raise CacheError(f"{path}: fields 'vertices', 'channels' must be {expected} for a "
                         f"{manifest['representation']} cache of {joints} joints, got "
                         f"{(manifest['vertices'], manifest['channels'])}")  # fmt: skip
    for split, entry in manifest["splits"].items():
        file = entry["file"]
        if not file.endswith(".npz") or "/" in file or "\\" in file or file.startswith("."):
            raise CacheError(f"{path}: field 'splits.{split}.file' must be a file name in the "
                             f"cache folder ending in .npz, got {file[:60]!r}")  # fmt: skip
    return manifest


def pick_split(folder: Path, manifest: dict, split: str | None) -> str:
    """The split to read: ``split``, or ``"train"``, or the only split."""
    splits = manifest.get("splits", {})
    if split is None:
        if "train" in splits:
            return "train"
        if len(splits) == 1:
            return next(iter(splits))
        raise CacheError(f"{folder}: choose a split ({', '.join(splits)}), e.g. {folder}:train")
    if split not in splits:
        raise CacheError(f"{folder}: no split {split!r}; splits are {', '.join(splits) or 'none'}")
    return split


def manifest_skeleton(manifest: dict) -> Skeleton:
    """The manifest's skeleton (the built-in object where it is one)."""
    skeleton = Skeleton.from_dict(manifest["skeleton"])
    builtin = BUILTIN_SKELETONS.get(skeleton.name)
    return builtin if builtin == skeleton else skeleton


def read_split_arrays(folder: Path, manifest: dict, split: str, keys: tuple[str, ...]) -> dict:
    """The named arrays of one split file (see the layout above), read eagerly and checked
    against each other and the manifest (shapes, dtypes, finite values, offsets that cut
    the frames into the split's clips, labels that index the classes): `CacheError`."""
    entry = manifest["splits"][split]
    path = folder / entry["file"]
    needed = tuple(dict.fromkeys((*keys, "offsets")))
    arrays = read_npz(path, CacheError, needed, what="cache split file")
    clips = entry["clips"]
    if clips < 1:
        raise CacheError(f"{path}: the manifest lists no clips in split {split!r}")
    persons, joints = manifest["persons"], len(manifest["skeleton"]["joint_names"])
    shapes = {
        "data": ("f", ("frames", persons, manifest["vertices"], manifest["channels"])),
        "joints": ("f", ("frames", persons, joints, 3)),
        "offsets": ("iu", (clips + 1,)),
        "labels": ("iu", (clips,)),
        "bone_lengths": ("f", (clips, persons, joints)),
        "origins": ("f", (clips, 3)),
        "names": ("U", (clips,)),
    }
    frames = None
    for key in needed:
        array = arrays[key]
        kinds, shape = shapes.get(key, ("", None))
        if shape is None:
            continue
        first = array.shape[0] if array.ndim else -1  # a scalar matches no shape
        want = tuple(first if d == "frames" else d for d in shape)
        if (
            array.dtype.kind not in kinds
            or array.shape != want
            or (kinds == "f" and array.dtype != np.float32)
        ):
            text = ", ".join(str(d) for d in shape)
            raise CacheError(f"{path}: field {key!r}: expected {kinds}-kind ({text}), got "
                             f"{array.dtype} {array.shape}")  # fmt: skip
        if shape[0] == "frames":
            if frames is not None and array.shape[0] != frames:
                raise CacheError(f"{path}: field {key!r}: {array.shape[0]} frames, 'data' or "
                                 f"'joints' has {frames}")  # fmt: skip
            frames = array.shape[0]
        if kinds == "f" and not np.isfinite(array).all():
            raise CacheError(f"{path}: field {key!r}: NaN or infinite values")
    offsets = arrays["offsets"].astype(np.int64)
    total = entry["frames"] if frames is None else frames
    if offsets[0] != 0 or offsets[-1] != total or np.any(np.diff(offsets) < 1):
        raise CacheError(f"{path}: field 'offsets': expected increasing clip starts from 0 to "
                         f"{total} frames")  # fmt: skip
    arrays["offsets"] = offsets
    if "labels" in arrays:
        labels = arrays["labels"]
        classes = len(manifest["classes"])
        if labels.size and (labels.min() < 0 or labels.max() >= classes):
            bad = labels[(labels < 0) | (labels >= classes)][0]
            raise CacheError(f"{path}: field 'labels': expected class indices in "
                             f"0..{classes - 1}, found {bad}")  # fmt: skip
        arrays["labels"] = labels.astype(np.int64)
    if "bone_lengths" in arrays and (arrays["bone_lengths"] < 0).any():
        raise CacheError(f"{path}: field 'bone_lengths': negative lengths")
    return {k: arrays[k] for k in keys}


def load_cache_motions(folder: str | os.PathLike, split: str | None = None) -> list[Motion]:
    """The joint positions of one split, one `Motion` per clip (for viewing and metrics)."""
    folder = Path(folder)
    manifest = read_manifest(folder)
    split = pick_split(folder, manifest, split)
    arrays = read_split_arrays(folder, manifest, split, ("joints", "offsets", "labels", "names"))
    skeleton = manifest_skeleton(manifest)
    classes = manifest["classes"]
    offsets = arrays["offsets"].tolist()
    return [
        Motion(
            arrays["joints"][a:b].transpose(1, 0, 2, 3),
            skeleton,
            fps=float(manifest["fps"]),
            action=classes[int(label)],
            metadata={"name": str(name), "cache": str(folder), "split": split},
        )
        for a, b, label, name in zip(
            offsets[:-1], offsets[1:], arrays["labels"], arrays["names"], strict=True
        )
    ]


def resolve_cache_spec(spec: str) -> tuple[Path, str | None] | None:
    """``DIR`` or ``DIR:SPLIT`` naming a cache folder → ``(folder, split)``; else ``None``."""
    path = Path(spec)
    if (path / MANIFEST).is_file():
        return path, None
    if ":" in spec:
        head, _, split = spec.rpartition(":")
        if head and split and (Path(head) / MANIFEST).is_file():
            return Path(head), split
    if path.is_dir():
        raise CacheError(f"{path}: not a prepared cache ({MANIFEST} not found); "
                         "create one with 'main.py prepare'")  # fmt: skip
    return None
