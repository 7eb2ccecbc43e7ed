"""bench.motion_stats and bench.actor_latent: the statistics against hand-made motions and models."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import torch

from bench.motion_stats import main, motion_statistics

ROOT = Path(__file__).resolve().parent.parent


def test_statistics_of_a_root_at_constant_speed_and_one_swinging_limb():
    frames = 11
    x = torch.zeros(2, 1, frames, 3, 3)
    x[..., 0, 0] = 0.05 * torch.arange(frames)  # the root walks 5 cm per frame along x
    x[..., 1:, 1] = 1.0  # both limbs point up ...
    angle = torch.linspace(0, math.pi / 2, frames)
    x[:, 0, :, 2, 0], x[:, 0, :, 2, 1] = angle.sin(), angle.cos()  # ... one swings to x
    stats = motion_statistics(x)
    assert stats["root_step_mean"] == pytest.approx(0.05)
    assert stats["root_step_max"] == pytest.approx(0.05) and stats[
        "root_step_p99"
    ] == pytest.approx(0.05)
    swing = torch.stack([angle.sin(), angle.cos(), torch.zeros(frames)], -1)
    expected_std = swing.std(0).sum().item() / 6  # 2 limbs × 3 channels, one limb moving
    assert stats["limb_std_over_time"] == pytest.approx(expected_std, rel=1e-5)
    expected_step = (swing[1:] - swing[:-1]).abs().sum().item() / (2 * (frames - 1) * 3)
    assert stats["limb_step_mean"] == pytest.approx(expected_step, rel=1e-5)


def test_the_default_one_person_model_against_real_windows(capsys):
    main(["--persons", "1", "--samples", "8"])
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert result["persons"] == 1 and result["samples"] == 8
    for side in ("real", "generated"):
        assert 0 < result[side]["root_step_mean"] <= result[side]["root_step_max"]
        assert 0 < result[side]["limb_std_over_time"] < 1


def test_a_person_count_the_model_does_not_have_is_refused():
    model = ROOT / "resources" / "actformer_synthetic_1p.safetensors"
    with pytest.raises(SystemExit, match=r"has 1 person\(s\), --persons is 2"):
        main(["--checkpoint", str(model), "--persons", "2"])


def test_actor_latent_reports_its_accuracies_and_refuses_other_kinds(tmp_path_factory, capsys):
    from app_models import baseline_model

    from bench import actor_latent

    actor = baseline_model(tmp_path_factory, "actor", persons=1)
    actor_latent.main(["--checkpoint", str(actor), "--samples", "20"])
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert result["samples"] == 20 and result["accuracy_real"] > 0.5  # the embedded recogniser
    for key in ("accuracy_reconstructed_from_mu", "accuracy_prior_samples"):
        assert 0.0 <= result[key] <= 1.0
    assert result["posterior_sigma"] > 0
    with pytest.raises(SystemExit, match="an ACTOR model is needed, this is 'actformer'"):
        actor_latent.main(
            ["--checkpoint", str(ROOT / "resources/actformer_synthetic_1p.safetensors")]
        )
