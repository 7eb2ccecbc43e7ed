"""Fast kernels of the discriminator: the same map as `core.models.discriminator`.

- `FastGraphTemporalConv`: the per-joint convolutions either as one grouped convolution on
  channels-last ``(N, T, V, C)`` activations (``"conv"``) or as windows and one batched
  matmul over joints on ``(V, C, T, N)`` (``"matmul"``); the joint mixing by a constant
  matrix with a contiguous-transpose backward (`JointMixing`), or, compiled, from the
  matrix's non-zeros with bias and activation fused (`GatheredMixing`, no second
  derivative);
- `FastGraphDiscriminator`: layers 1–3 ``"conv"``, layer 4 and the final one ``"matmul"``,
  the layout copies compiled, the final layer's spectral norm applied to its output. It
  replaces the graph network only (`GraphDiscriminator.graph_features`), so the pooled
  discriminators of Table 4 run it on each person and pool as the reference does.
Why each is faster: ``docs/performance.md``.
"""

from __future__ import annotations

from functools import cache
from typing import Literal

import torch
import torch.nn.functional as F
from torch import nn
from torch.autograd.function import once_differentiable
from torch.nn.utils import parametrize

from core.models.discriminator import (
    SLOPE,
    GraphDiscriminator,
    GraphTemporalConv,
    motion_input,
)

Method = Literal["conv", "matmul"]
METHODS: tuple[Method, ...] = ("conv", "conv", "conv", "matmul")  # per layer
GATHERED_LAYERS = 1  # layers (from the first) whose mixing is gathered when allowed


def weight_and_spectral_norm(module: nn.Module) -> tuple[torch.Tensor, torch.Tensor | float]:
    """A 2-D ``weight``'s raw values and the σ its `spectral_norm` parametrisation divides by
    (1 without one), taking the power-iteration step in training mode: ``weight / σ`` is
    what ``module.weight`` returns."""
    if not parametrize.is_parametrized(module, "weight"):
        return module.weight, 1.0
    norm = module.parametrizations.weight[0]
    weight = module.parametrizations.weight.original
    if norm.training:
        norm._power_method(weight, norm.n_power_iterations)
    u, v = norm._u.clone(), norm._v.clone()
    return weight, torch.vdot(u, torch.mv(weight, v))


class JointMixing(torch.autograd.Function):
    """``mixing (V_out, J) @ y (B, J, C)`` → ``(B, V_out, C)`` for a constant ``mixing``,
    the backward by a contiguous transpose."""

    @staticmethod
    def forward(ctx, mixing: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        ctx.save_for_backward(mixing)
        return torch.matmul(mixing, y)

    @staticmethod
    def backward(ctx, grad: torch.Tensor):
        (mixing,) = ctx.saved_tensors
        return None, torch.matmul(mixing.t().contiguous(), grad)


def gather_tables(matrix: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """A sparse ``(R, J)`` matrix as ``index`` (int64) and ``weight`` (float32), both
    ``(R, S)``: each row's non-zero columns and values, padded with zero weights on column 0
    (``S``: the most non-zeros in a row)."""
    rows = [torch.nonzero(row).flatten() for row in matrix]
    slots = max(1, max(len(cols) for cols in rows))
    index = torch.zeros(len(rows), slots, dtype=torch.int64)
    weight = torch.zeros(len(rows), slots)
    for r, cols in enumerate(rows):
        index[r, : len(cols)] = cols
        weight[r, : len(cols)] = matrix[r, cols]
    return index, weight


def gathered_mixing(y: torch.Tensor, index: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """``matrix @ y`` for ``y (B, J, C)`` from the matrix's `gather_tables` → ``(B, R, C)``."""
    weight = weight.to(y.dtype)
    out = y[:, index[:, 0]] * weight[:, 0, None]
    for slot in range(1, index.shape[1]):
        out = out + y[:, index[:, slot]] * weight[:, slot, None]
    return out


def _mix_bias_leaky(y, index, weight, bias, slope: float) -> torch.Tensor:
    return F.leaky_relu(gathered_mixing(y, index, weight) + bias, slope)


def _leaky_bias_backward(grad, out, slope: float) -> tuple[torch.Tensor, torch.Tensor]:
    """The gradient before the activation in ≥ float32 (``out > 0`` ⇔ its input > 0), and
    the bias gradient in ``out``'s dtype."""
    grad = grad.to(torch.promote_types(grad.dtype, torch.float32))
    pre = torch.where(out > 0, grad, grad * slope)
    return pre, pre.sum((0, 1)).to(out.dtype)


def _gathered_mixing_to(y, index, weight, dtype: torch.dtype) -> torch.Tensor:
    return gathered_mixing(y, index, weight).to(dtype)


@cache
def _compiled(fn):
    return torch.compile(fn, dynamic=False)


class GatheredMixing(torch.autograd.Function):
    """``leaky_relu(mixing @ y + bias, slope)`` for ``y (B, J, C)``, ``bias (C,)``, from the
    mixing's `gather_tables` (``tables``: forward index and weight, then its transpose's);
    both passes compiled, in float32 for bfloat16 input."""

    @staticmethod
    def forward(ctx, y: torch.Tensor, bias: torch.Tensor, tables, slope: float) -> torch.Tensor:
        out = _compiled(_mix_bias_leaky)(y, tables[0], tables[1], bias, slope)
        ctx.save_for_backward(out)
        ctx.tables, ctx.slope = tables, slope
        return out

    @staticmethod
    @once_differentiable  # no second derivatives: a gradient penalty keeps `JointMixing`
    def backward(ctx, grad: torch.Tensor):
        (out,) = ctx.saved_tensors
        index_t, weight_t = ctx.tables[2], ctx.tables[3]
        pre, grad_bias = _compiled(_leaky_bias_backward)(grad.contiguous(), out, ctx.slope)
        grad_y = _compiled(_gathered_mixing_to)(pre, index_t, weight_t, out.dtype)
        return grad_y, grad_bias, None, None


class TemporalWindows(torch.autograd.Function):
    """Sliding windows along axis 2 of ``(V, C, T, N)`` → ``(V, C, kernel, T', N)``,
    zero-padded by ``padding`` at both ends; the backward adds each tap into one buffer."""

    @staticmethod
    def forward(ctx, x: torch.Tensor, kernel: int, stride: int, padding: int) -> torch.Tensor:
        v, c, t, n = x.shape
        padded = x.new_zeros(v, c, t + 2 * padding, n)
        padded[:, :, padding : padding + t] = x  # contiguous whatever x's strides
        t_out = (t + 2 * padding - kernel) // stride + 1
        span = stride * (t_out - 1) + 1
        ctx.geometry = (padded.shape, kernel, stride, padding, span)
        return torch.stack([padded[:, :, tap : tap + span : stride] for tap in range(kernel)], 2)

    @staticmethod
    def backward(ctx, grad: torch.Tensor):
        padded_shape, kernel, stride, padding, span = ctx.geometry
        out = grad.new_zeros(padded_shape)
        for tap in range(kernel):
            out[:, :, tap : tap + span : stride] += grad[:, :, tap]
        return out[:, :, padding : padded_shape[2] - padding], None, None, None


def temporal_windows(x: torch.Tensor, kernel: int, stride: int, padding: int) -> torch.Tensor:
    """`TemporalWindows`: ``(V, C, T, N)`` → contiguous ``(V, C, kernel, T', N)``."""
    return TemporalWindows.apply(x, kernel, stride, padding)


def to_matmul_layout(h: torch.Tensor) -> torch.Tensor:
    """``(N, T, V, C)`` → ``(V, C, T, N)``, a view (the windows copy it)."""
    return h.permute(2, 3, 1, 0)


def _contiguous_matmul_layout(h: torch.Tensor) -> torch.Tensor:
    return to_matmul_layout(h).contiguous()


class FastGraphTemporalConv(GraphTemporalConv):
    """`GraphTemporalConv` in the layout of its ``method`` (``"conv"``: ``(N, T, V, C)``,
    ``"matmul"``: ``(V, C, T, N)``, in and out), optionally with `GatheredMixing`."""

    method: Method
    gathered: bool

    def _to_fast(self, method: Method = "matmul", gathered: bool = False) -> None:
        self.method, self.gathered = method, gathered and method == "conv"
        joint_mixing = self._joint_mixing(torch.float32)
        for name, matrix in (("forward", joint_mixing), ("backward", joint_mixing.t())):
            index, weight = gather_tables(matrix)  # derived from `mixing`: not saved
            self.register_buffer(f"{name}_index", index.to(self.mixing.device), persistent=False)
            self.register_buffer(f"{name}_weight", weight.to(self.mixing.device), persistent=False)

    def _to_reference(self) -> None:
        del self.forward_index, self.forward_weight, self.backward_index, self.backward_weight
        del self.method, self.gathered

    def _joint_mixing(self, dtype: torch.dtype) -> torch.Tensor:
        """``(V_out, V_in·K)``: all partitions' mixing in one matrix."""
        return self.mixing.permute(1, 2, 0).reshape(self.mixing.shape[1], -1).to(dtype)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.method == "conv":
            return self._forward_conv(x)
        return self._forward_matmul(x)

    def _forward_conv(self, x: torch.Tensor) -> torch.Tensor:
        n, t, v, c = x.shape
        # a channels-last weight makes the output channels-last too, so `y` below is a view
        w = self.filters.weight.view(-1, c, 1, self.kernel)
        w = w.contiguous(memory_format=torch.channels_last)
        # (N, V·C, 1, T) with the canonical channels-last strides (float64 grouped
        # convolutions get wrong weight gradients from other strides, torch 2.13)
        image = x.view(n, 1, t, v * c).permute(0, 3, 1, 2)
        y = F.conv2d(image, w, stride=(1, self.stride), padding=(0, self.padding), groups=v)
        t_out = y.shape[-1]
        y = y.permute(0, 2, 3, 1).reshape(n * t_out, v * self.partitions, self.n_out)  # a view
        bias = self.bias.view(-1).to(y.dtype)  # under bf16 autocast the stack stays bf16
        if self.gathered and y.device.type == "cpu":
            tables = (self.forward_index, self.forward_weight)
            tables += (self.backward_index, self.backward_weight)
            out = GatheredMixing.apply(y, bias, tables, SLOPE)
        else:
            out = JointMixing.apply(self._joint_mixing(y.dtype), y)  # (N·T', V_out, C_out)
            out = F.leaky_relu(out + bias, SLOPE)
        return out.view(n, t_out, -1, self.n_out)

    def _forward_matmul(self, x: torch.Tensor) -> torch.Tensor:
        v, c, _, n = x.shape
        windows = temporal_windows(x, self.kernel, self.stride, self.padding)  # (V, C, k, T', N)
        t_out = windows.shape[3]
        windows = windows.view(v, c * self.kernel, t_out * n)
        w = self.filters.weight.view(v, self.partitions * self.n_out, c * self.kernel)
        y = torch.bmm(w, windows)  # (V_in, K·C_out, T'·N)
        out = self._joint_mixing(y.dtype) @ y.view(v * self.partitions, -1)  # (V_out, C_out·T'·N)
        out = out.view(-1, self.n_out, t_out * n) + self.bias.to(out.dtype)
        return F.leaky_relu(out, SLOPE).view(-1, self.n_out, t_out, n)


class FastGraphDiscriminator(GraphDiscriminator):
    """`GraphDiscriminator` on the fast layers; ``compiled`` (CPU) runs the layout copies
    compiled and gathers the first `GATHERED_LAYERS` layers' mixing."""

    compiled: bool

    def _to_fast(self, compiled: bool = True) -> None:
        self.compiled = compiled
        for i, (layer, method) in enumerate(zip(self.layers, METHODS, strict=True)):
            layer.method = method
            layer.gathered = compiled and i < GATHERED_LAYERS and method == "conv"

    def _to_reference(self) -> None:
        del self.compiled

    def _motion_input(self, x: torch.Tensor) -> torch.Tensor:
        if self.compiled and x.device.type == "cpu":
            return _compiled(motion_input)(x)
        return motion_input(x)

    def _to_matmul_layout(self, h: torch.Tensor) -> torch.Tensor:
        if self.compiled and h.device.type == "cpu":
            return _compiled(_contiguous_matmul_layout)(h)
        return to_matmul_layout(h)

    def graph_features(self, x: torch.Tensor) -> torch.Tensor:
        n = x.shape[0]
        h = self._motion_input(x)  # (N, T, V, C')
        matmul_layout = False  # the "conv" layers come first, then the "matmul" ones
        for layer in self.layers:
            if layer.method == "matmul" and not matmul_layout:
                h, matmul_layout = self._to_matmul_layout(h), True
            h = layer(h)
        if not matmul_layout:
            h = self._to_matmul_layout(h)
        windows = temporal_windows(h, kernel=4, stride=2, padding=1)  # (V, C, 4, T', N)
        t_out = windows.shape[3]
        weight, sigma = weight_and_spectral_norm(self.final)
        # (W / σ) x as (W x) / σ: the division runs over the small output, not the weight
        h = (weight @ windows.view(-1, t_out * n)) / sigma  # (C_final, T'·N)
        h = F.leaky_relu(h + self.final_bias[:, None].to(h.dtype), SLOPE)
        return h.view(-1, t_out, n).sum(dim=1).T  # (N, C_final)
