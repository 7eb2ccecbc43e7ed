"""`MotionDataset`: labelled clips in a model representation, ready for window sampling."""

from __future__ import annotations

from dataclasses import dataclass, field

import torch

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


def load_dataset(spec: str, persons: int, seed: int = 0) -> MotionDataset:
    """Resolve a ``--data`` argument.

    ``"synthetic"`` builds the embedded procedural dataset; ``DIR`` or ``DIR:SPLIT`` names a
    cache folder written by ``main.py prepare`` (``DIR`` alone: its ``train`` split).
    """
    if spec == "synthetic":
        return synthetic_dataset(persons=persons, seed=seed)
    from core.data.cache import load_cache, resolve_cache_spec

    cache = resolve_cache_spec(spec)
    if cache is not None:
        dataset = load_cache(*cache)
        if dataset.persons != persons:
            raise ValueError(
                f"{cache[0]}: the cache holds {dataset.persons}-person clips, "
                f"expected {persons} (pass --persons {dataset.persons})"
            )
        return dataset
    raise ValueError(
        f"unknown dataset {spec!r}; expected 'synthetic' or a cache folder (DIR or DIR:SPLIT) "
        "written by 'main.py prepare'"
    )


SYNTHETIC_CLIPS_PER_ACTION = 64


def synthetic_dataset(
    persons: int, seed: int = 0, clips_per_action: int = SYNTHETIC_CLIPS_PER_ACTION
) -> MotionDataset:
    """The embedded procedural dataset for ``persons`` persons, as a `MotionDataset`."""
    from core.data.synthetic import synthetic_clips

    motions, labels, class_names = synthetic_clips(persons, clips_per_action, seed)
    return MotionDataset.from_motions(
        f"synthetic-{persons}p",
        motions,
        labels,
        class_names,
        metadata={"source": "synthetic", "seed": seed, "clips_per_action": clips_per_action},
    )
