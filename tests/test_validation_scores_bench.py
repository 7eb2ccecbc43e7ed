"""bench.validation_scores: saved weights scored again reproduce the run's own scores."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest
from toy_data import SMALL_D_WIDTHS, small_generator_config

from bench.validation_scores import main, score_weights, training_data_of
from core.data.dataset import synthetic_dataset
from core.training import TRAINING_STATE, Trainer, TrainingConfig
from core.validation import validation_for

pytestmark = pytest.mark.usefixtures("one_torch_thread")

SCORES = ("accuracy", "fid_w", "fid_m", "diversity_ratio", "worst_class_accuracy")


@pytest.fixture(scope="module")
def scored_run(tmp_path_factory):
    """Two iterations on a little of the synthetic 1P data, averaged and raw weights scored."""
    out = tmp_path_factory.mktemp("run")
    training = synthetic_dataset(1, seed=0, clips_per_action=2)
    validation = replace(validation_for("synthetic", training),
                         split=synthetic_dataset(1, seed=2, clips_per_action=3))  # fmt: skip
    config = TrainingConfig(iterations=2, batch_size=8, checkpoint_every=2, log_every=1, seed=3,
                            precision="fp32", ema_decay=0.9, ema_warmup=1, eval_every=2,
                            eval_per_class=3, eval_raw=True)  # fmt: skip
    Trainer(training, out, config, generator_config=small_generator_config(training),
            discriminator_widths=SMALL_D_WIDTHS, validation=validation).run()  # fmt: skip
    rows = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    return out, validation, next(r for r in rows if "val_fid_w" in r)


def test_the_average_and_the_raw_weights_score_as_the_run_scored_them(scored_run):
    out, validation, logged = scored_run
    average, raw = score_weights(
        [out / "model.safetensors", out / TRAINING_STATE], validation, per_class=3
    )
    assert (average["weights"], average["iteration"]) == ("average", 2)
    assert (raw["weights"], raw["iteration"]) == ("raw", 2)
    for name in SCORES:
        assert average[f"val_{name}"] == pytest.approx(logged[f"val_{name}"], rel=1e-5), name
        assert raw[f"val_{name}"] == pytest.approx(logged[f"raw_val_{name}"], rel=1e-5), name
    assert average["val_fid_w"] != pytest.approx(raw["val_fid_w"], rel=1e-5)  # two weight sets
    assert average["val_worst_class"] == logged["val_worst_class"]


def test_the_training_data_is_read_from_the_descriptions(scored_run, tmp_path):
    out, _, _ = scored_run
    assert training_data_of([out / TRAINING_STATE], None) == ("synthetic", 1)
    two = Path("resources/actformer_synthetic_2p.safetensors")
    with pytest.raises(SystemExit, match=r"different data \(synthetic-1p, synthetic-2p; "):
        training_data_of([out / "model.safetensors", two], None)
    with pytest.raises(SystemExit, match="missing.safetensors"):
        main([str(tmp_path / "missing.safetensors")])
