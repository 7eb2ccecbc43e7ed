"""The synthetic clips' clock and smooth curves: frame rate, ramps, keyframes, low-pass noise."""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d

FPS = 30.0


def _ramp(t: np.ndarray, t0: float, t1: float) -> np.ndarray:
    """Smoothstep from 0 (before t0) to 1 (after t1)."""
    if t1 <= t0:
        return (t >= t0).astype(float)
    u = np.clip((t - t0) / (t1 - t0), 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def _bump(t, t0, t1, t2, t3) -> np.ndarray:
    """0 -> 1 over [t0, t1], 1 until t2, back to 0 over [t2, t3]."""
    return _ramp(t, t0, t1) * (1.0 - _ramp(t, t2, t3))


def _keys(t: np.ndarray, times, values) -> np.ndarray:
    """Smoothstep interpolation through keyframes ``values (K, ...)`` at ``times (K,)``."""
    times = np.asarray(times, float)
    values = np.asarray(values, float)
    if len(times) == 1:
        return np.broadcast_to(values[0], t.shape + values.shape[1:]).copy()
    idx = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
    t0, t1 = times[idx], times[idx + 1]
    u = np.clip((t - t0) / np.maximum(t1 - t0, 1e-9), 0.0, 1.0)
    s = (u * u * (3.0 - 2.0 * u)).reshape(t.shape + (1,) * (values.ndim - 1))
    return values[idx] + (values[idx + 1] - values[idx]) * s


def _fit(start: float, durations, available: float) -> tuple[float, list[float]]:
    """Scale ``durations`` (and pull ``start`` in) so that they end by ``available``."""
    total = float(sum(durations))
    if start + total <= available:
        return start, list(durations)
    start = min(start, 0.1 * available)
    k = max(available - start, 1e-3) / total
    return start, [d * k for d in durations]


def _smooth_noise(rng: np.random.Generator, frames: int, dims: int, std: float) -> np.ndarray:
    """Low-pass filtered Gaussian noise, ``(frames, dims)``, std about ``std``."""
    sigma = 0.25 * FPS
    white = rng.standard_normal((frames, dims))
    smooth = gaussian_filter1d(white, sigma, axis=0, mode="reflect")
    return smooth * std * np.sqrt(2.0 * np.sqrt(np.pi) * sigma)
