"""The legend of persons: which colour is which person, and the person's role where known.

A scene of 2 to 5 persons gets one (`SkeletonScene` in the window and in videos; the
montage draws the same entries with Pillow). Roles come from the clip's metadata
(``metadata["roles"]``, one name per person) when the data set names them; the synthetic
data set's two-person actions put the actor first and the partner second.
"""

from __future__ import annotations

from collections.abc import Sequence

from core.motion import Motion

LEGEND_MIN_PERSONS = 2
LEGEND_MAX_PERSONS = 5
TWO_PERSON_ROLES = ("actor", "partner")  # core.data.synthetic: person 0 acts, person 1 partners


def person_roles(motion: Motion, persons: int) -> tuple[str | None, ...]:
    """The role of each of the first ``persons`` persons (None where none is known)."""
    roles = motion.metadata.get("roles")
    if isinstance(roles, (list, tuple)) and len(roles) >= persons:
        return tuple(str(r) if r else None for r in roles[:persons])
    from core.data.synthetic import TWO_PERSON_ACTIONS  # torch-backed registry: on first use

    if persons == 2 and motion.action in TWO_PERSON_ACTIONS:
        return TWO_PERSON_ROLES
    return (None,) * persons


def legend_entries(motion: Motion, persons: int, colours: Sequence[str]) -> list[tuple[str, str]]:
    """``(text, "#RRGGBB")`` per person: ``"person 1 · actor"``, ``"person 2 · partner"``, …;
    empty outside 2–5 persons."""
    if not LEGEND_MIN_PERSONS <= persons <= LEGEND_MAX_PERSONS:
        return []
    roles = person_roles(motion, persons)
    return [
        (f"person {p + 1}" + (f" · {roles[p]}" if roles[p] else ""), colours[p % len(colours)])
        for p in range(persons)
    ]
