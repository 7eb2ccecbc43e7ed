"""The registry of data sources: what each dataset reader tells `prepare` and `load_dataset`.

Each reader module registers one `DataSource` when it is imported: its name, a description,
its ``prepare`` options declared as data (`Option`: name, type, default, help, choices), an
adapter that turns a release into `Clip` objects for ``prepare`` and, for a source that needs
no release (``synthetic``), a loader that builds its clips directly. `get_source` imports the
built-in reader modules (`BUILTIN_SOURCES`) on first use, so this module imports none
of them and imports point one way: reader → registry.

The front-end (``cli/prepare.py``) builds its command-line flags from the declared options.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from core.data.cache import Clip
from core.motion import Motion
from core.representations import joints_to_limbs
from core.skeleton import SMPL24, SMPL24_WITH_TRANSLATION_EDGES, Skeleton

# The built-in sources and the reader modules that register them, in listing order.
BUILTIN_SOURCES = {
    "ntu120": "core.data.ntu",
    "babel": "core.data.amass",
    "humanact12": "core.data.humanact12",
    "gta": "core.data.gta",
    "bvh": "core.data.bvh",
    "synthetic": "core.data.synthetic",
}


class PrepareError(ValueError):
    """Bad ``prepare`` arguments or a source that cannot be used at all."""


class UnknownSourceError(ValueError):
    """A data source name that no reader registered."""


@dataclass(frozen=True)
class Option:
    """One ``prepare`` option of a source (the flag is ``--`` + name with ``-`` for ``_``).

    ``type`` is ``str``, ``int``, ``float`` or ``bool`` (a bool is an on/off switch, default
    False). Several sources may declare the same option with the same type and default.
    """

    name: str
    type: type = str
    default: object = None
    help: str | None = None
    choices: tuple | None = None
    metavar: str | None = None

    @property
    def flag(self) -> str:
        return "--" + self.name.replace("_", "-")


@dataclass
class Skipped:
    """A file (or sequence) an adapter could not turn into a clip, and why."""

    path: str
    reason: str


@dataclass
class Adapter:
    """What a source tells the ``prepare`` driver: the cache's identity, the work, the files.

    ``run(tick)`` yields `Clip` and `Skipped` items, calling ``tick(n)`` as it advances by
    ``n`` of ``total`` units.
    """

    dataset: str
    name: str
    skeleton: Skeleton | None  # None: known only after running (BVH: the folder's rig)
    representation: str
    persons: int
    fps: float
    total: int
    unit: str
    run: Callable[[Callable[[int], None]], Iterator[Clip | Skipped]]
    source_files: Callable[[], list[Path]]
    class_names: tuple[str, ...] | None = None
    options: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)


@dataclass
class SourceClips:
    """Joint-position clips a loader builds directly: one skeleton, one person count."""

    name: str
    motions: list[Motion]
    labels: np.ndarray  # (n,) int64
    class_names: tuple[str, ...]
    metadata: dict = field(default_factory=dict)


@dataclass(frozen=True)
class DataSource:
    """A registered data source.

    Attributes:
        adapter: ``adapter(source: Path, persons, split, **options) -> Adapter`` for
            ``prepare``; ``None`` for a source that is not prepared from files.
        loader: ``loader(persons, seed, **options) -> SourceClips`` for a source
            `load_dataset` builds by name; ``None`` for a source read through a prepared cache.
        persons_help, split_help: what ``--persons`` and ``--split`` mean for this source.
    """

    name: str
    description: str
    options: tuple[Option, ...] = ()
    adapter: Callable[..., Adapter] | None = None
    loader: Callable[..., SourceClips] | None = None
    persons_help: str | None = None
    split_help: str | None = None


_REGISTRY: dict[str, DataSource] = {}
_discovered = False


def register(source: DataSource) -> DataSource:
    """Add ``source`` to the registry (a reader module calls this at import)."""
    known = _REGISTRY.get(source.name)
    if known is not None and known != source:
        raise ValueError(f"data source {source.name!r} is registered twice")
    _REGISTRY[source.name] = source
    return source


def _discover() -> None:
    global _discovered
    if not _discovered:
        _discovered = True
        for module in BUILTIN_SOURCES.values():
            importlib.import_module(module)


def registered_sources() -> dict[str, DataSource]:
    """Every registered source by name: the built-in ones in `BUILTIN_SOURCES` order, then
    any other in registration order."""
    _discover()
    builtin = [name for name in BUILTIN_SOURCES if name in _REGISTRY]
    others = [name for name in _REGISTRY if name not in BUILTIN_SOURCES]
    return {name: _REGISTRY[name] for name in builtin + others}


def get_source(name: str) -> DataSource:
    """The source registered as ``name``; `UnknownSourceError` lists the registered ones."""
    sources = registered_sources()
    if name not in sources:
        raise UnknownSourceError(
            f"unknown data source {name!r}; registered sources: {', '.join(sources)}"
        )
    return sources[name]


# --- helpers for adapters -------------------------------------------------------------------


def limb_clip(motion: Motion, name: str, split: str, label: str) -> Clip:
    """A joint-position `Motion` → a limb-representation `Clip`."""
    rep = joints_to_limbs(torch.from_numpy(motion.joints.astype(np.float32)), motion.skeleton)
    return Clip(
        name=name,
        split=split,
        label=label,
        data=rep.tensor.numpy(),
        joints=motion.joints,
        bone_lengths=rep.bone_lengths.numpy(),
        origin=rep.origin.numpy(),
    )


def rot6d_extra(rest_joints: np.ndarray) -> dict:
    """The manifest ``extra`` of a 6D + translation (SMPL) cache: rest pose and graph."""
    return {
        "rest_joints": np.asarray(rest_joints).tolist(),
        "graph_edges": [list(e) for e in SMPL24_WITH_TRANSLATION_EDGES],
        "translation_vertex": SMPL24.num_joints,
    }
