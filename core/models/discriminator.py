"""Graph discriminator: a coarsening GCN over the skeleton with projection conditioning.

Paper §3.3 and Table 6; layer shapes from the reference-implementation facts. Persons are
concatenated on the channel axis together with a motion-difference copy. Each layer runs a
temporal convolution per (partition, input joint) and mixes joints with the normalised
partition adjacencies, pooling onto a coarser graph where the pyramid says so
(NTU-25: 25 → 11 → 5). A final convolution spans all coarse vertices; the scores are
``ψ(h) + ⟨embed(label), h⟩`` of the time-pooled features ``h`` (projection discriminator).

``pooling`` other than ``"concat"`` is the permutation-invariant ablation of paper Table 4
(5)–(7): the same graph network runs on each person alone (weights shared), and the
persons' features are aggregated by a symmetric function (`PersonPooling`: mean, max, or
one self-attention layer then the mean) before the projection head.

``pooling`` ``"concat+avg"``, ``"concat+max"`` or ``"concat+attention"`` (this lab's, not the
paper's) keeps the paper's concatenating network and adds a second one of its own weights
that sees each person alone, pooled as named (`GraphDiscriminator.person_branch`); the score
is the sum of the two (``per_network`` gives them apart, for a hinge per network:
`core.training.TrainingConfig.two_view_loss`). The first judges how the persons move
together, the second each person's own motion, which the concatenating one judges less well
as persons are added (``docs/training.md``, "Three persons").
Faster computations of the same map, chosen by name: `core.models.kernels`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from typing import Literal

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from torch.nn.utils import parametrize
from torch.nn.utils.parametrizations import spectral_norm

from core.skeleton import adjacency_from_edges, coarsening_pyramid, hop_partitions

FilterNorm = Literal["stack", "per-joint"]
PoolingOverPersons = Literal["avg", "max", "attention"]
PERSON_POOLINGS: tuple[str, ...] = ("avg", "max", "attention")
# the paper's "concat", a per-person network alone, or "concat+" one: both, scores summed
Pooling = Literal[
    "concat", "avg", "max", "attention", "concat+avg", "concat+max", "concat+attention"
]
POOLINGS: tuple[str, ...] = ("concat", *PERSON_POOLINGS, *(f"concat+{p}" for p in PERSON_POOLINGS))

SLOPE = 0.2  # negative slope of every layer's leaky ReLU


@dataclass
class DiscriminatorConfig:
    """``edges`` is the vertex graph of the representation (root/translation included).

    ``filter_norm`` says how spectral norm treats the per-joint temporal filters:
    ``"per-joint"`` divides each input joint's filters by their own top singular value, the
    spectral norm of the layer's block-diagonal map; ``"stack"`` divides all joints' filters
    by that of their stacked matrix (what `torch.nn.utils.parametrizations.spectral_norm`
    does to a grouped convolution, as in the authors' code), which leaves the discriminator
    nearly blind (``docs/training.md``).

    ``pooling``: ``"concat"`` (the paper's discriminator) sees all persons concatenated on
    the channels; ``"avg"``, ``"max"`` and ``"attention"`` (Table 4 (5)–(7)) run the network
    on each person and pool their features, invariant to the persons' order;
    ``"concat+<pooling>"`` adds such a per-person network to the concatenating one.
    """

    num_classes: int
    vertices: int
    edges: list[tuple[int, int]] = field(default_factory=list)
    channels: int = 3
    persons: int = 1
    widths: tuple[int, ...] = (32, 64, 128, 256, 512)
    use_spectral_norm: bool = True
    filter_norm: FilterNorm = "per-joint"
    pooling: Pooling = "concat"

    def __post_init__(self) -> None:
        self.edges = [tuple(int(v) for v in e) for e in self.edges]
        self.widths = tuple(self.widths)
        if len(self.widths) != 5:
            raise ValueError(f"discriminator needs 5 layer widths, got {self.widths}")
        if self.filter_norm not in ("stack", "per-joint"):
            raise ValueError(
                f"filter_norm must be 'stack' or 'per-joint', got {self.filter_norm!r}"
            )
        if self.pooling not in POOLINGS:
            raise ValueError(f"pooling must be one of {', '.join(POOLINGS)}, got {self.pooling!r}")

    @property
    def own_pooling(self) -> Pooling:
        """How the network itself treats the persons: the part of ``pooling`` before "+"."""
        return self.pooling.partition("+")[0]  # type: ignore[return-value]

    @property
    def person_branch(self) -> Pooling | None:
        """The pooling of the added per-person network (after "+"), or None."""
        return self.pooling.partition("+")[2] or None  # type: ignore[return-value]

    @property
    def input_persons(self) -> int:
        """Persons the graph network sees at once: all (concat), else one."""
        return self.persons if self.own_pooling == "concat" else 1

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
    """Per-joint temporal convolution, mixed (and optionally pooled) over the graph, then
    bias and leaky ReLU (slope `SLOPE`); ``(N, V_in, C_in, T)`` → ``(N, V_out, C_out, T')``.

    ``y[n, j, k] = conv1d(x[n, j], filters[j, k])`` for every input joint ``j`` and partition
    ``k`` (one grouped convolution, a group per joint), then
    ``out[n, i] = Σ_{k, j} mixing[k, i, j] · y[n, j, k]``.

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
        # one (n_in·kernel → n_out) filter per input joint and partition: rows (V_in, K,
        # C_out), columns (C_in, tap), the order of a grouped convolution's weight
        self.filters = _Weight(v_in * k * n_out, n_in * kernel)
        if sn and filter_norm == "per-joint":
            norm = BlockSpectralNorm(self.filters.weight, blocks=v_in)
            parametrize.register_parametrization(self.filters, "weight", norm)
        else:
            self.filters = _maybe_sn(self.filters, sn)
        self.bias = nn.Parameter(torch.zeros(n_out, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        n, v, c, t = x.shape
        weight = self.filters.weight.view(-1, c, self.kernel)  # (V_in·K·C_out, C_in, tap)
        y = F.conv1d(x.reshape(n, v * c, t), weight, stride=self.stride, padding=self.padding,
                     groups=v)  # fmt: skip
        y = y.view(n, v, self.partitions, self.n_out, -1)  # (N, V_in, K, C_out, T')
        out = torch.einsum("kij,njkct->nict", self.mixing.to(y.dtype), y)
        return F.leaky_relu(out + self.bias, SLOPE)


def motion_input(x: torch.Tensor) -> torch.Tensor:
    """``(N, P, T, V, C)`` → ``(N, T, V, P·2C)``: each person's pose and its change since the
    previous frame (zero at the first), persons concatenated on channels."""
    n, p, t, v, c = x.shape
    diff = torch.cat([torch.zeros_like(x[:, :, :1]), x[:, :, 1:] - x[:, :, :-1]], dim=2)
    h = torch.cat([x, diff], dim=-1)  # (N, P, T, V, 2C)
    return h.permute(0, 2, 3, 1, 4).reshape(n, t, v, p * 2 * c)


class PersonPooling(nn.Module):
    """Per-person features ``(N, P, F)`` → ``(N, F)``, invariant to the order of persons.

    ``"avg"``: the mean over persons; ``"max"``: the channel-wise maximum; ``"attention"``:
    one single-head self-attention layer over the P feature vectors (no positional
    information, so it is permutation-equivariant), ``h + softmax(q kᵀ / √F) v`` with
    (spectral-normed) linear q, k, v, then the mean.
    """

    def __init__(self, kind: PoolingOverPersons, features: int, sn: bool) -> None:
        super().__init__()
        self.kind = kind
        if kind == "attention":
            self.q, self.k, self.v = (_maybe_sn(nn.Linear(features, features), sn) for _ in "qkv")

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        if self.kind == "max":
            return h.amax(dim=1)
        if self.kind == "attention":
            q, k, v = self.q(h), self.k(h), self.v(h)  # each (N, P, F)
            weights = torch.softmax(q @ k.transpose(1, 2) / h.shape[-1] ** 0.5, dim=-1)
            h = h + weights @ v  # written out: the gradient penalty differentiates it twice
        return h.mean(dim=1)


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
        n_in = 2 * cfg.input_persons * cfg.channels
        self.layers = nn.ModuleList(
            [
                GraphTemporalConv(n_in, w[0], part_fine, 5, 1, sn, fn),
                GraphTemporalConv(w[0], w[1], fine.pooling @ part_fine, 4, 2, sn, fn),
                GraphTemporalConv(w[1], w[2], mid.pooling @ part_mid, 4, 2, sn, fn),
                GraphTemporalConv(w[2], w[3], part_coarse, 4, 2, sn, fn),
            ]
        )
        self.coarse_vertices = part_coarse.shape[-1]
        # a plain convolution spanning all coarse vertices, temporal kernel 4, stride 2:
        # columns (vertex, channel, tap)
        self.final = _maybe_sn(_Weight(w[4], self.coarse_vertices * w[3] * 4), sn)
        self.final_bias = nn.Parameter(torch.zeros(w[4]))
        if cfg.own_pooling != "concat":
            self.pooling = PersonPooling(cfg.own_pooling, w[4], sn)
        self.score = _maybe_sn(nn.Linear(w[4], 1), sn)
        self.class_embedding = _maybe_sn(nn.Embedding(cfg.num_classes, w[4]), sn)
        self.person_branch: GraphDiscriminator | None = None
        if cfg.person_branch is not None:
            self.person_branch = GraphDiscriminator(replace(cfg, pooling=cfg.person_branch))

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """``(N, P, T, V, C)`` → time-pooled ``(N, widths[-1])`` features: of all persons
        concatenated, or pooled over each person's own (``pooling``)."""
        if self.cfg.own_pooling == "concat":
            return self.graph_features(x)
        n, p = x.shape[:2]
        h = self.graph_features(x.reshape(n * p, 1, *x.shape[2:]))  # (N·P, F)
        return self.pooling(h.view(n, p, -1))

    def graph_features(self, x: torch.Tensor) -> torch.Tensor:
        """The graph network: ``(N, P', T, V, C)`` → ``(N, widths[-1])``, the ``P'`` persons
        concatenated on channels."""
        h = motion_input(x).permute(0, 2, 3, 1)  # (N, V, C', T)
        for layer in self.layers:
            h = layer(h)
        n, v, c, t = h.shape
        weight = self.final.weight.view(-1, v * c, 4)  # (C_final, V·C, tap)
        h = F.conv1d(h.reshape(n, v * c, t), weight, self.final_bias, stride=2, padding=1)
        return F.leaky_relu(h, SLOPE).sum(-1)  # (N, C_final)

    def forward(
        self, x: torch.Tensor, labels: torch.Tensor, per_network: bool = False
    ) -> torch.Tensor:
        """``(N, P, T, V, C)`` motion, ``(N,)`` labels → ``(N,)`` scores; with
        ``per_network``, ``(N, K)``: column 0 this network's, column 1 the person branch's
        (K = 2 with one, else 1). The ``(N,)`` score is their sum."""
        h = self.features(x)
        scores = self.score(h).squeeze(-1) + (self.class_embedding(labels) * h).sum(-1)
        if self.person_branch is not None:
            branch = self.person_branch(x, labels)
            if per_network:
                return torch.stack([scores, branch], dim=-1)
            scores = scores + branch
        return scores[:, None] if per_network else scores
