"""Conditional CSGN baseline: a graph-convolutional sequence generator fed by a GP latent.

* `CSGNGenerator` — the latent sequence ``z (N, T, C0)`` (drawn by the caller from
  `core.prior.GaussianProcessPrior`) starts on a one-vertex graph; each `UpsamplingBlock`
  refines the graph one level of the skeleton's coarsening pyramid in reverse (NTU-25:
  1 → 5 → 11 → 25) by unpooling with the transposed pooling matrix and adding a learned
  embedding of each vertex, then mixes neighbours with a graph convolution over the level's
  hop partitions and mixes time with a temporal convolution. A linear map of each vertex's
  own (`VertexLinear`) gives every person's pose.
* Why the vertex embeddings and per-vertex head: graph convolutions share their weights
  over vertices, so from a one-vertex top every vertex that a symmetry of the skeleton maps
  onto another (left and right limbs) would get the other's features exactly, and a shared
  head would give both the same limb direction (measured on the first version of this file:
  ten left/right pairs identical, samples at chance; ``docs/paper-tables.md``).
* `ConditionalBatchNorm` — the action enters through per-class scale and shift after every
  batch-norm (how the ActFormer paper makes CSGN conditional).
* Its discriminator is the project's `core.models.discriminator.GraphDiscriminator`, whose
  projection term is the conditional half; `discriminator_config` builds a matching config.
  The two are trained with the hinge loss like ActFormer.

Several persons share the graph: their channels are concatenated per vertex.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from core.models.action2motion import Representation, shape_motion_output, validate_motion_fields
from core.models.discriminator import DiscriminatorConfig
from core.models.graph_layers import GraphConv, default_edges, upsampling_levels
from core.skeleton import adjacency_from_edges, coarsening_pyramid

__all__ = [  # the graph blocks live in core.models.graph_layers; named here for old imports
    "CSGNConfig",
    "CSGNGenerator",
    "ConditionalBatchNorm",
    "GraphConv",
    "UpsamplingBlock",
    "VertexLinear",
    "default_edges",
    "discriminator_config",
    "upsampling_levels",
]

SLOPE = 0.2  # negative slope of the leaky ReLUs


@dataclass
class CSGNConfig:
    """Sizes of the conditional CSGN generator.

    ``widths`` are the channels per graph level from the one-vertex top to the full graph,
    one more entry than the pyramid has levels (NTU-25: 4). CSGN has no public code; these
    sizes are this project's choice. ``lr``, ``batch_size`` and ``d_steps`` are the training
    settings the ActFormer paper uses for every method (Adam betas (0, 0.999)).
    """

    num_classes: int
    vertices: int = 25
    channels: int = 3
    persons: int = 1
    frames: int = 60
    representation: Representation = "limbs"
    edges: list[tuple[int, int]] = field(default_factory=list)
    latent_channels: int = 120
    widths: tuple[int, ...] = (256, 128, 64, 32)
    kernel: int = 3
    lr: float = 2e-4
    batch_size: int = 64
    d_steps: int = 4

    def __post_init__(self) -> None:
        validate_motion_fields(self, "CSGNConfig")
        if not self.edges:
            self.edges = default_edges(self.vertices, self.representation)
        self.edges = [tuple(int(v) for v in e) for e in self.edges]
        for e in self.edges:
            if len(e) != 2 or not all(0 <= v < self.vertices for v in e):
                raise ValueError(
                    f"CSGNConfig.edges: {e} is not a pair of vertices in 0..{self.vertices - 1}"
                )
        self.widths = tuple(int(w) for w in self.widths)
        levels = len(coarsening_pyramid(adjacency_from_edges(self.vertices, self.edges)))
        if len(self.widths) != levels + 1 or min(self.widths) < 1:
            raise ValueError(
                f"CSGNConfig.widths needs {levels + 1} positive entries (one per graph level, "
                f"coarsest first), got {self.widths}"
            )
        if self.latent_channels < 1:
            raise ValueError(
                f"CSGNConfig.latent_channels must be positive, got {self.latent_channels}"
            )
        if self.kernel < 1 or self.kernel % 2 == 0:
            raise ValueError(f"CSGNConfig.kernel must be a positive odd number, got {self.kernel}")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["edges"] = [list(e) for e in self.edges]
        d["widths"] = list(self.widths)
        return d


def discriminator_config(cfg: CSGNConfig, **overrides) -> DiscriminatorConfig:
    """A `DiscriminatorConfig` for the same classes, graph, channels and persons."""
    fields = dict(
        num_classes=cfg.num_classes,
        vertices=cfg.vertices,
        edges=list(cfg.edges),
        channels=cfg.channels,
        persons=cfg.persons,
    )
    return DiscriminatorConfig(**(fields | overrides))


class ConditionalBatchNorm(nn.Module):
    """Batch-norm without affine, then ``γ[label] · x + β[label]``; ``x (N, C, V, T)``."""

    def __init__(self, channels: int, num_classes: int) -> None:
        super().__init__()
        self.norm = nn.BatchNorm2d(channels, affine=False)
        self.gamma = nn.Embedding(num_classes, channels)
        self.beta = nn.Embedding(num_classes, channels)
        nn.init.normal_(self.gamma.weight, 1.0, 0.02)
        nn.init.zeros_(self.beta.weight)

    def forward(self, x: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
        gamma = self.gamma(labels)[:, :, None, None]
        return gamma * self.norm(x) + self.beta(labels)[:, :, None, None]


class _ConvNormAct(nn.Module):
    """A temporal convolution (or graph convolution), conditional batch-norm, leaky ReLU."""

    def __init__(self, conv: nn.Module, channels: int, num_classes: int) -> None:
        super().__init__()
        self.conv = conv
        self.norm = ConditionalBatchNorm(channels, num_classes)

    def forward(self, x: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
        return F.leaky_relu(self.norm(self.conv(x), labels), SLOPE)


def _temporal_conv(width: int, kernel: int) -> nn.Conv2d:
    return nn.Conv2d(width, width, (1, kernel), padding=(0, kernel // 2))


class UpsamplingBlock(nn.Module):
    """One graph level finer: unpool ``(N, C_in, V_coarse, T) → (N, C_in, V_fine, T)``, graph
    convolution to ``C_out``, temporal convolution; each followed by CBN and leaky ReLU."""

    def __init__(
        self, n_in: int, n_out: int, unpool: np.ndarray, partitions: np.ndarray, cfg: CSGNConfig
    ) -> None:
        super().__init__()
        self.register_buffer("unpool", torch.from_numpy(unpool).float())
        # which vertex is which: (C_in, V_fine, 1), on the scale of the unit-variance features
        self.vertex_embedding = nn.Parameter(torch.randn(n_in, unpool.shape[0], 1))
        self.graph = _ConvNormAct(GraphConv(n_in, n_out, partitions), n_out, cfg.num_classes)
        self.temporal = _ConvNormAct(_temporal_conv(n_out, cfg.kernel), n_out, cfg.num_classes)

    def forward(self, x: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
        x = torch.einsum("vw,ncwt->ncvt", self.unpool.to(x.dtype), x)
        x = x + self.vertex_embedding.to(x.dtype)
        return self.temporal(self.graph(x, labels), labels)


class VertexLinear(nn.Module):
    """A linear map per vertex, ``out[:, :, v] = W_v x[:, :, v] + b_v`` on ``(N, C, V, T)``
    (``W (V, C_out, C_in)``, ``b (V, C_out)``; PyTorch's default linear initialisation)."""

    def __init__(self, n_in: int, n_out: int, vertices: int) -> None:
        super().__init__()
        bound = 1.0 / n_in**0.5
        self.weight = nn.Parameter(torch.empty(vertices, n_out, n_in).uniform_(-bound, bound))
        self.bias = nn.Parameter(torch.empty(vertices, n_out).uniform_(-bound, bound))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = torch.einsum("voc,ncvt->novt", self.weight.to(x.dtype), x)
        return y + self.bias.T[None, :, :, None].to(x.dtype)


class CSGNGenerator(nn.Module):
    """``forward(z, labels) -> (N, persons, T, vertices, channels)``.

    Args (forward):
        z: ``(N, T, latent_channels)`` GP latent sequence.
        labels: ``(N,)`` int64 action indices.

    Batch-norm uses batch statistics in training mode and running ones in eval mode; call it
    in eval mode for output that depends on each sample's own ``z`` only.
    """

    noise_kind = "gp"

    def __init__(self, cfg: CSGNConfig) -> None:
        super().__init__()
        self.cfg = cfg
        w = cfg.widths
        self.embed = _ConvNormAct(nn.Conv2d(cfg.latent_channels, w[0], 1), w[0], cfg.num_classes)
        self.top = _ConvNormAct(_temporal_conv(w[0], cfg.kernel), w[0], cfg.num_classes)
        levels = upsampling_levels(cfg.vertices, cfg.edges)
        self.blocks = nn.ModuleList(
            UpsamplingBlock(w[i], w[i + 1], unpool, partitions, cfg)
            for i, (unpool, partitions) in enumerate(levels)
        )
        self.head = VertexLinear(w[-1], cfg.persons * cfg.channels, cfg.vertices)

    def noise_shape(self, frames: int) -> tuple[int, ...]:
        return (frames, self.cfg.latent_channels)

    def forward(self, z: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
        cfg = self.cfg
        if z.dim() != 3 or z.shape[0] != labels.shape[0] or z.shape[2] != cfg.latent_channels:
            raise ValueError(
                f"CSGN latent must be (N, T, {cfg.latent_channels}) with N = {labels.shape[0]}, "
                f"got {tuple(z.shape)}"
            )
        n, t = z.shape[:2]
        h = self.top(self.embed(z.transpose(1, 2)[:, :, None], labels), labels)  # (N, W0, 1, T)
        for block in self.blocks:
            h = block(h, labels)
        x = self.head(h).view(n, cfg.persons, cfg.channels, cfg.vertices, t)
        return shape_motion_output(x.permute(0, 1, 4, 3, 2), cfg.representation)
