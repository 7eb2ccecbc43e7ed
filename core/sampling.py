"""Sampling from a trained generator: action name + seed (+ length-scales) → `Motion`.

`MotionSampler` wraps a generator with the metadata needed to turn its output back into
joint positions. The same seed, length-scales and model give the same motion bit for bit:
each sample's latent comes from its own ``torch.Generator`` seeded with the sample's seed.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch
from torch.nn.utils import parametrize

from core.checkpoint import CheckpointError, load_model_files
from core.models.generator import ActFormerGenerator, GeneratorConfig, SelfAttention
from core.motion import Motion
from core.prior import GaussianProcessPrior, LengthScaleSpectrum
from core.representations import (
    limbs_to_joints,
    rest_offsets_from_joints,
    rot6d_translation_to_joints,
)
from core.skeleton import BUILTIN_SKELETONS, Skeleton

RESOURCES = Path(__file__).resolve().parent.parent / "resources"
DEFAULT_MODELS = {p: RESOURCES / f"actformer_synthetic_{p}p.safetensors" for p in (1, 2, 3, 4, 5)}


class SamplingError(ValueError):
    """A request the model cannot serve (unknown action, person count, length-scales...)."""


def default_model_path(persons: int) -> Path:
    available = [p for p, path in DEFAULT_MODELS.items() if path.exists()]
    if persons not in available:
        raise SamplingError(
            f"no default model for {persons} person(s); default models exist for "
            f"{', '.join(map(str, available)) or 'none'}"
        )
    return DEFAULT_MODELS[persons]


def available_default_persons() -> list[int]:
    return [p for p, path in DEFAULT_MODELS.items() if path.exists()]


def bake_spectral_norm(module: torch.nn.Module) -> torch.nn.Module:
    """Replace spectral-norm parametrisations by their current (normalised) weights, in place.

    For inference only: the output is unchanged and no per-call normalisation is computed.
    Attention layers then precompute their fused q/k/v projections (`SelfAttention.freeze`).
    """
    module.eval()
    for sub in module.modules():
        if parametrize.is_parametrized(sub, "weight"):
            parametrize.remove_parametrizations(sub, "weight", leave_parametrized=True)
    for sub in module.modules():
        if isinstance(sub, SelfAttention):
            sub.freeze()
    return module


class MotionSampler:
    """A loaded generator plus what is needed to produce `Motion` clips from it."""

    def __init__(self, generator: ActFormerGenerator, info: dict, source: str = "") -> None:
        self.generator = bake_spectral_norm(generator).eval()
        self.info = info
        self.source = source
        self.class_names: tuple[str, ...] = tuple(info["class_names"])
        skeleton = Skeleton.from_dict(info["skeleton"])
        self.skeleton = BUILTIN_SKELETONS.get(skeleton.name, skeleton)
        if self.skeleton.parents != skeleton.parents:
            self.skeleton = skeleton
        self.fps = float(info["fps"])
        self.bone_lengths = torch.tensor(info["bone_lengths"], dtype=torch.float32)
        self.rest_offsets = None  # 6D models: forward kinematics on the training data's rest pose
        if generator.cfg.output == "rot6d":
            rest = (info.get("extra") or {}).get("rest_joints")
            if rest is None:
                raise CheckpointError(
                    f"{source or 'model'}: a 6D model needs 'extra.rest_joints' (the rest pose) "
                    "in its description"
                )
            self.rest_offsets = rest_offsets_from_joints(
                torch.tensor(rest, dtype=torch.float32), self.skeleton
            )

    @property
    def config(self) -> GeneratorConfig:
        return self.generator.cfg

    @property
    def persons(self) -> int:
        return self.config.persons

    @classmethod
    def load(cls, path: str | os.PathLike) -> MotionSampler:
        tensors, info = load_model_files(path)
        try:
            config = GeneratorConfig(**info["generator"])
            generator = ActFormerGenerator(config)
            generator.load_state_dict(tensors)
            for key in ("class_names", "skeleton", "fps", "bone_lengths"):
                info[key]  # noqa: B018 - presence check
        except (KeyError, TypeError, RuntimeError, ValueError) as exc:
            raise CheckpointError(f"{path}: model does not match its description ({exc})") from None
        return cls(generator, info, source=str(path))

    @classmethod
    def load_default(cls, persons: int = 1) -> MotionSampler:
        return cls.load(default_model_path(persons))

    @classmethod
    def from_spec(cls, checkpoint: str, persons: int | None = None) -> MotionSampler:
        """``"default"`` (the embedded model for ``persons``) or a model file path."""
        if checkpoint == "default":
            return cls.load_default(persons or 1)
        return cls.load(checkpoint)

    def action_index(self, action: str | int) -> int:
        if isinstance(action, int) or (isinstance(action, str) and action.isdigit()):
            index = int(action)
            if 0 <= index < len(self.class_names):
                return index
        elif action in self.class_names:
            return self.class_names.index(action)
        raise SamplingError(
            f"unknown action {action!r}; this model knows: {', '.join(self.class_names)}"
        )

    def check_persons(self, persons: int | None) -> None:
        if persons is not None and persons != self.persons:
            raise SamplingError(
                f"this model generates {self.persons} person(s), not {persons}; "
                f"choose a model trained for {persons}"
            )

    def prior(self, length_scales=None, frames: int | None = None) -> GaussianProcessPrior:
        """The latent prior; without ``length_scales``, the one the model was trained with."""
        training = self.info.get("training", {})
        if length_scales is None:
            length_scales = training.get("single_length_scale")
        try:
            return GaussianProcessPrior(
                frames or self.config.frames,
                self.config.latent_channels,
                length_scales,
                kind=training.get("prior", "gp"),
            )
        except ValueError as exc:
            raise SamplingError(f"invalid length-scales: {exc}") from None

    def latents(
        self, seeds: list[int], length_scales=None, frames: int | None = None
    ) -> torch.Tensor:
        """``(n, T, C0)`` (or ``(n, P, T, C0)`` with unshared latents), one draw per seed."""
        prior = self.prior(length_scales, frames)
        persons = None if self.config.shared_latent else self.persons
        draws = [prior.sample(1, torch.Generator().manual_seed(int(s)), persons) for s in seeds]
        return torch.cat(draws)

    @torch.inference_mode()
    def decode(self, z: torch.Tensor, labels: torch.Tensor) -> np.ndarray:
        """Generator output → joints ``(n, P, T, J, 3)`` float32, feet on the ground."""
        out = self.generator(z, labels)
        if self.rest_offsets is not None:
            joints = rot6d_translation_to_joints(out, self.rest_offsets, self.skeleton)
        else:
            joints = limbs_to_joints(out, self.bone_lengths, self.skeleton)
        joints[..., 1] -= joints[..., 1].amin(dim=(1, 2, 3), keepdim=True)
        return joints.numpy().astype(np.float32)

    def sample(
        self,
        action: str | int,
        seed: int = 0,
        length_scales: LengthScaleSpectrum | None = None,
        frames: int | None = None,
        persons: int | None = None,
    ) -> Motion:
        """One clip of ``action`` drawn with ``seed``."""
        return self.sample_many(action, [seed], length_scales, frames, persons)[0]

    def sample_many(
        self,
        action: str | int,
        seeds: list[int],
        length_scales: LengthScaleSpectrum | None = None,
        frames: int | None = None,
        persons: int | None = None,
    ) -> list[Motion]:
        self.check_persons(persons)
        if frames is not None and not 1 <= frames <= self.config.frames:
            raise SamplingError(f"frames must be between 1 and {self.config.frames}, got {frames}")
        index = self.action_index(action)
        z = self.latents(seeds, length_scales, self.config.frames)
        joints = self.decode(z, torch.full((len(seeds),), index, dtype=torch.int64))
        if frames is not None:
            joints = joints[:, :, :frames]
        return [
            Motion(j, self.skeleton, self.fps, self.class_names[index], int(s))
            for j, s in zip(joints, seeds, strict=True)
        ]
