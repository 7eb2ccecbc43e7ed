"""An exponential moving average of a model's weights, for sampling from a GAN generator.

After update ``t`` (counting from 1) every floating-point parameter holds

    θ̄_t = d_t · θ̄_{t−1} + (1 − d_t) · θ_t,    d_t = min(decay, (1 + t) / (warmup + t)),

so the average follows the raw weights closely while they change fast at the start and
settles to ``decay`` later. Buffers (spectral-norm power-iteration vectors, integer
counters) are copied, not averaged; `refresh_spectral_norms` re-estimates the vectors for the
averaged weights before they are used. `power_iteration` switches the spectral norms'
power-iteration step on or off without touching any other module's mode (the trainer's
repeated no-grad passes).
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn.utils import parametrize


class WeightAverage:
    """The averaged copy of ``model``'s state, keyed like ``model.state_dict()``."""

    def __init__(self, model: nn.Module, decay: float = 0.999, warmup: int = 10) -> None:
        if not 0.0 <= decay < 1.0:
            raise ValueError(f"decay must be in [0, 1), got {decay!r}")
        if warmup < 1:
            raise ValueError(f"warmup must be ≥ 1, got {warmup!r}")
        self.decay, self.warmup = float(decay), int(warmup)
        self.updates = 0
        self.averaged = {k: v.detach().clone() for k, v in model.state_dict().items()}
        self._parameters = {k for k, _ in model.named_parameters()}

    def decay_at(self, update: int) -> float:
        """``d_t`` for update ``t`` ≥ 1."""
        return min(self.decay, (1.0 + update) / (self.warmup + update))

    @torch.no_grad()
    def update(self, model: nn.Module) -> None:
        """Fold ``model``'s current weights into the average."""
        self.updates += 1
        d = self.decay_at(self.updates)
        for key, value in model.state_dict().items():
            target = self.averaged[key]
            if key in self._parameters and value.is_floating_point():
                target.lerp_(value.detach().to(target.dtype), 1.0 - d)
            else:
                target.copy_(value)

    def copy_to(self, model: nn.Module) -> nn.Module:
        """Load the averaged weights into ``model`` (same architecture), in place."""
        model.load_state_dict(self.averaged)
        return model

    def state_dict(self) -> dict[str, torch.Tensor]:
        """Tensors only (safetensors-friendly): the averaged state plus the update count."""
        state = {f"averaged.{k}": v for k, v in self.averaged.items()}
        state["updates"] = torch.tensor(self.updates, dtype=torch.int64)
        return state

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        keys = {k.removeprefix("averaged.") for k in state if k.startswith("averaged.")}
        if keys != set(self.averaged):
            missing, extra = set(self.averaged) - keys, keys - set(self.averaged)
            raise ValueError(
                f"weight average does not match the model (missing {sorted(missing)[:3]}, "
                f"unexpected {sorted(extra)[:3]})"
            )
        for key, target in self.averaged.items():
            target.copy_(state[f"averaged.{key}"])
        self.updates = int(state["updates"])


def power_iteration(model: nn.Module, on: bool) -> None:
    """Turn the power-iteration step of every spectral-norm parametrisation in ``model`` on
    or off (its training flag), leaving every other module's mode as it is: batch-norm
    keeps using batch statistics, so a pass with the step off computes what a training-mode
    pass would, on the same normalised weights as the pass before."""
    for module in model.modules():
        if parametrize.is_parametrized(module):
            for parametrizations in module.parametrizations.values():
                parametrizations.train(on)


@torch.no_grad()
def refresh_spectral_norms(model: nn.Module, iterations: int = 20) -> nn.Module:
    """Run ``iterations`` power-iteration steps of every spectral-norm parametrisation on
    the weights ``model`` holds now (each training-mode read of a parametrised weight is
    one step), then return ``model`` in eval mode."""
    model.train()
    for module in model.modules():
        if parametrize.is_parametrized(module, "weight"):
            for _ in range(iterations):
                module.weight  # noqa: B018 - the read runs the power iteration
    return model.eval()
