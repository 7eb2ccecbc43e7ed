"""One sampling path: `SampleRequest` → `MotionSampler.serve` → `Motion` clips.

Validation, the model's own default length-scales, latent interpolation, grids, bit-identical
repeats and the thread count a request runs with. No Qt here.
"""

from __future__ import annotations

import json
import shutil
import threading
from pathlib import Path

import numpy as np
import pytest
import torch

from core.prior import LengthScaleSpectrum
from core.sampling import (
    DEFAULT_MODELS,
    MAX_SEED,
    SMALL_REQUEST_SAMPLES,
    Interpolation,
    MotionSampler,
    SampleRequest,
    SamplingError,
    blend_latents,
    grid_seeds,
    sampling_threads,
)

pytestmark = pytest.mark.usefixtures("one_torch_thread")

SINGLE_LENGTH_SCALE = 4.0


def single_length_scale_model(folder: Path, length_scale: float = SINGLE_LENGTH_SCALE) -> Path:
    """The 2-person default model, saved as if trained with ``--single-length-scale``."""
    path = folder / "single.safetensors"
    shutil.copy(DEFAULT_MODELS[2], path)
    info = json.loads(DEFAULT_MODELS[2].with_suffix(".json").read_text())
    info["training"]["single_length_scale"] = length_scale
    path.with_suffix(".json").write_text(json.dumps(info))
    return path


@pytest.fixture(scope="module")
def sampler() -> MotionSampler:
    return MotionSampler.load_default(2)


@pytest.fixture(scope="module")
def single(tmp_path_factory) -> MotionSampler:
    return MotionSampler.load(single_length_scale_model(tmp_path_factory.mktemp("single")))


# --- the request --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"seeds": (-1,)}, "seed must be between 0 and 2147483647, got -1"),
        ({"seeds": (MAX_SEED + 1,)}, "seed must be between 0"),
        ({"seeds": (1.5,)}, "seed must be an integer"),
        ({"seeds": ()}, "at least one seed"),
        ({"frames": 0}, "frames must be a positive integer"),
        ({"persons": 0}, "persons must be a positive integer"),
        ({"length_scales": -2.0}, "positive number"),
        ({"length_scales": "long"}, "LengthScaleSpectrum, one number or None"),
        ({"length_scales": LengthScaleSpectrum(60.0, 50.0)}, "below the minimum"),
    ],
)
def test_bad_requests_name_the_field(fields, message) -> None:
    with pytest.raises(SamplingError, match=message):
        SampleRequest("hug", **fields)


def test_bad_interpolation_and_grid() -> None:
    with pytest.raises(SamplingError, match="blend must be between 0 and 1, got 1.5"):
        Interpolation(3, 1.5)
    with pytest.raises(SamplingError, match="seed B must be between 0"):
        Interpolation(-3, 0.5)
    assert grid_seeds(5, 3) == (5, 6, 7)
    assert SampleRequest.grid("hug", 5, 3).seeds == (5, 6, 7)
    with pytest.raises(SamplingError, match=r"grid seed \(seed \+ 1\) must be between 0"):
        grid_seeds(MAX_SEED, 2)
    with pytest.raises(SamplingError, match="at least one sample"):
        grid_seeds(0, 0)
    request = SampleRequest("hug", (4, 5), interpolation=Interpolation(10, 0.5))
    assert request.seeds_b == (10, 11)


def test_requests_the_model_cannot_serve(sampler) -> None:
    with pytest.raises(SamplingError, match="unknown action 'juggle'; this model knows: .*hug"):
        sampler.serve(SampleRequest("juggle"))
    with pytest.raises(SamplingError, match="frames must be between 1 and 60, got 61"):
        sampler.serve(SampleRequest("hug", frames=61))
    with pytest.raises(SamplingError, match="generates 2 person"):
        sampler.serve(SampleRequest("hug", persons=1))


# --- what is served -----------------------------------------------------------------------


def test_same_request_same_motion_bit_for_bit(sampler) -> None:
    request = SampleRequest.grid("hug", 7, 2, frames=30)
    a, again = sampler.serve(request), sampler.serve(request)
    for x, y in zip(a, again, strict=True):
        np.testing.assert_array_equal(x.joints, y.joints)
    assert [m.seed for m in a] == [7, 8] and a[0].joints.shape == (2, 30, 25, 3)
    np.testing.assert_array_equal(sampler.sample("hug", 7, frames=30).joints, a[0].joints)
    assert not np.allclose(a[0].joints, a[1].joints)
    # A shorter clip is the start of the whole window.
    whole = sampler.serve(SampleRequest("hug", (7,)))[0]
    np.testing.assert_array_equal(whole.joints[:, :30], a[0].joints)


def test_interpolation_ends_are_the_two_seeds(sampler) -> None:
    (own,), (other,) = (
        sampler.serve(SampleRequest("hug", (3,))),
        sampler.serve(SampleRequest("hug", (9,))),
    )
    ends = [
        sampler.serve(SampleRequest("hug", (3,), interpolation=Interpolation(9, a)))[0]
        for a in (0.0, 0.5, 1.0)
    ]
    np.testing.assert_allclose(ends[0].joints, own.joints, atol=1e-5)
    np.testing.assert_allclose(ends[2].joints, other.joints, atol=1e-5)
    assert not np.allclose(ends[1].joints, own.joints, atol=1e-3)
    assert ends[1].metadata == {"seed_b": 9, "blend": 0.5}


def test_blend_keeps_the_prior_variance() -> None:
    g = torch.Generator().manual_seed(0)
    z_a, z_b = torch.randn(2, 200_000, generator=g)
    for a in (0.0, 0.3, 0.5, 1.0):
        assert abs(float(blend_latents(z_a, z_b, a).std()) - 1.0) < 0.01


def test_default_length_scales_are_the_models_own(sampler, single) -> None:
    channels = sampler.config.latent_channels
    assert sampler.default_length_scales == LengthScaleSpectrum.default(channels)
    assert single.default_length_scales == LengthScaleSpectrum(4.0, 4.0, 1.0)
    np.testing.assert_array_equal(single.prior().length_scales, np.full(channels, 4.0))
    by_default = single.serve(SampleRequest("hug", (2,)))[0]
    as_number = single.serve(SampleRequest("hug", (2,), length_scales=4.0))[0]
    spectrum = single.serve(SampleRequest("hug", (2,), LengthScaleSpectrum.default(channels)))[0]
    np.testing.assert_array_equal(by_default.joints, as_number.joints)
    assert not np.allclose(by_default.joints, spectrum.joints, atol=1e-3)
    # The same weights with the default spectrum: the spectrum is all that differs.
    np.testing.assert_array_equal(
        spectrum.joints, sampler.serve(SampleRequest("hug", (2,)))[0].joints
    )


# --- threads ------------------------------------------------------------------------------


def test_small_requests_run_on_one_thread_and_restore_the_count(sampler) -> None:
    seen: list[int] = []  # torch.get_num_threads() inside each generator forward
    handle = sampler.generator.register_forward_pre_hook(
        lambda *_: seen.append(torch.get_num_threads())
    )
    try:
        with sampling_threads(2):
            sampler.serve(SampleRequest("hug"))
            sampler.serve(SampleRequest.grid("hug", 0, SMALL_REQUEST_SAMPLES))
            assert torch.get_num_threads() == 2  # restored
            sampler.serve(SampleRequest.grid("hug", 0, SMALL_REQUEST_SAMPLES + 1))
            sampler.threads = 2
            sampler.serve(SampleRequest("hug"))
        assert seen == [1, 1, 2, 2]
    finally:
        sampler.threads = None
        handle.remove()


def test_sampling_leaves_a_running_thread_its_count(sampler) -> None:
    """A thread that already runs torch (as the app's training thread does) keeps its count
    while another thread serves a one-thread request (torch's per-thread OpenMP setting)."""
    with sampling_threads(2):
        torch.ones(4).sum()  # this thread has run torch
        inside, release = threading.Event(), threading.Event()

        def hold(*_args) -> None:
            inside.set()
            release.wait(10)

        handle = sampler.generator.register_forward_pre_hook(hold)
        served = []
        worker = threading.Thread(target=lambda: served.append(sampler.serve(SampleRequest("hug"))))
        try:
            worker.start()
            assert inside.wait(10)
            assert torch.get_num_threads() == 2  # unchanged here while the sample runs
        finally:
            release.set()
            worker.join(10)
            handle.remove()
        assert torch.get_num_threads() == 2 and len(served) == 1
