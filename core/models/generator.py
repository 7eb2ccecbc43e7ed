"""ActFormer generator: GP latent + action label → multi-person motion, with Transformers.

Paper §3.1–3.2 and Table 6; shapes and initialisation from the reference-implementation facts.
A latent sequence ``z (N, T, C0)`` is embedded per step, a class token is prepended, the
``T + 1`` tokens are shared across persons and offset by positional encodings, then ``depth``
rounds of [I-Former over persons at each step] + [T-Former over steps of each person] mix them.
The class token is dropped and a per-token head emits each person's pose at each step.

The ablations of the paper are config fields: ``positional_encoding`` (Table 3 (3), Table 4
(8), (9)), ``interaction`` (Table 5 (2)), ``shared_latent`` (Table 5 (1)) and ``tokens``
(Table 3 (2): graph tokens from `core.models.graph_tokens` in place of the vector embedding
and head). Faster computations of the same map, chosen by name: `core.models.kernels`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Literal

import torch
import torch.nn.functional as F
from torch import nn
from torch.nn.utils.parametrizations import spectral_norm

from core.models.graph_layers import default_edges
from core.models.graph_tokens import GraphTokenEmbedding, GraphTokenHead

PositionalEncoding = Literal["factored", "independent", "sinusoidal"]
Interaction = Literal["iformer", "concat"]
OutputKind = Literal["limbs", "rot6d"]
Tokens = Literal["vector", "graphconv"]
TOKENS: tuple[Tokens, ...] = ("vector", "graphconv")


@dataclass
class GeneratorConfig:
    """Everything needed to rebuild a generator.

    ``vertices`` × ``channels`` is one person's pose per frame: 25 × 3 for NTU limb vectors
    (vertex 0 = root translation), 25 × 6 for SMPL 6D (vertex 24 = translation).

    ``tokens``: ``"vector"`` (the paper's model) embeds each latent step and decodes each
    token with a linear layer; ``"graphconv"`` (Table 3 (2)) makes each token a graph over
    ``edges`` (the representation's vertex graph; empty: the built-in one of 25 vertices)
    by graph upsampling and decodes it by a graph convolution. ``edges`` is used by
    ``"graphconv"`` only. ``shared_latent`` off with ``interaction="concat"`` is refused: the
    concatenated persons have one token stream, so one latent.
    """

    num_classes: int
    vertices: int = 25
    channels: int = 3
    persons: int = 1
    frames: int = 60
    latent_channels: int = 120
    width: int = 0  # 0 → 8 × vertices, as in the authors' code
    depth: int = 2
    heads: int = 8
    mlp_ratio: float = 2.0
    positional_encoding: PositionalEncoding = "factored"
    interaction: Interaction = "iformer"
    shared_latent: bool = True
    output: OutputKind = "limbs"
    use_spectral_norm: bool = True
    tokens: Tokens = "vector"
    edges: list[tuple[int, int]] = field(default_factory=list)

    def __post_init__(self) -> None:
        if self.width == 0:
            self.width = 8 * self.vertices
        if self.width % self.heads:
            raise ValueError(f"width {self.width} is not divisible by heads {self.heads}")
        if self.positional_encoding not in ("factored", "independent", "sinusoidal"):
            raise ValueError(f"unknown positional_encoding {self.positional_encoding!r}")
        if self.interaction not in ("iformer", "concat"):
            raise ValueError(f"unknown interaction {self.interaction!r}")
        if self.output not in ("limbs", "rot6d"):
            raise ValueError(f"unknown output {self.output!r}")
        if not self.shared_latent and self.interaction == "concat":
            raise ValueError(
                "shared_latent=False contradicts interaction='concat': concatenated persons "
                "share one token stream, hence one latent"
            )
        if self.tokens not in TOKENS:
            raise ValueError(f"unknown tokens {self.tokens!r}; expected one of {TOKENS}")
        self.edges = [tuple(int(v) for v in e) for e in self.edges]
        if self.tokens == "graphconv":
            self._check_graph_tokens()

    def _check_graph_tokens(self) -> None:
        if self.vertices < 2:
            raise ValueError(
                f"tokens='graphconv' needs a skeleton graph with a coarsening pyramid, got "
                f"{self.vertices} vertex"
            )
        if not self.edges:
            self.edges = default_edges(self.vertices, self.output, "GeneratorConfig")
        for e in self.edges:
            if len(e) != 2 or not all(0 <= v < self.vertices for v in e):
                raise ValueError(
                    f"GeneratorConfig.edges: {e} is not a pair of vertices in "
                    f"0..{self.vertices - 1}"
                )
        if self.width % self.vertices:
            raise ValueError(
                f"tokens='graphconv' needs a width divisible by the {self.vertices} vertices "
                f"(a token is vertices × channels), got width {self.width}"
            )

    @property
    def tokens_per_step(self) -> int:
        """Persons carried by separate tokens (1 when persons are concatenated in one token)."""
        return 1 if self.interaction == "concat" else self.persons

    def to_dict(self) -> dict:
        d = asdict(self)
        d["edges"] = [list(e) for e in self.edges]
        return d


def _linear(cfg: GeneratorConfig, n_in: int, n_out: int) -> nn.Module:
    layer = nn.Linear(n_in, n_out)
    nn.init.normal_(layer.weight, std=0.02)
    nn.init.zeros_(layer.bias)
    return spectral_norm(layer) if cfg.use_spectral_norm else layer


def _layer_norm(width: int) -> nn.LayerNorm:
    norm = nn.LayerNorm(width, eps=1e-6)
    nn.init.normal_(norm.weight, mean=1.0, std=0.02)
    nn.init.zeros_(norm.bias)
    return norm


class SelfAttention(nn.Module):
    """Multi-head self-attention over the second-to-last axis of ``(batch, tokens, width)``:
    ``proj(softmax(q kᵀ / √d) v)`` per head, q, k, v and proj each a (spectral-normed) linear."""

    def __init__(self, cfg: GeneratorConfig) -> None:
        super().__init__()
        self.heads = cfg.heads
        self.q = _linear(cfg, cfg.width, cfg.width)
        self.k = _linear(cfg, cfg.width, cfg.width)
        self.v = _linear(cfg, cfg.width, cfg.width)
        self.proj = _linear(cfg, cfg.width, cfg.width)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, s, w = x.shape
        q, k, v = (
            layer(x).view(b, s, self.heads, w // self.heads).transpose(1, 2)
            for layer in (self.q, self.k, self.v)
        )  # each (b, heads, s, w / heads)
        y = F.scaled_dot_product_attention(q, k, v)  # (b, heads, s, w / heads)
        return self.proj(y.transpose(1, 2).reshape(b, s, w))


class TransformerBlock(nn.Module):
    """Pre-norm block: ``x + attn(LN(x))`` then ``x + mlp(LN(x))``."""

    def __init__(self, cfg: GeneratorConfig) -> None:
        super().__init__()
        hidden = int(cfg.width * cfg.mlp_ratio)
        self.norm1 = _layer_norm(cfg.width)
        self.attn = SelfAttention(cfg)
        self.norm2 = _layer_norm(cfg.width)
        self.mlp = nn.Sequential(
            _linear(cfg, cfg.width, hidden), nn.GELU(), _linear(cfg, hidden, cfg.width)
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x + self.attn(self.norm1(x))
        return x + self.mlp(self.norm2(x))


def sinusoidal_table(positions: int, width: int) -> torch.Tensor:
    """Fixed ``(positions, width)`` sine/cosine encoding."""
    pos = torch.arange(positions, dtype=torch.float32)[:, None]
    freq = torch.exp(torch.arange(0, width, 2, dtype=torch.float32) * (-math.log(10000.0) / width))
    table = torch.zeros(positions, width)
    table[:, 0::2] = torch.sin(pos * freq)
    table[:, 1::2] = torch.cos(pos * freq)[:, : width // 2]
    return table


class PositionalEncodings(nn.Module):
    """``(persons, T + 1, width)`` encodings: factored TPE ⊕ PPE, independent, or fixed."""

    def __init__(self, cfg: GeneratorConfig) -> None:
        super().__init__()
        self.kind = cfg.positional_encoding
        steps, persons, width = cfg.frames + 1, cfg.tokens_per_step, cfg.width
        half = width // 2
        if self.kind == "sinusoidal":
            if persons == 1:
                table = sinusoidal_table(steps, width)[None]
            else:
                temporal = sinusoidal_table(steps, half)[None].expand(persons, -1, -1)
                person = sinusoidal_table(persons, width - half)[:, None].expand(-1, steps, -1)
                table = torch.cat([temporal, person], dim=-1)
            self.register_buffer("table", table.contiguous(), persistent=False)
        elif persons == 1 or self.kind == "independent":
            self.table = nn.Parameter(
                nn.init.trunc_normal_(torch.empty(persons, steps, width), std=0.02)
            )
        else:
            self.temporal = nn.Parameter(nn.init.trunc_normal_(torch.empty(steps, half), std=0.02))
            self.person = nn.Parameter(
                nn.init.trunc_normal_(torch.empty(persons, width - half), std=0.02)
            )

    def forward(self) -> torch.Tensor:
        if hasattr(self, "temporal"):
            persons, steps = self.person.shape[0], self.temporal.shape[0]
            return torch.cat(
                [
                    self.temporal[None].expand(persons, -1, -1),
                    self.person[:, None].expand(-1, steps, -1),
                ],
                dim=-1,
            )
        return self.table


class ActFormerGenerator(nn.Module):
    """``forward(z, labels) -> (N, persons, T, vertices, channels)``.

    Args (forward):
        z: ``(N, T, C0)`` latents, or ``(N, persons, T, C0)`` when ``shared_latent`` is off.
        labels: ``(N,)`` int64 action indices.
    """

    def __init__(self, cfg: GeneratorConfig) -> None:
        super().__init__()
        self.cfg = cfg
        sn, out_persons = cfg.use_spectral_norm, cfg.persons if cfg.interaction == "concat" else 1
        if cfg.tokens == "graphconv":  # Table 3 (2): tokens are skeleton graphs
            self.embed = GraphTokenEmbedding(
                cfg.latent_channels, cfg.width, cfg.vertices, cfg.edges, sn
            )
        else:
            self.embed = _linear(cfg, cfg.latent_channels, cfg.width)
        self.class_token = nn.Embedding(cfg.num_classes, cfg.width)
        nn.init.orthogonal_(self.class_token.weight)
        self.positions = PositionalEncodings(cfg)
        interacting = cfg.tokens_per_step > 1
        self.iformers = nn.ModuleList(
            [TransformerBlock(cfg) for _ in range(cfg.depth)] if interacting else []
        )
        self.tformers = nn.ModuleList([TransformerBlock(cfg) for _ in range(cfg.depth)])
        self.norm = _layer_norm(cfg.width)
        if cfg.tokens == "graphconv":
            outputs = out_persons * cfg.channels
            self.head = GraphTokenHead(cfg.width, cfg.vertices, cfg.edges, outputs, sn)
        else:
            self.head = _linear(cfg, cfg.width, out_persons * cfg.vertices * cfg.channels)

    def forward(self, z: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
        cfg = self.cfg
        n, p = labels.shape[0], cfg.tokens_per_step
        tokens = self._embed(z)  # (N, T, W) or (N, P, T, W)
        if tokens.dim() == 3:
            tokens = tokens[:, None].expand(-1, p, -1, -1)
        cls = self.class_token(labels)[:, None, None, :].expand(-1, p, 1, -1)
        x = torch.cat([cls, tokens], dim=2) + self.positions()  # (N, P, T + 1, W)
        steps, width = x.shape[2], x.shape[3]
        for i in range(cfg.depth):
            if self.iformers:  # attention across persons at each step
                x = x.transpose(1, 2).reshape(n * steps, p, width)
                x = self.iformers[i](x).view(n, steps, p, width).transpose(1, 2)
            x = self.tformers[i](x.reshape(n * p, steps, width)).view(n, p, steps, width)
        x = self._head(self.norm(x[:, :, 1:]))  # drop the class token: (N, P', T, V, P/P'·C)
        if p != cfg.persons:  # concatenated persons: each step's token holds all of them
            x = x.view(n, steps - 1, cfg.vertices, cfg.persons, cfg.channels)
            x = x.permute(0, 3, 1, 2, 4)
        return self._shape_output(x.reshape(n, cfg.persons, steps - 1, cfg.vertices, cfg.channels))

    def _embed(self, z: torch.Tensor) -> torch.Tensor:
        """``(N, [P,] T, C0)`` → ``(N, [P,] T, W)`` tokens."""
        if self.cfg.tokens == "vector":
            return self.embed(z)
        return self.embed(z.reshape(-1, *z.shape[-2:])).view(*z.shape[:-1], self.cfg.width)

    def _head(self, x: torch.Tensor) -> torch.Tensor:
        """``(N, P', T, W)`` tokens → ``(N, P', T, V, P/P'·C)`` raw poses, persons of a token
        vertex-major then person, channel."""
        n, p, t, _ = x.shape
        cfg = self.cfg
        out = cfg.channels * (cfg.persons // p)
        if cfg.tokens == "vector":
            y = self.head(x).view(n, p, t, cfg.persons // p, cfg.vertices, cfg.channels)
            return y.transpose(3, 4).reshape(n, p, t, cfg.vertices, out)
        return self.head(x.reshape(n * p, t, -1)).view(n, p, t, cfg.vertices, out)

    def _shape_output(self, x: torch.Tensor) -> torch.Tensor:
        return shape_motion_output(x, self.cfg.output)


def shape_motion_output(x: torch.Tensor, representation: str) -> torch.Tensor:
    """Raw output ``(..., V, C)`` → a valid pose. ``"limbs"``: vertex 0 (root) raw, the
    others unit limb directions; ``"rot6d"``: vertices 0..V-2 orthonormal 6D rotations
    (Gram–Schmidt), vertex V-1 the raw translation."""
    if representation == "limbs":
        limbs = F.normalize(torch.tanh(x[..., 1:, :]), dim=-1, eps=1e-6)
        return torch.cat([x[..., :1, :], limbs], dim=-2)
    a, b = x[..., :-1, :3], x[..., :-1, 3:]
    a = F.normalize(a, dim=-1, eps=1e-6)
    b = F.normalize(b - (a * b).sum(-1, keepdim=True) * a, dim=-1, eps=1e-6)
    return torch.cat([torch.cat([a, b], dim=-1), x[..., -1:, :]], dim=-2)
