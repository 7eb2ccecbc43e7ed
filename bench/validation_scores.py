"""Scores saved weights on the validation split, as the trainer's in-training scores do.

Each argument is a model file (``model.safetensors`` of a run, of its ``best/`` or of
``resources/``: its sampling weights) or a run's ``training_state.safetensors`` (the raw
generator weights of the state as last saved, described by the ``model.json`` beside it).
Every one is scored by a `core.validation.ValidationScorer` built as `core.training.Trainer`
builds its own (the recognisers and split of `core.validation.validation_for`, the model's
own latent prior), so the figures reproduce the ``val_*`` rows of a run's ``metrics.jsonl``
for the same weights and ``--per-class`` — which is how a shipped checkpoint is chosen among
weight sets that are no longer the run's current ones::

    python -m bench.validation_scores runs/r25_3p_dual/model.safetensors \\
        runs/r25_3p_dual/training_state.safetensors --per-class 128

The last line of stdout is one JSON object: ``{"data", "per_class", "scores": [{"source",
"weights", "iteration", "val_accuracy", "val_fid_w", ...}, ...]}`` (the names of
``metrics.jsonl``).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from bench.common import emit, log, set_threads

TRAINING_STATE_NAME = "training_state.safetensors"


def load_weights(path: Path):
    """``(MotionSampler, "average"|"raw"|"model", iteration)`` for one argument."""
    from core.checkpoint import load_training_state
    from core.sampling import MotionSampler

    if path.name != TRAINING_STATE_NAME:
        sampler = MotionSampler.load(path)
        weights = sampler.info.get("weights", "model")
        return sampler, weights, sampler.info.get("iteration")
    described = MotionSampler.load(path.parent / "model.safetensors")
    state, meta = load_training_state(path)
    return described.with_weights(state["generator"], str(path)), "raw", int(meta["iteration"])


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m bench.validation_scores", description=__doc__.splitlines()[0]
    )
    parser.add_argument("weights", nargs="+", type=Path,
                        help=f"model files or runs' {TRAINING_STATE_NAME}")  # fmt: skip
    parser.add_argument("--data", default=None,
                        help="the training data spec (default: 'synthetic' for a model "
                             "trained on synthetic data; needed otherwise)")  # fmt: skip
    parser.add_argument("--per-class", type=int, default=128,
                        help="samples per class (the run's --eval-per-class; default 128)")  # fmt: skip
    parser.add_argument("--threads", type=int, default=None)
    return parser.parse_args(argv)


def score_weights(paths: list[Path], validation, per_class: int) -> list[dict]:
    """One row per path: ``{"source", "weights", **ValidationScores.to_dict()}`` on
    ``validation`` (a `core.validation.ValidationSet`)."""
    from core.validation import ValidationScorer

    rows, scorers = [], {}  # one scorer per latent prior: the real windows recognised once
    for path in paths:
        start = time.perf_counter()
        sampler, weights, iteration = load_weights(path)
        noise = sampler.noise()
        prior = json.dumps([sampler.info.get("training", {}).get("prior", "gp"),
                            sampler.info.get(sampler.kind.config_key),
                            sampler.info.get("training", {}).get("single_length_scale")])  # fmt: skip
        if prior not in scorers:
            scorers[prior] = ValidationScorer(
                validation.recognizer, validation.split, noise, None, per_class,
                single_person=validation.single_person,
            )  # fmt: skip
        scorer = scorers[prior]
        scores = scorer.score(sampler.generator, iteration or 0).to_dict()
        rows.append({"source": str(path), "weights": weights, **scores})
        log(f"{path}: {json.dumps(scores)} ({time.perf_counter() - start:.0f} s)")
    return rows


def training_data_of(paths: list[Path], data: str | None) -> tuple[str, int]:
    """``(data spec, persons)`` the weights were trained on; one-line exit otherwise."""
    from core.checkpoint import load_model_files

    described = [p.parent / "model.json" if p.name == TRAINING_STATE_NAME else p for p in paths]
    infos = [load_model_files(p)[1] for p in described]
    persons = {int(info["persons"]) for info in infos}
    datasets = {str(info.get("dataset", "")) for info in infos}
    if len(persons) != 1 or len(datasets) != 1:
        raise SystemExit(
            f"the weights were trained on different data ({', '.join(sorted(datasets))}; "
            f"persons {sorted(persons)}): score them in separate calls"
        )
    if data is None and not datasets.pop().startswith("synthetic"):
        raise SystemExit("--data: name the training data of these weights (not synthetic)")
    return data or "synthetic", persons.pop()


def main(argv: list[str] | None = None) -> None:
    from core.checkpoint import CheckpointError
    from core.data.dataset import load_dataset
    from core.validation import ValidationError, validation_for

    args = parse_args(argv)
    set_threads(args.threads)
    try:
        data, persons = training_data_of(args.weights, args.data)
        validation = validation_for(data, load_dataset(data, persons))
        rows = score_weights(args.weights, validation, args.per_class)
    except (CheckpointError, ValidationError) as exc:
        raise SystemExit(str(exc)) from None
    emit({"data": data, "per_class": args.per_class, "scores": rows})


if __name__ == "__main__":
    main()
