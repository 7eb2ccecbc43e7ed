"""Fast kernels of the generator: the same maps as `core.models.generator`, faster on the CPU.

- `FastSelfAttention`: q, k and v in one product (each weight keeps its own spectral norm;
  precomputed once by `freeze` for sampling), attention over a few tokens (the I-Former's
  persons) as broadcast products in float32 (`short_attention`), attention over time by
  `time_attention` (per device, eager or compiled);
- `FastTransformerBlock`: its MLP through `affine`.
Why each is faster: ``docs/performance.md``.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch.nn.attention import SDPBackend, sdpa_kernel
from torch.nn.utils import parametrize

from core.models.generator import SelfAttention, TransformerBlock

SHORT_SEQUENCE = 8  # attention over at most this many tokens uses `short_attention`


def affine(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
    """``F.linear(x, weight, bias)``; compiled for the CPU, a matmul plus a bias add (which
    inductor fuses into the next element-wise kernel)."""
    if torch.compiler.is_compiling() and x.device.type == "cpu":
        y = torch.matmul(x, weight.t())
        return y + bias.to(y.dtype)
    return F.linear(x, weight, bias)


def short_attention(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Softmax attention over a few tokens in the ``(b, s, heads, d)`` layout, in float32;
    returns ``(b, s, heads, d)`` in ``q``'s dtype. Compiled, the inputs are not copied to
    float32 (the fused kernels compute in float32)."""
    dtype = q.dtype
    if not torch.compiler.is_compiling():
        q, k, v = q.float(), k.float(), v.float()
    scores = (q[:, :, None] * k[:, None]).sum(-1, dtype=torch.float32) * (q.shape[-1] ** -0.5)
    weights = scores.softmax(dim=2)  # (b, s_q, s_k, heads)
    return (weights[..., None] * v[:, None]).sum(2, dtype=torch.float32).to(dtype)


def written_attention(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """``softmax(q kᵀ / √d) v`` for ``(b, heads, s, d)``, written out for inductor: the scale
    on ``q``, the row maximum (a constant to autograd) subtracted inside the exponential,
    the normalisation on the ``(s, d)`` output."""
    scores = (q * q.shape[-1] ** -0.5) @ k.transpose(-1, -2)  # (b, heads, s, s)
    weights = torch.exp(scores - scores.amax(-1, keepdim=True).detach())
    return (weights @ v) / weights.sum(-1, keepdim=True)


def time_attention(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Attention over the time axis; ``(b, s, heads, d)`` in and out.

    Other devices: `scaled_dot_product_attention`. CPU: in float32, compiled as
    `written_attention`; eager, SDPA's math kernel with gradients and its fused kernel
    without.
    """
    q, k, v = (t.transpose(1, 2) for t in (q, k, v))
    dtype = q.dtype
    if q.device.type != "cpu":
        return F.scaled_dot_product_attention(q, k, v).transpose(1, 2)
    if torch.compiler.is_compiling():
        return written_attention(q.float(), k.float(), v.float()).to(dtype).transpose(1, 2)
    if torch.is_grad_enabled():
        with sdpa_kernel([SDPBackend.MATH]):
            y = F.scaled_dot_product_attention(q.float(), k.float(), v.float())
        return y.to(dtype).transpose(1, 2)
    with sdpa_kernel([SDPBackend.FLASH_ATTENTION, SDPBackend.MATH]):
        return F.scaled_dot_product_attention(q, k, v).transpose(1, 2)


class FastSelfAttention(SelfAttention):
    """`SelfAttention` with fused q/k/v and per-length attention kernels."""

    frozen_qkv_weight: torch.Tensor | None
    frozen_qkv_bias: torch.Tensor | None

    def _to_fast(self) -> None:
        # the fused q/k/v weight and bias, precomputed by `freeze` (not saved)
        self.register_buffer("frozen_qkv_weight", None, persistent=False)
        self.register_buffer("frozen_qkv_bias", None, persistent=False)

    def _to_reference(self) -> None:
        del self.frozen_qkv_weight, self.frozen_qkv_bias

    def _qkv(self) -> tuple[torch.Tensor, torch.Tensor]:
        """``(3·width, width)`` weight and ``(3·width,)`` bias of q, k and v together."""
        if self.frozen_qkv_weight is not None:
            return self.frozen_qkv_weight, self.frozen_qkv_bias
        weight = torch.cat([self.q.weight, self.k.weight, self.v.weight])
        return weight, torch.cat([self.q.bias, self.k.bias, self.v.bias])

    def freeze(self) -> None:
        """Precompute the fused projection, for inference with fixed (baked) weights;
        `unfreeze` or `train()` drops it."""
        if any(parametrize.is_parametrized(m, "weight") for m in (self.q, self.k, self.v)):
            raise ValueError("freeze() needs plain weights: bake the spectral norm first")
        with torch.no_grad():
            self.frozen_qkv_weight, self.frozen_qkv_bias = (t.clone() for t in self._qkv())

    def unfreeze(self) -> None:
        self.frozen_qkv_weight = self.frozen_qkv_bias = None

    def train(self, mode: bool = True) -> FastSelfAttention:
        if mode:
            self.unfreeze()
        return super().train(mode)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, s, w = x.shape
        weight, bias = self._qkv()
        q, k, v = (
            t.view(b, s, self.heads, w // self.heads) for t in affine(x, weight, bias).split(w, -1)
        )  # each (b, s, heads, w / heads)
        y = short_attention(q, k, v) if s <= SHORT_SEQUENCE else time_attention(q, k, v)
        return affine(y.reshape(b, s, w), self.proj.weight, self.proj.bias)


class FastTransformerBlock(TransformerBlock):
    """`TransformerBlock` whose MLP's linears run as `affine`."""

    def _to_fast(self) -> None:
        pass

    def _to_reference(self) -> None:
        pass

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x + self.attn(self.norm1(x))
        up, act, down = self.mlp
        h = act(affine(self.norm2(x), up.weight, up.bias))
        return x + affine(h, down.weight, down.bias)
