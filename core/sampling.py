"""Sampling from a trained model of any kind: one `SampleRequest` → `Motion` clips.

`SampleRequest` says what to draw (action, persons, seeds or a grid, length-scales, frames,
an interpolation to other seeds); `MotionSampler.serve` draws it. Every front-end (the app's
tabs, ``main.py sample``/``montage``/``render``, the benchmarks) goes through that pair, so
the default length-scales (`MotionSampler.default_length_scales`: the model's own training
setting) and the validation live here only. The same request and model give the same motion
bit for bit: each sample's latent comes from its own ``torch.Generator`` seeded with its seed,
and a request's thread count depends only on its size (`sampling_threads`). The model file
names its kind (`core.models.kinds`; files without one hold ActFormer): GP-noise kinds take
length-scales, standard-normal ones refuse them.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
import torch

from core.checkpoint import CheckpointError, check_config_fits, load_model_files, one_line
from core.input_checks import (  # the torch-free checks, shared with the front-ends
    DEFAULT_MODELS as DEFAULT_MODELS,
)
from core.input_checks import MAX_SEED as MAX_SEED
from core.input_checks import RESOURCES as RESOURCES
from core.input_checks import SamplingError, check_seed, default_model_path
from core.input_checks import available_default_persons as available_default_persons
from core.models.kernels import prepare_for_sampling
from core.models.kinds import (
    Body,
    LatentNoise,
    kind_of_description,
    noise_shape,
    representation_of,
)
from core.motion import Motion
from core.prior import GaussianProcessPrior, LengthScaleSpectrum
from core.representations import (
    limbs_to_joints,
    rest_offsets_from_joints,
    rot6d_translation_to_joints,
)
from core.skeleton import BUILTIN_SKELETONS, Skeleton

# Requests of at most this many samples run on one intra-op thread (see `sampling_threads`).
SMALL_REQUEST_SAMPLES = 8

LengthScales = LengthScaleSpectrum | float | None


def grid_seeds(seed: int, count: int) -> tuple[int, ...]:
    """The seeds of a grid of ``count`` samples: ``seed, seed + 1, ..., seed + count - 1``."""
    if count < 1:
        raise SamplingError(f"a grid needs at least one sample, got {count}")
    check_seed(seed)
    return tuple(check_seed(seed + i, f"grid seed (seed + {i})") for i in range(count))


@dataclass(frozen=True)
class Interpolation:
    """Blend sample i's latent with the latent of seed ``seed_b + i`` by ``blend``
    (0 = the sample's own seed, 1 = seed B), see `blend_latents`."""

    seed_b: int
    blend: float

    def __post_init__(self) -> None:
        check_seed(self.seed_b, "seed B")
        if not 0.0 <= self.blend <= 1.0:
            raise SamplingError(f"blend must be between 0 and 1, got {self.blend}")


@dataclass(frozen=True)
class SampleRequest:
    """What one `MotionSampler.serve` call draws: one clip per seed.

    Args:
        action: class name or index.
        seeds: one sample per seed, each in 0..2^31-1 (`SampleRequest.grid` for k seeds
            from a base seed).
        length_scales: a `LengthScaleSpectrum`, one length-scale for every channel (a
            float), or None: the model's own (`MotionSampler.default_length_scales`).
        frames: clip length, 1..the model's window; None: the whole window.
        persons: must match the model's persons; None: the model's.
        interpolation: blend each latent with the latent of another seed.

    The fields are checked here on construction; what depends on the model (the action,
    frames and persons it allows) is checked by `MotionSampler.check`. Both raise
    `SamplingError` (a ValueError) naming the field.
    """

    action: str | int
    seeds: tuple[int, ...] = (0,)
    length_scales: LengthScales = None
    frames: int | None = None
    persons: int | None = None
    interpolation: Interpolation | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "seeds", tuple(self.seeds))
        if not self.seeds:
            raise SamplingError("a request needs at least one seed")
        for seed in self.seeds:
            check_seed(seed)
        for name in ("frames", "persons"):
            value = getattr(self, name)
            if value is not None and (isinstance(value, bool) or int(value) != value or value < 1):
                raise SamplingError(f"{name} must be a positive integer, got {value!r}")
        scales = self.length_scales
        if isinstance(scales, LengthScaleSpectrum):
            try:
                scales.values(2)
            except ValueError as exc:
                raise SamplingError(f"invalid length-scales: {exc}") from None
        elif scales is not None:
            if isinstance(scales, bool) or not isinstance(scales, int | float | np.floating):
                raise SamplingError(
                    f"length-scales must be a LengthScaleSpectrum, one number or None, "
                    f"got {scales!r}"
                )
            if not math.isfinite(scales) or scales <= 0:
                raise SamplingError(f"a length-scale must be a positive number, got {scales}")

    @classmethod
    def grid(cls, action: str | int, seed: int, count: int = 1, **fields) -> SampleRequest:
        """``count`` samples with seeds ``seed .. seed + count - 1`` (`grid_seeds`)."""
        return cls(action, grid_seeds(seed, count), **fields)

    @property
    def seeds_b(self) -> tuple[int, ...] | None:
        """The seeds blended in (``seed_b + i`` for sample i), or None."""
        if self.interpolation is None:
            return None
        return grid_seeds(self.interpolation.seed_b, len(self.seeds))


def blend_latents(z_a: torch.Tensor, z_b: torch.Tensor, a: float) -> torch.Tensor:
    """``((1 - a) z_A + a z_B) / sqrt((1 - a)^2 + a^2)``: a straight line between two prior
    draws, rescaled so that the blend of two independent unit-variance draws has unit
    variance again (a = 0 gives z_A, a = 1 gives z_B exactly)."""
    return ((1.0 - a) * z_a + a * z_b) / math.sqrt((1.0 - a) ** 2 + a**2)


def request_threads(samples: int) -> int | None:
    """Intra-op threads for a request of ``samples`` clips: 1 for small (interactive)
    requests, None (torch's current setting) for larger ones."""
    return 1 if samples <= SMALL_REQUEST_SAMPLES else None


@contextmanager
def sampling_threads(threads: int | None) -> Iterator[None]:
    """Run the block with ``threads`` torch intra-op threads on the calling thread, then
    restore the previous count (None: leave it).

    One clip at batch 1 is too small to split: a second thread mostly waits for a busy core
    (figures in docs/performance.md). With torch's OpenMP backend the count is per thread
    once a thread has run a parallel operation, so this limits the sampling thread only: a
    training thread of the same process that already runs keeps its own count. Only a thread
    whose *first* parallel operation falls inside the block would start from ``threads``,
    since `torch.set_num_threads` also sets the default that new threads copy.
    """
    previous = torch.get_num_threads()
    if threads is None or threads == previous:
        yield
        return
    torch.set_num_threads(threads)
    try:
        yield
    finally:
        torch.set_num_threads(previous)


def bake_spectral_norm(module: torch.nn.Module) -> torch.nn.Module:
    """`prepare_for_sampling` on the fast kernels: spectral norms baked in, q/k/v fused."""
    return prepare_for_sampling(module, "fast")


def _build_with(kind, info: dict, state_dict: dict[str, torch.Tensor]) -> torch.nn.Module:
    """A fresh ``kind`` model of ``info``'s config and body holding ``state_dict``."""
    config = kind.config_from_dict(info[kind.config_key])
    skeleton = Skeleton.from_dict(info["skeleton"])
    skeleton = BUILTIN_SKELETONS.get(skeleton.name, skeleton)
    rest = (info.get("extra") or {}).get("rest_joints")
    body = Body.of(skeleton, info["bone_lengths"], rest)
    with torch.random.fork_rng(devices=[]):  # the fresh weights are overwritten
        generator = kind.build(config, body)
    generator.load_state_dict(state_dict)
    return generator


class MotionSampler:
    """A loaded model (``generator``, of any kind) plus what is needed to produce `Motion`
    clips from it."""

    def __init__(
        self,
        generator: torch.nn.Module,
        info: dict,
        source: str = "",
        threads: int | None = None,
    ) -> None:
        """``threads``: intra-op threads for every request; None: `request_threads` (one
        thread for small requests, torch's setting for large ones)."""
        self.kind = kind_of_description(info)
        self.generator = bake_spectral_norm(generator).eval()
        self.info = info
        self.source = source
        self.threads = threads
        self.class_names: tuple[str, ...] = tuple(info["class_names"])
        skeleton = Skeleton.from_dict(info["skeleton"])
        self.skeleton = BUILTIN_SKELETONS.get(skeleton.name, skeleton)
        if self.skeleton.parents != skeleton.parents:
            self.skeleton = skeleton
        self.fps = float(info["fps"])
        self.bone_lengths = torch.tensor(info["bone_lengths"], dtype=torch.float32)
        self.rest_offsets = None  # 6D models: forward kinematics on the training data's rest pose
        if representation_of(generator.cfg) == "rot6d":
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
    def config(self):
        """The model's config (its kind's config class; all have ``frames`` and ``persons``)."""
        return self.generator.cfg

    @property
    def noise_kind(self) -> str:
        """``"gp"`` (takes length-scales) or ``"gaussian"`` (standard-normal noise)."""
        return self.kind.noise_kind

    @property
    def latent_channels(self) -> int:
        """Channels of the noise's last axis (a GP kind's latent channels)."""
        return noise_shape(self.config, 1)[-1] if self.noise_kind == "gp" else 0

    @property
    def persons(self) -> int:
        return self.config.persons

    @classmethod
    def load(cls, path: str | os.PathLike) -> MotionSampler:
        tensors, info = load_model_files(path)
        try:
            kind = kind_of_description(info)
        except ValueError as exc:
            raise CheckpointError(f"{path}: {exc}") from None
        try:
            check_config_fits(info[kind.config_key], tensors, str(path))  # before building
            generator = _build_with(kind, info, tensors)
            for key in ("class_names", "skeleton", "fps", "bone_lengths"):
                info[key]  # noqa: B018 - presence check
        except CheckpointError:
            raise
        except (KeyError, TypeError, RuntimeError, ValueError, IndexError, OverflowError) as exc:
            raise CheckpointError(
                f"{path}: model does not match its description ({one_line(exc)})"
            ) from None
        return cls(generator, info, source=str(path))

    def with_weights(self, state_dict: dict[str, torch.Tensor], source: str = "") -> MotionSampler:
        """The same model and description with other weights of it (e.g. a training
        state's raw generator beside the averaged ones this sampler was loaded with)."""
        return type(self)(_build_with(self.kind, self.info, state_dict), self.info, source,
                          self.threads)  # fmt: skip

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

    @property
    def default_length_scales(self) -> LengthScaleSpectrum | None:
        """The spectrum a request without length-scales gets: the model's training setting
        (one length-scale L for a single-length-scale model, as the spectrum L..L; else the
        default spectrum); None for a standard-normal-noise kind. The only place this
        default is decided."""
        if self.noise_kind != "gp":
            return None
        single = self.info.get("training", {}).get("single_length_scale")
        if single is not None:
            return LengthScaleSpectrum(float(single), float(single), 1.0)
        return LengthScaleSpectrum.default(self.latent_channels)

    def check_length_scales(self, length_scales) -> None:
        """`SamplingError` when a standard-normal-noise model is given length-scales."""
        if length_scales is not None and self.noise_kind != "gp":
            raise SamplingError(
                f"{self.source or 'this model'}: model kind {self.kind.name!r} draws "
                "standard-normal noise and takes no length-scales"
            )

    def length_scale_spectrum(self, length_scales: LengthScales) -> LengthScaleSpectrum | None:
        """A request's length-scales as a spectrum (None: `default_length_scales`)."""
        self.check_length_scales(length_scales)
        if length_scales is None:
            return self.default_length_scales
        if isinstance(length_scales, LengthScaleSpectrum):
            return length_scales
        return LengthScaleSpectrum(float(length_scales), float(length_scales), 1.0)

    def noise(self, length_scales=None, frames: int | None = None) -> LatentNoise:
        """The model's noise for ``frames`` (None: its window); GP kinds: with
        ``length_scales`` (None: the model's own; also per-channel values ``(C0,)``)."""
        self.check_length_scales(length_scales)
        if self.noise_kind == "gp" and (
            length_scales is None or isinstance(length_scales, int | float)
        ):
            length_scales = self.length_scale_spectrum(length_scales)
        try:
            return self.kind.noise(
                self.config,
                frames or self.config.frames,
                length_scales,
                prior=self.info.get("training", {}).get("prior", "gp"),
            )
        except ValueError as exc:
            raise SamplingError(f"invalid length-scales: {exc}") from None

    def prior(self, length_scales=None, frames: int | None = None) -> GaussianProcessPrior:
        """The GP latent prior of a GP-noise kind; without ``length_scales``, the one the
        model was trained with (`SamplingError` for a standard-normal-noise kind)."""
        noise = self.noise(length_scales, frames)
        if noise.prior is None:
            raise SamplingError(f"a {self.kind.name} model has no GP prior")
        return noise.prior

    def latents(
        self, seeds: list[int], length_scales=None, frames: int | None = None
    ) -> torch.Tensor:
        """``(n, *noise shape)``, one draw per seed from its own ``torch.Generator``:
        ``(n, T, C0)`` (or ``(n, P, T, C0)`` with unshared latents) for GP kinds."""
        noise = self.noise(length_scales, frames)
        return torch.cat([noise.sample(1, torch.Generator().manual_seed(int(s))) for s in seeds])

    def check(self, request: SampleRequest) -> int:
        """Check ``request`` against this model (action, persons, frames); returns the class
        index. Raises `SamplingError` saying what the model allows."""
        self.check_persons(request.persons)
        if request.frames is not None and request.frames > self.config.frames:
            raise SamplingError(
                f"frames must be between 1 and {self.config.frames}, got {request.frames}"
            )
        return self.action_index(request.action)

    def threads_for(self, request: SampleRequest) -> int | None:
        """The intra-op thread count ``request`` runs with (see `sampling_threads`)."""
        return self.threads if self.threads is not None else request_threads(len(request.seeds))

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

    def serve(self, request: SampleRequest) -> list[Motion]:
        """The request's clips, one `Motion` per seed: joints ``(P, frames, J, 3)``.

        Latents are drawn for the model's whole window and the clips cut to ``frames``, so a
        shorter clip is the start of the longer one. Interpolated clips carry ``seed_b`` and
        ``blend`` in their metadata.
        """
        index = self.check(request)
        spectrum = self.length_scale_spectrum(request.length_scales)
        with sampling_threads(self.threads_for(request)):
            z = self.latents(list(request.seeds), spectrum, self.config.frames)
            metadata = [{} for _ in request.seeds]
            if request.interpolation is not None:
                seeds_b, blend = request.seeds_b, request.interpolation.blend
                z_b = self.latents(list(seeds_b), spectrum, self.config.frames)
                z = blend_latents(z, z_b, blend)
                metadata = [{"seed_b": b, "blend": blend} for b in seeds_b]
            labels = torch.full((len(request.seeds),), index, dtype=torch.int64)
            joints = self.decode(z, labels)[:, :, : request.frames or self.config.frames]
        if not np.isfinite(joints).all():  # finite but huge weights can still overflow
            raise SamplingError(f"{self.source or 'this model'}: the model produced NaN or "
                                "infinite joints")  # fmt: skip
        return [
            Motion(j, self.skeleton, self.fps, self.class_names[index], int(s), metadata=m)
            for j, s, m in zip(joints, request.seeds, metadata, strict=True)
        ]

    def sample(
        self,
        action: str | int,
        seed: int = 0,
        length_scales: LengthScales = None,
        frames: int | None = None,
        persons: int | None = None,
    ) -> Motion:
        """One clip of ``action`` drawn with ``seed`` (`serve` of a one-seed request)."""
        return self.serve(SampleRequest(action, (seed,), length_scales, frames, persons))[0]

    def sample_many(
        self,
        action: str | int,
        seeds: list[int],
        length_scales: LengthScales = None,
        frames: int | None = None,
        persons: int | None = None,
    ) -> list[Motion]:
        """One clip of ``action`` per seed (`serve` of a request with these seeds)."""
        return self.serve(SampleRequest(action, tuple(seeds), length_scales, frames, persons))
