"""Graph building blocks over a skeleton's coarsening pyramid, shared by the generators.

* `default_edges` — the built-in vertex graph of a 25-vertex representation.
* `upsampling_levels` — the graph levels from one vertex up to the full graph (NTU-25:
  1 → 5 → 11 → 25): an unpooling matrix and the hop partitions per refinement.
* `GraphConv` — ``out[:, :, v] = Σ_k Σ_w A_k[v, w] · W_k x[:, :, w]`` on ``(N, C, V, T)``.

CSGN (`core.models.csgn`) upsamples with them; so does the ActFormer ablation whose tokens
are skeleton graphs (`core.models.graph_tokens`, paper Table 3 (2)).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from core.skeleton import (
    NTU25,
    SMPL24_WITH_TRANSLATION_EDGES,
    adjacency_from_edges,
    coarsening_pyramid,
    hop_partitions,
)


def default_edges(
    vertices: int, representation: str, owner: str = "CSGNConfig"
) -> list[tuple[int, int]]:
    """Built-in vertex graph of a 25-vertex representation: NTU-25 limbs, SMPL-24 + translation
    (``owner`` names the config in the error for other vertex counts)."""
    if vertices == 25:
        edges = NTU25.bones if representation == "limbs" else SMPL24_WITH_TRANSLATION_EDGES
        return [tuple(e) for e in edges]
    raise ValueError(
        f"{owner}.edges is empty and there is no built-in graph for {vertices} vertices; "
        "pass the representation's edges"
    )


def upsampling_levels(vertices: int, edges) -> list[tuple[np.ndarray, np.ndarray]]:
    """Graph levels from one vertex up to the full graph, coarsest first.

    Returns one ``(unpooling (V_fine, V_coarse), partitions (2, V_fine, V_fine))`` pair per
    refinement. The unpooling matrix is the transposed pooling matrix of the coarsening
    pyramid with rows renormalised, so each fine vertex averages the coarse vertices whose
    neighbourhood held it.
    """
    adjacency = adjacency_from_edges(vertices, edges)
    pyramid = coarsening_pyramid(adjacency)
    fine_adjacency = [adjacency] + [level.adjacency for level in pyramid[:-1]]
    levels = []
    for level, fine in zip(reversed(pyramid), reversed(fine_adjacency), strict=True):
        unpool = level.pooling.T.astype(np.float64)
        unpool = unpool / unpool.sum(1, keepdims=True)
        levels.append((unpool.astype(np.float32), hop_partitions(fine)))
    return levels


class GraphConv(nn.Module):
    """Graph convolution ``out[:, :, v] = Σ_k Σ_w A_k[v, w] · W_k x[:, :, w]``.

    ``x (N, C_in, V, T) → (N, C_out, V, T)``; ``A_k`` are the level's hop partitions
    ``(K, V, V)``; one 1×1 convolution holds all ``W_k``.
    """

    def __init__(self, n_in: int, n_out: int, partitions: np.ndarray) -> None:
        super().__init__()
        self.register_buffer("partitions", torch.from_numpy(partitions).float())
        self.n_out = n_out
        self.linear = nn.Conv2d(n_in, partitions.shape[0] * n_out, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        n, _, v, t = x.shape
        y = self.linear(x).view(n, -1, self.n_out, v, t)  # (N, K, C_out, V, T)
        return torch.einsum("kvw,nkcwt->ncvt", self.partitions.to(y.dtype), y)
