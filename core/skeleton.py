"""Skeleton topology: joint names, parents, bones, adjacency partitions and graph coarsening.

A `Skeleton` is immutable. Joint 0 is always the root (it carries the translation in the
model representations); every other joint has exactly one parent. Parents need not precede
children in index order (NTU's neck has a larger index than its child), so traversals use
`topological_order`.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np


@dataclass(frozen=True)
class Skeleton:
    """A joint hierarchy.

    Attributes:
        name: identifier, e.g. ``"ntu25"``.
        joint_names: one name per joint.
        parents: parent index per joint, ``-1`` for the root (which must be joint 0).
        left_joints / right_joints: indices of joints on the body's left / right side
            (used by viewers to shade limbs apart and by mirroring augmentations).
    """

    name: str
    joint_names: tuple[str, ...]
    parents: tuple[int, ...]
    left_joints: tuple[int, ...] = field(default=())
    right_joints: tuple[int, ...] = field(default=())

    def __post_init__(self) -> None:
        n = len(self.joint_names)
        if len(self.parents) != n:
            raise ValueError(
                f"skeleton {self.name!r}: {len(self.parents)} parents for {n} joint names"
            )
        if n == 0 or self.parents[0] != -1:
            raise ValueError(f"skeleton {self.name!r}: joint 0 must be the root (parent -1)")
        for j, p in enumerate(self.parents[1:], start=1):
            if not 0 <= p < n or p == j:
                raise ValueError(
                    f"skeleton {self.name!r}: joint {j} ({self.joint_names[j]}) has parent {p}, "
                    f"expected an index in 0..{n - 1} other than itself"
                )
        if len(self.topological_order) != n:
            raise ValueError(f"skeleton {self.name!r}: parents contain a cycle")

    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    @cached_property
    def bones(self) -> tuple[tuple[int, int], ...]:
        """(child, parent) pairs, one per non-root joint, in joint index order."""
        return tuple((j, p) for j, p in enumerate(self.parents) if p >= 0)

    @cached_property
    def topological_order(self) -> tuple[int, ...]:
        """Joint indices ordered so that every parent comes before its children."""
        children: dict[int, list[int]] = {j: [] for j in range(len(self.parents))}
        for j, p in enumerate(self.parents):
            if p >= 0:
                children[p].append(j)
        order, queue = [], deque([0])
        while queue:
            j = queue.popleft()
            order.append(j)
            queue.extend(children[j])
        return tuple(order)

    def index(self, joint_name: str) -> int:
        try:
            return self.joint_names.index(joint_name)
        except ValueError:
            raise KeyError(
                f"skeleton {self.name!r} has no joint {joint_name!r}; "
                f"joints are {', '.join(self.joint_names)}"
            ) from None

    def adjacency(self) -> np.ndarray:
        """Symmetric 0/1 bone adjacency without self loops, shape ``(J, J)``."""
        return adjacency_from_edges(self.num_joints, self.bones)

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "joint_names": list(self.joint_names),
            "parents": list(self.parents),
            "left_joints": list(self.left_joints),
            "right_joints": list(self.right_joints),
        }

    @classmethod
    def from_dict(cls, d: dict) -> Skeleton:
        return cls(
            name=str(d["name"]),
            joint_names=tuple(d["joint_names"]),
            parents=tuple(int(p) for p in d["parents"]),
            left_joints=tuple(int(j) for j in d.get("left_joints", ())),
            right_joints=tuple(int(j) for j in d.get("right_joints", ())),
        )

    @classmethod
    def from_hierarchy(cls, name: str, joints: list[tuple[str, str | None]]) -> Skeleton:
        """Build a skeleton from ``(joint name, parent name or None)`` pairs (e.g. a BVH).

        Exactly one joint may have no parent; it becomes joint 0. Sides are guessed from
        names that start or end with left/right markers (``Left``, ``L_``, ``_l`` ...).
        """
        roots = [n for n, p in joints if p is None]
        if len(roots) != 1:
            raise ValueError(f"skeleton {name!r}: expected exactly one root, found {roots}")
        names = [roots[0]] + [n for n, p in joints if p is not None]
        if len(set(names)) != len(names):
            raise ValueError(f"skeleton {name!r}: joint names are not unique")
        lookup = {n: i for i, n in enumerate(names)}
        parent_of = dict(joints)
        parents = []
        for n in names:
            p = parent_of[n]
            if p is not None and p not in lookup:
                raise ValueError(f"skeleton {name!r}: joint {n!r} has unknown parent {p!r}")
            parents.append(-1 if p is None else lookup[p])
        left = tuple(i for i, n in enumerate(names) if _side_of(n) == "left")
        right = tuple(i for i, n in enumerate(names) if _side_of(n) == "right")
        return cls(name, tuple(names), tuple(parents), left, right)


def _side_of(joint_name: str) -> str | None:
    """``"left"``/``"right"`` from names like ``LeftArm``, ``l_knee``, ``Hand_R``, ``LHip``."""
    n = joint_name.lower()
    for side, (word, prefix, *suffixes) in (
        ("left", ("left", "l_", "_l", ".l")),
        ("right", ("right", "r_", "_r", ".r")),
    ):
        if word in n or n.startswith(prefix) or n.endswith(tuple(suffixes)):
            return side
        # a capital side letter glued to a capitalised word: LHip, RShoulder
        if joint_name[:1] == side[0].upper() and joint_name[1:2].isupper():
            return side
    return None


def adjacency_from_edges(num_vertices: int, edges) -> np.ndarray:
    a = np.zeros((num_vertices, num_vertices), dtype=np.float32)
    for i, j in edges:
        a[i, j] = a[j, i] = 1.0
    return a


def hop_partitions(adjacency: np.ndarray) -> np.ndarray:
    """Self and 1-hop partitions, symmetrically normalised.

    With ``A = I + adjacency`` and ``deg = A.sum(1)``, partition k is
    ``P_k[w, v] / sqrt(deg_w * deg_v)`` where ``P_0 = I`` and ``P_1 = adjacency``.

    Returns:
        ``(2, V, V)`` float32.
    """
    v = adjacency.shape[0]
    full = np.eye(v, dtype=np.float64) + adjacency
    inv_sqrt = 1.0 / np.sqrt(full.sum(1))
    norm = inv_sqrt[:, None] * inv_sqrt[None, :]
    return np.stack([np.eye(v) * norm, adjacency * norm]).astype(np.float32)


def shortest_path_lengths(adjacency: np.ndarray) -> np.ndarray:
    """Hop distance between all vertex pairs (BFS); ``inf`` where unreachable."""
    v = adjacency.shape[0]
    dist = np.full((v, v), np.inf)
    neighbours = [np.flatnonzero(adjacency[i]) for i in range(v)]
    for s in range(v):
        dist[s, s] = 0
        queue = deque([s])
        while queue:
            i = queue.popleft()
            for j in neighbours[i]:
                if dist[s, j] == np.inf:
                    dist[s, j] = dist[s, i] + 1
                    queue.append(j)
    return dist


@dataclass(frozen=True)
class CoarseningLevel:
    """One step of graph coarsening.

    Attributes:
        kept: indices (in the finer graph) of the vertices that survive.
        pooling: ``(V_coarse, V_fine)`` row-normalised matrix; each coarse vertex averages
            its 1-hop neighbourhood (itself included) in the finer graph.
        adjacency: ``(V_coarse, V_coarse)`` 0/1 adjacency of the coarse graph.
    """

    kept: tuple[int, ...]
    pooling: np.ndarray
    adjacency: np.ndarray


def coarsen(adjacency: np.ndarray) -> CoarseningLevel:
    """Coarsen a graph by a greedy maximal independent vertex set.

    Vertices are taken greedily by decreasing degree, then decreasing closeness centrality,
    then increasing index. Coarse vertices are connected when their shortest path in the
    finer graph has at most 4 vertices (3 edges).
    """
    v = adjacency.shape[0]
    if v == 1:
        return CoarseningLevel((0,), np.ones((1, 1), np.float32), np.zeros((1, 1), np.float32))
    dist = shortest_path_lengths(adjacency)
    degree = adjacency.sum(1)
    finite = np.where(np.isinf(dist), 0, dist)
    closeness = (v - 1) / np.maximum(finite.sum(1), 1)
    order = sorted(range(v), key=lambda i: (-degree[i], -closeness[i], i))
    kept: list[int] = []
    blocked = np.zeros(v, dtype=bool)
    for i in order:
        if not blocked[i]:
            kept.append(i)
            blocked[i] = True
            blocked[adjacency[i] > 0] = True
    kept.sort()
    pooling = np.zeros((len(kept), v), dtype=np.float32)
    for row, i in enumerate(kept):
        hood = np.flatnonzero(adjacency[i] > 0).tolist() + [i]
        pooling[row, hood] = 1.0 / len(hood)
    sub = dist[np.ix_(kept, kept)]
    coarse_adj = ((sub > 0) & (sub <= 3)).astype(np.float32)
    return CoarseningLevel(tuple(kept), pooling, coarse_adj)


def coarsening_pyramid(adjacency: np.ndarray) -> list[CoarseningLevel]:
    """Coarsen repeatedly until one vertex remains (NTU-25: 25 → 11 → 5 → 1)."""
    levels = []
    while adjacency.shape[0] > 1:
        level = coarsen(adjacency)
        if len(level.kept) == adjacency.shape[0]:  # disconnected singletons: pool all at once
            n = adjacency.shape[0]
            level = CoarseningLevel(
                (0,), np.full((1, n), 1.0 / n, np.float32), np.zeros((1, 1), np.float32)
            )
        levels.append(level)
        adjacency = level.adjacency
    return levels


# --- built-in skeletons -----------------------------------------------------------------

_NTU_NAMES = (
    "SpineBase", "SpineMid", "Neck", "Head",
    "ShoulderLeft", "ElbowLeft", "WristLeft", "HandLeft",
    "ShoulderRight", "ElbowRight", "WristRight", "HandRight",
    "HipLeft", "KneeLeft", "AnkleLeft", "FootLeft",
    "HipRight", "KneeRight", "AnkleRight", "FootRight",
    "SpineShoulder", "HandTipLeft", "ThumbLeft", "HandTipRight", "ThumbRight",
)  # fmt: skip
# Kinect v2 hierarchy (0-based joint indices).
_NTU_PARENTS = (
    -1,
    0,
    20,
    2,
    20,
    4,
    5,
    6,
    20,
    8,
    9,
    10,
    0,
    12,
    13,
    14,
    0,
    16,
    17,
    18,
    1,
    7,
    6,
    11,
    10,
)

NTU25 = Skeleton(
    name="ntu25",
    joint_names=_NTU_NAMES,
    parents=_NTU_PARENTS,
    left_joints=(4, 5, 6, 7, 12, 13, 14, 15, 21, 22),
    right_joints=(8, 9, 10, 11, 16, 17, 18, 19, 23, 24),
)

_SMPL_NAMES = (
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
    "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck",
    "left_collar", "right_collar", "head", "left_shoulder", "right_shoulder",
    "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hand", "right_hand",
)  # fmt: skip
_SMPL_PARENTS = (-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21)

SMPL24 = Skeleton(
    name="smpl24",
    joint_names=_SMPL_NAMES,
    parents=_SMPL_PARENTS,
    left_joints=tuple(i for i, n in enumerate(_SMPL_NAMES) if n.startswith("left")),
    right_joints=tuple(i for i, n in enumerate(_SMPL_NAMES) if n.startswith("right")),
)

# SMPL plus an extra translation vertex (index 24) attached to the pelvis: the graph the
# discriminator sees for 6D + translation data.
SMPL24_WITH_TRANSLATION_EDGES = SMPL24.bones + ((24, 0),)

BUILTIN_SKELETONS = {s.name: s for s in (NTU25, SMPL24)}


def skeleton_by_name(name: str) -> Skeleton:
    try:
        return BUILTIN_SKELETONS[name]
    except KeyError:
        raise KeyError(
            f"unknown skeleton {name!r}; built-in skeletons are {', '.join(BUILTIN_SKELETONS)}"
        ) from None
