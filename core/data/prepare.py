"""``main.py prepare``: convert a dataset release once into a cache folder (`core.data.cache`).

``prepare(dataset, source, out, persons, split, **options)`` looks the dataset up in the
registry of data sources (`core.data.sources`; each reader module registers its own, with
its options) and streams what the source's adapter yields — `Clip` objects or `Skipped`
notes — into a `CacheWriter` under a tqdm progress bar. Files that fail to load are skipped
and listed with their reason at the end (and in the manifest); an interrupted or failed run
leaves the previous cache.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from pathlib import Path

from core.data.cache import (
    CacheWriter,
    Clip,
    check_output_folder,
    file_sha256,
    recover_interrupted_swap,
)
from core.data.sources import (
    Adapter,
    DataSource,
    PrepareError,
    Skipped,
    limb_clip,
    registered_sources,
)

__all__ = ["PrepareError", "PrepareResult", "Skipped", "limb_clip", "prepare", "preparable_sources"]


def preparable_sources() -> dict[str, DataSource]:
    """The registered sources that ``prepare`` can convert (those with an adapter)."""
    return {n: s for n, s in registered_sources().items() if s.adapter is not None}


# --- the driver ------------------------------------------------------------------------------------


@dataclass
class PrepareResult:
    out: Path
    manifest: dict
    skipped: list[Skipped]


class _LazyWriter:
    """Opens the `CacheWriter` at the first clip (the BVH rig is known only then)."""

    def __init__(self, out: Path, adapter: Adapter) -> None:
        self.out, self.adapter, self.writer = out, adapter, None

    def add(self, clip: Clip) -> None:
        if self.writer is None:
            a = self.adapter
            skeleton = a.skeleton or a.extra["skeleton"]
            fps = a.fps or a.extra.get("fps", 30.0)
            self.writer = CacheWriter(self.out, dataset=a.dataset, name=a.name, skeleton=skeleton,
                                      representation=a.representation, persons=a.persons, fps=fps)  # fmt: skip
            self.writer.__enter__()
        self.writer.add(clip)

    def close(self) -> None:
        if self.writer is not None:
            self.writer.__exit__(None, None, None)


def prepare(
    dataset: str,
    source: str | os.PathLike,
    out: str | os.PathLike,
    persons: int | None = None,
    split: str | None = None,
    progress: bool = True,
    **options,
) -> PrepareResult:
    """Convert ``source`` into a cache at ``out`` (see the module docstring)."""
    from tqdm import tqdm

    known = preparable_sources()
    if dataset not in known:
        raise PrepareError(f"unknown dataset {dataset!r}; expected one of {', '.join(known)}")
    source, out = Path(source), Path(out)
    if not source.exists():
        raise PrepareError(f"{source}: source not found")
    recover_interrupted_swap(out)
    check_output_folder(out)
    adapter = known[dataset].adapter(source, persons, split, **options)
    skipped: list[Skipped] = []
    lazy = _LazyWriter(out, adapter)
    try:
        with tqdm(total=adapter.total, desc=f"prepare {dataset}", unit=adapter.unit,
                  disable=not progress, dynamic_ncols=True, file=sys.stderr) as bar:  # fmt: skip
            for item in adapter.run(bar.update):
                if isinstance(item, Skipped):
                    skipped.append(item)
                else:
                    lazy.add(item)
        if lazy.writer is None:
            reasons = "; ".join(f"{s.path}: {s.reason}" for s in skipped[:3])
            raise PrepareError(f"{source}: no clip could be prepared ({len(skipped)} skipped"
                               f"{': ' + reasons if reasons else ''})")  # fmt: skip
        files = adapter.source_files()
        base = (source if source.is_dir() else source.parent).resolve()
        hashes = {}
        for path in tqdm(files, desc="hashing sources", unit="file", disable=not progress,
                         dynamic_ncols=True, file=sys.stderr):  # fmt: skip
            try:
                key = str(Path(path).resolve().relative_to(base))
            except ValueError:
                key = str(path)
            hashes[key] = file_sha256(path)
        extra = {k: v for k, v in adapter.extra.items() if k not in ("skeleton", "fps")}
        manifest = lazy.writer.commit(
            adapter.class_names,
            source=str(source.resolve()),
            source_files=hashes,
            skipped=[(s.path, s.reason) for s in skipped],
            options={"persons": persons, "split": split, **adapter.options},
            extra=extra,
        )
    finally:
        lazy.close()
    return PrepareResult(out, manifest, skipped)
