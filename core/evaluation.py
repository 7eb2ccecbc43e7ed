"""Evaluate a generator with a trained recogniser: Accuracy, FID_w, FID_m, FID^a, Diversity,
Multimodality — for generated samples and for a real-vs-real reference.

Protocol (`evaluate`):

1. ``per_class`` samples of every class are generated in batches; sample ``k`` of class
   ``c`` uses the latent seed ``seed·N + c·per_class + k`` (``N`` = samples in all), so a
   run is reproducible and different ``seed`` values never share latents.
2. The real clips are cut into non-overlapping windows of the generated length
   (`core.recognition.clip_windows`). Per class, whole clips (in a seeded random order) are
   set aside until they hold ``min(per_class, windows // 2)`` windows: these *real
   samples* play the generator's part in the reference row; the remaining windows give the
   *real statistics* that both the generated and the real samples are compared with. The
   two parts are disjoint.
3. Recogniser features (the pooled ST-GCN feature) and predictions of every set; with a
   single-person recogniser also per-person features max-pooled over persons (FID^a).
4. Accuracy = mean per-class accuracy of the recogniser on each set against the intended
   labels (each class also records what its samples were predicted as); FID_w over all
   samples; FID_m per class then averaged; Diversity (200 random pairs) and Multimodality
   (20 same-class pairs per class) as mean ± 95 % interval over ``repeats`` draws.

5. With the training split given: the memorisation check (`core.memorisation`) of up to
   `MEMORISATION_PER_CLASS` generated samples and real reference samples per class, all
   turned into joints with the training split's mean bone lengths.
6. With two or more persons: the closest pair of persons in every generated sample and
   real reference sample (`core.person_separation`), in joints with the real data's mean
   bone lengths: a generator that draws two persons on top of each other scores well on
   the recogniser metrics and shows here.

With fewer samples per class than feature dimensions (the protocol's 100 vs 256) the
per-class covariances are singular; the FID is still defined and computed exactly, and the
result lists this under ``notes``.

A recogniser whose skeleton, class set or person count differs from the generator's is
refused (`EvaluationError`, naming both).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from core.data.cache import file_sha256
from core.data.dataset import MotionDataset
from core.memorisation import memorisation_summary, nearest_training_distances
from core.metrics import (
    DIVERSITY_PAIRS,
    MULTIMODALITY_PAIRS,
    accuracy,
    diversity,
    fid_per_class,
    frechet_distance,
    max_pool_persons,
    multimodality,
    per_class_accuracy,
    predicted_counts,
)
from core.person_separation import limb_closest_pair_distances, separation_summary
from core.recognition import TrainedRecognizer, clip_windows, dataset_hash
from core.representations import limbs_to_joints

MEMORISATION_PER_CLASS = 20  # queries per class and set for the nearest-training-clip check

# ``(stage, done, total)`` after each step of an evaluation: stage "generating" (samples),
# "features" (samples and real windows), "memorisation" (0 or 1 of 1). A callback that
# raises stops the evaluation (the exception propagates).
ProgressCallback = Callable[[str, int, int], None]


class EvaluationError(ValueError):
    """The generator, the recogniser and the real data do not fit together."""


def _describe(skeleton, class_names, persons) -> str:
    return (
        f"skeleton {skeleton.name} ({skeleton.num_joints} joints), {persons} person(s), "
        f"{len(class_names)} classes [{', '.join(class_names)}]"
    )


def _differences(a_skel, a_classes, a_persons, b_skel, b_classes, b_persons) -> list[str]:
    diffs = []
    if a_skel.name != b_skel.name or tuple(a_skel.parents) != tuple(b_skel.parents):
        diffs.append(f"skeleton {a_skel.name} vs {b_skel.name}")
    if tuple(a_classes) != tuple(b_classes):
        diffs.append(f"class set of {len(a_classes)} vs {len(b_classes)} classes (or their order)")
    if a_persons != b_persons:
        diffs.append(f"{a_persons} vs {b_persons} person(s)")
    return diffs


def _refuse_mismatch(subject: str, description: str, skeleton, class_names, persons, sampler):
    """Raise `EvaluationError` when (skeleton, classes, persons) differ from the generator's."""
    diffs = _differences(
        skeleton, class_names, persons, sampler.skeleton, sampler.class_names, sampler.persons
    )
    if diffs:
        raise EvaluationError(
            f"{subject} ({description}) does not match the generator "
            f"{getattr(sampler, 'source', '') or '(in memory)'} "
            f"({_describe(sampler.skeleton, sampler.class_names, sampler.persons)}): "
            + "; ".join(diffs)
        )


def check_compatible(sampler, recognizer: TrainedRecognizer) -> None:
    """Refuse a recogniser that does not fit the generator (skeleton, classes, persons)."""
    _refuse_mismatch(
        f"recogniser {recognizer.source or '(in memory)'}", recognizer.describe(),
        recognizer.skeleton, recognizer.class_names, recognizer.persons, sampler,
    )  # fmt: skip


def _check_real(sampler, real: MotionDataset) -> None:
    _refuse_mismatch(
        f"real data {real.name!r}", _describe(real.skeleton, real.class_names, real.persons),
        real.skeleton, real.class_names, real.persons, sampler,
    )  # fmt: skip


def _check_single(single: TrainedRecognizer, sampler) -> None:
    if single.persons != 1:
        raise EvaluationError(
            f"the aggregated FID needs a single-person recogniser; {single.source or 'the one given'} "
            f"takes {single.persons} persons"
        )
    if single.skeleton.name != sampler.skeleton.name or tuple(single.skeleton.parents) != tuple(
        sampler.skeleton.parents
    ):
        raise EvaluationError(
            f"single-person recogniser {single.source or '(in memory)'} uses skeleton "
            f"{single.skeleton.name}, the generator {sampler.skeleton.name}"
        )


def _bar(total: int, desc: str, progress: bool):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="sample", disable=not progress, dynamic_ncols=True)


@torch.no_grad()
def generate_samples(
    sampler, per_class: int, seed: int = 0, batch_size: int = 256, progress: bool = False,
    on_progress: ProgressCallback | None = None,
) -> tuple[torch.Tensor, np.ndarray, np.ndarray]:  # fmt: skip
    """``per_class`` generator outputs per class in the model representation.

    Returns:
        samples ``(n, P, T, V, C)`` float32, labels ``(n,)``, latent seeds ``(n,)``.
    """
    classes = len(sampler.class_names)
    total = classes * per_class
    labels = np.repeat(np.arange(classes), per_class)
    seeds = seed * total + np.arange(total)
    outputs = []
    with _bar(total, "generating", progress) as bar:
        for start in range(0, total, batch_size):
            lab = torch.as_tensor(labels[start : start + batch_size], dtype=torch.int64)
            z = sampler.latents([int(s) for s in seeds[start : start + batch_size]])
            outputs.append(sampler.generator(z, lab).detach().float().cpu())
            bar.update(lab.shape[0])
            if on_progress is not None:
                on_progress("generating", min(start + batch_size, total), total)
    return torch.cat(outputs), labels, seeds


def split_real(labels: np.ndarray, owners: np.ndarray, per_class: int, seed: int = 0):
    """Disjoint (statistics, samples) window indices, split by whole clips within each class.

    The samples part of class ``c`` gets clips until it holds ``min(per_class, n_c // 2)``
    windows; the statistics part keeps the rest.
    """
    rng = np.random.default_rng(seed)
    stats, samples = [], []
    for c in np.unique(labels):
        in_class = np.flatnonzero(labels == c)
        clips = rng.permutation(np.unique(owners[in_class]))
        target = min(per_class, in_class.size // 2)
        taken = 0
        chosen = []
        for clip in clips:
            if taken >= target:
                break
            chosen.append(clip)
            taken += int((owners[in_class] == clip).sum())
        is_sample = np.isin(owners[in_class], chosen)
        samples.append(in_class[is_sample])
        stats.append(in_class[~is_sample])
    return np.concatenate(stats), np.concatenate(samples)


def _set_metrics(
    features, predictions, labels, stats_features, stats_labels, class_names, repeats, seed,
    aggregated=None, stats_aggregated=None,
) -> dict:  # fmt: skip
    fid_m, fid_classes = fid_per_class(
        features, labels, stats_features, stats_labels, warn_singular=False
    )
    acc_classes = per_class_accuracy(predictions, labels)
    counts = predicted_counts(predictions, labels, len(class_names))
    result = {
        "samples": int(features.shape[0]),
        "accuracy": accuracy(predictions, labels),
        "fid_w": frechet_distance(features, stats_features, warn_singular=False),
        "fid_m": fid_m,
        "fid_a": None,
        "diversity": diversity(features, DIVERSITY_PAIRS, repeats, seed).to_dict(),
        "multimodality": multimodality(
            features, labels, MULTIMODALITY_PAIRS, repeats, seed + 1
        ).to_dict(),
        "per_class": {
            class_names[c]: {
                "accuracy": acc_classes.get(c),
                "fid": fid_classes.get(c),
                "samples": int((labels == c).sum()),
                # what the recogniser took them for (the classes it predicted at least once)
                "predicted": {class_names[k]: int(n) for k, n in enumerate(counts.get(c, ())) if n},
            }
            for c in range(len(class_names))
        },
    }
    if aggregated is not None:
        result["fid_a"] = frechet_distance(aggregated, stats_aggregated, warn_singular=False)
    return result


def _weights_sha256(recognizer) -> str | None:
    """sha256 of the recogniser's weights file (None: none given, or built in memory), so
    that reports made with a recogniser retrained elsewhere can be told apart."""
    source = getattr(recognizer, "source", None)
    if not source or not Path(source).is_file():
        return None
    return file_sha256(source)


def evaluate(
    sampler,
    recognizer: TrainedRecognizer,
    real: MotionDataset,
    per_class: int = 100,
    repeats: int = 20,
    single_person_recognizer: TrainedRecognizer | None = None,
    seed: int = 0,
    batch_size: int = 256,
    progress: bool = False,
    training: MotionDataset | None = None,
    on_progress: ProgressCallback | None = None,
) -> dict:
    """All metrics for ``sampler`` (a `MotionSampler` or any object with ``class_names``,
    ``persons``, ``skeleton``, ``latents(seeds)`` and ``generator(z, labels)`` returning
    ``(n, P, T, V, C)``) against ``real``, plus the real-vs-real reference, plus the
    memorisation check against ``training`` when it is given. JSON-able. ``on_progress``
    hears of each step (`ProgressCallback`)."""
    report = on_progress or (lambda _stage, _done, _total: None)
    if per_class < 2 or repeats < 1:
        raise EvaluationError(f"per_class must be ≥ 2 and repeats ≥ 1 (got {per_class}, {repeats})")
    check_compatible(sampler, recognizer)
    _check_real(sampler, real)
    if single_person_recognizer is not None:
        _check_single(single_person_recognizer, sampler)
    class_names = tuple(sampler.class_names)
    generated, gen_labels, seeds = generate_samples(
        sampler, per_class, seed, batch_size, progress, on_progress
    )
    expected = (recognizer.config.vertices, recognizer.config.channels)
    if generated.dim() != 5 or tuple(generated.shape[3:]) != expected:
        raise EvaluationError(
            f"generator output {tuple(generated.shape)} does not fit the recogniser's "
            f"{expected[0]} vertices × {expected[1]} channels"
        )
    frames = int(generated.shape[2])
    windows, window_labels, owners = clip_windows(real, frames)
    window_labels, owners = window_labels.numpy(), owners.numpy()
    stats_idx, sample_idx = split_real(window_labels, owners, per_class, seed)
    for c, name in enumerate(class_names):
        for part, idx in (("statistics", stats_idx), ("reference samples", sample_idx)):
            count = int((window_labels[idx] == c).sum())
            if count < 2:
                raise EvaluationError(
                    f"real data {real.name!r}: class {name!r} has {count} window(s) of {frames} "
                    f"frames for the real {part}; at least 2 are needed (more clips of this "
                    "class are needed)"
                )

    featured = len(generated) + len(windows)
    with _bar(featured, "features", progress) as bar:
        report("features", 0, featured)
        gen_f, gen_logits = recognizer.features_and_logits(generated, batch_size)
        bar.update(len(generated))
        report("features", len(generated), featured)
        real_f, real_logits = recognizer.features_and_logits(windows, batch_size)
        bar.update(len(windows))
        report("features", featured, featured)
    agg_gen = agg_real = None
    if single_person_recognizer is not None:
        agg_gen = max_pool_persons(single_person_recognizer.per_person_features(generated))
        agg_real = max_pool_persons(single_person_recognizer.per_person_features(windows))

    stats_f, stats_labels = real_f[stats_idx], window_labels[stats_idx]
    gen_metrics = _set_metrics(
        gen_f, gen_logits.argmax(1), gen_labels, stats_f, stats_labels, class_names, repeats, seed,
        agg_gen, None if agg_real is None else agg_real[stats_idx],
    )  # fmt: skip
    real_metrics = _set_metrics(
        real_f[sample_idx], real_logits[sample_idx].argmax(1), window_labels[sample_idx],
        stats_f, stats_labels, class_names, repeats, seed,
        None if agg_real is None else agg_real[sample_idx],
        None if agg_real is None else agg_real[stats_idx],
    )  # fmt: skip

    d = gen_f.shape[1]
    notes = []
    smallest = min(
        int(np.bincount(labels, minlength=len(class_names)).min())
        for labels in (gen_labels, stats_labels, window_labels[sample_idx])
    )
    if smallest <= d:
        notes.append(
            f"per-class FIDs use as few as {smallest} samples of {d}-d features (n ≤ d): the "
            "covariances are singular; the distance is defined but noisy and biased upwards"
        )
    if single_person_recognizer is None:
        notes.append("no single-person recogniser given: FID^a not computed")
    memorisation = None
    if training is not None:
        _check_real(sampler, training)
        if training.representation != "limbs":
            notes.append(f"memorisation check skipped: {training.representation} clips")
        else:
            report("memorisation", 0, 1)
            memorisation = memorisation_check(
                training, generated, gen_labels, windows[sample_idx], window_labels[sample_idx]
            )
            report("memorisation", 1, 1)
    separation = None
    if sampler.persons >= 2:
        if real.representation != "limbs":
            notes.append(f"person separation skipped: {real.representation} clips")
        else:
            separation = separation_check(real, generated, windows[sample_idx])
    return {
        "generator": getattr(sampler, "source", "") or "(in memory)",
        "recognizer": recognizer.source or "(in memory)",
        "recognizer_test_accuracy": recognizer.info.get("test_accuracy"),
        "recognizer_sha256": _weights_sha256(recognizer),
        "single_person_recognizer": (
            None
            if single_person_recognizer is None
            else single_person_recognizer.source or "(in memory)"
        ),  # fmt: skip
        "single_person_recognizer_sha256": _weights_sha256(single_person_recognizer),
        "dataset": real.name,
        "dataset_hash": dataset_hash(real),
        "persons": int(sampler.persons),
        "class_names": list(class_names),
        "per_class": per_class,
        "repeats": repeats,
        "seed": seed,
        "frames": frames,
        "feature_dim": int(d),
        "latent_seeds": [int(seeds[0]), int(seeds[-1])],
        "sizes": {
            "generated": int(len(gen_f)),
            "real_statistics": int(stats_idx.size),
            "real_samples": int(sample_idx.size),
        },
        "generated": gen_metrics,
        "real": real_metrics,
        "memorisation": memorisation,
        "separation": separation,
        "notes": notes,
    }


def separation_check(real: MotionDataset, generated: torch.Tensor, samples: torch.Tensor) -> dict:
    """Closest-pair distances of generated and real ``(n, P, T, V, 3)`` limb windows, in
    joints with ``real``'s mean bone lengths (`core.person_separation.separation_summary`)."""
    body = (real.bone_lengths, real.skeleton)
    return separation_summary(
        limb_closest_pair_distances(generated, *body), limb_closest_pair_distances(samples, *body)
    )


def _first_per_class(labels: np.ndarray, count: int) -> np.ndarray:
    return np.concatenate([np.flatnonzero(labels == c)[:count] for c in np.unique(labels)])


def memorisation_check(
    training: MotionDataset,
    generated: torch.Tensor,
    generated_labels: np.ndarray,
    real: torch.Tensor,
    real_labels: np.ndarray,
    per_class: int = MEMORISATION_PER_CLASS,
) -> dict:
    """Nearest-training-clip distances of generated and real ``(n, P, T, V, 3)`` limb
    windows (`core.memorisation.memorisation_summary`, plus the query counts)."""
    lengths, skeleton = training.bone_lengths, training.skeleton

    def joints(limbs: torch.Tensor) -> np.ndarray:
        return limbs_to_joints(limbs.float(), lengths, skeleton).numpy()

    train_joints = [joints(c) for c in training.clips]
    train_labels = training.labels.numpy()
    distances = {}
    for name, clips, labels in (
        ("generated", generated, generated_labels),
        ("real", real, real_labels),
    ):
        chosen = _first_per_class(np.asarray(labels), per_class)
        queries = joints(clips[torch.as_tensor(chosen)])
        distances[name] = nearest_training_distances(
            list(queries), labels[chosen], train_joints, train_labels, skeleton
        )
    summary = memorisation_summary(distances["generated"], distances["real"])
    summary.update(
        generated_queries=len(distances["generated"]), real_queries=len(distances["real"])
    )
    return summary


def most_taken_for(name: str, entry: dict) -> tuple[str, float] | None:
    """The other class that a class's samples were most often predicted as, and the share
    of its samples (ties: the first class in the report); None when none was, or for
    reports written before ``predicted`` was recorded."""
    predicted = entry.get("predicted")
    samples = entry.get("samples")
    others = [(n, other) for other, n in (predicted or {}).items() if other != name]
    if not others or not samples:
        return None
    count, other = max(others, key=lambda pair: pair[0])
    return other, count / samples


def _fmt(value, digits: int = 3) -> str:
    return "–" if value is None else f"{value:.{digits}f}"


def _interval(d: dict) -> str:
    return f"{d['mean']:.3f} ± {d['half_width']:.3f}"


def report_markdown(result: dict) -> str:
    """The evaluation as Markdown: a summary table, a per-class table, and the notes."""
    lines = [
        f"Evaluation of `{result['generator']}` with recogniser `{result['recognizer']}` on "
        f"{result['dataset']} ({result['persons']} person(s), {result['per_class']} samples per "
        f"class, {result['frames']} frames, seed {result['seed']})",
        "",
        "| | Accuracy (%) ↑ | FID_w ↓ | FID_m ↓ | FID^a ↓ | Diversity → | Multimodality → |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for title, key in (("Real (reference)", "real"), ("Generated", "generated")):
        m = result[key]
        lines.append(
            f"| {title} | {100 * m['accuracy']:.2f} | {_fmt(m['fid_w'])} | {_fmt(m['fid_m'])} | "
            f"{_fmt(m['fid_a'])} | {_interval(m['diversity'])} | {_interval(m['multimodality'])} |"
        )
    lines += [
        "",
        "| class | Acc. real (%) | Acc. generated (%) | FID real | FID generated "
        "| generated most often taken for |",
        "|---|---:|---:|---:|---:|---|",
    ]
    for name in result["class_names"]:
        r, g = result["real"]["per_class"][name], result["generated"]["per_class"][name]
        acc_r = "–" if r["accuracy"] is None else f"{100 * r['accuracy']:.1f}"
        acc_g = "–" if g["accuracy"] is None else f"{100 * g['accuracy']:.1f}"
        taken = most_taken_for(name, g)
        taken_for = "–" if taken is None else f"{taken[0]} ({100 * taken[1]:.0f} %)"
        lines.append(
            f"| {name} | {acc_r} | {acc_g} | {_fmt(r['fid'])} | {_fmt(g['fid'])} | {taken_for} |"
        )
    sizes = result["sizes"]
    lines += [
        "",
        f"Samples: {sizes['generated']} generated, {sizes['real_samples']} real (reference), "
        f"{sizes['real_statistics']} real windows for the statistics.",
    ]
    memo = result.get("memorisation")
    if memo:
        lines += [
            "",
            "Nearest training clip (mean per-joint error, m): generated median "
            f"{memo['generated_median_m']:.3f} (5th percentile {memo['generated_p5_m']:.3f}), "
            f"held-out real median {memo['real_median_m']:.3f} (5th percentile "
            f"{memo['real_p5_m']:.3f}); ratio {_fmt(memo['ratio'], 2)} (near 0: copies).",
        ]
    apart = result.get("separation")
    if apart:
        lines += [
            "",
            "Closest pair of persons (mean per-joint distance, m): generated median "
            f"{apart['generated_median_m']:.3f} (5th percentile {apart['generated_p5_m']:.3f}), "
            f"real median {apart['real_median_m']:.3f} (5th percentile "
            f"{apart['real_p5_m']:.3f}); ratio {_fmt(apart['ratio'], 2)} (near 0: persons "
            "drawn on top of each other).",
        ]
    lines += [f"Note: {n}" for n in result.get("notes", [])]
    return "\n".join(lines) + "\n"
