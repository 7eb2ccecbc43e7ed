"""In-training scores: fixed latents, a recognisable generator scoring better than noise,
refusals of unusable recognisers and overlapping splits."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from core.data.dataset import synthetic_dataset
from core.prior import GaussianProcessPrior
from core.recognition import clip_windows, default_recognizer_path, load_recognizer
from core.validation import ValidationError, ValidationScorer, check_disjoint

pytestmark = pytest.mark.usefixtures("one_torch_thread")


class WindowsGenerator(nn.Module):
    """'Generates' the real windows of the requested class (or noise), latent → window."""

    def __init__(self, dataset, noise: bool = False) -> None:
        super().__init__()
        windows, labels, _ = clip_windows(dataset)
        self.pool = [windows[labels == c] for c in range(dataset.num_classes)]
        self.noise = noise
        self.scale = nn.Parameter(torch.ones(()))

    def forward(self, z: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
        picks = (z[:, 0, 0].abs() * 1e4).long()
        out = torch.stack(
            [
                self.pool[c][i % len(self.pool[c])]
                for c, i in zip(labels.tolist(), picks.tolist(), strict=True)
            ]
        )
        return torch.randn_like(out) if self.noise else out * self.scale


@pytest.fixture(scope="module")
def scorer_and_data():
    recognizer = load_recognizer(default_recognizer_path(1))
    validation = synthetic_dataset(1, seed=2, clips_per_action=4)
    other = synthetic_dataset(1, seed=1, clips_per_action=3)
    scorer = ValidationScorer(recognizer, validation, GaussianProcessPrior(60, 8), per_class=4)
    return scorer, validation, other


def test_a_recognisable_generator_scores_better_than_noise(scorer_and_data):
    scorer, _, other = scorer_and_data
    good = scorer.score(WindowsGenerator(other), iteration=7)
    bad = scorer.score(WindowsGenerator(other, noise=True), iteration=7)
    assert good.iteration == 7 and good.accuracy > 0.9 and bad.accuracy < 0.5
    assert good.fid_w < bad.fid_w / 5 and good.fid_m < bad.fid_m
    assert scorer.score(WindowsGenerator(other), iteration=7) == good  # fixed latents
    assert set(good.to_dict()) == {
        "iteration", "val_accuracy", "val_fid_w", "val_fid_m", "val_diversity_ratio",
        "val_worst_class", "val_worst_class_accuracy",
    }  # fmt: skip


class OneClassGenerator(nn.Module):
    """Real windows, but those of class 0 whatever the class asked for."""

    def __init__(self, dataset) -> None:
        super().__init__()
        self.inner = WindowsGenerator(dataset)
        self.scale = self.inner.scale

    def forward(self, z: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
        return self.inner(z, torch.zeros_like(labels))


def test_the_worst_class_is_the_one_the_recogniser_misses(scorer_and_data):
    scorer, validation, other = scorer_and_data
    good = scorer.score(WindowsGenerator(other), iteration=1)
    assert good.worst_class in validation.class_names and good.worst_class_accuracy > 0.7
    # every class made as class 0: class 0 recognised, the first other class never
    one = scorer.score(OneClassGenerator(other), iteration=1)
    assert (one.worst_class, one.worst_class_accuracy) == (validation.class_names[1], 0.0)
    assert one.to_dict()["val_worst_class"] == validation.class_names[1]
    assert one.accuracy == pytest.approx(1 / validation.num_classes, abs=0.05)


class OneWindowGenerator(nn.Module):
    """A collapsed generator: the same real window whatever the latent and the class."""

    def __init__(self, dataset) -> None:
        super().__init__()
        windows, _, _ = clip_windows(dataset)
        self.window = windows[0]
        self.scale = nn.Parameter(torch.ones(()))

    def forward(self, z: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
        return self.window.expand(len(z), *self.window.shape) * self.scale


def test_the_diversity_ratio_is_near_one_for_real_clips_and_zero_for_one_motion(
    scorer_and_data,
):
    scorer, validation, other = scorer_and_data
    good = scorer.score(WindowsGenerator(other), iteration=1)
    assert 0.7 < good.diversity_ratio < 1.3
    # independently: the mean distance over all pairs of the validation windows' features
    # (the scorer samples 200 pairs 20 times; the two agree to a few per cent)
    features = torch.as_tensor(scorer.real_statistics[0], dtype=torch.float64)
    distances = torch.cdist(features, features)
    n = len(features)
    assert scorer.real_diversity == pytest.approx(distances.sum().item() / (n * (n - 1)), rel=0.1)
    collapsed = scorer.score(OneWindowGenerator(other), iteration=1)
    assert collapsed.diversity_ratio == pytest.approx(0.0, abs=1e-6)
    assert good.to_dict()["val_diversity_ratio"] == good.diversity_ratio


def test_the_generator_mode_is_restored(scorer_and_data):
    scorer, _, other = scorer_and_data
    generator = WindowsGenerator(other).train()
    scorer.score(generator, 0)
    assert generator.training


def test_unusable_recogniser_and_overlapping_splits_are_refused(scorer_and_data):
    _, validation, other = scorer_and_data
    two_person = load_recognizer(default_recognizer_path(2))
    with pytest.raises(ValidationError, match="does not fit the validation split"):
        ValidationScorer(two_person, validation, GaussianProcessPrior(60, 8))
    with pytest.raises(ValidationError, match="is the training split"):
        check_disjoint(validation, validation)
    subset = type(validation)(**{**validation.__dict__, "clips": validation.clips[:3],
                                "labels": validation.labels[:3], "name": "part"})  # fmt: skip
    with pytest.raises(ValidationError, match="shares 3 clip"):
        check_disjoint(validation, subset)
    check_disjoint(other, validation)  # different data seeds: disjoint


@pytest.fixture(scope="module")
def two_person_scorer():
    """A 2-person scorer with the one-person recogniser's FID^a, and other real 2P clips."""
    validation = synthetic_dataset(2, seed=2, clips_per_action=3)
    other = synthetic_dataset(2, seed=1, clips_per_action=3)
    scorer = ValidationScorer(
        load_recognizer(default_recognizer_path(2)), validation, GaussianProcessPrior(60, 8),
        per_class=4, single_person=load_recognizer(default_recognizer_path(1)),
    )  # fmt: skip
    return scorer, other


class SwappedPersons(nn.Module):
    def __init__(self, inner: nn.Module) -> None:
        super().__init__()
        self.inner = inner

    def forward(self, z: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
        return self.inner(z, labels).flip(1)


class DuplicatedPerson(nn.Module):
    def __init__(self, inner: nn.Module) -> None:
        super().__init__()
        self.inner = inner

    def forward(self, z: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
        out = self.inner(z, labels).clone()
        out[:, 1] = out[:, 0]
        return out


def test_several_persons_are_also_scored_by_fid_a(two_person_scorer, scorer_and_data):
    scorer, other = two_person_scorer
    real = WindowsGenerator(other)
    good = scorer.score(real, iteration=3)
    bad = scorer.score(WindowsGenerator(other, noise=True), iteration=3)
    assert good.fid_a is not None and good.fid_a < bad.fid_a / 5
    assert good.to_dict()["val_fid_a"] == good.fid_a
    # real partners from another split stand about as far apart as the validation ones;
    # a generator that draws the second person on the first has them at 0
    assert 0.5 < good.closest_pair_ratio < 2
    assert good.to_dict()["val_closest_pair_ratio"] == good.closest_pair_ratio
    assert scorer.score(DuplicatedPerson(real), iteration=3).closest_pair_ratio < 1e-6
    # max-pooled over persons: swapping them leaves FID^a as it was; the 2P recogniser,
    # which sees who is who, does change its features
    swapped = scorer.score(SwappedPersons(real), iteration=3)
    assert swapped.fid_a == pytest.approx(good.fid_a, rel=1e-9, abs=1e-9)
    assert swapped.fid_w != good.fid_w
    one_person, _, one_person_other = scorer_and_data
    assert one_person.single_person is None
    one_row = one_person.score(WindowsGenerator(one_person_other), 0).to_dict()
    assert "val_fid_a" not in one_row and "val_closest_pair_ratio" not in one_row


def test_fid_a_needs_a_one_person_recogniser_of_the_skeleton(two_person_scorer):
    validation = synthetic_dataset(2, seed=2, clips_per_action=3)
    two_person = load_recognizer(default_recognizer_path(2))
    with pytest.raises(ValidationError, match=r"cannot score FID\^a .* takes 2 person"):
        ValidationScorer(two_person, validation, GaussianProcessPrior(60, 8),
                         single_person=two_person)  # fmt: skip


def test_the_real_windows_are_recognised_once_and_only_when_first_scored(monkeypatch):
    recognizer = load_recognizer(default_recognizer_path(1))
    validation = synthetic_dataset(1, seed=2, clips_per_action=2)
    calls = []
    original = recognizer.features_and_logits

    def counted(windows, batch_size):
        calls.append(len(windows))
        return original(windows, batch_size)

    monkeypatch.setattr(recognizer, "features_and_logits", counted)
    scorer = ValidationScorer(recognizer, validation, GaussianProcessPrior(60, 8), per_class=2)
    assert calls == []  # building a scorer recognises nothing
    generator = WindowsGenerator(synthetic_dataset(1, seed=1, clips_per_action=2))
    first = scorer.score(generator, iteration=1)
    real_windows = len(clip_windows(validation, 60)[0])
    assert calls == [real_windows, 2 * validation.num_classes]  # real windows, then samples
    second = scorer.score(generator, iteration=1)
    assert calls[2:] == [2 * validation.num_classes]  # the real features are kept
    assert second == first
