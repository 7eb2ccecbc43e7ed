"""ST-GCN action recogniser: the evaluation network behind Accuracy, FID and Diversity.

The standard spatial-temporal graph convolutional network (Yan et al., AAAI 2018), set up
as in the field's evaluation protocol:

* input ``(N, P, T, V, C)`` in the model representation (limb vectors: vertex 0 is the root
  translation, vertex j ≥ 1 the unit vector from joint j's parent to joint j). Several
  persons are treated as one body whose channels are the persons' channels concatenated
  (``C·P`` input channels, person-major: channel ``p·C + c``);
* a data batch-norm over the ``V·C·P`` values of a frame;
* ten ST-GCN blocks (64, 64, 64, 64, 128, 128, 128, 256, 256, 256 channels, temporal stride
  2 at blocks 5 and 8, temporal kernel 9) on the skeleton graph with the spatial
  partitioning into 3 subsets, a learnable edge-importance mask per block, dropout 0.5 and
  residual connections (none in the first block, as in the original network);
* global average pooling over frames and vertices → the feature (`features`, 256-d) →
  a linear classifier.

The graph is the skeleton's bones; the root vertex (which carries the translation) is the
centre of gravity used by the partitioning.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn

from core.skeleton import adjacency_from_edges, shortest_path_lengths

STANDARD_WIDTHS = (64, 64, 64, 64, 128, 128, 128, 256, 256, 256)
STANDARD_STRIDES = (1, 1, 1, 1, 2, 1, 1, 2, 1, 1)


def spatial_partitions(adjacency: np.ndarray, center: int = 0) -> np.ndarray:
    """The ST-GCN spatial partitioning of every 1-hop neighbourhood into 3 subsets.

    For the neighbourhood of vertex ``w`` (itself and its graph neighbours), a neighbour
    ``v`` belongs to

    * subset 0 (root) if it is as far from ``center`` as ``w`` is (``w`` itself, and in
      non-tree graphs neighbours at the same distance),
    * subset 1 (centripetal) if it is closer to ``center`` than ``w``,
    * subset 2 (centrifugal) if it is farther from ``center`` than ``w``.

    Every subset is normalised by the size of the whole neighbourhood, so that the three
    matrices sum to the column-normalised ``I + adjacency``. Vertices not connected to the
    centre keep only their root subset.

    Returns:
        ``(3, V, V)`` float32 where entry ``[k, v, w]`` weights input vertex ``v`` in the
        output at vertex ``w`` (each column of the sum over ``k`` sums to 1).
    """
    v = adjacency.shape[0]
    if adjacency.shape != (v, v) or not 0 <= center < v:
        raise ValueError(f"adjacency must be square with the centre inside, got {adjacency.shape}")
    hood = np.eye(v) + (adjacency > 0)
    hood = (hood > 0).astype(np.float64)
    normalised = hood / hood.sum(0, keepdims=True)
    dist = shortest_path_lengths(adjacency > 0)[center]  # hop distance of every vertex to centre
    parts = np.zeros((3, v, v), dtype=np.float64)
    for src, dst in zip(*np.nonzero(hood), strict=True):
        d_src, d_dst = dist[src], dist[dst]
        if d_src == d_dst or not (np.isfinite(d_src) and np.isfinite(d_dst)):
            k = 0
        elif d_src < d_dst:
            k = 1
        else:
            k = 2
        parts[k, src, dst] = normalised[src, dst]
    return parts.astype(np.float32)


@dataclass
class RecognizerConfig:
    """Everything needed to rebuild a recogniser.

    ``edges`` are ``(child, parent)`` vertex pairs (the skeleton's bones); ``center`` is the
    vertex the spatial partitioning measures distances from (the root).
    """

    num_classes: int
    edges: list[tuple[int, int]]
    vertices: int = 25
    channels: int = 3
    persons: int = 1
    center: int = 0
    widths: tuple[int, ...] = STANDARD_WIDTHS
    strides: tuple[int, ...] = STANDARD_STRIDES
    temporal_kernel: int = 9
    dropout: float = 0.5
    edge_importance: bool = True

    def __post_init__(self) -> None:
        self.edges = [tuple(int(i) for i in e) for e in self.edges]
        self.widths = tuple(int(w) for w in self.widths)
        self.strides = tuple(int(s) for s in self.strides)
        if len(self.widths) != len(self.strides) or not self.widths:
            raise ValueError(
                f"widths ({len(self.widths)}) and strides ({len(self.strides)}) must be "
                "non-empty and of equal length"
            )
        if self.temporal_kernel < 1 or self.temporal_kernel % 2 == 0:
            raise ValueError(f"temporal_kernel must be odd, got {self.temporal_kernel}")
        if self.num_classes < 1 or self.persons < 1 or self.vertices < 1 or self.channels < 1:
            raise ValueError("num_classes, persons, vertices and channels must be ≥ 1")
        for i, j in self.edges:
            if not (0 <= i < self.vertices and 0 <= j < self.vertices):
                raise ValueError(f"edge {(i, j)} outside 0..{self.vertices - 1}")

    @property
    def feature_dim(self) -> int:
        return self.widths[-1]

    def to_dict(self) -> dict:
        d = asdict(self)
        d["edges"] = [list(e) for e in self.edges]
        d["widths"], d["strides"] = list(self.widths), list(self.strides)
        return d


class GraphConv(nn.Module):
    """Spatial graph convolution: one 1×1 convolution per subset, mixed by the partitions."""

    def __init__(self, c_in: int, c_out: int, subsets: int) -> None:
        super().__init__()
        self.subsets = subsets
        self.conv = nn.Conv2d(c_in, c_out * subsets, kernel_size=1)

    def forward(self, x: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        n, _, t, v = x.shape
        y = self.conv(x).view(n, self.subsets, -1, t, v)
        return torch.einsum("nkctv,kvw->nctw", y, a)


class STGCNBlock(nn.Module):
    """Graph conv → BN, ReLU → temporal conv (stride) → BN, dropout; + residual; ReLU."""

    def __init__(
        self,
        c_in: int,
        c_out: int,
        subsets: int,
        kernel: int,
        stride: int,
        dropout: float,
        residual: bool,
    ) -> None:
        super().__init__()
        self.gcn = GraphConv(c_in, c_out, subsets)
        self.tcn = nn.Sequential(
            nn.BatchNorm2d(c_out),
            nn.ReLU(inplace=True),
            nn.Conv2d(c_out, c_out, (kernel, 1), (stride, 1), ((kernel - 1) // 2, 0)),
            nn.BatchNorm2d(c_out),
            nn.Dropout(dropout),
        )
        if not residual:
            self.residual: nn.Module | None = None
        elif c_in == c_out and stride == 1:
            self.residual = nn.Identity()
        else:
            self.residual = nn.Sequential(
                nn.Conv2d(c_in, c_out, kernel_size=1, stride=(stride, 1)), nn.BatchNorm2d(c_out)
            )
        self.relu = nn.ReLU(inplace=True)

    def forward(self, x: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        y = self.tcn(self.gcn(x, a))
        if self.residual is not None:
            y = y + self.residual(x)
        return self.relu(y)


class STGCNRecognizer(nn.Module):
    """``(N, P, T, V, C)`` → class logits; `features` gives the pooled feature vector."""

    def __init__(self, cfg: RecognizerConfig) -> None:
        super().__init__()
        self.cfg = cfg
        adjacency = adjacency_from_edges(cfg.vertices, cfg.edges)
        parts = torch.from_numpy(spatial_partitions(adjacency, cfg.center))
        self.register_buffer("partitions", parts)
        c_in = cfg.channels * cfg.persons
        self.data_bn = nn.BatchNorm1d(cfg.vertices * c_in)
        blocks = []
        for i, (width, stride) in enumerate(zip(cfg.widths, cfg.strides, strict=True)):
            blocks.append(
                STGCNBlock(
                    c_in,
                    width,
                    parts.shape[0],
                    cfg.temporal_kernel,
                    stride,
                    dropout=0.0 if i == 0 else cfg.dropout,
                    residual=i > 0,
                )
            )
            c_in = width
        self.blocks = nn.ModuleList(blocks)
        if cfg.edge_importance:
            self.edge_importance = nn.ParameterList(
                [nn.Parameter(torch.ones_like(parts)) for _ in blocks]
            )
        else:
            self.edge_importance = None
        self.classifier = nn.Linear(cfg.feature_dim, cfg.num_classes)

    def _check_input(self, x: torch.Tensor) -> None:
        cfg = self.cfg
        if x.dim() != 5 or tuple(x.shape[i] for i in (1, 3, 4)) != (
            cfg.persons, cfg.vertices, cfg.channels
        ):  # fmt: skip
            raise ValueError(
                f"recogniser expects (N, {cfg.persons}, T, {cfg.vertices}, {cfg.channels}) input, "
                f"got {tuple(x.shape)}"
            )

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """``(N, P, T, V, C)`` → ``(N, widths[-1])`` globally pooled features."""
        self._check_input(x)
        n, p, t, v, c = x.shape
        x = x.permute(0, 3, 1, 4, 2).reshape(n, v * p * c, t)  # per vertex: person-major channels
        x = self.data_bn(x)
        x = x.view(n, v, p * c, t).permute(0, 2, 3, 1).contiguous()  # (N, P·C, T, V)
        for i, block in enumerate(self.blocks):
            a = self.partitions
            if self.edge_importance is not None:
                a = a * self.edge_importance[i]
            x = block(x, a)
        return x.mean(dim=(2, 3))

    def classify(self, features: torch.Tensor) -> torch.Tensor:
        return self.classifier(features)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.classify(self.features(x))
