"""Graph tokens for the ActFormer generator: the GraphConv ablation of paper Table 3 (2).

"Explicitly modeling skeleton topology with Graph Convolution and Graph Upsampling like in
[CSGN], meanwhile modeling temporal correlations with T-Former." With
``GeneratorConfig.tokens = "graphconv"`` each (person, step) token is a skeleton graph of
``V`` vertices × ``width / V`` channels, flattened to ``width`` for the Transformer blocks,
in place of a vector embedding of the pose:

* `GraphTokenEmbedding` (in place of ``Linear(C0 → width)``): the latent step ``z_t`` is
  embedded on the one-vertex top of the coarsening pyramid, then upsampled level by level
  (NTU-25: 1 → 5 → 11 → 25) by unpooling and a graph convolution, halving the channels per
  level down to ``width / V`` on the full graph;
* `GraphTokenHead` (in place of ``Linear(width → V·C)``): one graph convolution over the
  full skeleton maps each vertex's ``width / V`` channels to its ``C`` pose channels (per
  person when the persons share one token).

The blocks are `core.models.graph_layers` (CSGN's unpooling and `GraphConv`), without CSGN's
batch-norm and temporal convolutions: the T-Former models time. Leaky ReLU (slope 0.2)
between the levels; spectral norm on every graph convolution, as on the linears it replaces.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn
from torch.nn.utils.parametrizations import spectral_norm

from core.models.graph_layers import GraphConv, upsampling_levels
from core.skeleton import adjacency_from_edges, hop_partitions

SLOPE = 0.2  # negative slope of the leaky ReLUs between graph levels


def graph_token_channels(width: int, vertices: int, levels: int) -> list[int]:
    """Channels per graph level, coarsest (one vertex) first: ``width / V`` on the full
    graph, doubling towards the top (NTU-25, width 200: 64, 32, 16, 8)."""
    base = width // vertices
    return [base * 2 ** (levels - i) for i in range(levels + 1)]


def _init(layer: nn.Module, sn: bool) -> nn.Module:
    """N(0, 0.02) weights and zero bias (the generator's init), spectral norm if asked."""
    nn.init.normal_(layer.weight, std=0.02)
    nn.init.zeros_(layer.bias)
    return spectral_norm(layer) if sn else layer


def _graph_conv(n_in: int, n_out: int, partitions, sn: bool) -> GraphConv:
    conv = GraphConv(n_in, n_out, partitions)
    _init(conv.linear, sn)
    return conv


class GraphTokenEmbedding(nn.Module):
    """``z (B, T, C0)`` → tokens ``(B, T, V · width/V)``, vertex-major (vertex v holds
    channels ``v·c .. (v+1)·c - 1``)."""

    def __init__(self, latent_channels: int, width: int, vertices: int, edges, sn: bool) -> None:
        super().__init__()
        levels = upsampling_levels(vertices, edges)
        channels = graph_token_channels(width, vertices, len(levels))
        self.top = _init(nn.Linear(latent_channels, channels[0]), sn)
        for i, (unpool, _) in enumerate(levels):
            self.register_buffer(f"unpool{i}", torch.from_numpy(unpool), persistent=False)
        self.convs = nn.ModuleList(
            _graph_conv(channels[i], channels[i + 1], partitions, sn)
            for i, (_, partitions) in enumerate(levels)
        )

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        b, t, _ = z.shape
        h = self.top(z).transpose(1, 2)[:, :, None]  # (B, C_top, 1, T)
        for i, conv in enumerate(self.convs):
            h = F.leaky_relu(h, SLOPE) if i else h
            unpool = getattr(self, f"unpool{i}").to(h.dtype)
            h = conv(torch.einsum("vw,ncwt->ncvt", unpool, h))  # (B, C_i, V_i, T)
        return h.permute(0, 3, 2, 1).reshape(b, t, -1)  # (B, T, V · C)


class GraphTokenHead(nn.Module):
    """Tokens ``(B, T, V · width/V)`` → poses ``(B, T, V, outputs)`` by one graph
    convolution over the full skeleton (``outputs``: channels × persons per token)."""

    def __init__(self, width: int, vertices: int, edges, outputs: int, sn: bool) -> None:
        super().__init__()
        self.vertices = vertices
        partitions = hop_partitions(adjacency_from_edges(vertices, edges))
        self.conv = _graph_conv(width // vertices, outputs, partitions, sn)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, t, w = x.shape
        h = x.view(b, t, self.vertices, w // self.vertices).permute(0, 3, 2, 1)  # (B, c, V, T)
        return self.conv(h).permute(0, 3, 2, 1)  # (B, T, V, outputs)
