"""A table file (TOML) read and checked, and the command lines and hashes of its runs.

`load_table` turns a file into a `TableConfig` (rows of a ``--model`` and extra ``train``
flags, the budget, the seeds, the evaluation settings, the prerequisites); every error names
the file and the dotted field. `TableConfig` builds each (row, seed) run's ``main.py train``
and ``main.py evaluate`` arguments and the hashes that name its run folder and stamp its
report.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shlex
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

# Options of ``train`` that the runner sets itself; a table's flags may not give them.
RUNNER_OPTIONS = (
    "--data", "--persons", "--model", "--out", "--resume", "--iterations", "--seed", "--threads",
)  # fmt: skip
REAL_SPLITS = ("test", "train")
# ``main.py`` commands a table may run to make its inputs (``[[prerequisites]]``)
PREREQUISITE_COMMANDS = ("prepare", "train-recognizer")
NAME_PATTERN = re.compile(r"[a-z0-9][a-z0-9_-]*")
# the paper's columns a row may quote, in the order the tables print them
PAPER_COLUMNS = {
    "accuracy": "paper Acc. (%)",
    "fid_m": "paper FID_m",
    "fid_w": "paper FID_w",
    "fid_a_m": "paper FID^a_m",
    "fid_a_w": "paper FID^a_w",
    "fid_a": "paper FID^a",
}


class ExperimentConfigError(ValueError):
    """A table file that cannot be used: the message names the file and the field."""


@dataclass(frozen=True)
class EvaluationSettings:
    """The ``evaluate`` flags of a table (a row may override ``recognizer``)."""

    recognizer: str
    real: str
    per_class: int
    single_person_recognizer: str = "auto"
    repeats: int = 20
    seed: int = 0


@dataclass(frozen=True)
class Row:
    """One line of a table: ``model`` with ``flags`` (extra ``train`` arguments)."""

    name: str
    label: str
    model: str
    flags: tuple[str, ...] = ()
    persons: int | None = None  # None: the table's
    recognizer: str | None = None  # None: the table's
    paper: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class Prerequisite:
    """An input of the table's runs (a prepared cache, a recogniser) and the ``main.py``
    command that makes it; ``argv`` writes ``output`` (its ``--out``) and nothing else."""

    output: str
    argv: tuple[str, ...]


@dataclass(frozen=True)
class TableConfig:
    """A parsed table file. ``name`` is the file's stem; it names the runs' folder."""

    path: Path
    name: str
    title: str
    data: str
    persons: int
    iterations: int
    seeds: tuple[int, ...]
    flags: tuple[str, ...]
    evaluation: EvaluationSettings
    rows: tuple[Row, ...]
    paper_source: str = ""
    budget_note: str = ""
    prerequisites: tuple[Prerequisite, ...] = ()

    def row(self, name: str) -> Row:
        for row in self.rows:
            if row.name == name:
                return row
        raise KeyError(name)

    def persons_of(self, row: Row) -> int:
        return self.persons if row.persons is None else row.persons

    def recognizer_of(self, row: Row) -> str:
        return self.evaluation.recognizer if row.recognizer is None else row.recognizer

    def trains_with(self, output: str) -> bool:
        """Whether the training commands name ``output`` (the data, or a path among the
        flags): a prerequisite the runs need before they train, not only to be evaluated."""
        target = Path(output)
        words = (self.data, *self.flags, *(flag for row in self.rows for flag in row.flags))
        return any(Path(word) == target for word in words)

    # --- command lines and hashes ------------------------------------------------------

    def train_flags(self, row: Row) -> tuple[str, ...]:
        """The table's flags, then the row's."""
        return (*self.flags, *row.flags)

    def train_argv(
        self, row: Row, seed: int, out: str | os.PathLike, threads: int | None = None,
        resume: bool = False,
    ) -> list[str]:  # fmt: skip
        """``main.py`` arguments that train (``resume``: continue) one (row, seed) run."""
        argv = ["train", "--data", self.data, "--persons", str(self.persons_of(row)),
                "--model", row.model, *self.train_flags(row),
                "--iterations", str(self.iterations), "--seed", str(seed), "--out", str(out)]  # fmt: skip
        if threads:
            argv += ["--threads", str(threads)]
        if resume:
            argv.append("--resume")
        return argv

    def evaluate_argv(
        self, row: Row, run: str | os.PathLike, out: str | os.PathLike, threads: int | None = None
    ) -> list[str]:
        """``main.py`` arguments that evaluate a finished run's model into ``out``."""
        e = self.evaluation
        argv = ["evaluate", "--checkpoint", str(Path(run) / "model.safetensors"),
                "--recognizer", self.recognizer_of(row),
                "--single-person-recognizer", e.single_person_recognizer,
                "--data", self.data, "--real", e.real, "--persons", str(self.persons_of(row)),
                "--per-class", str(e.per_class), "--repeats", str(e.repeats),
                "--seed", str(e.seed), "--no-progress", "--out", str(out)]  # fmt: skip
        if threads:
            argv += ["--threads", str(threads)]
        return argv

    def training_settings(self, row: Row) -> dict:
        """What a row's training depends on, the seed and the budget aside (raising the
        budget continues a run; changing anything here makes it another run)."""
        return {"data": self.data, "persons": self.persons_of(row), "model": row.model,
                "flags": list(self.train_flags(row))}  # fmt: skip

    def train_hash(self, row: Row, seed: int) -> str:
        """What one run folder's training depends on: the row's settings and the seed."""
        return _digest({**self.training_settings(row), "seed": seed})

    def run_key(self, row: Row) -> str:
        """The row's folder under RUNS, ``<data>-<P>p/<model>-<id>``: the same for every
        table's row that trains the same thing."""
        data = "synthetic" if self.data == "synthetic" else Path(self.data.split(":")[0]).name
        slug = re.sub(r"[^A-Za-z0-9_.-]+", "_", data) or "data"
        return f"{slug}-{self.persons_of(row)}p/{row.model}-{_digest(self.training_settings(row))[:10]}"

    def evaluation_hash(self, row: Row) -> str:
        """What a run's evaluation report depends on beyond its training: the budget and
        the evaluation settings."""
        e = self.evaluation
        return _digest(
            {
                "iterations": self.iterations,
                "recognizer": self.recognizer_of(row),
                "single_person_recognizer": e.single_person_recognizer,
                "real": e.real,
                "per_class": e.per_class,
                "repeats": e.repeats,
                "evaluation_seed": e.seed,
            }
        )

    def evaluation_file(self, row: Row, partial: bool = False) -> str:
        """The report's file name in a run folder (``partial``: while it is written)."""
        return f"evaluation-{self.evaluation_hash(row)[:12]}{'.partial' if partial else ''}.json"

    def row_hash(self, row: Row) -> str:
        """What a row's numbers depend on: training (every seed) and evaluation."""
        return _digest(
            {
                "train": [self.train_hash(row, seed) for seed in self.seeds],
                "evaluation": self.evaluation_hash(row),
            }
        )

    def command(self, runs: str | os.PathLike | None = None) -> str:
        """The runner command for this table (for the docs)."""
        extra = f" --runs {runs}" if runs else ""
        return f"python main.py experiment run {self.path.as_posix()}{extra}"


def _digest(value: dict) -> str:
    text = json.dumps(value, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


# --- reading a table file -------------------------------------------------------------


class _Fields:
    """Typed reads from one TOML table, errors naming the file and the dotted field."""

    def __init__(self, path: Path, where: str, table: object) -> None:
        self.path, self.where = path, where
        if not isinstance(table, dict):
            self.fail("", f"expected a table, got {_type_name(table)}")
        self.table: dict = table  # type: ignore[assignment]

    def name(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def fail(self, key: str, message: str):
        where = self.name(key) if key else self.where
        raise ExperimentConfigError(f"{self.path}: {where}: {message}")

    def check_keys(self, allowed: tuple[str, ...]) -> None:
        for key in self.table:
            if key not in allowed:
                self.fail(key, f"unknown field; expected one of {', '.join(allowed)}")

    def get(self, key: str, kind: type | tuple[type, ...], default=..., what: str = ""):
        if key not in self.table:
            if default is ...:
                self.fail(key, f"missing field ({what or _kind_name(kind)})")
            return default
        value = self.table[key]
        if isinstance(value, bool) and bool not in (kind if isinstance(kind, tuple) else (kind,)):
            self.fail(key, f"expected {what or _kind_name(kind)}, got a boolean")
        if not isinstance(value, kind):
            self.fail(key, f"expected {what or _kind_name(kind)}, got {_type_name(value)}")
        return value

    def integer(self, key: str, minimum: int, default=...) -> int:
        value = self.get(key, int, default, f"an integer ≥ {minimum}")
        if value < minimum:
            self.fail(key, f"expected an integer ≥ {minimum}, got {value}")
        return value

    def text(self, key: str, default=..., choices: tuple[str, ...] | None = None) -> str:
        value = self.get(key, str, default, "a string")
        if choices is not None and value not in choices:
            self.fail(key, f"expected one of {', '.join(choices)}, got {value!r}")
        if choices is None and default is ... and not value.strip():
            self.fail(key, "expected a non-empty string")
        return value

    def command_line(self, key: str, default=...) -> tuple[str, ...]:
        value = self.get(key, str, default, "a string of command-line arguments")
        try:
            return tuple(shlex.split(value))
        except ValueError as exc:
            self.fail(key, f"cannot split {value!r} into arguments ({exc})")

    def flags(self, key: str) -> tuple[str, ...]:
        tokens = self.command_line(key, "")
        for token in tokens:
            option = token.split("=", 1)[0]
            if option in RUNNER_OPTIONS:
                self.fail(key, f"{option} is set by the runner, not by a table's flags")
        return tokens


def _kind_name(kind) -> str:
    kinds = kind if isinstance(kind, tuple) else (kind,)
    names = {int: "an integer", float: "a number", str: "a string", list: "a list", dict: "a table"}
    return " or ".join(names.get(k, k.__name__) for k in kinds)


def _type_name(value: object) -> str:
    names = {bool: "a boolean", int: "an integer", float: "a number", str: "a string",
             list: "a list", dict: "a table"}  # fmt: skip
    return names.get(type(value), type(value).__name__)


# check_train(argv, expected): ``expected`` holds the values the runner gives its own
# options (data, persons, model, iterations, seed, out), which the flags may not change.
TrainCheck = Callable[[list[str], dict], None]


def load_table(path: str | os.PathLike, check_train: TrainCheck | None = None) -> TableConfig:
    """Read and check a table file. ``check_train(argv, expected)`` (from the front-end)
    is given each row's ``train`` arguments and raises ``ValueError`` for arguments the
    train command would refuse (an unknown model, a flag that model does not take); its
    message is reported against the row."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ExperimentConfigError(f"{path}: cannot read the table file ({exc})") from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ExperimentConfigError(f"{path}: not valid TOML ({exc})") from None
    top = _Fields(path, "", raw)
    top.check_keys(
        ("title", "paper_source", "data", "training", "evaluation", "rows", "prerequisites")
    )
    data = _Fields(path, "data", top.get("data", dict, what="a table [data]"))
    data.check_keys(("data", "persons"))
    training = _Fields(path, "training", top.get("training", dict, what="a table [training]"))
    training.check_keys(("iterations", "seeds", "flags", "budget_note"))
    seeds = training.get("seeds", list, what="a list of at least 2 integer seeds")
    if len(seeds) < 2 or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds):
        training.fail("seeds", f"expected a list of at least 2 integer seeds, got {seeds!r}")
    if len(set(seeds)) != len(seeds) or min(seeds) < 0:
        training.fail("seeds", f"expected distinct seeds ≥ 0, got {seeds!r}")
    evaluation = _Fields(
        path, "evaluation", top.get("evaluation", dict, what="a table [evaluation]")
    )
    evaluation.check_keys(
        ("recognizer", "single_person_recognizer", "real", "per_class", "repeats", "seed")
    )
    settings = EvaluationSettings(
        recognizer=evaluation.text("recognizer"),
        real=evaluation.text("real", choices=REAL_SPLITS),
        per_class=evaluation.integer("per_class", 2),
        single_person_recognizer=evaluation.text("single_person_recognizer", "auto"),
        repeats=evaluation.integer("repeats", 1, 20),
        seed=evaluation.integer("seed", 0, 0),
    )
    raw_rows = top.get("rows", list, what="a list of [[rows]]")
    if not raw_rows:
        top.fail("rows", "expected at least one [[rows]] entry")
    rows = []
    for index, raw_row in enumerate(raw_rows):
        rows.append(_read_row(_Fields(path, f"rows[{index}]", raw_row)))
    names = [row.name for row in rows]
    for index, name in enumerate(names):
        if names.index(name) != index:
            raise ExperimentConfigError(f"{path}: rows[{index}].name: {name!r} is used twice")
    config = TableConfig(
        path=path,
        name=path.stem,
        title=top.text("title"),
        data=data.text("data"),
        persons=data.integer("persons", 1),
        iterations=training.integer("iterations", 1),
        seeds=tuple(seeds),
        flags=training.flags("flags"),
        evaluation=settings,
        rows=tuple(rows),
        paper_source=top.text("paper_source", ""),
        budget_note=training.text("budget_note", ""),
        prerequisites=tuple(
            _read_prerequisite(_Fields(path, f"prerequisites[{index}]", raw))
            for index, raw in enumerate(top.get("prerequisites", list, [], "a list of tables"))
        ),
    )
    if any(row.paper for row in rows) and not config.paper_source:
        top.fail("paper_source", "missing field (a string naming where the paper's numbers are)")
    if check_train is not None:
        for index, row in enumerate(rows):
            where = f"rows[{index}] ({row.name})"
            seed = config.seeds[0]
            expected = {"data": config.data, "persons": config.persons_of(row),
                        "model": row.model, "iterations": config.iterations, "seed": seed,
                        "out": "RUN"}  # fmt: skip
            try:
                check_train(config.train_argv(row, seed, "RUN"), expected)
            except ValueError as exc:
                raise ExperimentConfigError(f"{path}: {where}: {exc}") from None
    return config


def _read_prerequisite(fields: _Fields) -> Prerequisite:
    fields.check_keys(("output", "command"))
    output = fields.text("output")
    argv = fields.command_line("command")
    if not argv or argv[0] not in PREREQUISITE_COMMANDS:
        fields.fail("command", f"expected a main.py command line starting with one of "
                    f"{', '.join(PREREQUISITE_COMMANDS)}, got {shlex.join(argv)!r}")  # fmt: skip
    outs = [argv[i + 1] for i, arg in enumerate(argv[:-1]) if arg == "--out"]
    if outs != [output]:
        fields.fail("command", f"expected exactly one '--out {output}' (the output), got "
                    f"{shlex.join(argv)!r}")  # fmt: skip
    return Prerequisite(output=output, argv=argv)


def _read_row(fields: _Fields) -> Row:
    fields.check_keys(("name", "label", "model", "flags", "persons", "recognizer", "paper"))
    name = fields.text("name")
    if not NAME_PATTERN.fullmatch(name):
        fields.fail("name", f"expected lower-case letters, digits, '-' or '_', got {name!r}")
    paper = fields.get("paper", dict, {}, "a table of the paper's numbers")
    for key, value in paper.items():
        if key not in PAPER_COLUMNS:
            fields.fail(
                f"paper.{key}", f"unknown column; expected one of {', '.join(PAPER_COLUMNS)}"
            )
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            fields.fail(f"paper.{key}", f"expected a number, got {_type_name(value)}")
    persons = fields.get("persons", int, None, "an integer ≥ 1")
    if persons is not None and persons < 1:
        fields.fail("persons", f"expected an integer ≥ 1, got {persons}")
    return Row(
        name=name,
        label=fields.text("label", name),
        model=fields.text("model"),
        flags=fields.flags("flags"),
        persons=persons,
        recognizer=fields.get("recognizer", str, None, "a string"),
        paper={k: float(v) for k, v in paper.items()},
    )
