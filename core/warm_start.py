"""Starting a run's generator from a trained model's weights (``train --init-generator``).

The source must be the same model kind with the same config and classes; only the number
of persons may differ. Person-indexed tables (the learned person encodings,
``positions.*`` with persons as the first axis) keep the source's first rows. A person the
source did not have gets a new row drawn around the source's rows: their mean plus, per
channel, their standard deviation times a standard normal draw (seeded). Persons are
permuted at every training iteration, so no row stands for a particular person; but the
rows must differ, because the persons share one latent and their encoding is what sets
them apart: with the plain mean, two added persons get the same row and move as one, and
even one added person moved almost exactly with another (session 19, `docs/training.md`).
Every other tensor must have the source's shape.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch

from core.checkpoint import CheckpointError, load_model_files, one_line
from core.data.cache import file_sha256
from core.input_checks import model_file_path
from core.models.kinds import ModelKind

PERSON_TABLE_PREFIX = "positions."


@dataclass(frozen=True)
class InitialWeights:
    """The state to load into the new generator and where it came from."""

    state: dict[str, torch.Tensor]
    source: str  # the weights file
    sha256: str


def person_rows(table: torch.Tensor, persons: int, seed: int = 0) -> torch.Tensor:
    """``(P_src, ...)`` → ``(persons, ...)``: the first rows; rows beyond the source's are
    ``mean + std · ε`` over the source rows (per channel, ``ε ~ N(0, 1)`` from ``seed``)."""
    if persons <= table.shape[0]:
        return table[:persons].clone()
    if table.shape[0] < 2:
        raise ValueError(f"{table.shape[0]} source row(s): no spread to draw new rows from")
    draws = torch.randn(
        persons - table.shape[0], *table.shape[1:],
        generator=torch.Generator().manual_seed(seed), dtype=torch.float64,
    )  # fmt: skip
    rows = table.double()
    extra = rows.mean(dim=0) + rows.std(dim=0) * draws
    return torch.cat([table, extra.to(table.dtype)]).contiguous()


def initial_weights(
    path: str | Path,
    kind: ModelKind,
    config: dict,
    class_names: list[str],
    target: dict[str, torch.Tensor],
    seed: int = 0,
) -> InitialWeights:
    """Read the model at ``path`` and fit its weights to a ``kind`` model of ``config``
    (a config dict) whose state dict is ``target`` (new person rows drawn with ``seed``);
    `CheckpointError` names what differs."""
    tensors, info = load_model_files(path)
    weights = model_file_path(path)
    source_kind = info.get("model", "actformer")
    if source_kind != kind.name:
        raise CheckpointError(f"{weights}: a {source_kind!r} model, this run trains {kind.name!r}")
    try:  # fields added since the source was saved take their defaults
        source_config = kind.config_from_dict(info[kind.config_key]).to_dict()
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(
            f"{weights}: no usable {kind.name} config in its description ({one_line(exc)})"
        ) from None
    differing = sorted(
        k for k in set(source_config) | set(config)
        if k != "persons" and source_config.get(k) != config.get(k)
    )  # fmt: skip
    if differing:
        k = differing[0]
        raise CheckpointError(
            f"{weights}: config field {k!r} is {source_config.get(k)!r}, this run's is "
            f"{config.get(k)!r} (only 'persons' may differ)"
        )
    if list(info.get("class_names", [])) != list(class_names):
        raise CheckpointError(
            f"{weights}: classes {info.get('class_names')} differ from the data's {class_names}"
        )
    source_persons, persons = int(source_config["persons"]), int(config["persons"])
    state = {}
    for key, want in target.items():
        have = tensors.get(key)
        if have is None:
            raise CheckpointError(f"{weights}: tensor {key!r} is missing")
        person_table = (
            key.startswith(PERSON_TABLE_PREFIX)
            and have.dim() == want.dim()
            and have.shape[0] == source_persons
            and want.shape[0] == persons
            and have.shape[1:] == want.shape[1:]
        )
        if person_table and source_persons != persons:
            try:
                have = person_rows(have, persons, seed)
            except ValueError as exc:
                raise CheckpointError(f"{weights}: tensor {key!r}: {exc}") from None
        if have.shape != want.shape:
            raise CheckpointError(
                f"{weights}: tensor {key!r} has shape {tuple(have.shape)}, the run's "
                f"generator needs {tuple(want.shape)}"
            )
        state[key] = have.to(want.dtype)
    return InitialWeights(state, str(weights), file_sha256(weights))
