"""The generators shipped in resources/: size, metadata, and samples a recogniser reads."""

import json

import numpy as np
import pytest
import torch

from core import recognition
from core.data.synthetic import actions_for
from core.evaluation import generate_samples
from core.recognition import load_recognizer
from core.sampling import DEFAULT_MODELS, MotionSampler, available_default_persons

SHIPPED = available_default_persons()
# generated accuracy measured with `python main.py evaluate` (docs/evaluation.md), with a
# margin for 10 instead of 100 samples per class
ACCURACY_FLOOR = {1: 0.4, 2: 0.35, 3: 0.9, 5: 0.7}


def test_default_models_for_one_and_two_persons_ship():
    assert {1, 2} <= set(SHIPPED)


@pytest.mark.parametrize("persons", SHIPPED)
def test_default_model_files_and_metadata(persons):
    path = DEFAULT_MODELS[persons]
    assert path.stat().st_size <= 20 * 2**20
    info = json.loads(path.with_suffix(".json").read_text())
    assert info["persons"] == persons and info["iteration"] > 0
    assert tuple(info["class_names"]) == actions_for(persons)


@pytest.mark.parametrize("persons", SHIPPED)
def test_default_model_samples_have_the_skeletons_bones_and_the_requested_action(persons):
    sampler = MotionSampler.load_default(persons)
    motion = sampler.sample(sampler.class_names[-1], seed=3)
    joints = motion.joints  # (P, T, J, 3)
    assert joints.shape[:2] == (persons, 60) and np.isfinite(joints).all()
    bones = np.array(motion_bones(motion))
    assert np.abs(bones - bones[:, :1]).max() < 1e-4  # constant bone lengths over time
    if not recognition.default_recognizer_path(persons).is_file():
        pytest.skip(f"no shipped {persons}P recogniser")
    recognizer = load_recognizer(recognition.default_recognizer_path(persons))
    with torch.inference_mode():
        samples, labels, _ = generate_samples(sampler, per_class=10, seed=7)
    predicted = recognizer.predict(samples)
    accuracy = np.mean([(predicted[labels == c] == c).mean() for c in np.unique(labels)])
    assert accuracy >= ACCURACY_FLOOR[persons], accuracy


def motion_bones(motion):
    """``(P·bones, T)`` bone lengths from the motion's joints and parents."""
    joints, parents = motion.joints, motion.skeleton.parents
    return [
        np.linalg.norm(joints[p, :, j] - joints[p, :, parent], axis=-1)
        for p in range(joints.shape[0])
        for j, parent in enumerate(parents)
        if parent >= 0
    ]
