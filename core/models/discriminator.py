"""Graph discriminator: a coarsening GCN over the skeleton with projection conditioning.

Paper §3.3 and Table 6; layer shapes from the reference-implementation facts. Persons are
concatenated on the channel axis together with a motion-difference copy. Each layer runs a
temporal convolution per (partition, input joint) and mixes joints with the normalised
partition adjacencies, pooling onto a coarser graph where the pyramid says so
(NTU-25: 25 → 11 → 5). The temporal convolutions are computed as one batched matmul over
joints (grouped convolutions are slow on CPU).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Literal

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from torch.nn.utils import parametrize
from torch.nn.utils.parametrizations import spectral_norm

from core.skeleton import adjacency_from_edges, coarsening_pyramid, hop_partitions

FilterNorm = Literal["stack", "per-joint"]


@dataclass
class DiscriminatorConfig:
    """``edges`` is the vertex graph of the representation (root/translation included).

    ``filter_norm`` says how spectral norm treats the per-joint temporal filters:
    ``"per-joint"`` divides each input joint's filters by their own top singular value, the
    spectral norm of the layer's block-diagonal map; ``"stack"`` divides all joints' filters
    by that of their stacked matrix (what `torch.nn.utils.parametrizations.spectral_norm`
    does to a grouped convolution, as in the authors' code), which leaves the discriminator
    nearly blind (``docs/training.md``).
    """

    num_classes: int
    vertices: int
    edges: list[tuple[int, int]] = field(default_factory=list)
    channels: int = 3
    persons: int = 1
    widths: tuple[int, ...] = (32, 64, 128, 256, 512)
    use_spectral_norm: bool = True
    filter_norm: FilterNorm = "per-joint"

    def __post_init__(self) -> None:
        self.edges = [tuple(int(v) for v in e) for e in self.edges]
        self.widths = tuple(self.widths)
        if len(self.widths) != 5:
            raise ValueError(f"discriminator needs 5 layer widths, got {self.widths}")
        if self.filter_norm not in ("stack", "per-joint"):
            raise ValueError(
                f"filter_norm must be 'stack' or 'per-joint', got {self.filter_norm!r}"
            )

    def to_dict(self) -> dict:
        d = asdict(self)
        d["edges"] = [list(e) for e in self.edges]
        d["widths"] = list(self.widths)
        return d


def _maybe_sn(module: nn.Module, enabled: bool) -> nn.Module:
    return spectral_norm(module) if enabled else module


class BlockSpectralNorm(nn.Module):
    """Parametrisation: a ``(blocks·rows, cols)`` weight with each ``(rows, cols)`` block
    divided by its own largest singular value.

    One power iteration per training-mode call, as `spectral_norm` does, with the vectors
    kept as buffers (``u (blocks, rows)``, ``v (blocks, cols)``) and σ computed in float32.
    """

    def __init__(self, weight: torch.Tensor, blocks: int, eps: float = 1e-12) -> None:
        super().__init__()
        if weight.dim() != 2 or weight.shape[0] % blocks:
            raise ValueError(f"weight {tuple(weight.shape)} does not split into {blocks} blocks")
        self.blocks, self.eps = blocks, eps
        rows, cols = weight.shape[0] // blocks, weight.shape[1]
        self.register_buffer("_u", F.normalize(weight.new_empty(blocks, rows).normal_(), dim=1))
        self.register_buffer("_v", F.normalize(weight.new_empty(blocks, cols).normal_(), dim=1))
        with torch.no_grad():
            for _ in range(15):  # converge the vectors before the first use
                self._power_iteration(weight.view(blocks, rows, cols).float())

    def _power_iteration(self, w: torch.Tensor) -> None:
        v = torch.bmm(w.transpose(1, 2), self._u[..., None])[..., 0]
        self._v.copy_(F.normalize(v, dim=1, eps=self.eps))
        u = torch.bmm(w, self._v[..., None])[..., 0]
        self._u.copy_(F.normalize(u, dim=1, eps=self.eps))

    def forward(self, weight: torch.Tensor) -> torch.Tensor:
        with torch.autocast(weight.device.type, enabled=False):
            w = weight.float().view(self.blocks, -1, weight.shape[1])
            if self.training:
                with torch.no_grad():
                    self._power_iteration(w)
            u, v = self._u.clone(), self._v.clone()
            sigma = torch.einsum("br,brc,bc->b", u, w, v)  # (blocks,)
            return (w / sigma[:, None, None]).view_as(weight).to(weight.dtype)


class _Weight(nn.Module):
    """Holds a matrix parameter so spectral norm can wrap it like a layer's weight."""

    def __init__(self, rows: int, cols: int) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.empty(rows, cols))
        nn.init.kaiming_uniform_(self.weight, a=0.2)


class GraphTemporalConv(nn.Module):
    """Per-joint temporal convolution, mixed (and optionally pooled) over the graph.

    Input and output layout: ``(V, C, N, T)`` (joints, channels, batch, time), chosen so that
    the windows, the per-joint matmul and the joint mixing are all copy-free views.

    Args:
        mixing: ``(K, V_out, V_in)``; ``pooling @ partition_k`` for coarsening layers.
    """

    def __init__(
        self,
        n_in: int,
        n_out: int,
        mixing: np.ndarray,
        kernel: int,
        stride: int,
        sn: bool,
        filter_norm: FilterNorm = "per-joint",
    ) -> None:
        super().__init__()
        k, v_out, v_in = mixing.shape
        self.kernel, self.stride, self.padding = kernel, stride, (kernel - 1) // 2
        self.n_out, self.partitions = n_out, k
        self.register_buffer("mixing", torch.from_numpy(mixing).float())
        # one (n_in·kernel → n_out) filter per partition and input joint
        self.filters = _Weight(v_in * k * n_out, n_in * kernel)
        if sn and filter_norm == "per-joint":
            norm = BlockSpectralNorm(self.filters.weight, blocks=v_in)
            parametrize.register_parametrization(self.filters, "weight", norm)
        else:
            self.filters = _maybe_sn(self.filters, sn)
        self.bias = nn.Parameter(torch.zeros(n_out, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        v, c, n, _ = x.shape
        windows = temporal_windows(x, self.kernel, self.stride, self.padding)  # (V, C, k, N, T')
        t_out = windows.shape[-1]
        windows = windows.view(v, c * self.kernel, n * t_out)
        w = self.filters.weight.view(v, self.partitions * self.n_out, c * self.kernel)
        y = torch.bmm(w, windows)  # (V_in, K·C_out, N·T')
        mixing = self.mixing.to(y.dtype)
        out = sum(
            mixing[k] @ y[:, k * self.n_out : (k + 1) * self.n_out].reshape(v, -1)
            for k in range(self.partitions)
        )  # (V_out, C_out·N·T')
        # bias in the activations' dtype: under bf16 autocast the whole stack stays bf16
        out = out.view(-1, self.n_out, n * t_out) + self.bias.to(out.dtype)
        return out.view(-1, self.n_out, n, t_out)


def temporal_windows(x: torch.Tensor, kernel: int, stride: int, padding: int) -> torch.Tensor:
    """Sliding windows along the last axis of ``(V, C, N, T)`` → ``(V, C, kernel, N, T')``.

    Stacking strided slices gives the windows contiguous in the order the matmuls want.
    """
    x = F.pad(x, (padding, padding))
    t_out = (x.shape[-1] - kernel) // stride + 1
    span = stride * (t_out - 1) + 1
    return torch.stack([x[..., tap : tap + span : stride] for tap in range(kernel)], dim=2)


class GraphDiscriminator(nn.Module):
    """``forward(x, labels) -> (N,)`` scores; ``x`` is ``(N, persons, T, vertices, channels)``."""

    def __init__(self, cfg: DiscriminatorConfig) -> None:
        super().__init__()
        self.cfg = cfg
        sn, fn = cfg.use_spectral_norm, cfg.filter_norm
        adjacency = adjacency_from_edges(cfg.vertices, cfg.edges)
        pyramid = coarsening_pyramid(adjacency)
        if len(pyramid) < 2:
            raise ValueError(f"graph with {cfg.vertices} vertices is too small to coarsen twice")
        fine, mid = pyramid[0], pyramid[1]
        part_fine = hop_partitions(adjacency)
        part_mid = hop_partitions(fine.adjacency)
        part_coarse = hop_partitions(mid.adjacency)
        w = cfg.widths
        n_in = 2 * cfg.persons * cfg.channels
        self.layers = nn.ModuleList(
            [
                GraphTemporalConv(n_in, w[0], part_fine, 5, 1, sn, fn),
                GraphTemporalConv(w[0], w[1], fine.pooling @ part_fine, 4, 2, sn, fn),
                GraphTemporalConv(w[1], w[2], mid.pooling @ part_mid, 4, 2, sn, fn),
                GraphTemporalConv(w[2], w[3], part_coarse, 4, 2, sn, fn),
            ]
        )
        self.coarse_vertices = part_coarse.shape[-1]
        # a plain convolution spanning all coarse vertices, temporal kernel 4, stride 2,
        # computed as a matmul over (vertex, channel, tap) windows
        self.final = _maybe_sn(_Weight(w[4], self.coarse_vertices * w[3] * 4), sn)
        self.final_bias = nn.Parameter(torch.zeros(w[4]))
        self.score = _maybe_sn(nn.Linear(w[4], 1), sn)
        self.class_embedding = _maybe_sn(nn.Embedding(cfg.num_classes, w[4]), sn)

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """``(N, P, T, V, C)`` → pooled ``(N, widths[-1])`` features."""
        n, p, t, v, c = x.shape
        diff = torch.cat([torch.zeros_like(x[:, :, :1]), x[:, :, 1:] - x[:, :, :-1]], dim=2)
        h = torch.cat([x, diff], dim=-1)  # (N, P, T, V, 2C)
        h = h.permute(3, 1, 4, 0, 2).reshape(v, p * 2 * c, n, t)  # (V, C', N, T)
        for layer in self.layers:
            h = F.leaky_relu(layer(h), 0.2)
        windows = temporal_windows(h, kernel=4, stride=2, padding=1)  # (V, C, 4, N, T')
        t_out = windows.shape[-1]
        windows = windows.reshape(-1, n * t_out)  # (V·C·4, N·T')
        h = self.final.weight @ windows
        h = F.leaky_relu(h + self.final_bias[:, None].to(h.dtype), 0.2)
        return h.view(-1, n, t_out).sum(dim=2).T  # (N, C_final)

    def forward(self, x: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
        h = self.features(x)
        return self.score(h).squeeze(-1) + (self.class_embedding(labels) * h).sum(-1)
