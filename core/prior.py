"""Gaussian-process latent prior: temporally correlated noise with a spectrum of length-scales.

Channel c of a draw is an independent zero-mean GP over ``frames`` steps with the squared
exponential kernel ``K_c[i, j] = exp(-(|i - j| / l_c)^2)``. The default spectrum
``l_c = 100 (c + 1) / channels`` follows the authors' code (reference-implementation facts).
Factors are computed once per length-scale set (float64 eigen-decomposition) and cached, so
changing the app's sliders costs one factorisation, and a draw is one batched matmul.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from dataclasses import dataclass
from typing import Literal

import numpy as np
import torch

PriorKind = Literal["gp", "gaussian"]

DEFAULT_MAX_LENGTH_SCALE = 100.0


@dataclass(frozen=True)
class LengthScaleSpectrum:
    """A linear spectrum of length-scales from ``minimum`` to ``maximum``, times ``multiplier``.

    ``LengthScaleSpectrum.default(120)`` reproduces ``100 (c + 1) / 120``.
    """

    minimum: float
    maximum: float
    multiplier: float = 1.0

    @classmethod
    def default(cls, channels: int) -> LengthScaleSpectrum:
        return cls(DEFAULT_MAX_LENGTH_SCALE / channels, DEFAULT_MAX_LENGTH_SCALE, 1.0)

    def values(self, channels: int) -> np.ndarray:
        for name in ("minimum", "maximum", "multiplier"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"length-scale {name} must be a positive number, got {value}")
        if self.maximum < self.minimum:
            raise ValueError(
                f"length-scale maximum ({self.maximum}) is below the minimum ({self.minimum})"
            )
        return np.linspace(self.minimum, self.maximum, channels) * self.multiplier


def validate_length_scales(length_scales, channels: int) -> np.ndarray:
    """Return ``(channels,)`` float64 length-scales, or raise ValueError saying what is wrong."""
    if isinstance(length_scales, LengthScaleSpectrum):
        return length_scales.values(channels)
    values = np.asarray(length_scales, dtype=np.float64).reshape(-1)
    if values.size == 1:
        values = np.full(channels, values.item())
    if values.size != channels:
        raise ValueError(f"expected 1 or {channels} length-scales, got {values.size}")
    if not np.all(np.isfinite(values)) or np.any(values <= 0):
        raise ValueError(f"length-scales must be positive and finite, got {values.tolist()}")
    return values


def squared_exponential_kernel(frames: int, length_scale: float) -> np.ndarray:
    """``(frames, frames)`` unit-variance kernel ``exp(-(|i - j| / l)^2)``."""
    steps = np.arange(frames, dtype=np.float64)
    return np.exp(-(((steps[:, None] - steps[None, :]) / length_scale) ** 2))


def kernel_factors(frames: int, length_scales: np.ndarray) -> torch.Tensor:
    """``(n, frames, frames)`` float64 matrices F with ``F @ F.T == K(l)``, one per scale.

    Eigen-based, so nearly singular kernels (long length-scales) are fine; one batched
    decomposition for all scales.
    """
    kernels = np.stack([squared_exponential_kernel(frames, float(s)) for s in length_scales])
    eigenvalues, eigenvectors = torch.linalg.eigh(torch.from_numpy(kernels))
    return eigenvectors * eigenvalues.clamp_min(0.0).sqrt()[:, None, :]


_FACTOR_CACHE: OrderedDict[tuple, torch.Tensor] = OrderedDict()
_FACTOR_CACHE_SIZE = 32
_FACTOR_CACHE_LOCK = threading.Lock()  # the app samples from two worker threads


def _cached_factors(frames: int, length_scales: np.ndarray) -> torch.Tensor:
    key = (frames, tuple(np.round(length_scales, 12).tolist()))
    with _FACTOR_CACHE_LOCK:
        factors = _FACTOR_CACHE.get(key)
        if factors is not None:
            _FACTOR_CACHE.move_to_end(key)
            return factors
    unique, index = np.unique(np.asarray(key[1]), return_inverse=True)
    factors = kernel_factors(frames, unique)[torch.from_numpy(index)].float()
    with _FACTOR_CACHE_LOCK:
        _FACTOR_CACHE[key] = factors
        if len(_FACTOR_CACHE) > _FACTOR_CACHE_SIZE:
            _FACTOR_CACHE.popitem(last=False)
    return factors


class GaussianProcessPrior:
    """Latent sequences ``(n, frames, channels)``.

    Args:
        frames: time steps T.
        channels: latent channels C0.
        length_scales: None (default spectrum), a `LengthScaleSpectrum`, one number (the
            single-length-scale ablation) or one value per channel.
        kind: ``"gp"`` or ``"gaussian"`` (plain i.i.d. normal, the no-GP ablation).
    """

    def __init__(
        self,
        frames: int = 60,
        channels: int = 120,
        length_scales=None,
        kind: PriorKind = "gp",
    ) -> None:
        if frames < 1 or channels < 1:
            raise ValueError(f"frames and channels must be positive, got {frames}, {channels}")
        if kind not in ("gp", "gaussian"):
            raise ValueError(f"prior kind must be 'gp' or 'gaussian', got {kind!r}")
        self.frames, self.channels, self.kind = frames, channels, kind
        if length_scales is None:
            length_scales = LengthScaleSpectrum.default(channels)
        self.length_scales = validate_length_scales(length_scales, channels)

    def factors(self) -> torch.Tensor:
        """``(channels, frames, frames)`` float32 factors of each channel's kernel."""
        return _cached_factors(self.frames, self.length_scales)

    def covariance(self, channel: int) -> np.ndarray:
        if self.kind == "gaussian":
            return np.eye(self.frames)
        return squared_exponential_kernel(self.frames, float(self.length_scales[channel]))

    def sample(
        self, n: int, generator: torch.Generator | None = None, persons: int | None = None
    ) -> torch.Tensor:
        """Draw ``(n, frames, channels)`` float32 latents (CPU).

        With ``persons``, draw independently per person: ``(n, persons, frames, channels)``
        (the unshared-latent ablation).
        """
        if persons is not None:
            return self.sample(n * persons, generator).view(n, persons, self.frames, -1)
        white = torch.randn(n, self.channels, self.frames, generator=generator)
        if self.kind == "gaussian":
            return white.transpose(1, 2).contiguous()
        # (C, T, T) @ (n, C, T, 1) -> (n, C, T) -> (n, T, C)
        return torch.einsum("cts,ncs->ntc", self.factors(), white).contiguous()
