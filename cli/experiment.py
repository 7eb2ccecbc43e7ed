"""``main.py experiment run|status|table CONFIG``: one of the paper's tables from its table
file (`core.experiments` reads it and renders the results).

``run`` trains every (row, seed) that is not finished, each as a ``main.py train``
subprocess (``--resume`` where a checkpoint below the budget exists), evaluates each
trained run with ``main.py evaluate``, and writes the table anew after each evaluation
(so a runner stopped by SIGTERM leaves it current) and once more at its end. The
subprocesses' output goes to the run folder's ``train.log`` / ``evaluate.log``; the runner
prints one line per event.
A finished run (at the budget, its evaluation stamped with the row's hash) is never
retrained; its results are copied to the committed results folder, where they count as
finished on a machine that never had the run folder. A table's ``[[prerequisites]]``
(``prepare`` / ``train-recognizer`` commands) are run where their outputs are missing:
those the trainings need (the data) first, the others (recognisers) in a job slot of their
own beside the first trainings, whose evaluations wait for them. ``--rows`` picks rows and
their order, ``--seeds`` the seeds (to plan runs that finish within a session). ``status``
lists the runs; ``table`` rewrites the Markdown, JSON and figure from the finished
evaluations only, and will not replace a table that lists more finished runs than it
finds. Bad table files are one-line errors (exit 2) before anything is started or written.

Nothing here imports torch at module level; checking a table's flags builds the ``train``
parser of `cli.commands` (which does).
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import shlex
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path

from core.atomic import write_text_atomic
from core.experiments.run_folders import (
    LOCK_FILE,
    archive_finished,
    archive_run,
    finished_costs,
    finished_evaluations,
    lock_holder,
    logged_progress,
    recognizer_files,
    record_cost,
    run_state,
    stamp_evaluation,
    table_states,
    write_marker,
)
from core.experiments.table_file import (
    ExperimentConfigError,
    Prerequisite,
    Row,
    TableConfig,
    load_table,
)
from core.experiments.tabulation import aggregate, table_markdown
from core.run_folder import TRAINING_STATE

ROOT = Path(__file__).resolve().parents[1]
MAIN_COMMAND = (sys.executable, str(ROOT / "main.py"))
DEFAULT_RUNS = Path("runs") / "experiments"  # gitignored
DEFAULT_TABLES = Path("docs") / "tables"
DEFAULT_RESULTS = Path("experiments") / "results"  # committed: what finished runs leave
PREREQUISITES_FOLDER = "_prerequisites"  # under RUNS: logs and costs of the inputs made
RUN_FAILED = 1
# named specs that are not files
NAMED_RECOGNIZERS = ("default", "auto", "none")


def add_experiment_subcommand(sub: argparse._SubParsersAction) -> None:
    e = sub.add_parser(
        "experiment", help="train, evaluate and tabulate a paper table from experiments/*.toml"
    )
    actions = e.add_subparsers(dest="experiment_command", metavar="ACTION", required=True)
    runs_help = (f"run folders go under RUNS/<data>-<P>p/<model>-<id>/seed<k>, shared by the "
                 f"tables' rows that train the same thing (default {DEFAULT_RUNS})")  # fmt: skip
    out_help = f"output prefix: OUT.md, OUT.json, OUT.png (default {DEFAULT_TABLES}/<table>)"
    results_help = (f"finished runs' evaluation reports, costs and training logs are copied to "
                    f"RESULTS/<data>-<P>p/<model>-<id>/seed<k> (committed), and a run found "
                    f"there is finished even without its run folder (default {DEFAULT_RESULTS})")  # fmt: skip
    force_help = "overwrite a table file that lists more finished runs than are found now"

    r = actions.add_parser("run", help="train and evaluate every unfinished (row, seed), then "
                           "write the table")  # fmt: skip
    r.add_argument("config", metavar="CONFIG", nargs="+",
                   help="table file(s) (TOML); rows they share are trained once")  # fmt: skip
    r.add_argument("--jobs", type=int, default=1, help="runs at once (default 1)")
    r.add_argument("--threads", type=int, default=1, help="torch threads per run (default 1)")
    r.add_argument("--runs", type=Path, default=DEFAULT_RUNS, help=runs_help)
    r.add_argument("--out", type=Path, default=None, help=out_help)
    r.add_argument("--results", type=Path, default=DEFAULT_RESULTS, help=results_help)
    r.add_argument("--force", action="store_true", help=force_help)
    r.add_argument("--rows", type=_row_names, default=None, metavar="NAME[,NAME...]",
                   help="train and evaluate only these rows, in this order (the table is "
                   "still written whole)")  # fmt: skip
    r.add_argument("--seeds", type=_seed_list, default=None, metavar="K[,K...]",
                   help="train and evaluate only these seeds of the chosen rows (the table "
                   "is still written whole)")  # fmt: skip
    r.set_defaults(func=cmd_run)

    s = actions.add_parser("status", help="which rows and seeds are done, running, missing")
    s.add_argument("config", metavar="CONFIG", nargs="+", help="table file(s) (TOML)")
    s.add_argument("--runs", type=Path, default=DEFAULT_RUNS, help=runs_help)
    s.add_argument("--results", type=Path, default=DEFAULT_RESULTS, help=results_help)
    s.set_defaults(func=cmd_status)

    t = actions.add_parser("table", help="write the table from the finished evaluations only")
    t.add_argument("config", metavar="CONFIG", nargs="+", help="table file(s) (TOML)")
    t.add_argument("--runs", type=Path, default=DEFAULT_RUNS, help=runs_help)
    t.add_argument("--out", type=Path, default=None, help=out_help)
    t.add_argument("--results", type=Path, default=DEFAULT_RESULTS, help=results_help)
    t.add_argument("--force", action="store_true", help=force_help)
    t.set_defaults(func=cmd_table)


# --- checking a table file ------------------------------------------------------------


def _refuse(message: str):
    raise ValueError(message)


def parse_strictly(argv: list[str] | tuple[str, ...]) -> argparse.Namespace:
    """Parse ``argv`` (``COMMAND ...``) as ``main.py`` would, with no abbreviated options (a
    table spells its flags out: no hidden --seed as --se); raise ``ValueError`` with the
    command's own message for what it would refuse."""
    from cli.commands import add_subcommands

    parser = argparse.ArgumentParser(prog="main.py")
    sub = parser.add_subparsers(dest="command")
    add_subcommands(sub)
    command = sub.choices[argv[0]]
    command.allow_abbrev = False
    parser.error = _refuse  # type: ignore[method-assign]
    command.error = _refuse  # type: ignore[method-assign]
    return parser.parse_args(list(argv))


def check_train_argv(argv: list[str], expected: dict) -> None:
    """Parse ``argv`` (``train ...``) as ``main.py train`` would and check its model flags;
    raise ``ValueError`` with the train command's own message for what it would refuse, or
    when the flags change an option the runner sets (``expected``: its values)."""
    from cli import commands
    from cli.commands import UsageError, model_flags_given

    args = parse_strictly(argv)
    for name, value in expected.items():
        if getattr(args, name) != value:
            _refuse(f"the flags set --{name}, which the runner sets")
    if args.resume or args.threads is not None:
        _refuse("the flags set --resume or --threads, which the runner sets")
    check_ablations = getattr(commands, "check_ablation_flags", None)  # contradicting switches
    try:
        model, training = model_flags_given(args, expected["model"])
        if check_ablations is not None:
            check_ablations(model, training, expected["persons"])
    except UsageError as exc:
        _refuse(str(exc))


def load_checked(path: str | os.PathLike) -> TableConfig:
    config = load_table(path, check_train=check_train_argv)
    for index, prerequisite in enumerate(config.prerequisites):
        try:
            parse_strictly(prerequisite.argv)
        except ValueError as exc:
            raise ExperimentConfigError(
                f"{config.path}: prerequisites[{index}].command: {exc}"
            ) from None
    return config


def check_inputs(config: TableConfig) -> None:
    """The data and recogniser files a run needs exist, or a prerequisite of the table
    makes them (checked before anything starts)."""
    made = {Path(p.output) for p in config.prerequisites}
    data = Path(config.data.split(":")[0])
    if config.data != "synthetic" and not data.exists() and data not in made:
        raise ExperimentConfigError(
            f"{config.path}: data.data: {config.data} does not exist and no prerequisite "
            "makes it (see docs/paper-tables.md for the command that prepares it)"
        )
    specs = [("evaluation.single_person_recognizer", config.evaluation.single_person_recognizer)]
    for index, row in enumerate(config.rows):
        field = "evaluation.recognizer" if row.recognizer is None else f"rows[{index}].recognizer"
        specs.append((field, config.recognizer_of(row)))
    for field, spec in specs:
        if spec not in NAMED_RECOGNIZERS and not Path(spec).is_file() and Path(spec) not in made:
            raise ExperimentConfigError(
                f"{config.path}: {field}: recogniser {spec} does not exist and no prerequisite "
                "makes it (see docs/paper-tables.md for the command that trains it)"
            )


# --- running ------------------------------------------------------------------------


class _Stopped(Exception):
    """The runner is stopping: start no more subprocesses."""


@dataclass
class _Job:
    """One run folder and every (table, row) that needs it (they train the same thing)."""

    run: Path
    seed: int
    users: list[tuple[TableConfig, Row]]
    statuses: list[str]  # each user's `run_state` status when the job was made

    @property
    def name(self) -> str:
        config, row = self.users[0]
        return f"{row.name}/seed{self.seed}" if len(self.users) == 1 else (
            f"{config.name}:{row.name}/seed{self.seed} (shared with "
            + ", ".join(f"{c.name}:{r.name}" for c, r in self.users[1:]) + ")"
        )  # fmt: skip


def _refuse_unknown(option: str, noun: str, chosen, known: list, tables: str) -> None:
    """Raise `ExperimentConfigError` naming the ``chosen`` values not in ``known``."""
    unknown = [str(value) for value in chosen if value not in known]
    if unknown:
        raise ExperimentConfigError(
            f"{option}: {', '.join(unknown)}: no such {noun} in {tables} ({noun}s: "
            f"{', '.join(map(str, known))})"
        )


class TableRunner:
    """Trains and evaluates the unfinished runs of one or more tables, ``jobs`` at a time.

    A run folder that several rows need (the same data, persons, model and flags, in this
    table or another one given) is trained once and evaluated once per set of evaluation
    settings. ``main`` is the command that runs ``main.py`` (tests may pass another);
    ``say`` gets one line per event; ``on_evaluated(config)`` is called after each report
    of that table is written (the command rewrites the table then, so that a runner stopped
    later leaves it current). `run` returns ``{"trained": [...], "evaluated": [...],
    "skipped": [...], "failed": [...]}`` with ``row/seed<k>`` names (``table:row/seed<k>``
    where tables share a run)."""

    def __init__(self, configs: TableConfig | list[TableConfig], runs: Path, jobs: int = 1,
                 threads: int | None = 1, main: tuple[str, ...] = MAIN_COMMAND,
                 say=None, results: Path | None = None,
                 rows: tuple[str, ...] | None = None,
                 seeds: tuple[int, ...] | None = None,
                 on_evaluated: Callable[[TableConfig], None] | None = None) -> None:  # fmt: skip
        self.configs = [configs] if isinstance(configs, TableConfig) else list(configs)
        self.runs, self.jobs, self.threads = Path(runs), jobs, threads
        self.results = None if results is None else Path(results)
        self.rows = rows  # None: every row, in table order
        self.seeds = seeds  # None: every seed of the tables
        names = ", ".join(c.name for c in self.configs)
        if rows is not None:
            known_rows = sorted({row.name for config in self.configs for row in config.rows})
            _refuse_unknown("--rows", "row", rows, known_rows, names)
        if seeds is not None:
            known_seeds = sorted({seed for config in self.configs for seed in config.seeds})
            _refuse_unknown("--seeds", "seed", seeds, known_seeds, names)
        self.main, self.say = tuple(main), say or _say_line
        self.on_evaluated = on_evaluated
        self._table_lock = threading.Lock()  # one table written at a time
        self.report: dict[str, list[str]] = {"trained": [], "evaluated": [], "skipped": [],
                                             "failed": []}  # fmt: skip
        self._children: set[subprocess.Popen] = set()
        self._guard = threading.Lock()
        self._stopping = False
        self._inputs_made: bool | None = None  # the evaluation prerequisites; None: unsettled
        self._waiting: list[_Job] = []  # trained, their evaluation waiting for those
        self._finished: list[_Job] = []  # done when planned: a recogniser made later may undo it

    def jobs_to_do(self) -> list[_Job]:
        """Every run folder of the tables, in table order, with the rows that need it;
        raises `ExperimentConfigError` for a folder that cannot be used as it is."""
        found: dict[Path, _Job] = {}
        for config in self.configs:
            for state in table_states(self.runs, config, self.results):
                row = config.row(state.row)
                if state.status == "conflict":
                    raise ExperimentConfigError(f"{config.path}: {state.detail}")
                job = found.setdefault(state.path, _Job(state.path, state.seed, [], []))
                first, first_row = (job.users or [(config, row)])[0]
                if first.iterations != config.iterations:
                    raise ExperimentConfigError(
                        f"{config.path}: rows.{row.name} trains the same run as "
                        f"{first.path}: rows.{first_row.name} with another budget "
                        f"({config.iterations} against {first.iterations} iterations)"
                    )
                job.users.append((config, row))
                job.statuses.append(state.status)
        jobs = [j for j in found.values() if self.seeds is None or j.seed in self.seeds]
        if self.rows is None:
            return jobs
        order = {name: index for index, name in enumerate(self.rows)}

        def first_chosen(job: _Job) -> int:
            return min(order.get(row.name, len(order)) for _, row in job.users)

        return sorted((j for j in jobs if first_chosen(j) < len(order)), key=first_chosen)

    def make_prerequisites(self, for_training: bool) -> bool:
        """Run each table's prerequisite commands whose output does not exist yet, in
        order (their logs and costs go under RUNS/_prerequisites); False when one failed.
        ``for_training`` True: those the training commands need (the data); False: the
        others (recognisers, needed by the evaluations only)."""
        wanted: dict[str, tuple[TableConfig, Prerequisite]] = {}
        for config in self.configs:
            for prerequisite in config.prerequisites:
                wanted.setdefault(prerequisite.output, (config, prerequisite))
        for output, (config, prerequisite) in wanted.items():
            needed = any(c.trains_with(output) for c in self.configs)
            if Path(output).exists() or needed != for_training:
                continue
            log = self.runs / PREREQUISITES_FOLDER / (Path(output).name + ".log")
            log.parent.mkdir(parents=True, exist_ok=True)
            argv = _resuming(prerequisite)
            self.say(f"{output}: making it for {config.name} "
                     f"(main.py {shlex.join(argv)}); log {log}")  # fmt: skip
            code = self._call(argv, log)
            if code != 0 or not Path(output).exists():
                self._failed(output, f"exited with status {code}", log)
                return False
        return True

    def run(self) -> dict[str, list[str]]:
        """The training prerequisites first; then, ``jobs`` at a time, the evaluation
        prerequisites (first in the queue) beside the trainings, each training's evaluation
        waiting until they are made."""
        if not self.make_prerequisites(for_training=True):
            return self.report
        todo, elsewhere, self._finished = [], 0, []
        for job in self.jobs_to_do():
            if all(status == "done" for status in job.statuses):
                self.report["skipped"].append(job.name)
                self._finished.append(job)
            elif "running" in job.statuses:
                self.say(f"{job.name}: another runner is working on it, left alone")
                self.report["skipped"].append(job.name)
                elsewhere += 1
            else:
                todo.append(job)
        names = ", ".join(c.name for c in self.configs)
        total = len(todo) + len(self.report["skipped"])
        running = f", {elsewhere} running in another runner" if elsewhere else ""
        self.say(f"{names}: {total - len(todo) - elsewhere} of {total} runs finished"
                 f"{running}, {len(todo)} to do")  # fmt: skip
        self._inputs_made, self._waiting = None, []
        with ThreadPoolExecutor(max_workers=max(1, self.jobs)) as pool:
            pending = {pool.submit(self._make_evaluation_inputs)}
            pending |= {pool.submit(self._work, job) for job in todo}
            try:
                while pending:  # a timed wait, so that signals reach the main thread
                    finished, pending = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
                    for future in finished:
                        future.result()
                    pending |= {pool.submit(self._work, job) for job in self._released()}
            except BaseException:
                self.stop()
                for future in pending:
                    future.cancel()
                raise
        return self.report

    def _make_evaluation_inputs(self) -> None:
        """The prerequisites only the evaluations need; then the trained runs that waited
        for them may be evaluated (`_released`), or fail if one could not be made."""
        try:
            made = self.make_prerequisites(for_training=False)
        except _Stopped:
            made = False
        again = self._rescored() if made else []
        with self._guard:
            self._inputs_made = made
            self._waiting.extend(again)

    def _rescored(self) -> list[_Job]:
        """The runs found finished whose reports were scored with other weights than the
        recognisers' now (one retrained on a new machine need not be the same): they are
        trained again where their run folder is gone, and evaluated again."""
        again = []
        for job in self._finished:
            states = [run_state(self.runs, c, r, job.seed, self.results) for c, r in job.users]
            stale = [s.detail for s in states if s.status != "done"]
            if stale:
                self.say(f"{job.name}: no longer finished ({stale[0]}); trained and evaluated "
                         "again")  # fmt: skip
                self.report["skipped"].remove(job.name)
                again.append(job)
        return again

    def _released(self) -> list[_Job]:
        """The trained runs that waited for the evaluation prerequisites, once those are
        settled (made, or failed: `_work` then reports each run failed)."""
        with self._guard:
            if self._inputs_made is None:
                return []
            waiting, self._waiting = self._waiting, []
        return waiting

    def stop(self) -> None:
        """Terminate the running subprocesses (a training one saves its state first) and start
        none."""
        with self._guard:
            self._stopping = True
            children = list(self._children)
        _terminate(children)

    def _call(self, argv: list[str], log: Path) -> int:
        """Run ``main.py argv`` with its output in ``log``; its wall and CPU time go into
        ``costs.jsonl`` beside the log. Returns its exit status."""
        env = dict(os.environ, TQDM_MININTERVAL="30")  # a progress line per 30 s in the log
        with open(log, "a", encoding="utf-8") as stream:
            stream.write(f"{_line_start(log)}$ main.py {shlex.join(argv)}\n")
            stream.flush()
            with self._guard:
                if self._stopping:
                    raise _Stopped
                child = subprocess.Popen([*self.main, *argv], stdout=stream,
                                         stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                         env=env)  # fmt: skip
                self._children.add(child)
            started = time.perf_counter()
            try:
                code, cpu = _wait_with_usage(child)
            except BaseException:  # SIGTERM in the main thread, which runs the prerequisites
                _terminate([child])
                raise
            finally:
                with self._guard:
                    self._children.discard(child)
        record_cost(log.parent, argv, time.perf_counter() - started, cpu, code, _cpu_model())
        return code

    def _work(self, job: _Job) -> None:
        with self._guard:
            if self._stopping:  # queued before the stop: start nothing, say nothing
                return
        job.run.mkdir(parents=True, exist_ok=True)
        if not _take_lock(job.run):
            self.say(f"{job.name}: another runner is working on it, left alone")
            self.report["skipped"].append(job.name)
            return
        try:
            if self._train(job):
                with self._guard:
                    made = self._inputs_made
                    if made is None:
                        self._waiting.append(job)  # `run` submits it again once settled
                if made:
                    self._evaluate(job)
                elif made is False:
                    self._failed(job.name, "not evaluated: a prerequisite of its evaluation "
                                 "failed", self.runs / PREREQUISITES_FOLDER)  # fmt: skip
        except _Stopped:
            pass
        finally:
            (job.run / LOCK_FILE).unlink(missing_ok=True)

    def _train(self, job: _Job) -> bool:
        """Train (or resume) the run to its budget; True when it is there."""
        config, row = job.users[0]
        run, name = job.run, job.name
        state = run_state(self.runs, config, row, job.seed, self.results)
        if state.status in ("missing", "partial"):
            resume = state.status == "partial"
            if not resume:  # a run killed before its first checkpoint: start it afresh
                (run / "metrics.jsonl").unlink(missing_ok=True)
            write_marker(config, row, job.seed, run)
            start = state.iteration if resume else 0
            self.say(f"{name}: training {start} → {config.iterations} iterations"
                     f"{' (resumed)' if resume else ''}; log {run / 'train.log'}")  # fmt: skip
            argv = config.train_argv(row, job.seed, run, self.threads, resume=resume)
            code = self._call(argv, run / "train.log")
            state = run_state(self.runs, config, row, job.seed, self.results)
            if code != 0 or state.status not in ("trained", "done"):
                self._failed(name, f"training exited with status {code}", run / "train.log")
                return False
            self.report["trained"].append(name)
        if state.status not in ("trained", "done"):
            self._failed(name, f"unexpected state {state.status}", run / "train.log")
            return False
        return True

    def _evaluate(self, job: _Job) -> None:
        """One evaluation per set of evaluation settings the run's rows ask for."""
        run, evaluated, ran = job.run, set(), False
        for config, row in job.users:
            report = config.evaluation_file(row)
            status = run_state(self.runs, config, row, job.seed, self.results).status
            if report in evaluated or status == "done":
                evaluated.add(report)
                continue
            ran = True
            partial = run / config.evaluation_file(row, partial=True)
            partial.unlink(missing_ok=True)
            self.say(f"{job.name}: evaluating for {config.name}; log {run / 'evaluate.log'}")
            argv = config.evaluate_argv(row, run, partial, self.threads)
            code = self._call(argv, run / "evaluate.log")
            if code != 0 or not partial.is_file():
                self._failed(job.name, f"evaluation exited with status {code}",
                             run / "evaluate.log")  # fmt: skip
                return
            stamp_evaluation(config, row, job.seed, run)
            if self.results is not None:
                archive_run(self.results, config, row, job.seed, run)
            evaluated.add(report)
            self.say(f"{job.name}: done ({run / report})")
            if self.on_evaluated is not None:
                with self._table_lock:
                    self.on_evaluated(config)
        if ran:
            self.report["evaluated"].append(job.name)

    def _failed(self, name: str, why: str, log: Path) -> None:
        with self._guard:
            if self._stopping:
                return
        self.report["failed"].append(name)
        self.say(f"{name}: FAILED, {why}; see {log}")


def _line_start(log: Path) -> str:
    """A newline where ``log`` ends inside a line (a killed run's last progress line, which
    tqdm ends with ``\\r``), else nothing: each command's line starts a line."""
    with open(log, "rb") as stream:
        if stream.seek(0, os.SEEK_END) == 0:
            return ""
        stream.seek(-1, os.SEEK_END)
        return "" if stream.read(1) == b"\n" else "\n"


def _terminate(children: list[subprocess.Popen]) -> None:
    """SIGTERM each child (a training one saves its state at the iteration it is in), then
    kill what is left after a minute."""
    for child in children:
        child.terminate()
    for child in children:
        try:
            child.wait(timeout=60)
        except subprocess.TimeoutExpired:
            child.kill()


def _resuming(prerequisite: Prerequisite) -> list[str]:
    """The prerequisite's command, with ``--resume`` for a recogniser whose training an
    earlier run left unfinished (its state file beside the output)."""
    argv = list(prerequisite.argv)
    output = Path(prerequisite.output)
    if argv[0] == "train-recognizer" and output.suffix == ".safetensors":
        from core.recognition import recognizer_state_path

        if recognizer_state_path(output).is_file() and "--resume" not in argv:
            argv.append("--resume")
    return argv


def _wait_with_usage(child: subprocess.Popen) -> tuple[int, float | None]:
    """Wait for ``child``: its exit status and the CPU seconds (user + system) it and its
    own children used (None where another thread reaped it first)."""
    try:
        _, status, usage = os.wait4(child.pid, 0)
    except ChildProcessError:
        return child.wait(), None
    child.returncode = os.waitstatus_to_exitcode(status)
    return child.returncode, usage.ru_utime + usage.ru_stime


@functools.cache
def _cpu_model() -> str:
    from core.hardware import cpu_capabilities

    return cpu_capabilities().model


def _take_lock(run: Path) -> bool:
    """Create ``run/experiment.lock`` with this process's pid; False when a live process
    holds it (a lock left by a dead one is taken over)."""
    path = run / LOCK_FILE
    for _ in range(2):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            if lock_holder(run) is not None:
                return False
            path.unlink(missing_ok=True)
            continue
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(f"{os.getpid()}\n")
        return True
    return False


# --- outputs and commands -------------------------------------------------------------


def write_table(config: TableConfig, runs: Path, out: Path | None, results: Path | None = None,
                force: bool = False) -> tuple[Path, ...]:  # fmt: skip
    """OUT.md, OUT.json and OUT.png from the finished evaluations (after copying each
    finished run's results into ``results``). Refuses (`ExperimentConfigError`) to replace
    an OUT.json that lists more finished runs than are found now, unless ``force``."""
    from viewers.table_plot import plot_table

    out = out if out is not None else DEFAULT_TABLES / config.name
    out.parent.mkdir(parents=True, exist_ok=True)
    if results is not None:
        archive_finished(runs, config, results)
    table = aggregate(config, finished_evaluations(runs, config, results),
                      finished_costs(runs, config, results))  # fmt: skip
    paths = (out.with_suffix(".md"), out.with_suffix(".json"), out.with_suffix(".png"))
    listed = _finished_runs_listed(paths[1])
    found = table["cost"]["finished_runs"]
    if listed > found and not force:
        where = runs if results is None else f"{runs} or {results}"
        raise ExperimentConfigError(
            f"{paths[1]} lists {listed} finished runs, {where} holds {found}: not replaced "
            "(--force replaces it)"
        )
    write_text_atomic(paths[0], table_markdown(table))
    write_text_atomic(paths[1], json.dumps(table, indent=2) + "\n")
    plot_table(table, paths[2])
    return paths


def table_writer(args: argparse.Namespace, say) -> Callable[[TableConfig], None]:
    """What `run` calls after each evaluation: the table written again from what is finished
    (``args``: runs, out, results, force), or a line saying why it was not (the runs go on)."""

    def rewrite(config: TableConfig) -> None:
        try:
            paths = write_table(config, args.runs, args.out, args.results, args.force)
        except (ExperimentConfigError, OSError) as error:  # the runs matter more than it
            say(f"{config.name}: table not written: {error}")
        else:
            say(f"{config.name}: wrote {', '.join(map(str, paths))}")

    return rewrite


def _finished_runs_listed(path: Path) -> int:
    """How many finished (row, seed) runs a table JSON lists (0 when it is unreadable)."""
    try:
        table = json.loads(path.read_text(encoding="utf-8"))
        return sum(len(row["seeds"]) for row in table["rows"])
    except (OSError, ValueError, KeyError, TypeError):
        return 0


def _say(lock: threading.Lock, line: str) -> None:
    with lock:  # one whole line at a time from the job threads
        print(line, flush=True)


_say_line = functools.partial(_say, threading.Lock())


def _row_names(text: str) -> tuple[str, ...]:
    names = tuple(name.strip() for name in text.split(",") if name.strip())
    if not names:
        raise argparse.ArgumentTypeError("expected row names separated by commas")
    return names


def _seed_list(text: str) -> tuple[int, ...]:
    try:
        seeds = tuple(int(part) for part in text.split(",") if part.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected seeds separated by commas, got {text!r}"
        ) from None
    if not seeds:
        raise argparse.ArgumentTypeError("expected seeds separated by commas")
    return seeds


def _raise_on_sigterm(signum, frame):
    raise SystemExit(128 + signum)


def _load_all(paths: list[str]) -> list[TableConfig]:
    configs = [load_checked(path) for path in paths]
    names = [config.name for config in configs]
    for index, name in enumerate(names):
        if names.index(name) != index:
            raise ExperimentConfigError(
                f"{configs[index].path}: a table named {name} is given twice"
            )
    return configs


def cmd_run(args: argparse.Namespace) -> int:
    if args.jobs < 1 or (args.threads is not None and args.threads < 1):
        raise ExperimentConfigError("--jobs and --threads must be ≥ 1")
    if args.out is not None and len(args.config) > 1:
        raise ExperimentConfigError("--out names one table's outputs: give one CONFIG with it")
    configs = _load_all(args.config)
    for config in configs:
        check_inputs(config)
    runner = TableRunner(configs, args.runs, args.jobs, args.threads, results=args.results,
                         rows=args.rows, seeds=args.seeds, say=_say_line,
                         on_evaluated=table_writer(args, _say_line))  # fmt: skip
    previous = signal.signal(signal.SIGTERM, _raise_on_sigterm)  # stop the children too
    try:
        report = runner.run()
    finally:
        signal.signal(signal.SIGTERM, previous)
    paths = [p for config in configs
             for p in write_table(config, args.runs, args.out, args.results, args.force)]  # fmt: skip
    print(f"trained {len(report['trained'])}, evaluated {len(report['evaluated'])}, "
          f"already finished {len(report['skipped'])}, failed {len(report['failed'])}; "
          f"wrote {', '.join(map(str, paths))}")  # fmt: skip
    return RUN_FAILED if report["failed"] else 0


def cmd_status(args: argparse.Namespace) -> int:
    for config in _load_all(args.config):
        states = table_states(args.runs, config, args.results)
        counts: dict[str, int] = {}
        for state in states:
            counts[state.status] = counts.get(state.status, 0) + 1
        summary = ", ".join(f"{n} {status}" for status, n in sorted(counts.items()))
        print(f"{config.name}: {len(states)} runs ({summary}); budget {config.iterations} "
              f"iterations; runs under {args.runs}")  # fmt: skip
        written = (DEFAULT_TABLES / config.name).with_suffix(".json")
        listed, done = _finished_runs_listed(written), counts.get("done", 0)
        if listed > done:
            print(f"note: {written} lists {listed} finished runs, {done} of them found here "
                  "(the others' reports are in neither the run folders nor the results): "
                  "`run` trains those again, and `table` keeps that file unless --force")  # fmt: skip
        for prerequisite in config.prerequisites:
            if Path(prerequisite.output).exists():
                made = "present"
            elif "--resume" in _resuming(prerequisite)[len(prerequisite.argv) :]:
                made = (
                    f"missing, its training unfinished{_recogniser_progress(prerequisite)} "
                    "(run resumes it first)"
                )
            else:
                made = "missing (run makes it first)"
            print(f"prerequisite {prerequisite.output}: {made}")
        width = max(len(row.name) for row in config.rows)
        remade = {Path(p.output) for p in config.prerequisites if not Path(p.output).exists()}
        for state in states:
            progress = f"{state.iteration or 0}/{config.iterations}"
            detail = state.detail
            if state.status == "done":
                progress = f"{config.iterations}/{config.iterations}"
                files = recognizer_files(config, config.row(state.row)).values()
                if remade.intersection(files):
                    detail += ("; its recogniser is made again first, and the run is done again "
                               "if the new weights differ")  # fmt: skip
            elif state.status == "running" and (logged := logged_progress(state.path)):
                progress = f"{logged[0]}/{config.iterations}"
                detail = _time_left(logged, config.iterations, state.iteration)
            elif not (state.path / TRAINING_STATE).exists():
                progress = "-"
            line = f"{state.row:<{width}}  seed {state.seed:<3} {state.status:<9} {progress:<11}"
            where = state.path.relative_to(args.runs).as_posix()
            print(f"{line} {where}" + (f"  {detail}" if detail else ""))
    return 0


def _time_left(logged: tuple[int, float | None], budget: int, checkpoint: int | None) -> str:
    """A running run's detail: its last checkpoint and, at its logged rate, the time left
    ("checkpoint at 250; about 1 h 40 min left at 4.7 s per iteration ...")."""
    iteration, seconds = logged
    saved = f"checkpoint at {checkpoint}" if checkpoint is not None else "no checkpoint yet"
    if seconds is None or iteration >= budget:
        return saved
    left = _about((budget - iteration) * seconds)
    return f"{saved}; {left} left at {seconds:.1f} s per iteration (wall, training only)"


def _recogniser_progress(prerequisite: Prerequisite) -> str:
    """What an unfinished recogniser training's state says (" at epoch 7 of 80; about 2 h
    21 min left at 110 s per epoch"), or why it cannot be read."""
    from core.checkpoint import CheckpointError
    from core.recognition import training_progress

    try:
        progress = training_progress(prerequisite.output)
    except CheckpointError as exc:
        return f", its state unreadable ({exc})"
    if progress is None:
        return ""
    done, epochs, per_epoch = progress
    where = f" at epoch {done} of {epochs}"
    if per_epoch is None or done >= epochs:
        return where
    return f"{where}; {_about((epochs - done) * per_epoch)} left at {per_epoch:.0f} s per epoch"


def _about(seconds: float) -> str:
    """A duration to the minute: "under a minute", "about 40 min", "about 1 h 40 min"."""
    minutes = round(seconds / 60)
    if minutes == 0:
        return "under a minute"
    if minutes < 60:
        return f"about {minutes} min"
    return f"about {minutes // 60} h {minutes % 60} min"


def cmd_table(args: argparse.Namespace) -> int:
    if args.out is not None and len(args.config) > 1:
        raise ExperimentConfigError("--out names one table's outputs: give one CONFIG with it")
    for config in _load_all(args.config):
        paths = write_table(config, args.runs, args.out, args.results, args.force)
        found = finished_evaluations(args.runs, config, args.results)
        done = sum(len(v) for v in found.values())
        print(f"{config.name}: {done} finished evaluation(s); wrote {', '.join(map(str, paths))}")
    return 0
