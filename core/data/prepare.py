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
from collections import Counter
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

PROBED_PERSONS = 5  # person counts tried when a source gives nothing, to say which would work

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


def _count(n: int, unit: str) -> str:
    return f"{n} {unit}{'' if n == 1 else 's'}"


def _why_nothing(
    data_source: DataSource,
    source: Path,
    adapter: Adapter,
    split: str | None,
    options: dict,
    skipped: list[Skipped],
) -> str:
    """Why a source gave no clip: the commonest skip reasons, or else the person counts
    whose selection does hold input (each probed by building the source's adapter again)."""
    if skipped:
        reasons: Counter[str] = Counter()
        example: dict[str, str] = {}
        for item in skipped:
            reason = item.reason.removeprefix(f"{item.path}: ")  # messages that name the file
            reasons[reason] += 1
            example.setdefault(reason, Path(item.path).name)
        common = "; ".join(f"{n} × {r} (e.g. {example[r]})" for r, n in reasons.most_common(3))
        more = f"; {len(reasons) - 3} other reasons" if len(reasons) > 3 else ""
        if len(skipped) == 1:
            (reason,) = reasons
            return f"its one {adapter.unit} was skipped: {example[reason]}: {reason}"
        return f"all {_count(len(skipped), adapter.unit)} skipped: {common}{more}"
    hits = []
    for persons in range(1, PROBED_PERSONS + 1 if adapter.total == 0 else 1):
        if persons == adapter.persons:
            continue
        try:
            other = data_source.adapter(source, persons, split, **options)
        except (ValueError, OSError):  # that person count is not offered
            continue
        if other.total > 0:
            hits.append((persons, other))
    none_here = f"{_count(adapter.total, adapter.unit)} found for {adapter.name}"
    if len(hits) == 1:
        persons, other = hits[0]
        return (f"{_count(other.total, other.unit)} found, all in {persons}-person classes "
                f"({other.name}; none in {adapter.name}): pass --persons {persons}")  # fmt: skip
    if hits:
        found = ", ".join(
            f"{_count(o.total, o.unit)} for --persons {p} ({o.name})" for p, o in hits
        )
        return f"{none_here}, but {found}: pass one of these with --persons"
    if adapter.total:
        return f"{none_here}, none gave a clip or a reason"
    return f"{none_here}, and none for other --persons values"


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
            why = _why_nothing(known[dataset], source, adapter, split, options, skipped)
            raise PrepareError(f"{source}: no clip could be prepared: {why}")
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
