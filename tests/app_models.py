"""Small model files for the app tests, made once per test session: a baseline trained for 2
iterations on a few synthetic clips (same persons and actions as the default model), and
an untrained tiny recogniser for cheap evaluations."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from core.data.dataset import MotionDataset, synthetic_dataset
from core.models.kinds import get_kind
from core.recognition import RecognitionConfig, train_recognizer
from core.training import Trainer, TrainingConfig

CLIPS_PER_ACTION = 4  # per action, in the tiny training and held-out sets
SMALL = {
    "action2motion": dict(hidden=16, latent=4),
    "actor": dict(width=16, feedforward=32, heads=2, layers=1),
    "csgn": dict(latent_channels=4, widths=(8, 8, 8, 8)),
}
TINY_RECOGNIZER = dict(widths=(16, 32), strides=(1, 2), batch_size=32)

_made: dict[tuple, object] = {}


def tiny_split(persons: int) -> tuple[MotionDataset, MotionDataset]:
    """(training, held-out) synthetic sets of `CLIPS_PER_ACTION` clips per action."""
    key = ("split", persons)
    if key not in _made:
        _made[key] = (
            synthetic_dataset(persons, seed=0, clips_per_action=CLIPS_PER_ACTION),
            synthetic_dataset(persons, seed=1, clips_per_action=CLIPS_PER_ACTION),
        )
    return _made[key]


def baseline_model(factory: pytest.TempPathFactory, kind: str = "actor", persons: int = 2) -> Path:
    """``model.safetensors`` of a ``kind`` model trained for 2 iterations (cached)."""
    key = ("model", kind, persons)
    if key not in _made:
        train, _ = tiny_split(persons)
        out = factory.mktemp(f"{kind}_{persons}p")
        config = TrainingConfig.for_model(
            kind, iterations=2, batch_size=4, checkpoint_every=2, log_every=1, seed=3,
            precision="fp32",
        )  # fmt: skip
        model = get_kind(kind).config_for(train, frames=60, **SMALL[kind])
        with torch.random.fork_rng(devices=[]):
            Trainer(train, out, config, model, (8, 8, 8, 8, 8), model=kind).run()
        _made[key] = out / "model.safetensors"
    return _made[key]


def tiny_recognizer(factory: pytest.TempPathFactory, persons: int = 2) -> Path:
    """An untrained (0 epochs) recogniser of 32-d features on the tiny split (cached)."""
    key = ("recognizer", persons)
    if key not in _made:
        train, held_out = tiny_split(persons)
        path = factory.mktemp(f"recognizer_{persons}p") / "recognizer.safetensors"
        config = RecognitionConfig(epochs=0, bn_recalibration_batches=1, **TINY_RECOGNIZER)
        with torch.random.fork_rng(devices=[]):
            train_recognizer(train, held_out, path, config)
        _made[key] = path
    return _made[key]


def tiny_inputs(factory: pytest.TempPathFactory, persons: int = 2):
    """An `app.panels.results.InputsFactory` over the tiny recogniser and split."""
    from app.panels.results import EvaluationInputs
    from core.recognition import load_recognizer

    recognizer = load_recognizer(tiny_recognizer(factory, persons))
    train, held_out = tiny_split(persons)

    def make_inputs(_sampler, _settings) -> EvaluationInputs:
        return EvaluationInputs(recognizer, held_out, training=train)

    return make_inputs
