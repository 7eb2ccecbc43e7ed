"""Scores a generator during training: Accuracy, FID_w, FID_m (and, for several persons,
FID^a) on a validation split.

A `ValidationScorer` is built once per run: a recogniser that fits the training data, the
recogniser features of every non-overlapping window of a validation split (neither the
training nor the held-out split: for the synthetic data another data seed), and a fixed set
of latents, ``per_class`` per class from fixed seeds. `ValidationScorer.score` then runs the
generator on those latents and compares the features of its output with the validation
statistics, so two scores of a run differ only because the weights did. With a
single-person recogniser it also scores FID^a: per-person features max-pooled over persons,
as `core.evaluation` does, the measure the 3–5-person models are judged by. For several
persons it also logs the closest-pair ratio of `core.person_separation` (generated over
validation windows), which falls towards 0 when persons are drawn on top of each other,
and for any person count the diversity ratio (Diversity of the generated features over that
of the validation windows, `core.metrics.diversity`), which falls when samples collapse
towards a few motions.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import torch

from core.data.cache import read_manifest, resolve_cache_spec
from core.data.dataset import MotionDataset, load_dataset, synthetic_dataset
from core.metrics import (
    DIVERSITY_PAIRS,
    accuracy,
    diversity,
    fid_per_class,
    frechet_distance,
    max_pool_persons,
    per_class_accuracy,
)
from core.person_separation import limb_closest_pair_distances
from core.prior import GaussianProcessPrior
from core.recognition import (
    TrainedRecognizer,
    clip_windows,
    dataset_hash,
    default_recognizer_path,
    load_recognizer,
)

SYNTHETIC_VALIDATION_SEED = 2  # training uses data seed 0, the held-out split seed 1
SYNTHETIC_VALIDATION_CLIPS = 32  # clips per action of the synthetic validation split
VALIDATION_SPLIT = "val"  # the split of a prepared cache that `validation_for` looks for
LATENT_SEED_BASE = 1_000_000_007  # far from the seeds users and `evaluate` draw


class ValidationError(ValueError):
    """The recogniser or the validation split cannot score this run."""


@dataclass(frozen=True)
class ValidationSet:
    """What a run is scored with: the recogniser, the validation split and, for several
    persons, the single-person recogniser of FID^a (None: no FID^a)."""

    recognizer: TrainedRecognizer
    split: MotionDataset
    single_person: TrainedRecognizer | None = None


@dataclass(frozen=True)
class ValidationScores:
    iteration: int
    accuracy: float
    fid_w: float
    fid_m: float
    fid_a: float | None = None
    # several persons: median closest-pair distance, generated over real (near 0: persons
    # drawn on top of each other; `core.person_separation`)
    closest_pair_ratio: float | None = None
    # Diversity of the generated features over the validation windows' (near 0: collapse)
    diversity_ratio: float | None = None
    # the class whose samples the recogniser recognised least often, and that accuracy
    worst_class: str | None = None
    worst_class_accuracy: float | None = None

    def to_dict(self) -> dict:
        row = {
            "iteration": self.iteration,
            "val_accuracy": self.accuracy,
            "val_fid_w": self.fid_w,
            "val_fid_m": self.fid_m,
        }
        if self.fid_a is not None:
            row["val_fid_a"] = self.fid_a
        if self.closest_pair_ratio is not None:
            row["val_closest_pair_ratio"] = self.closest_pair_ratio
        if self.diversity_ratio is not None:
            row["val_diversity_ratio"] = self.diversity_ratio
        if self.worst_class is not None:
            row["val_worst_class"] = self.worst_class
            row["val_worst_class_accuracy"] = self.worst_class_accuracy
        return row


def check_fits(recognizer: TrainedRecognizer, dataset: MotionDataset, what: str) -> None:
    """Refuse a recogniser whose classes, persons or skeleton differ from ``dataset``'s."""
    problems = []
    if tuple(recognizer.class_names) != tuple(dataset.class_names):
        problems.append(f"classes {list(recognizer.class_names)} vs {list(dataset.class_names)}")
    if recognizer.persons != dataset.persons:
        problems.append(f"{recognizer.persons} vs {dataset.persons} person(s)")
    if tuple(recognizer.skeleton.parents) != tuple(dataset.skeleton.parents):
        problems.append(f"skeleton {recognizer.skeleton.name} vs {dataset.skeleton.name}")
    if problems:
        raise ValidationError(
            f"recogniser {recognizer.source or '(in memory)'} does not fit {what} "
            f"{dataset.name!r}: " + "; ".join(problems)
        )


def check_single_person(single: TrainedRecognizer, dataset: MotionDataset) -> None:
    """Refuse an FID^a recogniser that takes several persons or another skeleton."""
    if single.persons != 1 or tuple(single.skeleton.parents) != tuple(dataset.skeleton.parents):
        raise ValidationError(
            f"recogniser {single.source or '(in memory)'} cannot score FID^a of "
            f"{dataset.name!r}: it takes {single.persons} person(s) of skeleton "
            f"{single.skeleton.name}, FID^a needs 1 person of {dataset.skeleton.name}"
        )


def check_disjoint(training: MotionDataset, validation: MotionDataset) -> None:
    """Refuse a validation split that shares a clip with the training split."""
    if dataset_hash(training) == dataset_hash(validation):
        raise ValidationError(f"the validation split {validation.name!r} is the training split")
    seen = {(tuple(c.shape), c.flatten()[:64].numpy().tobytes()) for c in training.clips}
    shared = sum(
        (tuple(c.shape), c.flatten()[:64].numpy().tobytes()) in seen for c in validation.clips
    )
    if shared:
        raise ValidationError(
            f"the validation split {validation.name!r} shares {shared} clip(s) with the "
            f"training split {training.name!r}"
        )


class ValidationScorer:
    """Fixed latents + validation statistics; ``score(generator, iteration)``."""

    def __init__(
        self,
        recognizer: TrainedRecognizer,
        validation: MotionDataset,
        prior: GaussianProcessPrior,
        persons_per_latent: int | None = None,
        per_class: int = 20,
        batch_size: int = 256,
        single_person: TrainedRecognizer | None = None,
    ) -> None:
        """``persons_per_latent``: the person count for unshared latents, None when shared;
        ``single_person``: a one-person recogniser on the same skeleton, for FID^a."""
        check_fits(recognizer, validation, "the validation split")
        if single_person is not None:
            check_single_person(single_person, validation)
        if per_class < 2:
            raise ValidationError(f"per_class must be ≥ 2, got {per_class}")
        self.recognizer, self.batch_size = recognizer, batch_size
        self.class_names = validation.class_names
        classes = validation.num_classes
        self.labels = np.repeat(np.arange(classes), per_class)
        draws = [
            prior.sample(1, torch.Generator().manual_seed(LATENT_SEED_BASE + i), persons_per_latent)
            for i in range(len(self.labels))
        ]
        self.latents = torch.cat(draws)
        windows, labels, _ = clip_windows(validation, prior.frames)
        self.real_labels = labels.numpy()
        missing = [
            validation.class_names[c] for c in range(classes) if (self.real_labels == c).sum() < 2
        ]
        if missing:
            raise ValidationError(
                f"validation split {validation.name!r}: fewer than 2 windows of "
                f"{prior.frames} frames for {', '.join(missing)}"
            )
        self.single_person = single_person
        self._real_windows = windows  # recognised at the first `score` (`real_statistics`)
        # several persons in limbs: the real windows' median closest-pair distance (metres)
        self._body = None
        self.real_closest_pair = None
        if validation.persons >= 2 and validation.representation == "limbs":
            self._body = (validation.bone_lengths, validation.skeleton)
            self.real_closest_pair = float(
                np.median(limb_closest_pair_distances(windows, *self._body))
            )

    @cached_property
    def real_statistics(self) -> tuple[torch.Tensor, torch.Tensor | None]:
        """The validation windows' recogniser features (W, F) and, with a single-person
        recogniser, their max-pooled per-person features (W, F1): computed once, at the
        first `score`, so that a run stopped before its first scoring never pays for them."""
        windows = self._real_windows
        with torch.no_grad():
            features, _ = self.recognizer.features_and_logits(windows, self.batch_size)
            aggregated = None
            if self.single_person is not None:
                per_person = self.single_person.per_person_features(windows, self.batch_size)
                aggregated = max_pool_persons(per_person)
        del self._real_windows  # kept only until they are recognised
        return features, aggregated

    @cached_property
    def real_diversity(self) -> float:
        """Diversity of the validation windows' recogniser features (evaluate's pairs)."""
        return diversity(self.real_statistics[0], DIVERSITY_PAIRS).mean

    @torch.no_grad()
    def score(self, generator: torch.nn.Module, iteration: int) -> ValidationScores:
        """Score ``generator`` (left in the mode it was in) on the fixed latents."""
        was_training = generator.training
        generator.eval()
        try:
            device = next(generator.parameters()).device
            outputs = []
            for start in range(0, len(self.labels), self.batch_size):
                z = self.latents[start : start + self.batch_size].to(device)
                labels = torch.as_tensor(
                    self.labels[start : start + self.batch_size], device=device
                )
                outputs.append(generator(z, labels).float().cpu())
        finally:
            generator.train(was_training)
        generated = torch.cat(outputs)
        real_features, real_aggregated = self.real_statistics
        features, logits = self.recognizer.features_and_logits(generated, self.batch_size)
        fid_m, _ = fid_per_class(
            features, self.labels, real_features, self.real_labels, warn_singular=False
        )
        fid_a = None
        if self.single_person is not None:
            aggregated = max_pool_persons(
                self.single_person.per_person_features(generated, self.batch_size)
            )
            fid_a = frechet_distance(aggregated, real_aggregated, warn_singular=False)
        ratio = None
        if self._body is not None and self.real_closest_pair > 0:
            generated_median = np.median(limb_closest_pair_distances(generated, *self._body))
            ratio = float(generated_median) / self.real_closest_pair
        predictions = logits.argmax(1)
        worst, worst_accuracy = min(
            per_class_accuracy(predictions, self.labels).items(), key=lambda item: item[1]
        )  # the first such class on ties
        diversity_ratio = None
        if self.real_diversity > 0:
            diversity_ratio = diversity(features, DIVERSITY_PAIRS).mean / self.real_diversity
        return ValidationScores(
            iteration=int(iteration),
            accuracy=accuracy(predictions, self.labels),
            fid_w=frechet_distance(features, real_features, warn_singular=False),
            fid_m=fid_m,
            fid_a=fid_a,
            closest_pair_ratio=ratio,
            diversity_ratio=diversity_ratio,
            worst_class=self.class_names[worst],
            worst_class_accuracy=worst_accuracy,
        )


def validation_for(
    data: str,
    training: MotionDataset,
    recognizer: str = "default",
    split: str = "auto",
    single_person: str = "default",
) -> ValidationSet:
    """The recognisers and validation split for a run trained on ``data``.

    ``recognizer``: ``"default"`` (the embedded one for the person count) or a file.
    ``split``: ``"auto"`` (synthetic: data seed `SYNTHETIC_VALIDATION_SEED`; a cache: its
    `VALIDATION_SPLIT` split) or a ``--data``-style spec. ``single_person`` (FID^a, several
    persons only): ``"default"`` (the embedded one-person recogniser where it fits the
    skeleton, else none), ``"none"`` or a file. Raises `ValidationError` saying what is
    missing; the training split itself is refused (`check_disjoint`).
    """
    persons = training.persons
    if recognizer == "default":
        path = default_recognizer_path(persons)
        if not path.is_file():
            raise ValidationError(f"no default recogniser for {persons} person(s) ({path})")
        trained = load_recognizer(path)
    else:
        trained = load_recognizer(recognizer)
    if split != "auto":
        validation = load_dataset(split, persons)
    elif data == "synthetic":
        validation = synthetic_dataset(
            persons, seed=SYNTHETIC_VALIDATION_SEED, clips_per_action=SYNTHETIC_VALIDATION_CLIPS
        )
    else:
        cache = resolve_cache_spec(data)
        if cache is None:
            raise ValidationError(f"{data}: no validation split is known for this data")
        folder = cache[0]
        if VALIDATION_SPLIT not in read_manifest(folder)["splits"]:
            raise ValidationError(
                f"{folder}: the cache has no {VALIDATION_SPLIT!r} split; prepare one or name "
                "a validation split"
            )
        validation = load_dataset(f"{folder}:{VALIDATION_SPLIT}", persons)
    check_fits(trained, training, "the training data")
    check_fits(trained, validation, "the validation split")
    check_disjoint(training, validation)
    return ValidationSet(trained, validation, _single_person_for(training, single_person))


def _single_person_for(training: MotionDataset, spec: str) -> TrainedRecognizer | None:
    if training.persons == 1 or spec == "none":
        return None
    if spec != "default":
        single = load_recognizer(spec)
        check_single_person(single, training)
        return single
    path = default_recognizer_path(1)
    if not path.is_file():
        return None
    single = load_recognizer(path)
    try:
        check_single_person(single, training)
    except ValidationError:  # another skeleton: no FID^a by default
        return None
    return single
