"""``main.py experiment run|status|table CONFIG``: one of the paper's tables from its table
file (`core.experiments` reads it and renders the results).

``run`` trains every (row, seed) that is not finished, each as a ``main.py train``
subprocess (``--resume`` where a checkpoint below the budget exists), evaluates each
trained run with ``main.py evaluate``, then writes the table. The subprocesses' output goes
to the run folder's ``train.log`` / ``evaluate.log``; the runner prints one line per event.
A finished run (at the budget, its evaluation stamped with the row's hash) is never
retrained. ``status`` lists the runs; ``table`` rewrites the Markdown, JSON and figure from
the finished evaluations only. Bad table files are one-line errors (exit 2) before anything
is started or written.

Nothing here imports torch at module level; checking a table's flags builds the ``train``
parser of `cli.commands` (which does).
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import signal
import subprocess
import sys
import threading
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from pathlib import Path

from core.atomic import write_text_atomic
from core.experiments import (
    EVALUATION_FILE,
    LOCK_FILE,
    PARTIAL_EVALUATION_FILE,
    TRAINING_STATE,
    ExperimentConfigError,
    Row,
    TableConfig,
    aggregate,
    finished_evaluations,
    load_table,
    lock_holder,
    run_folder,
    run_state,
    stamp_evaluation,
    table_markdown,
    table_states,
    write_marker,
)

ROOT = Path(__file__).resolve().parents[1]
MAIN_COMMAND = (sys.executable, str(ROOT / "main.py"))
DEFAULT_RUNS = Path("runs") / "experiments"  # gitignored
DEFAULT_TABLES = Path("docs") / "tables"
RUN_FAILED = 1
# named specs that are not files
NAMED_RECOGNIZERS = ("default", "auto", "none")


def add_experiment_subcommand(sub: argparse._SubParsersAction) -> None:
    e = sub.add_parser(
        "experiment", help="train, evaluate and tabulate a paper table from experiments/*.toml"
    )
    actions = e.add_subparsers(dest="experiment_command", metavar="ACTION", required=True)
    runs_help = f"run folders go under RUNS/<table>/<row>/seed<k> (default {DEFAULT_RUNS})"
    out_help = f"output prefix: OUT.md, OUT.json, OUT.png (default {DEFAULT_TABLES}/<table>)"

    r = actions.add_parser("run", help="train and evaluate every unfinished (row, seed), then "
                           "write the table")  # fmt: skip
    r.add_argument("config", metavar="CONFIG", help="table file (TOML)")
    r.add_argument("--jobs", type=int, default=1, help="runs at once (default 1)")
    r.add_argument("--threads", type=int, default=1, help="torch threads per run (default 1)")
    r.add_argument("--runs", type=Path, default=DEFAULT_RUNS, help=runs_help)
    r.add_argument("--out", type=Path, default=None, help=out_help)
    r.set_defaults(func=cmd_run)

    s = actions.add_parser("status", help="which rows and seeds are done, running, missing")
    s.add_argument("config", metavar="CONFIG", help="table file (TOML)")
    s.add_argument("--runs", type=Path, default=DEFAULT_RUNS, help=runs_help)
    s.set_defaults(func=cmd_status)

    t = actions.add_parser("table", help="write the table from the finished evaluations only")
    t.add_argument("config", metavar="CONFIG", help="table file (TOML)")
    t.add_argument("--runs", type=Path, default=DEFAULT_RUNS, help=runs_help)
    t.add_argument("--out", type=Path, default=None, help=out_help)
    t.set_defaults(func=cmd_table)


# --- checking a table file ------------------------------------------------------------


def check_train_argv(argv: list[str], expected: dict) -> None:
    """Parse ``argv`` (``train ...``) as ``main.py train`` would and check its model flags;
    raise ``ValueError`` with the train command's own message for what it would refuse, or
    when the flags change an option the runner sets (``expected``: its values)."""
    from cli import commands
    from cli.commands import UsageError, add_subcommands, model_flags_given

    def refuse(message: str):
        raise ValueError(message)

    parser = argparse.ArgumentParser(prog="main.py")
    sub = parser.add_subparsers(dest="command")
    add_subcommands(sub)
    train = sub.choices["train"]
    train.allow_abbrev = False  # a table spells its flags out (no hidden --seed as --se)
    parser.error = refuse  # type: ignore[method-assign]
    train.error = refuse  # type: ignore[method-assign]
    args = parser.parse_args(argv)
    for name, value in expected.items():
        if getattr(args, name) != value:
            refuse(f"the flags set --{name}, which the runner sets")
    if args.resume or args.threads is not None:
        refuse("the flags set --resume or --threads, which the runner sets")
    check_ablations = getattr(commands, "check_ablation_flags", None)  # contradicting switches
    try:
        model, training = model_flags_given(args, expected["model"])
        if check_ablations is not None:
            check_ablations(model, training, expected["persons"])
    except UsageError as exc:
        refuse(str(exc))


def load_checked(path: str | os.PathLike) -> TableConfig:
    return load_table(path, check_train=check_train_argv)


def check_inputs(config: TableConfig) -> None:
    """The data and recogniser files a run needs exist (checked before anything starts)."""
    if config.data != "synthetic" and not Path(config.data.split(":")[0]).exists():
        raise ExperimentConfigError(
            f"{config.path}: data.data: {config.data} does not exist (see docs/paper-tables.md "
            "for the command that prepares it)"
        )
    specs = [("evaluation.single_person_recognizer", config.evaluation.single_person_recognizer)]
    for index, row in enumerate(config.rows):
        field = "evaluation.recognizer" if row.recognizer is None else f"rows[{index}].recognizer"
        specs.append((field, config.recognizer_of(row)))
    for field, spec in specs:
        if spec not in NAMED_RECOGNIZERS and not Path(spec).is_file():
            raise ExperimentConfigError(
                f"{config.path}: {field}: recogniser {spec} does not exist (see "
                "docs/paper-tables.md for the command that trains it)"
            )


# --- running ------------------------------------------------------------------------


class _Stopped(Exception):
    """The runner is stopping: start no more subprocesses."""


class TableRunner:
    """Trains and evaluates a table's unfinished runs, ``jobs`` at a time.

    ``main`` is the command that runs ``main.py`` (tests may pass another); ``say`` gets
    one line per event. `run` returns ``{"trained": [...], "evaluated": [...], "skipped":
    [...], "failed": [...]}`` with ``row/seed<k>`` names."""

    def __init__(self, config: TableConfig, runs: Path, jobs: int = 1, threads: int | None = 1,
                 main: tuple[str, ...] = MAIN_COMMAND, say=print) -> None:  # fmt: skip
        self.config, self.runs, self.jobs, self.threads = config, Path(runs), jobs, threads
        self.main, self.say = tuple(main), say
        self.report: dict[str, list[str]] = {"trained": [], "evaluated": [], "skipped": [],
                                             "failed": []}  # fmt: skip
        self._children: set[subprocess.Popen] = set()
        self._guard = threading.Lock()
        self._stopping = False

    def run(self) -> dict[str, list[str]]:
        states = table_states(self.runs, self.config)
        conflicts = [s.detail for s in states if s.status == "conflict"]
        if conflicts:
            raise ExperimentConfigError(f"{self.config.path}: {conflicts[0]}")
        todo = []
        for state in states:
            name = f"{state.row}/seed{state.seed}"
            if state.status == "done":
                self.report["skipped"].append(name)
            elif state.status == "running":
                self.say(f"{name}: another runner is working on it, left alone")
                self.report["skipped"].append(name)
            else:
                todo.append((self.config.row(state.row), state.seed))
        done, total = len(states) - len(todo), len(states)
        self.say(f"{self.config.name}: {done} of {total} runs finished, {len(todo)} to do")
        with ThreadPoolExecutor(max_workers=max(1, self.jobs)) as pool:
            pending = {pool.submit(self._work, row, seed) for row, seed in todo}
            try:
                while pending:  # a timed wait, so that signals reach the main thread
                    finished, pending = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
                    for future in finished:
                        future.result()
            except BaseException:
                self.stop()
                for future in pending:
                    future.cancel()
                raise
        return self.report

    def stop(self) -> None:
        """Terminate the running subprocesses (their last checkpoints stay) and start none."""
        with self._guard:
            self._stopping = True
            children = list(self._children)
        for child in children:
            child.terminate()
        for child in children:
            try:
                child.wait(timeout=60)
            except subprocess.TimeoutExpired:
                child.kill()

    def _call(self, argv: list[str], log: Path) -> int:
        env = dict(os.environ, TQDM_MININTERVAL="30")  # a progress line per 30 s in the log
        with open(log, "a", encoding="utf-8") as stream:
            stream.write(f"$ main.py {shlex.join(argv)}\n")
            stream.flush()
            with self._guard:
                if self._stopping:
                    raise _Stopped
                child = subprocess.Popen([*self.main, *argv], stdout=stream,
                                         stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                         env=env)  # fmt: skip
                self._children.add(child)
            try:
                return child.wait()
            finally:
                with self._guard:
                    self._children.discard(child)

    def _work(self, row: Row, seed: int) -> None:
        run = run_folder(self.runs, self.config, row, seed)
        name = f"{row.name}/seed{seed}"
        run.mkdir(parents=True, exist_ok=True)
        if not _take_lock(run):
            self.say(f"{name}: another runner is working on it, left alone")
            self.report["skipped"].append(name)
            return
        try:
            self._train_and_evaluate(row, seed, run, name)
        except _Stopped:
            pass
        finally:
            (run / LOCK_FILE).unlink(missing_ok=True)

    def _train_and_evaluate(self, row: Row, seed: int, run: Path, name: str) -> None:
        config = self.config
        state = run_state(self.runs, config, row, seed)
        if state.status in ("missing", "partial"):
            resume = state.status == "partial"
            if not resume:  # a run killed before its first checkpoint: start it afresh
                (run / "metrics.jsonl").unlink(missing_ok=True)
            write_marker(config, row, seed, run)
            start = state.iteration if resume else 0
            self.say(f"{name}: training {start} → {config.iterations} iterations"
                     f"{' (resumed)' if resume else ''}; log {run / 'train.log'}")  # fmt: skip
            argv = config.train_argv(row, seed, run, self.threads, resume=resume)
            code = self._call(argv, run / "train.log")
            state = run_state(self.runs, config, row, seed)
            if code != 0 or state.status != "trained":
                self._failed(name, f"training exited with status {code}", run / "train.log")
                return
            self.report["trained"].append(name)
        if state.status != "trained":
            self._failed(name, f"unexpected state {state.status}", run / "train.log")
            return
        (run / PARTIAL_EVALUATION_FILE).unlink(missing_ok=True)
        self.say(f"{name}: evaluating; log {run / 'evaluate.log'}")
        argv = config.evaluate_argv(row, run, run / PARTIAL_EVALUATION_FILE, self.threads)
        code = self._call(argv, run / "evaluate.log")
        if code != 0 or not (run / PARTIAL_EVALUATION_FILE).is_file():
            self._failed(name, f"evaluation exited with status {code}", run / "evaluate.log")
            return
        stamp_evaluation(config, row, seed, run)
        self.report["evaluated"].append(name)
        self.say(f"{name}: done ({run / EVALUATION_FILE})")

    def _failed(self, name: str, why: str, log: Path) -> None:
        with self._guard:
            if self._stopping:
                return
        self.report["failed"].append(name)
        self.say(f"{name}: FAILED, {why}; see {log}")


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


def write_table(config: TableConfig, runs: Path, out: Path | None) -> tuple[Path, ...]:
    """OUT.md, OUT.json and OUT.png from the finished evaluations."""
    from viewers.table_plot import plot_table

    out = out if out is not None else DEFAULT_TABLES / config.name
    out.parent.mkdir(parents=True, exist_ok=True)
    table = aggregate(config, finished_evaluations(runs, config))
    paths = (out.with_suffix(".md"), out.with_suffix(".json"), out.with_suffix(".png"))
    write_text_atomic(paths[0], table_markdown(table))
    write_text_atomic(paths[1], json.dumps(table, indent=2) + "\n")
    plot_table(table, paths[2])
    return paths


def _raise_on_sigterm(signum, frame):
    raise SystemExit(128 + signum)


def cmd_run(args: argparse.Namespace) -> int:
    if args.jobs < 1 or (args.threads is not None and args.threads < 1):
        raise ExperimentConfigError("--jobs and --threads must be ≥ 1")
    config = load_checked(args.config)
    check_inputs(config)
    runner = TableRunner(config, args.runs, args.jobs, args.threads)
    previous = signal.signal(signal.SIGTERM, _raise_on_sigterm)  # stop the children too
    try:
        report = runner.run()
    finally:
        signal.signal(signal.SIGTERM, previous)
    paths = write_table(config, args.runs, args.out)
    print(f"trained {len(report['trained'])}, evaluated {len(report['evaluated'])}, "
          f"already finished {len(report['skipped'])}, failed {len(report['failed'])}; "
          f"wrote {', '.join(map(str, paths))}")  # fmt: skip
    return RUN_FAILED if report["failed"] else 0


def cmd_status(args: argparse.Namespace) -> int:
    config = load_checked(args.config)
    states = table_states(args.runs, config)
    counts: dict[str, int] = {}
    for state in states:
        counts[state.status] = counts.get(state.status, 0) + 1
    summary = ", ".join(f"{n} {status}" for status, n in sorted(counts.items()))
    print(f"{config.name}: {len(states)} runs ({summary}); budget {config.iterations} "
          f"iterations; runs under {Path(args.runs) / config.name}")  # fmt: skip
    width = max(len(row.name) for row in config.rows)
    for state in states:
        progress = f"{state.iteration or 0}/{config.iterations}"
        if not (state.path / TRAINING_STATE).exists():
            progress = "-"
        line = f"{state.row:<{width}}  seed {state.seed:<3} {state.status:<9} {progress}"
        print(line + (f"  {state.detail}" if state.detail else ""))
    return 0


def cmd_table(args: argparse.Namespace) -> int:
    config = load_checked(args.config)
    paths = write_table(config, args.runs, args.out)
    done = sum(len(v) for v in finished_evaluations(args.runs, config).values())
    print(f"{config.name}: {done} finished evaluation(s); wrote {', '.join(map(str, paths))}")
    return 0
