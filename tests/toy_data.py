"""Small random-but-valid datasets for training tests (constant bone lengths via FK)."""

from __future__ import annotations

import torch

from core.data.dataset import MotionDataset
from core.geometry import axis_angle_to_matrix, forward_kinematics
from core.models.generator import GeneratorConfig
from core.motion import Motion
from core.skeleton import NTU25


def toy_motions(persons: int = 2, clips: int = 12, seed: int = 0) -> list[Motion]:
    g = torch.Generator().manual_seed(seed)
    offsets = torch.randn(25, 3, generator=g) * 0.1
    motions = []
    for i in range(clips):
        frames = 10 + 3 * i  # some shorter than the window, some longer
        rots = axis_angle_to_matrix(torch.randn(persons, frames, 25, 3, generator=g) * 0.2)
        root = torch.randn(persons, frames, 3, generator=g)
        motions.append(Motion(forward_kinematics(rots, offsets, root, NTU25).numpy(), NTU25))
    return motions


def toy_dataset(
    persons: int = 2, clips: int = 12, classes: int = 3, seed: int = 0
) -> MotionDataset:
    names = tuple(f"class{c}" for c in range(classes))
    labels = [i % classes for i in range(clips)]
    return MotionDataset.from_motions("toy", toy_motions(persons, clips, seed), labels, names)


def write_toy_cache(
    folder, persons: int = 2, clips: int = 6, classes: int = 2, name: str = "toycache"
) -> dict:
    """The toy clips as a prepared cache folder (limb representation, one train split), as
    ``main.py prepare`` writes it; returns its manifest."""
    from core.data.cache import CacheWriter
    from core.data.prepare import limb_clip

    with CacheWriter(folder, dataset="toy", name=name, skeleton=NTU25,
                     representation="limbs", persons=persons, fps=30.0) as writer:  # fmt: skip
        for i, motion in enumerate(toy_motions(persons, clips)):
            writer.add(limb_clip(motion, f"clip{i}", "train", f"class{i % classes}"))
        return writer.commit(tuple(f"class{c}" for c in range(classes)))


def small_generator_config(dataset: MotionDataset, **overrides) -> GeneratorConfig:
    fields = dict(
        num_classes=dataset.num_classes,
        vertices=dataset.vertices,
        channels=dataset.channels,
        persons=dataset.persons,
        output=dataset.representation,
        frames=16,
        latent_channels=8,
        width=32,
        depth=1,
        heads=4,
    )
    fields.update(overrides)
    return GeneratorConfig(**fields)


SMALL_D_WIDTHS = (8, 8, 8, 8, 8)
