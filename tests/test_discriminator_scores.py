"""bench.discriminator_scores: a run's discriminator, per network, on real and generated windows."""

from __future__ import annotations

import json

import pytest
import torch
from toy_data import SMALL_D_WIDTHS, small_generator_config

from bench.common import real_windows
from bench.discriminator_scores import load_run, main
from core.data.dataset import load_dataset
from core.models.kinds import get_kind
from core.training import Trainer, TrainingConfig, discriminator_loss

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def two_person_run(tmp_path_factory):
    """One iteration on the synthetic 2P data with a two-view discriminator."""
    out = tmp_path_factory.mktemp("run")
    data = load_dataset("synthetic", 2, seed=0)
    config = TrainingConfig(iterations=1, batch_size=2, checkpoint_every=1, seed=3,
                            discriminator_pooling="concat+max")  # fmt: skip
    cfg = small_generator_config(data, width=50, heads=5)
    trainer = Trainer(data, out, config, generator_config=cfg, discriminator_widths=SMALL_D_WIDTHS)
    trainer.run()
    return out, trainer


def test_the_run_is_loaded_as_trained_and_scored_per_network(two_person_run, capsys):
    out, trainer = two_person_run
    discriminator, generator, info, iteration = load_run(out)
    assert iteration == 1 and info["discriminator"]["pooling"] == "concat+max"
    for loaded, trained in ((discriminator, trainer.discriminator),
                            (generator, trainer.generator)):  # fmt: skip
        for key, value in trained.state_dict().items():
            assert torch.equal(loaded.state_dict()[key], value), key
    main(["--run", str(out), "--samples", "6"])
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert result["iteration"] == 1 and result["samples"] == 6
    networks, total = result["networks"], result["sum"]
    assert list(networks) == ["concatenated", "per-person branch"]
    for side in ("real_mean", "fake_mean"):
        assert total[side] == pytest.approx(sum(n[side] for n in networks.values()), abs=1e-5)
    for stats in (*networks.values(), total):
        assert stats["hinge"] >= 0 and stats["real_std"] >= 0
    assert 0 <= total["inside_margin_real"] <= 1 and 0 <= total["inside_margin_fake"] <= 1
    # the summed hinge is the trainer's own D loss of the same windows, by its own networks
    cfg = trainer.g_config
    real, real_labels = real_windows(2, cfg.frames, 6, data_seed=0, seed=0)
    noise = get_kind("actformer").noise(cfg).sample(6, torch.Generator().manual_seed(0))
    labels = torch.arange(6) % cfg.num_classes
    d, g = trainer.discriminator.eval(), trainer.generator.eval()
    with torch.no_grad():
        loss = discriminator_loss("hinge", d(real, real_labels), d(g(noise, labels), labels))
    assert total["hinge"] == pytest.approx(loss.item(), abs=1e-5)


def test_a_run_of_another_kind_is_refused(tmp_path):
    (tmp_path / "run.json").write_text(json.dumps({"model": "actor", "model_config": {}}))
    with pytest.raises(SystemExit, match="not an ActFormer GAN run"):
        main(["--run", str(tmp_path)])
