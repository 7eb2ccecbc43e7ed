"""Label policies for BVH files: the file name (Bandai pattern or any regex), a JSON sidecar,
or a CSV index (CMU); `make_labeler` turns a ``labels`` argument into one of them."""

from __future__ import annotations

import csv
import os
import re
from collections.abc import Callable
from pathlib import Path

from core import schema

BANDAI_PATTERN = r"dataset-\d+_(?P<action>.+?)_(?P<style>[^_]+)_\d+\.bvh"
_DATASET_PREFIX = re.compile(r"^dataset-\d+_")

Labeler = Callable[[Path], "str | None"]


def label_from_filename(path: str | os.PathLike, pattern: str = BANDAI_PATTERN) -> str | None:
    """The ``action`` group of ``pattern`` matched against the whole file name, or ``None``."""
    compiled = re.compile(pattern)
    if "action" not in compiled.groupindex:
        raise ValueError(f"label pattern {pattern!r} has no named group 'action'")
    m = compiled.fullmatch(Path(path).name)
    return m.group("action") if m else None


def _vocabulary(json_path: Path, key: str) -> list[str] | None:
    """``<key>_label.txt`` beside the JSON or in ``../cfg/`` (Bandai), one name a line."""
    for candidate in (
        json_path.parent / f"{key}_label.txt",
        json_path.parent.parent / "cfg" / f"{key}_label.txt",
    ):
        if candidate.is_file():
            lines = candidate.read_text(encoding="utf-8").splitlines()
            return [_DATASET_PREFIX.sub("", s.strip()) for s in lines if s.strip()]
    return None


def label_from_sidecar(path: str | os.PathLike, key: str = "content") -> str | None:
    """The label in the JSON file beside ``path`` (same stem), or ``None`` without one.

    The value under ``key`` is either the label itself or (Bandai-Namco) an index into
    ``<key>_label.txt`` found beside the JSON or in ``../cfg/``; the ``dataset-N_`` prefix of
    those names is removed, so labels agree with `label_from_filename`.
    """
    json_path = Path(path).with_suffix(".json")
    if not json_path.is_file():
        return None
    data = schema.read_json_file(json_path, ValueError, what="JSON label file")
    if not isinstance(data, dict) or key not in data:
        raise ValueError(f"{json_path}: expected a JSON object with the key {key!r}")
    value = data[key]
    if isinstance(value, str):
        return value
    if isinstance(value, int) and not isinstance(value, bool):
        vocab = _vocabulary(json_path, key)
        if vocab is None:
            raise ValueError(
                f"{json_path}: {key!r} is an index ({value}) but no {key}_label.txt was found "
                "beside it or in ../cfg/"
            )
        if not 0 <= value < len(vocab):
            raise ValueError(f"{json_path}: {key!r} index {value} is outside 0..{len(vocab) - 1}")
        return vocab[value]
    raise ValueError(f"{json_path}: expected a name or an index under {key!r}, found {value!r}")


_ROLE_SUFFIX = re.compile(r"\s*\(\d+ subjects? - subject [A-Z]\)\s*$", re.IGNORECASE)


def labels_from_csv(
    csv_path: str | os.PathLike,
    key_column: str = "trial_id",
    label_column: str = "description",
    strip_role: bool = True,
) -> dict[str, str]:
    """``{key: label}`` from a CSV index (CMU: ``cmu_trials.csv``, keys ``"18_01"``).

    With ``strip_role`` a trailing ``"(2 subjects - subject A)"`` is removed, so both
    performers of a pair get the same label.
    """
    csv_path = Path(csv_path)
    try:
        with open(csv_path, newline="", encoding="utf-8") as f:
            reader = csv.DictReader(f)
            columns = reader.fieldnames or []
            for col in (key_column, label_column):
                if col not in columns:
                    raise ValueError(
                        f"{csv_path}: expected a column {col!r}; columns are {', '.join(columns)}"
                    )
            table = {}
            for row in reader:
                label = (row[label_column] or "").strip()
                if strip_role:
                    label = _ROLE_SUFFIX.sub("", label)
                table[(row[key_column] or "").strip()] = label
    except FileNotFoundError:
        raise ValueError(f"{csv_path}: CSV label index not found") from None
    except (csv.Error, UnicodeDecodeError, OSError) as exc:
        raise ValueError(f"{csv_path}: unreadable CSV label index ({exc})") from None
    return table


class CSVLabels:
    """A labeler that looks a file's stem up in a CSV index (see `labels_from_csv`)."""

    def __init__(self, csv_path: str | os.PathLike, **kwargs):
        self.table = labels_from_csv(csv_path, **kwargs)

    def __call__(self, path: Path) -> str | None:
        return self.table.get(Path(path).stem) or None


CMU_INDEX_NAME = "cmu_trials.csv"


def make_labeler(labels) -> Labeler | None:
    """A ``labels`` argument of `load_bvh_folder` → a labeler (``None`` for ``"none"``)."""
    if labels is None or labels == "none":
        return None
    if callable(labels):
        return labels
    if isinstance(labels, os.PathLike) or (isinstance(labels, str) and labels.endswith(".csv")):
        return CSVLabels(labels)
    if labels == "filename":
        return label_from_filename
    if labels == "sidecar":
        return label_from_sidecar
    if isinstance(labels, str) and "(?P<action>" in labels:
        return lambda p: label_from_filename(p, labels)
    raise ValueError(
        f"labels must be 'filename', 'sidecar', 'none', a regex with a group (?P<action>...), "
        f"a .csv index or a callable, got {labels!r}"
    )
