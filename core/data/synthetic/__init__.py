"""Procedural, labelled synthetic motion on the NTU-25 skeleton (the default dataset).

Every clip is built by forward kinematics: a rest skeleton with per-clip bone lengths (a
random total height of about 1.55-1.90 m plus small per-bone variation, mirrored left and
right) is posed by per-joint rotations. Torso joints are driven by Euler angles, arms by
swing rotations towards target directions or by two-bone IK towards a target point (a
partner's hand, chest or back), legs by two-bone IK towards foot targets given relative to
the hip. The root then follows the feet: its height puts the lowest foot contact (toe or
virtual heel) on the ground plane ``y = 0`` (ballistic while airborne) and, where a foot is
planted, its horizontal motion keeps that foot still, so feet do not slide.

Conventions: metres, Y up, ground ``y = 0``; a person's rest pose faces +Z with its left
towards +X. Clips are deterministic given the ``np.random.Generator`` they are drawn from.

Person order in multi-person clips: person 0 is the actor (the pusher, kicker, pointer,
leader), person 1 the partner.

The package: `rig` (body model, two-bone IK, tracks), `timing` (clock, ramps, keyframes),
`primitives` (gait, steps, the per-clip context), the actions in `single`, `pairs` and
`groups`, and here the public API. Helpers shared inside the package keep a leading
underscore: they are not part of the API. Registers the ``synthetic`` data source.
"""

from __future__ import annotations

import numpy as np

from core.data.sources import DataSource, SourceClips, register
from core.data.synthetic import groups, pairs, single
from core.data.synthetic.primitives import _Ctx
from core.data.synthetic.timing import FPS
from core.geometry import axis_rotation, rotate
from core.motion import Motion
from core.skeleton import NTU25

SINGLE_PERSON_ACTIONS: tuple[str, ...] = tuple(single.ACTIONS)
TWO_PERSON_ACTIONS: tuple[str, ...] = tuple(pairs.ACTIONS)
GROUP_ACTIONS: tuple[str, ...] = tuple(groups.ACTIONS)  # valid for 3..5 persons

MIN_GROUP_PERSONS = 3
MAX_GROUP_PERSONS = 5
MIN_FRAMES = 10
CLIPS_PER_ACTION = 64  # the data set's default size per action

_BUILDERS = {**single.ACTIONS, **pairs.ACTIONS, **groups.ACTIONS}

__all__ = [
    "CLIPS_PER_ACTION",
    "FPS",
    "GROUP_ACTIONS",
    "MAX_GROUP_PERSONS",
    "MIN_FRAMES",
    "MIN_GROUP_PERSONS",
    "SINGLE_PERSON_ACTIONS",
    "TWO_PERSON_ACTIONS",
    "actions_for",
    "synthesize",
    "synthetic_clip",
    "synthetic_clips",
]


def actions_for(persons: int) -> tuple[str, ...]:
    """The synthetic action names for a person count (1, 2, or 3-5)."""
    if isinstance(persons, (int, np.integer)) and not isinstance(persons, bool):
        if persons == 1:
            return SINGLE_PERSON_ACTIONS
        if persons == 2:
            return TWO_PERSON_ACTIONS
        if MIN_GROUP_PERSONS <= persons <= MAX_GROUP_PERSONS:
            return GROUP_ACTIONS
    raise ValueError(
        f"synthetic motion supports 1, 2 or {MIN_GROUP_PERSONS}-{MAX_GROUP_PERSONS} persons, "
        f"got {persons!r}"
    )


def _persons_for(action: str) -> str:
    if action in SINGLE_PERSON_ACTIONS:
        return "1 person"
    if action in TWO_PERSON_ACTIONS:
        return "2 persons"
    return f"{MIN_GROUP_PERSONS}-{MAX_GROUP_PERSONS} persons"


def synthesize(
    action: str, persons: int, rng: np.random.Generator, frames: int | None = None
) -> Motion:
    """One synthetic clip of ``action`` with ``persons`` persons.

    Args:
        action: one of ``actions_for(persons)``.
        persons: 1, 2 or 3-5.
        rng: the generator all randomness (style, body, timing) is drawn from.
        frames: clip length; by default drawn per action (50-120 frames at 30 fps).

    Raises:
        ValueError: unknown action, an action that needs another person count, a bad person
            count or fewer than ``MIN_FRAMES`` frames.
    """
    valid = actions_for(persons)
    if action not in valid:
        if action in _BUILDERS:
            raise ValueError(
                f"action {action!r} needs {_persons_for(action)}, not {persons}; actions for "
                f"{persons} person{'s' if persons > 1 else ''}: {', '.join(valid)}"
            )
        raise ValueError(
            f"unknown synthetic action {action!r} for {persons} person"
            f"{'s' if persons > 1 else ''}; valid actions: {', '.join(valid)}"
        )
    builder, (lo, hi) = _BUILDERS[action]
    if frames is None:
        frames = int(rng.integers(lo, hi + 1))
    elif not isinstance(frames, (int, np.integer)) or isinstance(frames, bool):
        raise ValueError(f"frames must be an integer or None, got {frames!r}")
    elif frames < MIN_FRAMES:
        raise ValueError(f"frames must be at least {MIN_FRAMES}, got {frames}")
    ctx = _Ctx(rng, int(frames), persons)
    people = builder(ctx)
    joints = np.stack(people)  # (P, T, J, 3)
    yaw = float(rng.uniform(-np.pi, np.pi))
    start = rng.uniform(-1.0, 1.0, 2)
    joints = rotate(axis_rotation("Y", yaw), joints) + np.array([start[0], 0.0, start[1]])
    style = dict(ctx.style)
    style.update(
        heights_m=ctx.heights,
        yaw_deg=round(float(np.degrees(yaw)), 3),
        start_m=[round(float(start[0]), 4), round(float(start[1]), 4)],
    )
    return Motion(
        joints=joints.astype(np.float32),
        skeleton=NTU25,
        fps=FPS,
        action=action,
        metadata={"style": style},
    )


def synthetic_clips(
    persons: int, clips_per_action: int = 64, seed: int = 0
) -> tuple[list[Motion], np.ndarray, tuple[str, ...]]:
    """All actions for ``persons``: ``(clips, labels (n,) int64, class_names)``.

    Clip ``index`` of class ``label`` is drawn from ``np.random.default_rng((seed, label,
    index))``, so any clip can be regenerated on its own and results do not depend on order.
    """
    names = actions_for(persons)
    if not isinstance(clips_per_action, (int, np.integer)) or clips_per_action < 0:
        raise ValueError(
            f"clips_per_action must be a non-negative integer, got {clips_per_action!r}"
        )
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    clips: list[Motion] = []
    labels: list[int] = []
    for label, name in enumerate(names):
        for index in range(int(clips_per_action)):
            clips.append(_data_set_clip(name, persons, label, index, int(seed)))
            labels.append(label)
    return clips, np.asarray(labels, dtype=np.int64), names


def synthetic_clip(action: str, persons: int, index: int, seed: int = 0) -> Motion:
    """Clip ``index`` of ``action`` in the synthetic data set ``seed`` for ``persons``:
    the very clip `synthetic_clips` (and so training) holds at that place, with ``source``
    and ``index`` in its metadata. Raises ValueError for an action the data set lacks or a
    negative index."""
    names = actions_for(persons)
    if action not in names:
        raise ValueError(
            f"the synthetic data set for {persons} person(s) has no action {action!r}; "
            f"it has: {', '.join(names)}"
        )
    if not isinstance(index, (int, np.integer)) or isinstance(index, bool) or index < 0:
        raise ValueError(f"clip index must be a non-negative integer, got {index!r}")
    motion = _data_set_clip(action, persons, names.index(action), int(index), int(seed))
    motion.metadata.update(source="synthetic", index=int(index))
    return motion


def _data_set_clip(action: str, persons: int, label: int, index: int, seed: int) -> Motion:
    return synthesize(action, persons, np.random.default_rng((seed, label, index)))


def _load(persons: int, seed: int = 0, clips_per_action: int = CLIPS_PER_ACTION) -> SourceClips:
    motions, labels, names = synthetic_clips(persons, clips_per_action, seed)
    return SourceClips(
        name=f"synthetic-{persons}p",
        motions=motions,
        labels=labels,
        class_names=names,
        metadata={"source": "synthetic", "seed": seed, "clips_per_action": clips_per_action},
    )


register(
    DataSource(
        name="synthetic",
        description="procedural NTU-25 motion built by forward kinematics (no files needed)",
        loader=_load,
    )
)
