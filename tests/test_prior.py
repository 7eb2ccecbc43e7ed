import numpy as np
import pytest
import torch

from core.prior import (
    GaussianProcessPrior,
    LengthScaleSpectrum,
    kernel_factors,
    squared_exponential_kernel,
)


def test_default_spectrum_matches_formula():
    prior = GaussianProcessPrior(frames=60, channels=120)
    np.testing.assert_allclose(prior.length_scales, 100 * (np.arange(120) + 1) / 120)


def test_sample_shape_and_determinism():
    prior = GaussianProcessPrior(frames=60, channels=120)
    a = prior.sample(4, torch.Generator().manual_seed(3))
    b = prior.sample(4, torch.Generator().manual_seed(3))
    c = prior.sample(4, torch.Generator().manual_seed(4))
    assert a.shape == (4, 60, 120) and a.dtype == torch.float32
    assert torch.equal(a, b) and not torch.equal(a, c)


@pytest.mark.parametrize("channel", [0, 40, 119])
def test_empirical_covariance_matches_kernel(channel):
    n = 20000
    prior = GaussianProcessPrior(frames=30, channels=120)
    z = prior.sample(n, torch.Generator().manual_seed(0)).double().numpy()[:, :, channel]
    empirical = z.T @ z / n
    kernel = squared_exponential_kernel(30, prior.length_scales[channel])
    # each entry's standard error is at most sqrt(2 / n) ≈ 0.01; allow 5 of them
    assert np.abs(empirical - kernel).max() < 5 * np.sqrt(2 / n)
    # and a wrong kernel is detectably different
    other = squared_exponential_kernel(30, prior.length_scales[channel] / 3)
    assert np.abs(empirical - other).max() > 0.1


def test_variants():
    single = GaussianProcessPrior(frames=20, channels=8, length_scales=5.0)
    np.testing.assert_allclose(single.length_scales, 5.0)
    spectrum = GaussianProcessPrior(20, 8, LengthScaleSpectrum(2.0, 16.0, 0.5))
    np.testing.assert_allclose(spectrum.length_scales, np.linspace(2, 16, 8) * 0.5)
    white = GaussianProcessPrior(200, 4, kind="gaussian").sample(
        500, torch.Generator().manual_seed(0)
    )
    lag1 = (white[:, 1:] * white[:, :-1]).mean().item()
    assert abs(lag1) < 0.02  # no temporal correlation
    smooth = GaussianProcessPrior(200, 4, length_scales=20.0).sample(
        500, torch.Generator().manual_seed(0)
    )
    assert (smooth[:, 1:] * smooth[:, :-1]).mean().item() > 0.9


def test_factors_are_cached():
    prior = GaussianProcessPrior(frames=60, channels=120)
    assert prior.factors() is GaussianProcessPrior(frames=60, channels=120).factors()


@pytest.mark.parametrize(
    "scales, message",
    [
        (LengthScaleSpectrum(0.0, 10.0), "minimum must be a positive"),
        (LengthScaleSpectrum(5.0, 1.0), "below the minimum"),
        (LengthScaleSpectrum(1.0, 10.0, float("nan")), "multiplier"),
        ([1.0, 2.0], "expected 1 or 8"),
        ([-1.0] * 8, "positive and finite"),
    ],
)
def test_invalid_length_scales(scales, message):
    with pytest.raises(ValueError, match=message):
        GaussianProcessPrior(frames=10, channels=8, length_scales=scales)


def test_independent_draw_per_person():
    prior = GaussianProcessPrior(frames=10, channels=4)
    per_person = prior.sample(3, torch.Generator().manual_seed(0), persons=2)
    assert per_person.shape == (3, 2, 10, 4)
    assert not torch.equal(per_person[:, 0], per_person[:, 1])
    flat = prior.sample(6, torch.Generator().manual_seed(0))
    assert torch.equal(per_person.reshape(6, 10, 4), flat)


def test_kernel_factors_reproduce_kernels():
    scales = np.array([0.5, 7.0, 100.0])
    factors = kernel_factors(40, scales).numpy()
    for f, s in zip(factors, scales, strict=True):
        np.testing.assert_allclose(f @ f.T, squared_exponential_kernel(40, s), atol=1e-10)


def test_factor_cache_is_safe_under_concurrent_use():
    import threading

    from core.prior import _FACTOR_CACHE_SIZE

    errors: list[BaseException] = []

    def draw(offset: int) -> None:
        try:
            for i in range(3 * _FACTOR_CACHE_SIZE):
                GaussianProcessPrior(
                    8, 2, 1.0 + ((i + offset) % (2 * _FACTOR_CACHE_SIZE))
                ).factors()
        except BaseException as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=draw, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
