"""Evaluation metrics on recogniser features: FID (w / m / aggregated), Accuracy, Diversity,
Multimodality. Pure numpy, float64.

* `frechet_distance`: Fréchet distance between Gaussian fits of two feature sets,
  ``‖μa − μb‖² + tr(Sa + Sb − 2 (Sa^½ Sb Sa^½)^½)``. The matrix square root is taken of
  symmetric positive semi-definite matrices only (eigendecomposition, tiny negative
  eigenvalues from rounding clipped to 0), which is stable where the usual
  ``sqrtm(Sa @ Sb)`` of a non-symmetric product can turn complex. The trace of
  ``(Sa^½ Sb Sa^½)^½`` equals the trace of ``(Sa Sb)^½`` (same eigenvalues).
* With ``n ≤ d`` samples the sample covariance is singular (rank ≤ n − 1). The distance is
  still well defined (covariances are only required to be PSD) and computed exactly, but it
  is a high-variance, upward-biased estimate; `SingularCovarianceWarning` says so unless
  ``warn_singular=False`` (the evaluation then records a note instead). Fewer than 2
  samples, mismatched dimensions or non-finite values raise `MetricError`.
* `accuracy` is the mean of the per-class accuracies (classes present in the labels).
* `fid_per_class` (FID_m) averages the per-class distances; FID_w is `frechet_distance` of
  all samples; FID^a is FID_w of per-person features max-pooled over persons
  (`max_pool_persons`).
* `diversity` (mean distance of 200 random pairs) and `multimodality` (mean distance of 20
  same-class pairs per class) are drawn ``repeats`` times and reported as an `Interval`:
  mean ± 1.96·std/√repeats (sample std, ddof 1).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np


class MetricError(ValueError):
    """Features that a metric cannot be computed from (too few samples, NaN, shapes...)."""


class SingularCovarianceWarning(UserWarning):
    """n ≤ d: the sample covariance is singular; the FID is defined but poorly estimated."""


def _as_features(name: str, x, min_samples: int = 2) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] < 1:
        raise MetricError(f"{name}: expected an (n, d) feature array, got shape {x.shape}")
    if x.shape[0] < min_samples:
        raise MetricError(
            f"{name}: {x.shape[0]} sample(s) of dimension {x.shape[1]}; at least "
            f"{min_samples} are needed"
        )
    if not np.isfinite(x).all():
        raise MetricError(f"{name}: features contain NaN or infinite values")
    return x


def gaussian_fit(features) -> tuple[np.ndarray, np.ndarray]:
    """Mean ``(d,)`` and unbiased covariance ``(d, d)`` (float64) of ``(n, d)`` features."""
    x = _as_features("features", features)
    return x.mean(0), np.cov(x, rowvar=False, ddof=1).reshape(x.shape[1], x.shape[1])


def sqrtm_psd(matrix: np.ndarray) -> np.ndarray:
    """Square root of a symmetric positive semi-definite matrix (negative rounding → 0)."""
    m = np.asarray(matrix, dtype=np.float64)
    w, v = np.linalg.eigh((m + m.T) / 2)
    return (v * np.sqrt(np.clip(w, 0.0, None))) @ v.T


def frechet_distance_from_stats(mu_a, cov_a, mu_b, cov_b) -> float:
    """Fréchet distance between N(mu_a, cov_a) and N(mu_b, cov_b) (PSD covariances)."""
    mu_a, mu_b = np.asarray(mu_a, np.float64), np.asarray(mu_b, np.float64)
    cov_a, cov_b = np.asarray(cov_a, np.float64), np.asarray(cov_b, np.float64)
    if mu_a.shape != mu_b.shape or cov_a.shape != cov_b.shape or cov_a.shape != mu_a.shape * 2:
        raise MetricError(
            f"Gaussian statistics do not match: means {mu_a.shape} / {mu_b.shape}, "
            f"covariances {cov_a.shape} / {cov_b.shape}"
        )
    root_a = sqrtm_psd(cov_a)
    inner = root_a @ cov_b @ root_a
    eig = np.linalg.eigvalsh((inner + inner.T) / 2)
    trace_sqrt = np.sqrt(np.clip(eig, 0.0, None)).sum()
    diff = mu_a - mu_b
    value = diff @ diff + np.trace(cov_a) + np.trace(cov_b) - 2.0 * trace_sqrt
    return float(max(value, 0.0))


def frechet_distance(features_a, features_b, *, warn_singular: bool = True) -> float:
    """FID between two ``(n, d)`` feature sets (n may differ, d must agree), in float64.

    Raises:
        MetricError: fewer than 2 samples in either set, different dimensions, NaN/inf.
    Warns:
        SingularCovarianceWarning: when a set has ``n ≤ d`` (see the module docstring).
    """
    a = _as_features("first feature set", features_a)
    b = _as_features("second feature set", features_b)
    if a.shape[1] != b.shape[1]:
        raise MetricError(
            f"feature dimensions differ: {a.shape[1]} (first, {a.shape[0]} samples) vs "
            f"{b.shape[1]} (second, {b.shape[0]} samples)"
        )
    d = a.shape[1]
    if warn_singular and min(a.shape[0], b.shape[0]) <= d:
        warnings.warn(
            f"{a.shape[0]} and {b.shape[0]} samples of dimension {d}: a covariance is singular "
            "(n ≤ d); the Fréchet distance is defined but has a high variance and bias",
            SingularCovarianceWarning,
            stacklevel=2,
        )
    mu_a, cov_a = gaussian_fit(a)
    mu_b, cov_b = gaussian_fit(b)
    return frechet_distance_from_stats(mu_a, cov_a, mu_b, cov_b)


def _labels(name: str, labels, n: int) -> np.ndarray:
    labels = np.asarray(labels)
    if labels.shape != (n,):
        raise MetricError(f"{name}: {labels.shape} labels for {n} samples")
    return labels.astype(np.int64)


def per_class_accuracy(predictions, labels) -> dict[int, float]:
    """Accuracy within each class present in ``labels``."""
    predictions = np.asarray(predictions).astype(np.int64)
    labels = _labels("accuracy", labels, predictions.shape[0])
    if labels.size == 0:
        raise MetricError("accuracy: no samples")
    return {int(c): float((predictions[labels == c] == c).mean()) for c in np.unique(labels)}


def predicted_counts(predictions, labels, classes: int) -> dict[int, np.ndarray]:
    """For each class present in ``labels``, how many of its samples were predicted as each
    of the ``classes`` classes: ``{class: counts (classes,)}`` (a confusion matrix's rows)."""
    predictions = np.asarray(predictions).astype(np.int64)
    labels = _labels("predicted counts", labels, predictions.shape[0])
    return {
        int(c): np.bincount(predictions[labels == c], minlength=classes)[:classes]
        for c in np.unique(labels)
    }


def accuracy(predictions, labels) -> float:
    """Mean of the per-class accuracies (each class present in ``labels`` weighs the same)."""
    return float(np.mean(list(per_class_accuracy(predictions, labels).values())))


def fid_per_class(
    features_a, labels_a, features_b, labels_b, *, warn_singular: bool = True
) -> tuple[float, dict[int, float]]:
    """FID_m: the Fréchet distance within every class, averaged over classes.

    Every class present in either set must have at least 2 samples in both.

    Returns:
        ``(mean, {class: FID})``.
    """
    a = _as_features("first feature set", features_a)
    b = _as_features("second feature set", features_b)
    la, lb = (
        _labels("first labels", labels_a, a.shape[0]),
        _labels("second labels", labels_b, b.shape[0]),
    )
    per_class = {}
    for c in np.union1d(np.unique(la), np.unique(lb)):
        na, nb = int((la == c).sum()), int((lb == c).sum())
        if na < 2 or nb < 2:
            raise MetricError(
                f"FID_m: class {int(c)} has {na} and {nb} samples; at least 2 are needed in both"
            )
        per_class[int(c)] = frechet_distance(a[la == c], b[lb == c], warn_singular=warn_singular)
    return float(np.mean(list(per_class.values()))), per_class


def max_pool_persons(features) -> np.ndarray:
    """``(n, P, d)`` per-person features → ``(n, d)`` (FID^a's aggregation)."""
    x = np.asarray(features, dtype=np.float64)
    if x.ndim != 3 or x.shape[1] < 1:
        raise MetricError(f"expected (n, persons, d) features, got shape {x.shape}")
    return x.max(axis=1)


@dataclass(frozen=True)
class Interval:
    """``mean ± half_width`` (95 %: 1.96·std/√n over ``n`` repeated draws)."""

    mean: float
    half_width: float
    n: int

    @classmethod
    def from_values(cls, values) -> Interval:
        values = np.asarray(values, dtype=np.float64)
        n = values.size
        std = values.std(ddof=1) if n > 1 else 0.0
        return cls(float(values.mean()), float(1.96 * std / np.sqrt(n)), int(n))

    def to_dict(self) -> dict:
        return {"mean": self.mean, "half_width": self.half_width, "repeats": self.n}

    def __str__(self) -> str:
        return f"{self.mean:.3f} ± {self.half_width:.3f}"


def _distinct_pairs(rng: np.random.Generator, n: int, count: int) -> tuple[np.ndarray, np.ndarray]:
    """``count`` pairs (i, j), i ≠ j, uniform; first members without replacement if n ≥ count."""
    first = rng.choice(n, size=count, replace=count > n)
    second = (first + rng.integers(1, n, size=count)) % n
    return first, second


# the protocol's pair counts (`core.evaluation`, and the in-training scores of `core.validation`)
DIVERSITY_PAIRS = 200
MULTIMODALITY_PAIRS = 20


def diversity(features, pairs: int = DIVERSITY_PAIRS, repeats: int = 20, seed: int = 0) -> Interval:
    """Mean Euclidean distance of ``pairs`` random sample pairs, drawn ``repeats`` times."""
    x = _as_features("diversity", features)
    if pairs < 1 or repeats < 1:
        raise MetricError(f"diversity: pairs ({pairs}) and repeats ({repeats}) must be ≥ 1")
    rng = np.random.default_rng(seed)
    values = []
    for _ in range(repeats):
        i, j = _distinct_pairs(rng, x.shape[0], pairs)
        values.append(np.linalg.norm(x[i] - x[j], axis=1).mean())
    return Interval.from_values(values)


def multimodality(
    features, labels, pairs_per_class: int = MULTIMODALITY_PAIRS, repeats: int = 20, seed: int = 0
) -> Interval:
    """Mean distance of ``pairs_per_class`` same-class pairs in every class, ``repeats`` times.

    Classes with fewer than 2 samples are skipped; at least one class must have 2.
    """
    x = _as_features("multimodality", features)
    labels = _labels("multimodality", labels, x.shape[0])
    if pairs_per_class < 1 or repeats < 1:
        raise MetricError(
            f"multimodality: pairs_per_class ({pairs_per_class}) and repeats ({repeats}) must be ≥ 1"
        )
    groups = [np.flatnonzero(labels == c) for c in np.unique(labels)]
    groups = [g for g in groups if g.size >= 2]
    if not groups:
        raise MetricError("multimodality: no class has 2 samples")
    rng = np.random.default_rng(seed)
    values = []
    for _ in range(repeats):
        distances = []
        for g in groups:
            i, j = _distinct_pairs(rng, g.size, pairs_per_class)
            distances.append(np.linalg.norm(x[g[i]] - x[g[j]], axis=1))
        values.append(np.concatenate(distances).mean())
    return Interval.from_values(values)
