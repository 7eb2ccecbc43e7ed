"""Map any BVH rig onto the NTU RGB+D 25-joint (Kinect v2) skeleton by joint-name rules.

Used when a user wants to mix BVH data with NTU-shaped data (``convert --to-ntu25``,
``prepare --dataset bvh --to-ntu25``). Each NTU joint is a fixed linear combination of the
rig's joints (a row of ``NTUMapping.weights``), so mapping is one matrix product per frame.

Names are compared after normalisation: lower case, namespace prefixes such as
``mixamorig:`` / ``Bip01`` / ``joint_`` dropped, and a side (left / right) split off from
``Left``/``Right``/``L``/``R`` prefixes or ``_L``/``.R`` suffixes. The rules (the table in
``docs/datasets.md``, "Mapping a BVH rig onto NTU-25"):

* named joints: the first alias found wins, in the order of ``NAME_RULES`` (for example the
  NTU shoulder is the BVH upper arm, ``UpperArm`` / ``Arm``, not the clavicle ``Shoulder``,
  which is used only when the rig has no upper arm);
* the spine from the structure: ``SpineShoulder`` is the last joint on the path from the hips
  to the neck (the neck's parent), ``SpineMid`` the middle one of that path;
* hands from fingers or End Sites (``<joint>_End``), else extrapolated along the forearm
  (hand 0.3 and tip 0.7 forearm lengths past the wrist, about an adult hand); a missing
  thumb copies the hand.

A rig that lacks one of the joints with no fallback (hips, neck, head, and each side's upper
arm, elbow, wrist, hip, knee, ankle) raises `MappingError` naming the joint and the rig's
joints.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from core.motion import Motion
from core.skeleton import NTU25


class MappingError(ValueError):
    """A rig cannot be mapped onto NTU-25 (a required joint was not found)."""


# NTU joint (side-free, "{side}" filled with Left/Right) → aliases of the normalised,
# side-free BVH names, tried in order.
NAME_RULES: dict[str, tuple[str, ...]] = {
    "SpineBase": ("hips", "hip", "pelvis", "root"),
    "Neck": ("neck", "neck1", "neckbase"),
    "Head": ("head",),
    "Shoulder{side}": ("upperarm", "arm", "humerus", "shoulder"),
    "Elbow{side}": ("lowerarm", "forearm", "elbow"),
    "Wrist{side}": ("hand", "wrist"),
    "Hand{side}": ("fingerbase", "handmiddle1", "middle1", "handindex1", "index1"),
    "HandTip{side}": ("handmiddle3", "middle3", "handindex3", "index3", "handmiddle2"),
    "Thumb{side}": ("thumb", "thumb1", "handthumb1", "thumb2", "handthumb2"),
    "Hip{side}": ("upleg", "upperleg", "thigh", "femur", "hip"),
    "Knee{side}": ("leg", "lowerleg", "knee", "shin", "calf", "tibia"),
    "Ankle{side}": ("foot", "ankle"),
    "Foot{side}": ("toebase", "toes", "toe", "ball"),
}
REQUIRED = (
    "SpineBase", "Neck", "Head",
    *(f"{j}{s}" for s in ("Left", "Right") for j in ("Shoulder", "Elbow", "Wrist", "Hip", "Knee", "Ankle")),
)  # fmt: skip
HAND_FRACTION, TIP_FRACTION = 0.3, 0.7  # past the wrist, in forearm lengths

_PREFIX = re.compile(r"^(mixamorig\d*:|bip\d*[ _]?|character\d*_|joint_|j_|b_|def[-_])", re.I)
_SIDE_AFFIX = (
    (re.compile(r"^(left)(?=[a-z_ .-]|$)", re.I), "Left"),
    (re.compile(r"^(right)(?=[a-z_ .-]|$)", re.I), "Right"),
    (re.compile(r"(left)$", re.I), "Left"),
    (re.compile(r"(right)$", re.I), "Right"),
    (re.compile(r"^([lL])(?=[_ .-])"), "Left"),
    (re.compile(r"^([rR])(?=[_ .-])"), "Right"),
    (re.compile(r"^(l)(?=[A-Z])"), "Left"),
    (re.compile(r"^(r)(?=[A-Z])"), "Right"),
    (re.compile(r"^(L)(?=[A-Z][a-z])"), "Left"),
    (re.compile(r"^(R)(?=[A-Z][a-z])"), "Right"),
    (re.compile(r"(?<=[_ .-])(l)$", re.I), "Left"),
    (re.compile(r"(?<=[_ .-])(r)$", re.I), "Right"),
)


def split_name(name: str) -> tuple[str, str | None]:
    """A joint name → ``(normalised side-free name, "Left" | "Right" | None)``.

    ``"mixamorig:LeftForeArm"`` → ``("forearm", "Left")``; ``"UpperArm_L"`` →
    ``("upperarm", "Left")``; ``"LThumb"`` → ``("thumb", "Left")``; ``"Hips"`` → ``("hips", None)``.
    """
    end = name.endswith("_End")
    base = _PREFIX.sub("", name[:-4] if end else name)
    side = None
    for pattern, which in _SIDE_AFFIX:
        match = pattern.search(base)
        if match:
            base = base[: match.start(1)] + base[match.end(1) :]
            side = which
            break
    base = re.sub(r"[^a-z0-9]", "", base.lower())
    return (base + "_end" if end else base), side


@dataclass(frozen=True)
class NTUMapping:
    """How each NTU-25 joint is built from a rig.

    Attributes:
        weights: ``(25, J)`` float64; NTU joints = ``weights @ rig joints`` per frame.
        sources: per NTU joint, a short description (``"UpperArm_L"``,
            ``"end site of Hand_L"``, ``"wrist + 0.7 forearm"`` ...).
    """

    weights: np.ndarray
    sources: tuple[str, ...]

    def apply(self, joints: np.ndarray) -> np.ndarray:
        """``(..., J, 3)`` rig joints → ``(..., 25, 3)`` NTU joints (float32)."""
        return np.einsum("nj,...jc->...nc", self.weights, joints).astype(np.float32)


def ntu25_mapping(joint_names, parents, joints: np.ndarray | None = None) -> NTUMapping:
    """The name-rule mapping of a rig (``joint_names``, ``parents`` with -1 at the root).

    ``joints`` (``(..., J, 3)``, optional) lets End Sites that sit on their parent (zero
    offset, as in the Bandai-Namco rig's hands) be ignored.
    """
    names = list(joint_names)
    parents = [int(p) for p in parents]
    zero = np.zeros(len(names), bool)  # joints that sit on their parent (zero offset)
    if joints is not None:
        lengths = np.linalg.norm(joints - joints[..., [max(p, 0) for p in parents], :], axis=-1)
        zero = lengths.reshape(-1, len(names)).mean(0) < 1e-3
        zero[[j for j, p in enumerate(parents) if p < 0]] = False
    # End Sites on their parent carry no information: renamed, they are never picked.
    names = [
        f"{n} (on its parent)" if zero[j] and n.endswith("_End") else n for j, n in enumerate(names)
    ]
    index: dict[tuple[str, str | None], int] = {}
    for j, name in enumerate(names):
        index.setdefault(split_name(name), j)
    rows: dict[str, dict[int, float]] = {}
    sources: dict[str, str] = {}
    for template, aliases in NAME_RULES.items():
        for side in ("Left", "Right") if "{side}" in template else (None,):
            ntu = template.format(side=side or "")
            found = [index[(a, side)] for a in aliases if (a, side) in index]
            for j in found:  # a joint on its parent gives way to its End Site or the next alias
                end = _end_site_of(names, parents, j) if zero[j] else None
                if zero[j] and (end is None or zero[end]):
                    continue
                pick, how = (end, f"end site of {names[j]}") if zero[j] else (j, names[j])
                rows[ntu], sources[ntu] = {pick: 1.0}, how
                break
            else:
                if found and ntu in REQUIRED:
                    rows[ntu], sources[ntu] = {found[0]: 1.0}, names[found[0]]
    missing = [j for j in REQUIRED if j not in rows]
    if missing:
        raise MappingError(
            f"cannot map the rig onto NTU-25: no joint for {', '.join(missing)} "
            f"(rig joints: {', '.join(names)})"
        )
    _spine(names, parents, rows, sources)
    for side in ("Left", "Right"):
        _hand(names, parents, rows, sources, side)
    _foot(names, parents, rows, sources)
    weights = np.zeros((NTU25.num_joints, len(names)), np.float64)
    for n, ntu in enumerate(NTU25.joint_names):
        for j, w in rows[ntu].items():
            weights[n, j] += w
    return NTUMapping(weights, tuple(sources[n] for n in NTU25.joint_names))


def _path_up(parents, start: int, stop: int) -> list[int]:
    """Joints strictly between ``start`` and its ancestor ``stop`` (upwards); [] if not one."""
    path, j = [], parents[start]
    while j != -1 and j != stop:
        path.append(j)
        j = parents[j]
    return path[::-1] if j == stop else []


def _spine(names, parents, rows, sources) -> None:
    base, neck = next(iter(rows["SpineBase"])), next(iter(rows["Neck"]))
    chain = _path_up(parents, neck, base)
    if chain:
        rows["SpineShoulder"], sources["SpineShoulder"] = {chain[-1]: 1.0}, names[chain[-1]]
        mid = chain[(len(chain) - 1) // 2]
        rows["SpineMid"], sources["SpineMid"] = {mid: 1.0}, names[mid]
    else:
        rows["SpineShoulder"], sources["SpineShoulder"] = {neck: 1.0}, f"{names[neck]} (no spine)"
        rows["SpineMid"] = {base: 0.5, neck: 0.5}
        sources["SpineMid"] = f"midpoint of {names[base]} and {names[neck]}"


def _end_site_of(names, parents, joint: int) -> int | None:
    for j, p in enumerate(parents):
        if p == joint and names[j].endswith("_End"):
            return j
    return None


def _deepest_end(names, parents, joint: int) -> int | None:
    """The End Site of the longest chain below ``joint`` (a finger tip), if any."""
    best, best_depth = None, 0
    for j in range(len(names)):
        if not names[j].endswith("_End"):
            continue
        depth, k = 0, j
        while k != -1 and k != joint:
            k, depth = parents[k], depth + 1
        if k == joint and depth > best_depth:
            best, best_depth = j, depth
    return best


def _hand(names, parents, rows, sources, side: str) -> None:
    wrist, elbow = next(iter(rows[f"Wrist{side}"])), next(iter(rows[f"Elbow{side}"]))

    def along_forearm(f: float) -> dict[int, float]:
        return {wrist: 1.0 + f, elbow: -f}

    hand, tip, thumb = f"Hand{side}", f"HandTip{side}", f"Thumb{side}"
    if tip not in rows:
        below = rows[hand] if hand in rows else {wrist: 1.0}
        end = _deepest_end(names, parents, next(iter(below)))
        if end is not None and end != next(iter(below), None):
            rows[tip], sources[tip] = {end: 1.0}, f"end site of {names[parents[end]]}"
    if hand not in rows:
        end = _end_site_of(names, parents, wrist)
        if end is not None and tip not in rows:
            rows[hand], sources[hand] = {end: 1.0}, f"end site of {names[wrist]}"
        elif tip in rows:
            t = next(iter(rows[tip]))
            rows[hand], sources[hand] = (
                {wrist: 0.5, t: 0.5},
                f"midpoint of wrist and {sources[tip]}",
            )
        else:
            rows[hand] = along_forearm(HAND_FRACTION)
            sources[hand] = f"wrist + {HAND_FRACTION:g} forearm"
    if tip not in rows:
        if sources[hand].startswith("end site"):
            h = next(iter(rows[hand]))
            rows[tip], sources[tip] = {h: 2.0, wrist: -1.0}, "hand + (hand - wrist)"
        else:
            rows[tip], sources[tip] = (
                along_forearm(TIP_FRACTION),
                f"wrist + {TIP_FRACTION:g} forearm",
            )
    if thumb not in rows:
        rows[thumb], sources[thumb] = dict(rows[hand]), f"{sources[hand]} (no thumb)"


def _foot(names, parents, rows, sources) -> None:
    for side in ("Left", "Right"):
        foot, ankle = f"Foot{side}", next(iter(rows[f"Ankle{side}"]))
        if foot in rows:
            continue
        end = _end_site_of(names, parents, ankle)
        if end is None:
            raise MappingError(
                f"cannot map the rig onto NTU-25: no toe joint or End Site below "
                f"{names[ankle]} for Foot{side} (rig joints: {', '.join(names)})"
            )
        rows[foot], sources[foot] = {end: 1.0}, f"end site of {names[ankle]}"


def map_motion_to_ntu25(motion: Motion) -> tuple[Motion, NTUMapping]:
    """A `Motion` on any rig (End Sites kept as ``<joint>_End`` help) → one on `NTU25`."""
    skeleton = motion.skeleton
    mapping = ntu25_mapping(skeleton.joint_names, skeleton.parents, motion.joints)
    metadata = dict(motion.metadata)
    metadata["mapped_from"] = skeleton.name
    mapped = Motion(
        joints=mapping.apply(motion.joints),
        skeleton=NTU25,
        fps=motion.fps,
        action=motion.action,
        seed=motion.seed,
        metadata=metadata,
    )
    return mapped, mapping
