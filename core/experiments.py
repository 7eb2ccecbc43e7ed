"""Experiment tables: one of the paper's tables as a small TOML file, and its results.

A table file names the data (``--data``, ``--persons``), the iteration budget, the seeds,
the evaluation settings, and the rows (a name, a ``--model`` and extra ``train`` flags,
and the paper's numbers for that row). This module reads and checks such a file
(`load_table`), builds each (row, seed) run's ``main.py train`` and ``main.py evaluate``
command lines and hashes, reads what a run folder holds (`run_state`), aggregates the
evaluation reports over seeds (`aggregate`: mean, sample standard deviation, n) and renders
the table as Markdown (`table_markdown`). It starts no processes: `cli/experiment.py`
schedules them.

Run folders are shared between tables: ``RUNS/<data>-<P>p/<model>-<id>/seed<k>/``, where
``<id>`` hashes what the training depends on (data, persons, model, flags), so that a row
that two tables hold (the complete model of Tables 1 and 3, of Tables 2, 4 and 5) is trained
once. A folder holds the train command's files, plus ``experiment.json`` (the training
settings and hash), ``experiment.lock`` while a runner works on it, and one
``evaluation-<id>.json`` per set of evaluation settings (the evaluate report, stamped under
``"experiment"`` with the training and evaluation hashes and the budget).

Run folders are a cache (gitignored, lost with the machine); what a finished run leaves for
the record is its *results folder*, ``RESULTS/<data>-<P>p/<model>-<id>/seed<k>/``
(committed: `archive_run`): the stamped evaluation report, the cost records, the training
marker and ``metrics.jsonl``. A run whose stamped report is there counts as done whether or
not its run folder still exists, so a table is never retrained because a machine was.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import shlex
import tomllib
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

from core.atomic import write_text_atomic
from core.run_folder import TRAINING_STATE

EXPERIMENT_FILE = "experiment.json"
LOCK_FILE = "experiment.lock"
COSTS_FILE = "costs.jsonl"  # one line per train / evaluate subprocess: wall and CPU time
MODEL_DESCRIPTION = "model.json"
METRICS_FILE = "metrics.jsonl"
RUN_DESCRIPTION = "run.json"  # the train command's settings, with the precision it resolved
# what a finished run keeps in its results folder besides its evaluation reports
RESULT_FILES = (EXPERIMENT_FILE, COSTS_FILE, METRICS_FILE, RUN_DESCRIPTION)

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
class Metric:
    """One column of our results: ``key`` in the table JSON, read by ``read(report, side)``
    from an evaluation report for ``side`` "generated" or "real". An ``optional`` column is
    shown only when some finished report has it."""

    key: str
    label: str
    digits: int
    read: Callable[[dict, str], float | None]
    optional: bool = False


def _score(read: Callable[[dict], float | None]) -> Callable[[dict, str], float | None]:
    """A recogniser score, read from the report's ``generated`` / ``real`` section."""
    return lambda report, side: read(report[side])


def _median_distance(block: str) -> Callable[[dict, str], float | None]:
    """The median distance in metres of a report's distance block (``memorisation``: to the
    nearest training clip; ``separation``: between the closest two persons) for one side;
    None in reports from before the block was written."""
    return lambda report, side: (report.get(block) or {}).get(f"{side}_median_m")


METRICS = (
    Metric("accuracy", "Accuracy (%) ↑", 2, _score(lambda m: 100.0 * m["accuracy"])),
    Metric("fid_w", "FID_w ↓", 3, _score(lambda m: m["fid_w"])),
    Metric("fid_m", "FID_m ↓", 3, _score(lambda m: m["fid_m"])),
    Metric("fid_a", "FID^a ↓", 3, _score(lambda m: m.get("fid_a")), optional=True),
    Metric("diversity", "Diversity →", 3, _score(lambda m: m["diversity"]["mean"])),
    Metric("multimodality", "Multimodality →", 3, _score(lambda m: m["multimodality"]["mean"])),
    Metric(
        "nearest_clip", "Nearest clip (m) →", 3, _median_distance("memorisation"), optional=True
    ),
    Metric("closest_pair", "Closest pair (m) →", 3, _median_distance("separation"), optional=True),
)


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


# --- run folders ----------------------------------------------------------------------


def run_folder(runs: str | os.PathLike, config: TableConfig, row: Row, seed: int) -> Path:
    return Path(runs) / config.run_key(row) / f"seed{seed}"


@dataclass(frozen=True)
class RunState:
    """What one (row, seed) run folder holds.

    ``status``: ``done`` (trained to the budget, evaluation stamped with the row's hash),
    ``trained`` (at the budget, evaluation missing or out of date), ``partial`` (a
    checkpoint below the budget: resume it), ``missing`` (nothing usable yet),
    ``running`` (a live runner holds its lock) or ``conflict`` (the folder holds another
    run: other settings, or trained past the budget; ``detail`` says which)."""

    row: str
    seed: int
    path: Path
    status: str
    iteration: int | None = None
    detail: str = ""
    results: Path | None = None  # the results folder holding its stamped report, if one does


def _read_json(path: Path) -> dict | None:
    try:
        value = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return value if isinstance(value, dict) else None


def lock_holder(run: Path) -> int | None:
    """The pid of the live process holding ``run``'s lock, or None (also when that is
    this process)."""
    try:
        pid = int((run / LOCK_FILE).read_text(encoding="utf-8").split()[0])
    except (OSError, ValueError, IndexError):
        return None
    if pid == os.getpid():
        return None
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return None
    except PermissionError:
        return pid
    return pid


def trained_iteration(run: Path) -> int | None:
    """The iteration of the run's last checkpoint (from ``model.json``), or None."""
    info = _read_json(run / MODEL_DESCRIPTION)
    if info is None or not (run / TRAINING_STATE).is_file():
        return None
    iteration = info.get("iteration")
    return iteration if isinstance(iteration, int) else None


def record_cost(run: Path, argv: list[str], wall_s: float, cpu_s: float | None, code: int,
                cpu_model: str) -> None:  # fmt: skip
    """Append one subprocess's cost to ``run/costs.jsonl``."""
    line = {"command": argv[0], "argv": argv, "exit_status": code, "wall_s": round(wall_s, 3),
            "cpu_s": None if cpu_s is None else round(cpu_s, 3), "cpu": cpu_model}  # fmt: skip
    with open(run / COSTS_FILE, "a", encoding="utf-8") as stream:
        stream.write(json.dumps(line) + "\n")


def run_costs(run: Path) -> dict | None:
    """CPU seconds the run's ``train`` and ``evaluate`` subprocesses used (every attempt,
    interrupted ones included), their wall time, the CPU's model name and the precision the
    training ran in (``run.json``; "" when unknown); None when the runner recorded none."""
    try:
        lines = (run / COSTS_FILE).read_text(encoding="utf-8").splitlines()
    except OSError:
        return None
    totals: dict = {"train_cpu_s": 0.0, "evaluate_cpu_s": 0.0, "wall_s": 0.0, "cpu": ""}
    for line in lines:
        try:
            cost = json.loads(line)
        except ValueError:
            continue  # a torn last line
        if isinstance(cost, dict) and cost.get("command") in ("train", "evaluate"):
            totals[f"{cost['command']}_cpu_s"] += float(cost.get("cpu_s") or 0.0)
            totals["wall_s"] += float(cost.get("wall_s") or 0.0)
            totals["cpu"] = str(cost.get("cpu") or totals["cpu"])
    training = (_read_json(run / RUN_DESCRIPTION) or {}).get("training")
    resolved = training.get("resolved_precision") if isinstance(training, dict) else None
    totals["precision"] = str(resolved.get("precision", "")) if isinstance(resolved, dict) else ""
    return totals


def evaluation_stamp(config: TableConfig, row: Row, seed: int) -> dict:
    """What `stamp_evaluation` adds to a finished run's evaluation report."""
    return {"train_hash": config.train_hash(row, seed),
            "evaluation_hash": config.evaluation_hash(row), "iterations": config.iterations}  # fmt: skip


def results_folder(results: str | os.PathLike, config: TableConfig, row: Row, seed: int) -> Path:
    return Path(results) / config.run_key(row) / f"seed{seed}"


def archived_report(
    results: str | os.PathLike | None, config: TableConfig, row: Row, seed: int
) -> dict | None:
    """The run's stamped evaluation report from its results folder, when it is there and
    carries this table's stamp (training and evaluation hashes, budget); else None."""
    if results is None:
        return None
    report = _read_json(results_folder(results, config, row, seed) / config.evaluation_file(row))
    if report is None or report.get("experiment") != evaluation_stamp(config, row, seed):
        return None
    return report


def archive_run(results: str | os.PathLike, config: TableConfig, row: Row, seed: int,
                run: Path) -> Path:  # fmt: skip
    """Copy a finished run's stamped evaluation report and `RESULT_FILES` from its run
    folder into its results folder (each file atomically); returns that folder."""
    folder = results_folder(results, config, row, seed)
    folder.mkdir(parents=True, exist_ok=True)
    for name in (config.evaluation_file(row), *RESULT_FILES):
        if (run / name).is_file():
            write_text_atomic(folder / name, (run / name).read_text(encoding="utf-8"))
    return folder


def run_state(runs: str | os.PathLike, config: TableConfig, row: Row, seed: int,
              results: str | os.PathLike | None = None) -> RunState:  # fmt: skip
    """What the (row, seed) run holds; ``done`` also when only its results folder (under
    ``results``) holds its stamped report (``detail`` then names that folder)."""
    run = run_folder(runs, config, row, seed)
    iteration = trained_iteration(run)

    def state(status: str, detail: str = "") -> RunState:
        return RunState(row.name, seed, run, status, iteration, detail)

    if archived_report(results, config, row, seed) is not None:
        kept = results_folder(results, config, row, seed)
        return RunState(row.name, seed, run, "done", iteration, f"results in {kept}", kept)
    marker = _read_json(run / EXPERIMENT_FILE)
    if marker is None and (run / TRAINING_STATE).exists():
        return state("conflict", f"{run} holds a run the experiment runner did not start")
    if marker is not None and marker.get("train_hash") != config.train_hash(row, seed):
        return state(
            "conflict",
            f"{run} was trained with other settings (data, persons, model, flags or seed); "
            "remove it to train this row again",
        )
    if iteration is not None and iteration > config.iterations:
        return state(
            "conflict", f"{run} is trained to {iteration} iterations, past the budget of "
            f"{config.iterations} (another table trains it further?)"
        )  # fmt: skip
    if lock_holder(run) is not None:
        return state("running")
    if iteration == config.iterations:
        report = _read_json(run / config.evaluation_file(row))
        if report is not None and report.get("experiment") == evaluation_stamp(config, row, seed):
            return state("done")
        return state("trained")
    if iteration is not None:
        return state("partial")
    return state("missing")


def table_states(runs: str | os.PathLike, config: TableConfig,
                 results: str | os.PathLike | None = None) -> list[RunState]:  # fmt: skip
    return [run_state(runs, config, row, seed, results) for row in config.rows
            for seed in config.seeds]  # fmt: skip


def write_marker(config: TableConfig, row: Row, seed: int, run: Path) -> None:
    """``experiment.json``: what the folder trains (settings, seed, hash, command)."""
    marker = {**config.training_settings(row), "seed": seed,
              "train_hash": config.train_hash(row, seed),
              "train_argv": config.train_argv(row, seed, run)}  # fmt: skip
    write_text_atomic(run / EXPERIMENT_FILE, json.dumps(marker, indent=2) + "\n")


def stamp_evaluation(config: TableConfig, row: Row, seed: int, run: Path) -> Path:
    """Move the partial report to ``config.evaluation_file(row)``, stamped."""
    partial = run / config.evaluation_file(row, partial=True)
    report = _read_json(partial)
    if report is None:
        raise ValueError(f"{partial}: not a JSON evaluation report")
    report["experiment"] = evaluation_stamp(config, row, seed)
    final = run / config.evaluation_file(row)
    write_text_atomic(final, json.dumps(report, indent=2) + "\n")
    partial.unlink()
    return final


def _finished_folders(runs, config, results):
    """(row name, seed, folder holding its stamped report) of every finished run: the
    results folder where it holds the report, else the run folder."""
    for state in table_states(runs, config, results):
        if state.status == "done":
            yield state.row, state.seed, state.results or state.path


def finished_evaluations(
    runs: str | os.PathLike, config: TableConfig, results: str | os.PathLike | None = None
) -> dict[str, dict[int, dict]]:
    """The stamped evaluation reports of the table's finished runs: row → seed → report."""
    found: dict[str, dict[int, dict]] = {row.name: {} for row in config.rows}
    for name, seed, folder in _finished_folders(runs, config, results):
        report = _read_json(folder / config.evaluation_file(config.row(name)))
        if report is not None:
            found[name][seed] = report
    return found


def finished_costs(
    runs: str | os.PathLike, config: TableConfig, results: str | os.PathLike | None = None
) -> dict[str, dict[int, dict]]:
    """`run_costs` of the table's finished runs that have them: row → seed → costs."""
    found: dict[str, dict[int, dict]] = {row.name: {} for row in config.rows}
    for name, seed, folder in _finished_folders(runs, config, results):
        costs = run_costs(folder)
        if costs is not None:
            found[name][seed] = costs
    return found


def archive_finished(
    runs: str | os.PathLike, config: TableConfig, results: str | os.PathLike
) -> list[Path]:
    """`archive_run` for every finished run whose results folder lacks its report."""
    return [
        archive_run(results, config, config.row(state.row), state.seed, state.path)
        for state in table_states(runs, config, results)
        if state.status == "done" and state.results is None
    ]


# --- aggregation and rendering --------------------------------------------------------


def summarise(values: list[float]) -> dict:
    """Mean, sample standard deviation (ddof 1; None for one value) and n."""
    n = len(values)
    if n == 0:
        return {"mean": None, "std": None, "n": 0, "values": []}
    mean = math.fsum(values) / n
    std = math.sqrt(math.fsum((v - mean) ** 2 for v in values) / (n - 1)) if n > 1 else None
    return {"mean": mean, "std": std, "n": n, "values": list(values)}


def _metric_values(reports: list[dict], section: str, metric: Metric) -> list[float]:
    values = [metric.read(report, section) for report in reports]
    return [float(v) for v in values if v is not None]


def aggregate(
    config: TableConfig,
    evaluations: dict[str, dict[int, dict]],
    costs: dict[str, dict[int, dict]] | None = None,
) -> dict:
    """The table as JSON: per row, each metric's mean / std / n over the finished seeds,
    the paper's numbers, what the finished runs cost (``costs``: `finished_costs`), and
    the real reference row (over every finished report)."""
    costs = costs or {}
    every = [r for row in config.rows for _, r in sorted(evaluations.get(row.name, {}).items())]
    metrics = [m for m in METRICS if not m.optional or any(
        m.read(r, "generated") is not None for r in every)]  # fmt: skip
    rows = []
    for row in config.rows:
        done = evaluations.get(row.name, {})
        reports = [done[seed] for seed in sorted(done)]
        rows.append({
            "name": row.name,
            "label": row.label,
            "model": row.model,
            "flags": list(config.train_flags(row)),
            "persons": config.persons_of(row),
            "row_hash": config.row_hash(row),
            "seeds": sorted(done),
            "metrics": {m.key: summarise(_metric_values(reports, "generated", m)) for m in metrics},
            "paper": dict(row.paper),
            "cost": _cost_summary(list(costs.get(row.name, {}).values())),
        })  # fmt: skip
    table = {
        "table": config.name,
        "title": config.title,
        "config": config.path.as_posix(),
        "data": config.data,
        "persons": config.persons,
        "iterations": config.iterations,
        "seeds": list(config.seeds),
        "evaluation": asdict(config.evaluation),
        "paper_source": config.paper_source,
        "metrics": [{"key": m.key, "label": m.label} for m in metrics],
        "real": {m.key: summarise(_metric_values(every, "real", m)) for m in metrics},
        "rows": rows,
    }
    table["recognizers"] = _recognizers_used(every)
    table["cost"] = _cost_summary([c for row in costs.values() for c in row.values()])
    table["cost"]["finished_runs"] = sum(len(r["seeds"]) for r in rows)
    table["orderings"] = orderings(table)
    return table


def _recognizers_used(reports: list[dict]) -> list[dict]:
    """Each (recogniser, single-person recogniser) pair of weights the reports were scored
    with (by sha256; None in reports from before it was recorded), and how many reports
    used it: more than one pair means the runs are not comparable as they are."""
    names = ("recognizer", "recognizer_sha256", "single_person_recognizer",
             "single_person_recognizer_sha256")  # fmt: skip
    used: dict[tuple, dict] = {}
    for report in reports:
        pair = {name: report.get(name) for name in names}
        entry = used.setdefault(tuple(pair.values()), {**pair, "reports": 0})
        entry["reports"] += 1
    return list(used.values())


def _recognizers_that_changed(used: list[dict]) -> list[str]:
    """The recogniser paths that scored the reports with more than one set of weights."""
    digests: dict[str, set[str]] = {}
    for entry in used:
        for key in ("recognizer", "single_person_recognizer"):
            if entry.get(key) and entry.get(f"{key}_sha256"):
                digests.setdefault(entry[key], set()).add(entry[f"{key}_sha256"])
    return sorted(path for path, found in digests.items() if len(found) > 1)


def _cost_summary(costs: list[dict]) -> dict:
    """CPU hours of training and of evaluation summed over runs, and how many had costs."""
    return {
        "train_cpu_h": math.fsum(c["train_cpu_s"] for c in costs) / 3600,
        "evaluate_cpu_h": math.fsum(c["evaluate_cpu_s"] for c in costs) / 3600,
        "recorded_runs": len(costs),
        "cpus": sorted({c["cpu"] for c in costs if c["cpu"]}),
        "precisions": sorted({c.get("precision", "") for c in costs} - {""}),
    }


def _cell(summary: dict, digits: int) -> str:
    if summary["n"] == 0:
        return "—"
    if summary["std"] is None:
        return f"{summary['mean']:.{digits}f} (n = 1)"
    return f"{summary['mean']:.{digits}f} ± {summary['std']:.{digits}f}"


# the paper's column each of our metrics is compared with, and whether higher is better
PAPER_COUNTERPART = {
    "accuracy": ("accuracy", True),
    "fid_w": ("fid_w", False),
    "fid_m": ("fid_m", False),
    "fid_a": ("fid_a_w", False),  # ours is over all samples: the paper's FID^a_w
}


def orderings(table: dict) -> list[dict]:
    """Every pair of rows (with the same number of persons) that the paper ranks on a
    metric we measure, and what our seeds say about that ranking: ``holds`` or
    ``reversed`` when the two means differ by more than the sum of the two sample standard
    deviations, ``within spread`` when they do not, ``not measured`` below two seeds."""
    found = []
    keys = {m["key"] for m in table["metrics"]}
    for key, (paper_key, higher) in PAPER_COUNTERPART.items():
        if key not in keys:
            continue
        rows = [r for r in table["rows"] if paper_key in r["paper"] or (
            paper_key == "fid_a_w" and "fid_a" in r["paper"])]  # fmt: skip
        for i, first in enumerate(rows):
            for second in rows[i + 1 :]:
                if first["persons"] != second["persons"]:
                    continue
                paper = [
                    r["paper"].get(paper_key, r["paper"].get("fid_a")) for r in (first, second)
                ]
                if paper[0] == paper[1]:
                    continue
                better, worse = (
                    (first, second) if (paper[0] > paper[1]) == higher else (second, first)
                )
                a, b = better["metrics"][key], worse["metrics"][key]
                if a["n"] < 2 or b["n"] < 2:
                    verdict = "not measured"
                else:
                    gap = (a["mean"] - b["mean"]) * (1 if higher else -1)
                    if abs(gap) <= a["std"] + b["std"]:
                        verdict = "within spread"
                    else:
                        verdict = "holds" if gap > 0 else "reversed"
                found.append({"metric": key, "better": better["name"], "worse": worse["name"],
                              "verdict": verdict})  # fmt: skip
    return found


def _orderings_markdown(table: dict) -> list[str]:
    found = table["orderings"]
    if not found:
        return []
    labels = {row["name"]: row["label"] for row in table["rows"]}
    names = {m["key"]: m["label"] for m in table["metrics"]}
    lines = [
        "The paper's orderings, pair by pair: *holds* / *reversed* where our two means differ",
        "by more than the sum of their sample standard deviations, *within spread* where not.",
        "",
        "| metric | the paper ranks better | than | here |",
        "|---|---|---|---|",
    ]
    for o in found:
        lines.append(f"| {names[o['metric']]} | {labels[o['better']]} | {labels[o['worse']]} | "
                     f"{o['verdict']} |")  # fmt: skip
    counts = {v: sum(o["verdict"] == v for o in found) for v in
              ("holds", "reversed", "within spread", "not measured")}  # fmt: skip
    lines += ["", "Of " + f"{len(found)} pairs: " + ", ".join(
        f"{n} {v}" for v, n in counts.items() if n) + ".", ""]  # fmt: skip
    return lines


def table_markdown(table: dict) -> str:
    """The table JSON of `aggregate` as Markdown: ours (mean ± sample std over seeds, n)
    next to the paper's numbers."""
    digits = {m.key: m.digits for m in METRICS}
    metrics = table["metrics"]
    paper_keys = [k for k in PAPER_COLUMNS if any(k in row["paper"] for row in table["rows"])]
    header = ["row", "n", *(m["label"] for m in metrics), *(PAPER_COLUMNS[k] for k in paper_keys)]
    lines = [
        f"### {table['title']}",
        "",
        f"`{table['config']}`: data `{table['data']}`, {table['persons']} person(s), "
        f"{table['iterations']:,} iterations per run, seeds {', '.join(map(str, table['seeds']))}; "
        "mean ± sample standard deviation over the finished seeds (n). "
        f"Paper's numbers: {table['paper_source'] or 'none given'}.",
        "",
        "| " + " | ".join(header) + " |",
        "|---|" + "---:|" * (len(header) - 1),
    ]
    real = table["real"]
    n_real = max((s["n"] for s in real.values()), default=0)
    cells = [_cell(real[m["key"]], digits[m["key"]]) for m in metrics]
    lines.append(
        "| Real (reference) | "
        + " | ".join([str(n_real), *cells, *([""] * len(paper_keys))])
        + " |"
    )
    missing = []
    for row in table["rows"]:
        n = len(row["seeds"])
        if n == 0:
            missing.append(row["label"])
        cells = [_cell(row["metrics"][m["key"]], digits[m["key"]]) for m in metrics]
        paper = [f"{row['paper'][k]:g}" if k in row["paper"] else "" for k in paper_keys]
        lines.append(f"| {row['label']} | {n} | " + " | ".join([*cells, *paper]) + " |")
    lines.append("")
    if missing:
        lines += [f"Not yet measured in this repository: {', '.join(missing)}.", ""]
    cost = table.get("cost")
    if cost and cost["recorded_runs"]:
        lines += [
            f"What the finished runs cost: training {cost['train_cpu_h']:.2f} CPU-hours, "
            f"evaluation {cost['evaluate_cpu_h']:.2f} CPU-hours, recorded for "
            f"{cost['recorded_runs']} of {cost['finished_runs']} finished runs (a run another "
            f"table shares is counted in each), on {', '.join(cost['cpus']) or 'an unnamed CPU'}"
            + (f", trained in {', '.join(cost['precisions'])}" if cost.get("precisions") else "")
            + ".",
            "",
        ]
    changed = _recognizers_that_changed(table.get("recognizers", []))
    if changed:
        lines += [
            f"**Warning:** the finished runs were scored with different weights under the same "
            f"recogniser path ({', '.join(changed)}; sha256 in the JSON, `recognizers`): a "
            "recogniser retrained on another machine is not the same one, so their rows are "
            "not comparable as they are.",
            "",
        ]
    lines += _orderings_markdown(table)
    return "\n".join(lines)
