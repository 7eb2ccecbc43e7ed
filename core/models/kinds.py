"""The registry of model kinds: ActFormer and the three baselines behind one interface.

A `ModelKind` says how to build its model from a data set or from a model file's
description, which config class and description key it uses, whether it trains as a GAN
(against `GraphDiscriminator`) or a VAE (on its own ``training_loss``), its published
training settings, and its noise (`LatentNoise`: GP latents through
`core.prior.GaussianProcessPrior`, or standard-normal draws of ``noise_shape(frames)``).

Every model kind's module answers ``forward(z, labels) -> (N, P, T, V, C)``; the trainer,
the sampler and the front-ends reach the models only through this registry.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import Literal

import torch
from torch import nn

from core.models.action2motion import Action2Motion, Action2MotionConfig
from core.models.actor import Actor, ActorConfig
from core.models.csgn import CSGNConfig, CSGNGenerator
from core.models.csgn import discriminator_config as csgn_discriminator_config
from core.models.discriminator import DiscriminatorConfig
from core.models.generator import ActFormerGenerator, GeneratorConfig
from core.prior import GaussianProcessPrior, LengthScaleSpectrum
from core.representations import rest_offsets_from_joints
from core.skeleton import Skeleton

Family = Literal["gan", "vae"]
NoiseKind = Literal["gp", "gaussian"]
DEFAULT_KIND = "actformer"  # what a model file or run without a "model" field holds


@dataclass(frozen=True)
class Body:
    """What a model needs of its data besides sizes: the skeleton, the mean bone lengths
    ``(J,)`` (limb vectors) and the rest offsets ``(J, 3)`` (6D; None for limbs)."""

    skeleton: Skeleton
    bone_lengths: torch.Tensor
    rest_offsets: torch.Tensor | None = None

    @classmethod
    def of(cls, skeleton: Skeleton, bone_lengths, rest_joints=None) -> Body:
        """From a data set's (or a model file's) skeleton, bone lengths and rest pose."""
        lengths = torch.as_tensor(bone_lengths, dtype=torch.float32)
        offsets = None
        if rest_joints is not None:
            rest = torch.as_tensor(rest_joints, dtype=torch.float32)
            offsets = rest_offsets_from_joints(rest, skeleton)
        return cls(skeleton, lengths, offsets)


@dataclass(frozen=True)
class LatentNoise:
    """A model's noise for a window of ``frames``: ``sample(n, generator) -> (n, *shape)``.

    ``prior`` set: GP latents (``shape`` = ``(T, C0)``, or ``(P, T, C0)`` drawn per person
    when ``persons`` is set); None: standard-normal draws of ``shape``.
    """

    shape: tuple[int, ...]
    frames: int
    prior: GaussianProcessPrior | None = None
    persons: int | None = None

    @property
    def kind(self) -> str:
        return "gaussian" if self.prior is None else "gp"

    def sample(
        self, n: int, generator: torch.Generator | None = None, persons: int | None = None
    ) -> torch.Tensor:
        """``(n, *shape)`` float32 (CPU). ``persons`` must be None (the prior's signature)."""
        if persons is not None:
            raise ValueError("LatentNoise draws its own person layout; persons must be None")
        if self.prior is None:
            return torch.randn((n, *self.shape), generator=generator)
        return self.prior.sample(n, generator, self.persons)


def representation_of(cfg) -> str:
    """``"limbs"`` or ``"rot6d"``: the representation a model config generates."""
    return cfg.output if isinstance(cfg, GeneratorConfig) else cfg.representation


@dataclass(frozen=True)
class ModelKind:
    """One model kind. ``hyper``: the config fields offered as hyper-parameters (the rest
    come from the data); ``training``: published `TrainingConfig` settings (lr, betas,
    batch size...)."""

    name: str
    family: Family
    noise_kind: NoiseKind
    config_class: type
    config_key: str  # the model file's / run.json's key of the config
    description: str
    hyper: tuple[str, ...]
    builder: Callable[[object, Body | None], nn.Module]  # (config, body) → model
    training: dict = field(default_factory=dict)

    # --- configs ------------------------------------------------------------------------

    def config_for(self, dataset, **hyper):
        """The config for ``dataset`` (sizes, persons, representation, graph) + ``hyper``."""
        unknown = set(hyper) - set(self.hyper) - {"frames"}
        if unknown:
            raise ValueError(f"model {self.name!r} has no hyper-parameter {sorted(unknown)[0]!r}")
        sizes = dict(
            num_classes=dataset.num_classes,
            vertices=dataset.vertices,
            channels=dataset.channels,
            persons=dataset.persons,
        )
        if self.config_class is GeneratorConfig:
            sizes["output"] = dataset.representation
        else:
            sizes["representation"] = dataset.representation
        # CSGN's graph, and the graph of ActFormer's graph tokens (the ablation's only)
        graph = self.config_class is CSGNConfig or hyper.get("tokens") == "graphconv"
        if graph:
            edges = dataset.metadata.get("graph_edges", dataset.skeleton.bones)
            sizes["edges"] = [tuple(int(v) for v in e) for e in edges]
        return self.config_class(**sizes, **hyper)

    def config_from_dict(self, d: dict):
        """A config from its ``to_dict()`` (a model file or run.json); TypeError on unknown
        fields, ValueError on bad values."""
        return self.config_class(**d)

    def defaults(self) -> dict:
        """The published default of each hyper-parameter."""
        return {f.name: f.default for f in fields(self.config_class) if f.name in self.hyper}

    def check_config(self, cfg) -> None:
        """ValueError unless ``cfg`` is this kind's config class."""
        if not isinstance(cfg, self.config_class):
            raise ValueError(
                f"model {self.name!r} takes a {self.config_class.__name__}, "
                f"got {type(cfg).__name__}"
            )

    # --- models -------------------------------------------------------------------------

    def build(self, cfg, body: Body | None = None) -> nn.Module:
        """The model of ``cfg`` (fresh weights from torch's global RNG)."""
        self.check_config(cfg)
        return self.builder(cfg, body)

    def noise(
        self,
        cfg,
        frames: int | None = None,
        length_scales: LengthScaleSpectrum | torch.Tensor | float | None = None,
        prior: str = "gp",
    ) -> LatentNoise:
        """The noise of a window of ``frames`` (None: the config's). GP kinds: ``length_scales``
        and ``prior`` ("gp", or "gaussian" for the ablation) go to `GaussianProcessPrior`;
        gaussian kinds refuse length-scales (ValueError)."""
        frames = frames or cfg.frames
        shape = noise_shape(cfg, frames)
        if self.noise_kind == "gaussian":
            if length_scales is not None:
                raise ValueError(
                    f"model {self.name!r} draws standard-normal noise; it takes no length-scales"
                )
            return LatentNoise(shape, frames)
        persons = None if getattr(cfg, "shared_latent", True) else cfg.persons
        gp = GaussianProcessPrior(frames, shape[-1], length_scales, kind=prior)
        return LatentNoise(shape, frames, gp, persons)

    def discriminator_config(self, cfg, edges, **overrides) -> DiscriminatorConfig:
        """The `GraphDiscriminator` config a GAN kind trains against: same classes, persons
        and channels, the data's vertex graph ``edges`` (CSGN: its own, the same graph)."""
        if self.family != "gan":
            raise ValueError(f"model {self.name!r} is a VAE; it has no discriminator")
        if isinstance(cfg, CSGNConfig):
            return csgn_discriminator_config(cfg, **overrides)
        return DiscriminatorConfig(
            num_classes=cfg.num_classes,
            vertices=cfg.vertices,
            edges=[tuple(e) for e in edges],
            channels=cfg.channels,
            persons=cfg.persons,
            **overrides,
        )


def noise_kind(cfg) -> str:
    """``"gp"`` or ``"gaussian"``: how the model of ``cfg`` draws its noise."""
    return get_kind(kind_of_config(cfg)).noise_kind


def noise_shape(cfg, frames: int) -> tuple[int, ...]:
    """One sample's noise for ``frames`` frames, without the batch axis."""
    if isinstance(cfg, GeneratorConfig):
        single = (frames, cfg.latent_channels)
        return single if cfg.shared_latent else (cfg.persons, *single)
    if isinstance(cfg, Action2MotionConfig):
        return (frames, cfg.latent)
    if isinstance(cfg, ActorConfig):
        return (cfg.width,)
    return (frames, cfg.latent_channels)


def _build_actor(cfg: ActorConfig, body: Body | None) -> Actor:
    if body is None:
        return Actor(cfg)
    return Actor(cfg, body.skeleton, body.bone_lengths, body.rest_offsets)


KINDS: dict[str, ModelKind] = {
    "actformer": ModelKind(
        "actformer",
        "gan",
        "gp",
        GeneratorConfig,
        "generator",
        "ActFormer: GP latents → I-/T-Former GAN generator (the paper's method)",
        hyper=(
            "latent_channels",
            "width",
            "depth",
            "heads",
            "positional_encoding",
            "interaction",
            "shared_latent",
            "tokens",
        ),
        training=dict(lr=2e-4, betas=(0.0, 0.999), batch_size=64, d_steps=4),
        builder=lambda cfg, body: ActFormerGenerator(cfg),
    ),
    "action2motion": ModelKind(
        "action2motion",
        "vae",
        "gaussian",
        Action2MotionConfig,
        "model_config",
        "Action2Motion: per-frame conditional temporal VAE (GRUs)",
        hyper=(
            "hidden",
            "latent",
            "prior_layers",
            "posterior_layers",
            "decoder_layers",
            "kl_weight",
        ),
        training=dict(lr=2e-4, betas=(0.9, 0.999), batch_size=128, iterations=50_000),
        builder=lambda cfg, body: Action2Motion(cfg),
    ),
    "actor": ModelKind(
        "actor",
        "vae",
        "gaussian",
        ActorConfig,
        "model_config",
        "ACTOR: Transformer VAE with one sequence-level latent",
        hyper=(
            "width",
            "feedforward",
            "heads",
            "layers",
            "dropout",
            "representation_weight",
            "joints_weight",
            "kl_weight",
        ),
        training=dict(lr=1e-4, betas=(0.9, 0.999), batch_size=20),
        builder=_build_actor,
    ),
    "csgn": ModelKind(
        "csgn",
        "gan",
        "gp",
        CSGNConfig,
        "model_config",
        "conditional CSGN: GP latents → graph-upsampling generator, GCN discriminator",
        hyper=("latent_channels", "widths", "kernel"),
        training=dict(lr=2e-4, betas=(0.0, 0.999), batch_size=64, d_steps=4),
        builder=lambda cfg, body: CSGNGenerator(cfg),
    ),
}


def get_kind(name: str) -> ModelKind:
    """The registered kind ``name``; ValueError listing the kinds otherwise."""
    if name not in KINDS:
        raise ValueError(f"unknown model kind {name!r}; the kinds are {', '.join(KINDS)}")
    return KINDS[name]


def kind_of_config(cfg) -> str:
    for name, kind in KINDS.items():
        if type(cfg) is kind.config_class:
            return name
    raise ValueError(f"{type(cfg).__name__} is not the config of a registered model kind")


def kind_of_description(info: dict) -> ModelKind:
    """The kind a model file's or run's description names (none named: ActFormer)."""
    name = info.get("model", DEFAULT_KIND)
    if not isinstance(name, str):
        raise ValueError(f"'model' must be the name of a model kind, got {name!r}")
    return get_kind(name)
