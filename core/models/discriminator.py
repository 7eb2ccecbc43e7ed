"""Graph discriminator: a coarsening GCN over the skeleton with projection conditioning.

Paper §3.3 and Table 6; layer shapes from the reference-implementation facts. Persons are
concatenated on the channel axis together with a motion-difference copy. Each layer runs a
temporal convolution per (partition, input joint) and mixes joints with the normalised
partition adjacencies, pooling onto a coarser graph where the pyramid says so
(NTU-25: 25 → 11 → 5). The per-joint temporal convolutions are grouped convolutions (one
group per input joint) in the fine layers and one batched matmul over joints in the coarse
ones, whichever is faster on the CPU (``docs/performance.md``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Literal

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from torch.autograd.function import once_differentiable
from torch.nn.utils import parametrize
from torch.nn.utils.parametrizations import spectral_norm

from core.skeleton import adjacency_from_edges, coarsening_pyramid, hop_partitions

FilterNorm = Literal["stack", "per-joint"]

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


def _weight_and_spectral_norm(module: nn.Module) -> tuple[torch.Tensor, torch.Tensor | float]:
    """A 2-D ``weight``'s raw values and the σ its spectral-norm parametrisation divides
    by (1 without one), with the parametrisation's power-iteration step in training mode:
    ``weight / σ`` is exactly what ``module.weight`` returns (a test checks it)."""
    if not parametrize.is_parametrized(module, "weight"):
        return module.weight, 1.0
    norm = module.parametrizations.weight[0]
    weight = module.parametrizations.weight.original
    if norm.training:
        norm._power_method(weight, norm.n_power_iterations)
    u, v = norm._u.clone(), norm._v.clone()
    return weight, torch.vdot(u, torch.mv(weight, v))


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


Method = Literal["conv", "matmul"]


class GraphTemporalConv(nn.Module):
    """Per-joint temporal convolution, mixed (and optionally pooled) over the graph.

    Two computations of the same map, each with its own activation layout:

    - ``"conv"``: a grouped convolution (one group per input joint) on ``(N, T, V, C)``
      (batch, time, joints, channels; PyTorch's channels-last), then one batched product
      with the mixing matrix over the joint axis; in and out ``(N, T, V, C)``.
    - ``"matmul"``: windows and one batched matmul over joints on ``(V, C, T, N)``, then
      one product with the mixing matrix; in and out ``(V, C, T, N)``.

    Both add the bias and apply the leaky ReLU (slope `SLOPE`). On the CPU the grouped
    convolution is faster for the fine layers and slower for the coarsest one
    (``docs/performance.md``); `GraphDiscriminator` picks per layer. With
    ``compiled_mixing`` (CPU, ``"conv"`` only), mixing, bias and activation run as
    `_GatheredMixing`.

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
        method: Method = "matmul",
    ) -> None:
        super().__init__()
        k, v_out, v_in = mixing.shape
        self.kernel, self.stride, self.padding = kernel, stride, (kernel - 1) // 2
        self.n_out, self.partitions, self.method = n_out, k, method
        self.register_buffer("mixing", torch.from_numpy(mixing).float())
        # the mixing's non-zeros as gather tables, for `compiled_mixing` (derived: not saved)
        joint_mixing = self._joint_mixing(torch.float32)
        for name, matrix in (("forward", joint_mixing), ("backward", joint_mixing.t())):
            index, weight = gather_tables(matrix)
            self.register_buffer(f"{name}_index", index, persistent=False)
            self.register_buffer(f"{name}_weight", weight, persistent=False)
        self.compiled_mixing = False
        # one (n_in·kernel → n_out) filter per input joint and partition: rows (V_in, K,
        # C_out), columns (C_in, tap), the order of a grouped convolution's weight
        self.filters = _Weight(v_in * k * n_out, n_in * kernel)
        if sn and filter_norm == "per-joint":
            norm = BlockSpectralNorm(self.filters.weight, blocks=v_in)
            parametrize.register_parametrization(self.filters, "weight", norm)
        else:
            self.filters = _maybe_sn(self.filters, sn)
        self.bias = nn.Parameter(torch.zeros(n_out, 1))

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
        # (N, V·C, 1, T) with the canonical channels-last strides (float64 grouped convolutions
        # get wrong weight gradients from other strides of the size-1 axis, torch 2.13)
        image = x.view(n, 1, t, v * c).permute(0, 3, 1, 2)
        y = F.conv2d(image, w, stride=(1, self.stride), padding=(0, self.padding), groups=v)
        t_out = y.shape[-1]
        y = y.permute(0, 2, 3, 1).reshape(n * t_out, v * self.partitions, self.n_out)  # a view
        # bias in the activations' dtype: under bf16 autocast the whole stack stays bf16
        bias = self.bias.view(-1).to(y.dtype)
        if self.compiled_mixing and y.device.type == "cpu":
            tables = (self.forward_index, self.forward_weight)
            tables += (self.backward_index, self.backward_weight)
            out = _GatheredMixing.apply(y, bias, tables, SLOPE)
        else:
            out = _JointMixing.apply(self._joint_mixing(y.dtype), y)  # (N·T', V_out, C_out)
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


class _JointMixing(torch.autograd.Function):
    """``mixing (V_out, J) @ y (B, J, C)`` → ``(B, V_out, C)``, for a constant ``mixing``.

    The backward multiplies by a contiguous transpose: autograd's own backward of the
    broadcast matmul materialises the transposed, expanded matrix and takes a slow path.
    """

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
    """The gradient before the activation, in ≥ float32 (``out > 0`` ⇔ its input > 0),
    and the bias gradient, in ``out``'s dtype."""
    grad = grad.to(torch.promote_types(grad.dtype, torch.float32))
    pre = torch.where(out > 0, grad, grad * slope)
    return pre, pre.sum((0, 1)).to(out.dtype)


def _gathered_mixing_to(y, index, weight, dtype: torch.dtype) -> torch.Tensor:
    return gathered_mixing(y, index, weight).to(dtype)


_compiled_mix_bias_leaky = torch.compile(_mix_bias_leaky, dynamic=False)
# the backward in two passes, the activation's gradient kept: fused into one, the gather
# recomputed it at every non-zero (docs/performance.md)
_compiled_leaky_bias_backward = torch.compile(_leaky_bias_backward, dynamic=False)
_compiled_gathered_mixing_to = torch.compile(_gathered_mixing_to, dynamic=False)


class _GatheredMixing(torch.autograd.Function):
    """``leaky_relu(mixing @ y + bias, slope)`` for ``y (B, J, C)``, ``bias (C,)``, from the
    mixing's `gather_tables` (``tables``: forward index and weight, then those of its
    transpose). Both passes are compiled, one or two fused passes over the activations
    each, computed in float32 for bfloat16 input. The dense path multiplies mostly
    zeros and gives the bias and the activation passes of their own
    (``docs/performance.md``)."""

    @staticmethod
    def forward(ctx, y: torch.Tensor, bias: torch.Tensor, tables, slope: float) -> torch.Tensor:
        out = _compiled_mix_bias_leaky(y, tables[0], tables[1], bias, slope)
        ctx.save_for_backward(out)
        ctx.tables, ctx.slope = tables, slope
        return out

    @staticmethod
    @once_differentiable  # no second derivatives (the gradient penalty keeps the dense path)
    def backward(ctx, grad: torch.Tensor):
        (out,) = ctx.saved_tensors
        index_t, weight_t = ctx.tables[2], ctx.tables[3]
        pre, grad_bias = _compiled_leaky_bias_backward(grad.contiguous(), out, ctx.slope)
        grad_y = _compiled_gathered_mixing_to(pre, index_t, weight_t, out.dtype)
        return grad_y, grad_bias, None, None


def temporal_windows(x: torch.Tensor, kernel: int, stride: int, padding: int) -> torch.Tensor:
    """Sliding windows along axis 2 of ``(V, C, T, N)`` → ``(V, C, kernel, T', N)``,
    zero-padded by ``padding`` at both ends of time; contiguous, in the order the matmuls
    want. Time is not the last axis, so every slice below copies whole rows of ``N``."""
    return _TemporalWindows.apply(x, kernel, stride, padding)


class _TemporalWindows(torch.autograd.Function):
    """Strided time slices stacked on a new axis 2.

    The backward adds each tap's gradient into one zero buffer; autograd's own backward
    of slice + stack allocates a full-size zero tensor per tap and sums them.
    """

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


def motion_input(x: torch.Tensor) -> torch.Tensor:
    """``(N, P, T, V, C)`` → ``(N, T, V, P·2C)``: each person's pose and its change since the
    previous frame (zero at the first), persons concatenated on channels."""
    n, p, t, v, c = x.shape
    diff = torch.cat([torch.zeros_like(x[:, :, :1]), x[:, :, 1:] - x[:, :, :-1]], dim=2)
    h = torch.cat([x, diff], dim=-1)  # (N, P, T, V, 2C)
    return h.permute(0, 2, 3, 1, 4).reshape(n, t, v, p * 2 * c)


def to_matmul_layout(h: torch.Tensor) -> torch.Tensor:
    """``(N, T, V, C)`` → ``(V, C, T, N)``, a view (the windows copy it)."""
    return h.permute(2, 3, 1, 0)


# compiled, each is one tiled pass instead of eager's strided copies (docs/performance.md)
_COMPILED_LAYOUTS = {
    motion_input: torch.compile(motion_input, dynamic=False),
    to_matmul_layout: torch.compile(lambda h: to_matmul_layout(h).contiguous(), dynamic=False),
}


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
        # layers 1-3 as grouped convolutions on (N, T, V, C), layer 4 and the final one as
        # matmuls on (V, C, T, N): the faster computation for each on the CPU
        self.layers = nn.ModuleList(
            [
                GraphTemporalConv(n_in, w[0], part_fine, 5, 1, sn, fn, "conv"),
                GraphTemporalConv(w[0], w[1], fine.pooling @ part_fine, 4, 2, sn, fn, "conv"),
                GraphTemporalConv(w[1], w[2], mid.pooling @ part_mid, 4, 2, sn, fn, "conv"),
                GraphTemporalConv(w[2], w[3], part_coarse, 4, 2, sn, fn, "matmul"),
            ]
        )
        self.coarse_vertices = part_coarse.shape[-1]
        # a plain convolution spanning all coarse vertices, temporal kernel 4, stride 2,
        # computed as a matmul over (vertex, channel, tap) windows
        self.final = _maybe_sn(_Weight(w[4], self.coarse_vertices * w[3] * 4), sn)
        self.final_bias = nn.Parameter(torch.zeros(w[4]))
        self.score = _maybe_sn(nn.Linear(w[4], 1), sn)
        self.class_embedding = _maybe_sn(nn.Embedding(cfg.num_classes, w[4]), sn)
        self.compiled_layout = False  # see use_compiled_kernels

    def use_compiled_kernels(self, enabled: bool = True, layers: int = 1) -> None:
        """On the CPU (the trainer's ``compile`` option): the first ``layers`` layers mix
        joints, add the bias and activate in `_GatheredMixing`, and the input and layout
        copies run compiled. The same map, without second derivatives through the mixing.
        One gathered layer measured fastest (``docs/performance.md``)."""
        self.compiled_layout = enabled
        for i, layer in enumerate(self.layers):
            layer.compiled_mixing = enabled and i < layers and layer.method == "conv"

    def _layout(self, fn, x: torch.Tensor) -> torch.Tensor:
        compiled = self.compiled_layout and x.device.type == "cpu"
        return _COMPILED_LAYOUTS[fn](x) if compiled else fn(x)

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """``(N, P, T, V, C)`` → pooled ``(N, widths[-1])`` features."""
        n = x.shape[0]
        h = self._layout(motion_input, x)  # (N, T, V, C')
        matmul_layout = False  # the "conv" layers come first, then the "matmul" ones
        for layer in self.layers:
            if layer.method == "matmul" and not matmul_layout:
                h, matmul_layout = self._layout(to_matmul_layout, h), True
            h = layer(h)
        if not matmul_layout:
            h = self._layout(to_matmul_layout, h)
        windows = temporal_windows(h, kernel=4, stride=2, padding=1)  # (V, C, 4, T', N)
        t_out = windows.shape[3]
        weight, sigma = _weight_and_spectral_norm(self.final)
        # (W / σ) x as (W x) / σ: the division runs over the small output, not the weight
        h = (weight @ windows.view(-1, t_out * n)) / sigma  # (C_final, T'·N)
        h = F.leaky_relu(h + self.final_bias[:, None].to(h.dtype), SLOPE)
        return h.view(-1, t_out, n).sum(dim=1).T  # (N, C_final)

    def forward(self, x: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
        h = self.features(x)
        return self.score(h).squeeze(-1) + (self.class_embedding(labels) * h).sum(-1)
