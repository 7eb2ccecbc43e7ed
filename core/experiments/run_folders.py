"""Run folders and results folders of a table's (row, seed) runs: what each holds, its
lock, its cost records, its stamped evaluation report and the copy of it that is committed.
"""

from __future__ import annotations

import json
import os
import statistics
from dataclasses import dataclass
from pathlib import Path

from core.atomic import write_text_atomic
from core.experiments.table_file import Row, TableConfig
from core.run_folder import TRAINING_STATE

EXPERIMENT_FILE = "experiment.json"
LOCK_FILE = "experiment.lock"
COSTS_FILE = "costs.jsonl"  # one line per train / evaluate subprocess: wall and CPU time
MODEL_DESCRIPTION = "model.json"
METRICS_FILE = "metrics.jsonl"
RUN_DESCRIPTION = "run.json"  # the train command's settings, with the precision it resolved
# what a finished run keeps in its results folder besides its evaluation reports
RESULT_FILES = (EXPERIMENT_FILE, COSTS_FILE, METRICS_FILE, RUN_DESCRIPTION)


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


def logged_progress(run: Path, last: int = 10) -> tuple[int, float | None] | None:
    """The latest iteration the training logged to ``metrics.jsonl`` (ahead of the last
    checkpoint while it runs) and the median wall seconds of one iteration over its
    ``last`` logged iterations (None when none is timed); None without a logged iteration."""
    try:
        lines = (run / METRICS_FILE).read_text(encoding="utf-8").splitlines()
    except OSError:
        return None
    iteration, seconds = None, []
    for line in reversed(lines):
        try:
            entry = json.loads(line)
        except ValueError:
            continue  # a torn last line
        if not isinstance(entry, dict) or not isinstance(entry.get("iteration"), int):
            continue
        if iteration is None:
            iteration = entry["iteration"]
        if isinstance(entry.get("seconds"), (int, float)) and entry["seconds"] > 0:
            seconds.append(float(entry["seconds"]))
        if len(seconds) == last:
            break
    if iteration is None:
        return None
    return iteration, statistics.median(seconds) if seconds else None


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


def recognizer_files(config: TableConfig, row: Row) -> dict[str, Path]:
    """The recogniser files the row's evaluation scores with, by report field
    (``"recognizer"``, ``"single_person_recognizer"``): ``"default"`` resolved to the
    shipped one; ``"auto"`` and ``"none"`` name no file."""
    from core.recognition import default_recognizer_path  # torch, only when a report is read

    specs = {"recognizer": (config.recognizer_of(row), config.persons_of(row)),
             "single_person_recognizer": (config.evaluation.single_person_recognizer, 1)}  # fmt: skip
    files = {}
    for key, (spec, persons) in specs.items():
        if spec == "default":
            files[key] = default_recognizer_path(persons)
        elif spec not in ("auto", "none"):
            files[key] = Path(spec)
    return files


_digests: dict[tuple, str] = {}  # (path, size, mtime) → sha256: status reads many reports


def _sha256_of(path: Path) -> str | None:
    from core.data.cache import file_sha256

    try:
        stat = path.stat()
    except OSError:
        return None
    key = (str(path.resolve()), stat.st_size, stat.st_mtime_ns)
    if key not in _digests:
        _digests[key] = file_sha256(path)
    return _digests[key]


def rescored_recognizers(report: dict, config: TableConfig, row: Row) -> list[str]:
    """The recogniser files of the row whose weights are not the ones the report was scored
    with (its recorded sha256): retrained since, on another machine or another precision,
    so the report no longer counts. A file not there yet, or a report that recorded no
    sha256, is not held against it."""
    changed = []
    for key, path in recognizer_files(config, row).items():
        recorded = report.get(f"{key}_sha256")
        now = _sha256_of(path) if recorded else None
        if now is not None and now != recorded:
            changed.append(str(path))
    return changed


def results_folder(results: str | os.PathLike, config: TableConfig, row: Row, seed: int) -> Path:
    return Path(results) / config.run_key(row) / f"seed{seed}"


def archived_report(
    results: str | os.PathLike | None, config: TableConfig, row: Row, seed: int
) -> dict | None:
    """The run's stamped evaluation report from its results folder, when it is there,
    carries this table's stamp (training and evaluation hashes, budget) and was scored by
    the recognisers' present weights; else None."""
    return _archived(results, config, row, seed)[0]


def _archived(results, config: TableConfig, row: Row, seed: int) -> tuple[dict | None, str]:
    """`archived_report`, and why a stamped report there does not count ("" if none is)."""
    if results is None:
        return None, ""
    folder = results_folder(results, config, row, seed)
    report, changed = _stamped_report(folder, config, row, seed)
    if changed:
        return None, f"{folder}: scored with other weights of {', '.join(changed)}"
    return report, ""


def _stamped_report(folder: Path, config: TableConfig, row: Row, seed: int):
    """The report in ``folder`` that carries this table's stamp (else None), and the
    recogniser files holding other weights since it was scored (`rescored_recognizers`;
    it counts only without any)."""
    report = _read_json(folder / config.evaluation_file(row))
    if report is None or report.get("experiment") != evaluation_stamp(config, row, seed):
        return None, []
    return report, rescored_recognizers(report, config, row)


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

    archived, stale = _archived(results, config, row, seed)
    if archived is not None:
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
        report, changed = _stamped_report(run, config, row, seed)
        if report is not None and not changed:
            return state("done")
        if changed:
            return state("trained", f"evaluated with other weights of {', '.join(changed)}")
        return state("trained", stale)
    if iteration is not None:
        return state("partial", stale)
    return state("missing", stale)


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
