"""Kernel sets for the generator and the discriminator: ``"reference"`` or ``"fast"``.

``"reference"`` is the model files as written: standard PyTorch operations, the paper's
method. ``"fast"`` computes the same maps (up to float rounding; ``tests/test_kernels.py``
compares values and gradients) with the kernels of `generator_kernels` and
`discriminator_kernels`, and runs the training generator through ``torch.compile``.

`use_kernels(model, kernels)` switches a built model in place: the fast classes subclass the
model's own and override ``forward`` only, so parameters, buffers, spectral-norm
parametrisations, optimiser state and ``state_dict`` keys stay exactly as they are. Choose
the kernels before compiling or wrapping a model.

The ablations run on both sets: the graph tokens of ``GeneratorConfig.tokens="graphconv"``
(`core.models.graph_tokens`) have no fast version and keep their standard operations around
the fast Transformer blocks; the pooled discriminators (``DiscriminatorConfig.pooling``) run
the fast graph network on each person and pool as the reference does.
"""

from __future__ import annotations

from typing import Literal, TypeVar

import torch
from torch import nn
from torch.nn.utils import parametrize

from core.models.discriminator import DiscriminatorConfig, GraphDiscriminator, GraphTemporalConv
from core.models.generator import (
    ActFormerGenerator,
    GeneratorConfig,
    SelfAttention,
    TransformerBlock,
)
from core.models.kernels.discriminator_kernels import (
    FastGraphDiscriminator,
    FastGraphTemporalConv,
)
from core.models.kernels.generator_kernels import FastSelfAttention, FastTransformerBlock

Kernels = Literal["reference", "fast"]
KERNELS: tuple[Kernels, ...] = ("reference", "fast")

_FAST: dict[type, type] = {
    SelfAttention: FastSelfAttention,
    TransformerBlock: FastTransformerBlock,
    GraphTemporalConv: FastGraphTemporalConv,
    GraphDiscriminator: FastGraphDiscriminator,
}
_REFERENCE = {fast: reference for reference, fast in _FAST.items()}

M = TypeVar("M", bound=nn.Module)


def check_kernels(kernels: str) -> Kernels:
    if kernels not in KERNELS:
        raise ValueError(f"kernels must be one of {', '.join(KERNELS)}, got {kernels!r}")
    return kernels  # type: ignore[return-value]


def use_kernels(model: M, kernels: str, *, double_backward: bool = False) -> M:
    """Switch ``model`` (a generator, a discriminator or anything holding them) to the
    ``kernels`` set, in place; returns it. ``double_backward``: the discriminator must give
    second derivatives (a gradient penalty), so the fast set keeps its eager kernels."""
    check_kernels(kernels)
    modules = list(model.modules())
    for module in modules:  # back to reference first: `fast` then starts from a clean state
        if type(module) in _REFERENCE:
            module._to_reference()
            module.__class__ = _REFERENCE[type(module)]
    if kernels == "fast":
        for module in modules:
            if type(module) in _FAST:
                module.__class__ = _FAST[type(module)]
        for module in reversed(modules):  # children first: the discriminator sets its layers
            if isinstance(module, FastGraphDiscriminator):
                module._to_fast(compiled=not double_backward)
            elif type(module) in _REFERENCE:
                module._to_fast()
    return model


def kernels_of(model: nn.Module) -> Kernels:
    """The kernel set ``model`` runs on."""
    return "fast" if any(type(m) in _REFERENCE for m in model.modules()) else "reference"


def build_generator(cfg: GeneratorConfig, kernels: str = "reference") -> ActFormerGenerator:
    return use_kernels(ActFormerGenerator(cfg), kernels)


def build_discriminator(
    cfg: DiscriminatorConfig, kernels: str = "reference", *, double_backward: bool = False
) -> GraphDiscriminator:
    return use_kernels(GraphDiscriminator(cfg), kernels, double_backward=double_backward)


def compiled_for_training(module: M) -> M:
    """``module`` as the trainer calls it: through ``torch.compile`` on the fast set."""
    if kernels_of(module) == "fast":
        return torch.compile(module, dynamic=False)
    return module


def prepare_for_sampling(generator: M, kernels: str = "fast") -> M:
    """Inference preparation, in place: eval mode, spectral-norm parametrisations replaced
    by their current normalised weights, then the ``kernels`` set (fast: q/k/v fused once,
    `FastSelfAttention.freeze`). The output is unchanged up to rounding."""
    generator.eval()
    for sub in generator.modules():
        if parametrize.is_parametrized(sub, "weight"):
            parametrize.remove_parametrizations(sub, "weight", leave_parametrized=True)
    use_kernels(generator, kernels)
    for sub in generator.modules():
        if isinstance(sub, FastSelfAttention):
            sub.freeze()
    return generator
