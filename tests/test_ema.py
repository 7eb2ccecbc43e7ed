"""The weight average: the update formula, buffers, state round trip, spectral-norm refresh."""

from __future__ import annotations

import pytest
import torch
from torch import nn
from torch.nn.utils.parametrizations import spectral_norm

from core.ema import WeightAverage, refresh_spectral_norms


def _model(seed: int) -> nn.Module:
    torch.manual_seed(seed)
    model = nn.Sequential(nn.Linear(4, 3), nn.BatchNorm1d(3))
    return model


def test_average_follows_the_formula_with_warm_up():
    model = _model(0)
    average = WeightAverage(model, decay=0.9, warmup=4)
    expected = model[0].weight.detach().clone()
    for t in range(1, 8):
        with torch.no_grad():
            model[0].weight.add_(float(t))
            model[1].num_batches_tracked.fill_(t)
        average.update(model)
        d = min(0.9, (1 + t) / (4 + t))
        expected = d * expected + (1 - d) * model[0].weight.detach()
        torch.testing.assert_close(average.averaged["0.weight"], expected)
        # buffers are copied, not averaged
        assert int(average.averaged["1.num_batches_tracked"]) == t
    assert average.decay_at(1) == pytest.approx(2 / 5)
    assert average.decay_at(1000) == 0.9


def test_state_round_trip_continues_bit_exactly():
    model, twin = _model(0), _model(0)
    a = WeightAverage(model, decay=0.99)
    for _ in range(3):
        with torch.no_grad():
            model[0].weight.mul_(1.1)
        a.update(model)
    b = WeightAverage(twin, decay=0.99)
    b.load_state_dict({k: v.clone() for k, v in a.state_dict().items()})
    assert b.updates == 3
    with torch.no_grad():
        model[0].weight.mul_(0.5)
    a.update(model)
    b.update(model)
    for key in a.averaged:
        assert torch.equal(a.averaged[key], b.averaged[key])
    copy = a.copy_to(_model(5))
    assert torch.equal(copy[0].weight, a.averaged["0.weight"])


def test_mismatched_state_and_bad_settings_are_refused():
    average = WeightAverage(_model(0))
    with pytest.raises(ValueError, match="does not match the model"):
        average.load_state_dict({"averaged.other": torch.zeros(1), "updates": torch.tensor(0)})
    with pytest.raises(ValueError, match="decay"):
        WeightAverage(_model(0), decay=1.0)
    with pytest.raises(ValueError, match="warmup"):
        WeightAverage(_model(0), warmup=0)


def test_refresh_spectral_norms_estimates_the_norm_of_the_weights_held():
    torch.manual_seed(0)
    layer = spectral_norm(nn.Linear(6, 5))
    with torch.no_grad():  # new raw weights, as after loading an average
        layer.parametrizations.weight.original.copy_(torch.randn(5, 6) * 3)
    refresh_spectral_norms(layer, iterations=50)
    assert not layer.training
    sigma = torch.linalg.matrix_norm(layer.weight.detach(), ord=2)
    assert float(sigma) == pytest.approx(1.0, abs=1e-4)
