"""`MotionDataset`: labelled clips in a model representation, ready for window sampling.

Also how to get one: `load_dataset` resolves a ``--data`` argument (a registered source that
loads directly, such as ``synthetic``, or a cache folder from ``main.py prepare``),
`load_cache` reads one split of a cache, `synthetic_dataset` builds the synthetic data set.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import torch

from core.data.cache import (
    manifest_skeleton,
    pick_split,
    read_manifest,
    read_split_arrays,
    resolve_cache_spec,
)
from core.data.sources import SourceClips, get_source, registered_sources
from core.data.synthetic import CLIPS_PER_ACTION as SYNTHETIC_CLIPS_PER_ACTION
from core.motion import Motion
from core.representations import joints_to_limbs
from core.skeleton import Skeleton


@dataclass
class MotionDataset:
    """Clips of one person count, in the limb-vector representation.

    Attributes:
        clips: one ``(persons, frames_i, J, 3)`` float32 tensor per clip (lengths vary).
        labels: ``(n,)`` int64 class indices.
        bone_lengths: ``(J,)`` mean bone lengths over all clips and persons (metres), used to
            turn generated limb directions back into joints.
    """

    name: str
    skeleton: Skeleton
    class_names: tuple[str, ...]
    persons: int
    fps: float
    clips: list[torch.Tensor]
    labels: torch.Tensor
    bone_lengths: torch.Tensor
    representation: str = "limbs"
    metadata: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.clips)

    @property
    def num_classes(self) -> int:
        return len(self.class_names)

    @property
    def vertices(self) -> int:
        return self.clips[0].shape[2]

    @property
    def channels(self) -> int:
        return self.clips[0].shape[3]

    def class_counts(self) -> torch.Tensor:
        return torch.bincount(self.labels, minlength=self.num_classes)

    @classmethod
    def from_motions(
        cls,
        name: str,
        motions: list[Motion],
        labels,
        class_names: tuple[str, ...],
        metadata: dict | None = None,
    ) -> MotionDataset:
        """Convert joint-position clips (one skeleton, one person count) to limb vectors."""
        if not motions:
            raise ValueError(f"dataset {name!r} has no clips")
        first = motions[0]
        clips, lengths = [], []
        for i, m in enumerate(motions):
            if m.skeleton != first.skeleton or m.num_persons != first.num_persons:
                raise ValueError(
                    f"dataset {name!r}: clip {i} has skeleton {m.skeleton.name} with "
                    f"{m.num_persons} persons, expected {first.skeleton.name} with "
                    f"{first.num_persons}"
                )
            rep = joints_to_limbs(torch.from_numpy(m.joints), m.skeleton)
            clips.append(rep.tensor.float().contiguous())
            lengths.append(rep.bone_lengths)
        labels = torch.as_tensor(labels, dtype=torch.int64)
        if labels.shape != (len(motions),):
            raise ValueError(f"dataset {name!r}: {labels.shape[0]} labels for {len(motions)} clips")
        if labels.min() < 0 or labels.max() >= len(class_names):
            raise ValueError(f"dataset {name!r}: labels outside 0..{len(class_names) - 1}")
        mean_lengths = torch.cat(lengths).mean(0).float()
        return cls(
            name=name,
            skeleton=first.skeleton,
            class_names=tuple(class_names),
            persons=first.num_persons,
            fps=first.fps,
            clips=clips,
            labels=labels,
            bone_lengths=mean_lengths,
            metadata=dict(metadata or {}),
        )


def from_source_clips(clips: SourceClips) -> MotionDataset:
    """A loader's `SourceClips` as a `MotionDataset` (limb vectors)."""
    return MotionDataset.from_motions(
        clips.name, clips.motions, clips.labels, clips.class_names, metadata=clips.metadata
    )


def load_cache(folder: str | os.PathLike, split: str | None = None) -> MotionDataset:
    """One split of a prepared cache as a `MotionDataset` (``split=None``: ``"train"``, or
    the only split). Clips are views into one tensor per split."""
    folder = Path(folder)
    manifest = read_manifest(folder)
    split = pick_split(folder, manifest, split)
    arrays = read_split_arrays(folder, manifest, split,
                           ("data", "offsets", "labels", "bone_lengths", "origins", "names"))  # fmt: skip
    data = torch.from_numpy(arrays["data"]).permute(1, 0, 2, 3)  # (P, frames, V, C)
    offsets = arrays["offsets"].tolist()
    clips = [data[:, a:b] for a, b in zip(offsets[:-1], offsets[1:], strict=True)]
    bone_lengths = torch.from_numpy(arrays["bone_lengths"])
    skeleton = manifest_skeleton(manifest)
    metadata = {
        "source": "cache",
        "cache": str(folder),
        "split": split,
        "dataset": manifest["dataset"],
        "names": arrays["names"].tolist(),
        "origins": torch.from_numpy(arrays["origins"]),
        "clip_bone_lengths": bone_lengths,
        **manifest.get("extra", {}),
    }
    return MotionDataset(
        name=f"{manifest['name']}:{split}",
        skeleton=skeleton,
        class_names=tuple(manifest["classes"]),
        persons=int(manifest["persons"]),
        fps=float(manifest["fps"]),
        clips=clips,
        labels=torch.from_numpy(arrays["labels"]),
        bone_lengths=bone_lengths.reshape(-1, bone_lengths.shape[-1]).mean(0).float(),
        representation=manifest["representation"],
        metadata=metadata,
    )


def load_dataset(spec: str, persons: int, seed: int = 0) -> MotionDataset:
    """Resolve a ``--data`` argument.

    The name of a registered source with a loader (``"synthetic"``) builds that data set;
    ``DIR`` or ``DIR:SPLIT`` names a cache folder written by ``main.py prepare`` (``DIR``
    alone: its ``train`` split).
    """
    sources = registered_sources()
    source = sources.get(spec)
    if source is not None and source.loader is not None:
        return from_source_clips(source.loader(persons=persons, seed=seed))
    cache = resolve_cache_spec(spec)
    if cache is not None:
        dataset = load_cache(*cache)
        if dataset.persons != persons:
            raise ValueError(
                f"{cache[0]}: the cache holds {dataset.persons}-person clips, "
                f"expected {persons} (pass --persons {dataset.persons})"
            )
        return dataset
    loadable = [name for name, s in sources.items() if s.loader is not None]
    if source is not None:
        raise ValueError(
            f"dataset {spec!r} is read from a prepared cache: run 'main.py prepare --dataset "
            f"{spec} --source DIR --out CACHE' and pass CACHE (sources that load directly: "
            f"{', '.join(loadable)})"
        )
    raise ValueError(
        f"unknown dataset {spec!r}; expected a source that loads directly "
        f"({', '.join(loadable)}) or a cache folder (DIR or DIR:SPLIT) written by "
        "'main.py prepare'"
    )


def synthetic_dataset(
    persons: int, seed: int = 0, clips_per_action: int = SYNTHETIC_CLIPS_PER_ACTION
) -> MotionDataset:
    """The embedded procedural dataset for ``persons`` persons, as a `MotionDataset`."""
    loader = get_source("synthetic").loader
    return from_source_clips(loader(persons=persons, seed=seed, clips_per_action=clips_per_action))
