import warnings

import numpy as np
import pytest
import scipy.linalg

from core.metrics import (
    Interval,
    MetricError,
    SingularCovarianceWarning,
    accuracy,
    diversity,
    fid_per_class,
    frechet_distance,
    frechet_distance_from_stats,
    max_pool_persons,
    multimodality,
    per_class_accuracy,
    predicted_counts,
    sqrtm_psd,
)


def scipy_fid(a: np.ndarray, b: np.ndarray) -> float:
    """The usual formula with scipy's general matrix square root of the product."""
    mu_a, mu_b = a.mean(0), b.mean(0)
    cov_a, cov_b = np.cov(a, rowvar=False), np.cov(b, rowvar=False)
    covmean = scipy.linalg.sqrtm(cov_a @ cov_b)
    covmean = np.real(covmean)
    diff = mu_a - mu_b
    return float(diff @ diff + np.trace(cov_a) + np.trace(cov_b) - 2 * np.trace(covmean))


def test_frechet_distance_matches_scipy_sqrtm_formula():
    rng = np.random.default_rng(0)
    mix_a, mix_b = rng.normal(size=(8, 8)), rng.normal(size=(8, 8))
    a = rng.normal(size=(300, 8)) @ mix_a
    b = rng.normal(size=(200, 8)) @ mix_b + 0.5
    ours = frechet_distance(a, b)
    assert ours == pytest.approx(scipy_fid(a, b), rel=1e-7)
    assert frechet_distance(b, a) == pytest.approx(ours, rel=1e-9)  # symmetric
    assert frechet_distance(a, a) == pytest.approx(0.0, abs=1e-8)


def test_frechet_closed_forms_from_exact_statistics():
    rng = np.random.default_rng(1)
    m = rng.normal(size=(5, 5))
    cov = m @ m.T + np.eye(5)
    mu_a, mu_b = rng.normal(size=5), rng.normal(size=5)
    # equal covariances → squared distance of the means
    assert frechet_distance_from_stats(mu_a, cov, mu_b, cov) == pytest.approx(
        np.sum((mu_a - mu_b) ** 2), rel=1e-9, abs=1e-9
    )
    # diagonal covariances → Σ(σa − σb)² + ‖Δμ‖²
    sa, sb = np.array([1.0, 2.0, 0.5, 3.0, 1.5]), np.array([2.0, 1.0, 0.5, 0.1, 4.0])
    expected = np.sum((sa - sb) ** 2) + np.sum((mu_a - mu_b) ** 2)
    got = frechet_distance_from_stats(mu_a, np.diag(sa**2), mu_b, np.diag(sb**2))
    assert got == pytest.approx(expected, rel=1e-9)


def test_frechet_estimate_from_samples_of_known_gaussians():
    rng = np.random.default_rng(2)
    n, sa, sb = 20000, np.array([1.0, 2.0, 0.5]), np.array([2.0, 1.0, 1.5])
    mu_a, mu_b = np.array([0.0, 1.0, 2.0]), np.array([1.0, 1.0, 0.0])
    a = mu_a + rng.normal(size=(n, 3)) * sa
    b = mu_b + rng.normal(size=(n, 3)) * sb
    expected = np.sum((sa - sb) ** 2) + np.sum((mu_a - mu_b) ** 2)  # 3.25 + 5
    assert frechet_distance(a, b) == pytest.approx(expected, rel=0.02)
    same_cov = mu_b + rng.normal(size=(n, 3)) * sa
    assert frechet_distance(a, same_cov) == pytest.approx(5.0, rel=0.02)


def test_sqrtm_psd_is_a_square_root_and_clips_rounding():
    rng = np.random.default_rng(3)
    m = rng.normal(size=(6, 3))
    psd = m @ m.T  # rank 3: eigenvalues ~0 may come out slightly negative
    root = sqrtm_psd(psd)
    assert np.isfinite(root).all()
    np.testing.assert_allclose(root @ root, psd, atol=1e-10)
    np.testing.assert_allclose(root, root.T, atol=1e-12)


def test_degenerate_features_raise_metric_error_naming_sizes():
    good = np.zeros((10, 4))
    with pytest.raises(MetricError, match="1 sample.*dimension 4.*at least 2"):
        frechet_distance(np.ones((1, 4)), good)
    with pytest.raises(MetricError, match="0 sample"):
        frechet_distance(good, np.ones((0, 4)))
    with pytest.raises(MetricError, match="dimensions differ: 4 .* 3"):
        frechet_distance(good, np.ones((10, 3)))
    with pytest.raises(MetricError, match="NaN"):
        frechet_distance(good, np.full((10, 4), np.nan))
    with pytest.raises(MetricError, match=r"\(n, d\)"):
        frechet_distance(np.ones(10), good)
    assert issubclass(MetricError, ValueError)


def test_singular_covariance_warns_but_is_defined():
    rng = np.random.default_rng(4)
    a, b = rng.normal(size=(5, 8)), rng.normal(size=(6, 8)) + 1.0
    with pytest.warns(SingularCovarianceWarning, match="n ≤ d"):
        value = frechet_distance(a, b)
    assert np.isfinite(value) and value > 0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert frechet_distance(a, b, warn_singular=False) == value
    # constant features: zero covariance, the distance is the mean term alone
    assert frechet_distance(np.zeros((3, 2)), np.ones((3, 2)), warn_singular=False) == (
        pytest.approx(2.0)
    )


def test_accuracy_is_the_mean_of_per_class_accuracies():
    labels = np.array([0, 0, 0, 0, 1, 2, 2])
    preds = np.array([0, 0, 0, 0, 0, 2, 1])
    assert per_class_accuracy(preds, labels) == {0: 1.0, 1: 0.0, 2: 0.5}
    assert accuracy(preds, labels) == pytest.approx(0.5)  # overall would be 5/7
    with pytest.raises(MetricError):
        accuracy(preds, labels[:3])


def test_predicted_counts_are_the_confusion_matrix_rows_of_the_present_classes():
    labels = np.array([0, 0, 0, 0, 1, 2, 2])
    preds = np.array([0, 3, 0, 3, 0, 2, 1])
    counts = predicted_counts(preds, labels, 4)
    assert sorted(counts) == [0, 1, 2]  # class 3 has no samples of its own
    assert counts[0].tolist() == [2, 0, 0, 2] and counts[1].tolist() == [1, 0, 0, 0]
    assert counts[2].tolist() == [0, 1, 1, 0]
    matrix = np.zeros((4, 4), dtype=int)
    np.add.at(matrix, (labels, preds), 1)  # the matrix built another way
    for c, row in counts.items():
        assert row.tolist() == matrix[c].tolist()
        assert row[c] / row.sum() == per_class_accuracy(preds, labels)[c]
    with pytest.raises(MetricError, match="predicted counts: \\(3,\\) labels for 7 samples"):
        predicted_counts(preds, labels[:3], 4)


def test_fid_per_class_on_hand_made_features():
    a = np.array([[0.0], [2.0], [0.0], [2.0]])
    la = np.array([0, 0, 1, 1])
    b = np.array([[1.0], [3.0], [0.0], [2.0]])
    lb = np.array([0, 0, 1, 1])
    mean, per_class = fid_per_class(a, la, b, lb)
    assert per_class == {0: pytest.approx(1.0), 1: pytest.approx(0.0)}
    assert mean == pytest.approx(0.5)
    with pytest.raises(MetricError, match="class 1 has 1 and 2 samples"):
        fid_per_class(a[:3], la[:3], b, lb)


def test_diversity_and_multimodality_on_hand_made_features():
    # two points 5 apart: every pair of distinct samples is 5 apart
    two = np.array([[0.0, 0.0], [3.0, 4.0]])
    d = diversity(two, pairs=200, repeats=20, seed=0)
    assert d.mean == pytest.approx(5.0) and d.half_width == pytest.approx(0.0) and d.n == 20
    # class 0: two samples 1 apart; class 1: two samples 3 apart; class 2: one sample (skipped)
    x = np.array([[0.0], [1.0], [10.0], [13.0], [50.0]])
    labels = np.array([0, 0, 1, 1, 2])
    mm = multimodality(x, labels, pairs_per_class=20, repeats=5, seed=0)
    assert mm.mean == pytest.approx(2.0) and mm.half_width == pytest.approx(0.0)
    with pytest.raises(MetricError, match="no class has 2 samples"):
        multimodality(x[[0, 2, 4]], labels[[0, 2, 4]])


def test_diversity_is_seeded_and_reports_a_95_percent_interval():
    x = np.random.default_rng(5).normal(size=(300, 4))
    first, again = diversity(x, seed=1), diversity(x, seed=1)
    assert first == again
    assert diversity(x, seed=2) != first
    assert first.half_width > 0
    # E‖x − y‖ for standard normals in 4-d: sqrt(2) · E‖N(0, I4)‖ ≈ sqrt(2) · 1.880
    assert first.mean == pytest.approx(np.sqrt(2) * 1.880, rel=0.05)
    interval = Interval.from_values([1.0, 2.0, 3.0, 4.0])
    assert interval.mean == 2.5
    assert interval.half_width == pytest.approx(1.96 * np.std([1, 2, 3, 4], ddof=1) / 2)
    assert interval.to_dict() == {"mean": 2.5, "half_width": interval.half_width, "repeats": 4}


def test_max_pool_persons():
    f = np.array([[[1.0, 5.0], [3.0, 2.0]]])
    np.testing.assert_array_equal(max_pool_persons(f), [[3.0, 5.0]])
    with pytest.raises(MetricError):
        max_pool_persons(np.ones((2, 3)))
