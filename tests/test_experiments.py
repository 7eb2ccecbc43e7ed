"""The experiment runner: table files and their errors, aggregation over seeds, the
Markdown table, and scheduling (finished runs never retrained, interrupted ones resumed).

The scheduling tests run a stand-in for ``main.py`` (`FAKE_MAIN`) that writes the files
``train`` and ``evaluate`` write; the slow test runs the real commands on a tiny table."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from core.data.cache import file_sha256
from core.experiments.run_folders import (
    evaluation_stamp,
    finished_costs,
    finished_evaluations,
    logged_progress,
    results_folder,
    run_costs,
    run_folder,
    table_states,
    write_marker,
)
from core.experiments.table_file import ExperimentConfigError, load_table
from core.experiments.tabulation import aggregate, summarise, table_markdown

ROOT = Path(__file__).resolve().parent.parent

TABLE = """\
title = "A tiny table"
paper_source = "the paper, Table 9"

[data]
data = "synthetic"
persons = 1

[training]
iterations = 4
seeds = [0, 1]
flags = "--batch-size 4 --eval-every 0"

[evaluation]
recognizer = "default"
single_person_recognizer = "none"
real = "test"
per_class = 2
repeats = 1

[[rows]]
name = "small"
label = "Small model"
model = "actformer"
flags = "--positional-encoding sinusoidal"
paper = { accuracy = 42.01, fid_w = 3.57 }

[[rows]]
name = "other"
model = "action2motion"
"""


def write_table(folder: Path, text: str = TABLE, name: str = "tiny") -> Path:
    path = folder / f"{name}.toml"
    path.write_text(text, encoding="utf-8")
    return path


# --- table files ----------------------------------------------------------------------


def test_a_table_file_is_read_with_its_defaults(tmp_path):
    config = load_table(write_table(tmp_path))
    assert config.name == "tiny" and config.title == "A tiny table"
    assert (config.data, config.persons, config.iterations) == ("synthetic", 1, 4)
    assert config.seeds == (0, 1) and config.flags == ("--batch-size", "4", "--eval-every", "0")
    assert config.evaluation.per_class == 2 and config.evaluation.seed == 0  # default
    small, other = config.rows
    assert small.flags == ("--positional-encoding", "sinusoidal") and other.label == "other"
    assert small.paper == {"accuracy": 42.01, "fid_w": 3.57}
    argv = config.train_argv(small, 1, "R", threads=1, resume=True)
    assert argv[:7] == ["train", "--data", "synthetic", "--persons", "1", "--model", "actformer"]
    assert argv[7:] == ["--batch-size", "4", "--eval-every", "0", "--positional-encoding",
                        "sinusoidal", "--iterations", "4", "--seed", "1", "--out", "R",
                        "--threads", "1", "--resume"]  # fmt: skip
    evaluate = config.evaluate_argv(small, "R", "R/e.json")
    assert evaluate[:3] == ["evaluate", "--checkpoint", str(Path("R") / "model.safetensors")]
    assert evaluate[-2:] == ["--out", "R/e.json"]
    # the hashes: the budget changes the row's hash, not the training's
    longer = load_table(write_table(tmp_path, TABLE.replace("iterations = 4", "iterations = 8")))
    assert longer.train_hash(longer.rows[0], 0) == config.train_hash(small, 0)
    assert longer.row_hash(longer.rows[0]) != config.row_hash(small)
    assert config.train_hash(small, 0) != config.train_hash(small, 1)


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ('title = "A tiny table"\n', "", r"title: missing field"),
        ("persons = 1\n", 'persons = "one"\n', r"data\.persons: expected an integer ≥ 1, got a string"),
        ("iterations = 4", "iterations = 0", r"training\.iterations: expected an integer ≥ 1, got 0"),
        ("seeds = [0, 1]", "seeds = [0]", r"training\.seeds: expected a list of at least 2"),
        ("seeds = [0, 1]", "seeds = [1, 1]", r"training\.seeds: expected distinct seeds"),
        ('real = "test"', 'real = "val"', r"evaluation\.real: expected one of test, train"),
        ("per_class = 2\n", "", r"evaluation\.per_class: missing field"),
        ('"--batch-size 4', '"--seed 3 --batch-size 4', r"training\.flags: --seed is set by the runner"),
        ('name = "other"', 'name = "small"', r"rows\[1\]\.name: 'small' is used twice"),
        ('name = "other"', 'name = "Other Row"', r"rows\[1\]\.name: expected lower-case"),
        ('model = "action2motion"', "model = 3", r"rows\[1\]\.model: expected a string, got an integer"),
        ("paper = { accuracy", "paper = { acc", r"rows\[0\]\.paper\.acc: unknown column"),
        ('label = "Small model"', 'lable = "x"', r"rows\[0\]\.lable: unknown field"),
        ('paper_source = "the paper, Table 9"\n', "", r"paper_source: missing field"),
        ("per_class = 2", "per_class = 2.5", r"evaluation\.per_class: expected an integer ≥ 2, got a number"),
        ("[data]", "[data", r"not valid TOML"),
    ],
)  # fmt: skip
def test_bad_table_files_name_the_file_and_the_field(tmp_path, old, new, message):
    assert old in TABLE
    path = write_table(tmp_path, TABLE.replace(old, new, 1))
    with pytest.raises(ExperimentConfigError, match=message) as error:
        load_table(path)
    assert str(error.value).startswith(f"{path}: ") and "\n" not in str(error.value)


def test_flags_are_checked_by_the_train_commands_parser(tmp_path):
    from cli.experiment import check_train_argv

    load_table(write_table(tmp_path), check_train=check_train_argv)  # a good table passes
    cases = [
        ('model = "action2motion"', 'model = "gcn"', r"rows\[1\] \(other\): .*invalid choice: 'gcn'"),
        ('model = "action2motion"', 'model = "action2motion"\nflags = "--loss hinge"',
         r"rows\[1\] \(other\): --loss is a flag of --model actformer and csgn, not of --model "
         "action2motion"),
        ("--eval-every 0", "--eval-every 0 --no-such-flag", r"unrecognized arguments: --no-such-flag"),
        ("--eval-every 0", "--eval-every 0 --iter 9", r"unrecognized arguments: --iter 9"),
        ("--eval-every 0", "--eval-every zero", r"--eval-every: invalid int value"),
    ]  # fmt: skip
    for old, new, message in cases:
        path = write_table(tmp_path, TABLE.replace(old, new, 1), name="bad")
        with pytest.raises(ExperimentConfigError, match=message):
            load_table(path, check_train=check_train_argv)


def test_the_committed_tables_load_and_name_their_paper_numbers():
    from cli.experiment import check_train_argv

    paths = sorted((ROOT / "experiments").glob("*.toml"))
    assert {p.stem for p in paths} >= {"table1_synthetic", "table1_mocap", "table2_synthetic",
                                        "table3_synthetic", "table4_synthetic",
                                        "table5_synthetic", "table5_group"}  # fmt: skip
    for path in paths:
        config = load_table(path, check_train=check_train_argv)
        assert config.paper_source and all(row.paper for row in config.rows), path
        assert len(config.seeds) >= 2 and len({config.iterations}) == 1


# --- aggregation and Markdown ---------------------------------------------------------


def fake_report(accuracy: float, fid: float, fid_a: float | None = None) -> dict:
    def section(shift: float) -> dict:
        return {"accuracy": accuracy + shift, "fid_w": fid, "fid_m": 2 * fid,
                "fid_a": fid_a, "diversity": {"mean": 5.0 + fid, "half_width": 0.1},
                "multimodality": {"mean": 1.0 + fid / 10, "half_width": 0.1}}  # fmt: skip

    return {"generated": section(0.0), "real": {**section(0.0), "accuracy": 0.99, "fid_w": 0.07}}


def test_summarise_is_the_mean_and_sample_standard_deviation():
    values = [3.0, 4.5, 10.25]
    summary = summarise(values)
    assert summary["mean"] == pytest.approx(np.mean(values))
    assert summary["std"] == pytest.approx(np.std(values, ddof=1))
    assert summary["n"] == 3 and summary["values"] == values
    assert summarise([2.0])["std"] is None and summarise([])["mean"] is None


def test_aggregate_over_seeds_against_numpy(tmp_path):
    config = load_table(write_table(tmp_path))
    accuracies, fids = [0.5, 0.625], [9.0, 12.5]
    reports = [fake_report(a, f) for a, f in zip(accuracies, fids, strict=True)]
    evaluations = {"small": dict(enumerate(reports))}
    table = aggregate(config, evaluations)
    small, other = table["rows"]
    acc = small["metrics"]["accuracy"]
    assert acc["mean"] == pytest.approx(100 * np.mean(accuracies))
    assert acc["std"] == pytest.approx(100 * np.std(accuracies, ddof=1)) and acc["n"] == 2
    assert small["metrics"]["fid_m"]["std"] == pytest.approx(np.std(2 * np.array(fids), ddof=1))
    assert small["metrics"]["diversity"]["mean"] == pytest.approx(5 + np.mean(fids))
    assert "fid_a" not in small["metrics"]  # no report has FID^a
    assert other["seeds"] == [] and other["metrics"]["fid_w"]["n"] == 0
    (real,) = table["references"]  # one number of persons, one recogniser: one reference
    assert real["label"] == "Real (reference)" and real["rows"] == ["small", "other"]
    assert real["metrics"]["accuracy"]["mean"] == pytest.approx(99.0)
    assert real["metrics"]["fid_w"]["std"] == 0.0
    assert json.loads(json.dumps(table)) == table  # JSON as it is
    assert table["recognizers"] == [{"recognizer": None, "recognizer_sha256": None,
                                     "single_person_recognizer": None,
                                     "single_person_recognizer_sha256": None, "reports": 2}]  # fmt: skip
    assert "Warning" not in table_markdown(table)


def test_runs_scored_with_different_recogniser_files_are_flagged(tmp_path):
    config = load_table(write_table(tmp_path))
    reports = [fake_report(0.5, 9.0), fake_report(0.6, 9.5), fake_report(0.4, 8.0)]
    for report, digest in zip(reports, ["a" * 64, "a" * 64, "b" * 64], strict=True):
        report.update(recognizer="rec.safetensors", recognizer_sha256=digest)
    same = aggregate(config, {"small": {0: reports[0], 1: reports[1]}})
    assert [r["reports"] for r in same["recognizers"]] == [2]
    assert "Warning" not in table_markdown(same)
    mixed = aggregate(config, {"small": {0: reports[0], 1: reports[1]}, "other": {0: reports[2]}})
    assert sorted(r["recognizer_sha256"][0] + str(r["reports"]) for r in mixed["recognizers"]) == [
        "a2",
        "b1",
    ]
    assert "different weights under the same recogniser path (rec.safetensors;" in (
        table_markdown(mixed)
    )
    # rows scored on purpose with other recognisers (e.g. one per number of persons) are fine
    reports[2]["recognizer"] = "rec_3p.safetensors"
    by_rows = aggregate(config, {"small": {0: reports[0]}, "other": {0: reports[2]}})
    assert len(by_rows["recognizers"]) == 2 and "Warning" not in table_markdown(by_rows)


def _finished_run(runs: Path, config, row, seed: int, report: dict) -> Path:
    """A run folder as the runner leaves it (test fixture, not a result)."""
    run = run_folder(runs, config, row, seed)
    run.mkdir(parents=True)
    write_marker(config, row, seed, run)
    (run / "training_state.safetensors").write_bytes(b"-")
    (run / "model.json").write_text(json.dumps({"iteration": config.iterations}))
    stamped = {**report, "experiment": evaluation_stamp(config, row, seed)}
    (run / config.evaluation_file(row)).write_text(json.dumps(stamped))
    return run


def test_status_shows_a_running_run_at_its_logged_iteration_with_the_time_left(
    tmp_path, capsys, monkeypatch
):
    import main as entry

    config = load_table(write_table(tmp_path))
    runs = tmp_path / "runs"
    row = config.rows[0]
    run = run_folder(runs, config, row, 0)
    run.mkdir(parents=True)
    write_marker(config, row, 0, run)
    (run / "training_state.safetensors").write_bytes(b"-")
    (run / "model.json").write_text(json.dumps({"iteration": 1}))
    logged = [{"iteration": 1, "total": 4, "seconds": 9.0}, {"iteration": 2, "seconds": 30.0},
              {"iteration": 3, "total": 4, "seconds": 60.0}]  # fmt: skip
    (run / "metrics.jsonl").write_text("".join(json.dumps(e) + "\n" for e in logged) + '{"itera')
    assert logged_progress(run) == (3, 30.0)  # the torn line is skipped; median of 9, 30, 60
    assert logged_progress(run, last=1) == (3, 60.0)
    (run / "experiment.lock").write_text(f"{os.getppid()}\n")  # a live process holds it
    assert entry.main(["experiment", "status", str(config.path), "--runs", str(runs)]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith("small "))
    assert "running   3/4" in line  # logged, ahead of the checkpoint
    assert line.endswith("checkpoint at 1; under a minute left at 30.0 s per iteration "
                         "(wall, training only)")  # fmt: skip
    (run / "experiment.lock").unlink()  # stopped: the checkpoint is where it goes on
    assert entry.main(["experiment", "status", str(config.path), "--runs", str(runs)]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith("small "))
    assert "partial   1/4" in line and "left" not in line
    assert logged_progress(tmp_path) is None
    # a table file written from runs this machine no longer has
    written = tmp_path / "docs" / "tables" / "tiny.json"
    written.parent.mkdir(parents=True)
    written.write_text(json.dumps({"rows": [{"seeds": [0, 1]}, {"seeds": [0]}]}))
    monkeypatch.chdir(tmp_path)
    assert entry.main(["experiment", "status", str(config.path), "--runs", str(runs)]) == 0
    assert (f"note: {Path('docs/tables/tiny.json')} lists 3 finished runs, 0 of them found "
            "here") in capsys.readouterr().out  # fmt: skip


def test_markdown_of_finished_evaluations(tmp_path):
    config = load_table(write_table(tmp_path))
    runs = tmp_path / "runs"
    small, other = config.rows
    _finished_run(runs, config, small, 0, fake_report(0.5, 9.0, fid_a=4.0))
    _finished_run(runs, config, small, 1, fake_report(0.625, 12.5, fid_a=6.0))
    stale = _finished_run(runs, config, other, 0, fake_report(0.1, 50.0))
    report = json.loads((stale / config.evaluation_file(other)).read_text())
    report["experiment"]["evaluation_hash"] = "0" * 16  # other settings: not counted
    (stale / config.evaluation_file(other)).write_text(json.dumps(report))
    found = finished_evaluations(runs, config)
    assert sorted(found["small"]) == [0, 1] and found["other"] == {}
    assert [s.status for s in table_states(runs, config)] == ["done", "done", "trained", "missing"]
    text = table_markdown(aggregate(config, found))
    lines = text.splitlines()
    assert lines[0] == "### A tiny table"
    header = next(line for line in lines if line.startswith("| row"))
    assert header == ("| row | n | Accuracy (%) ↑ | FID_w ↓ | FID_m ↓ | FID^a ↓ | Diversity → | "
                      "Multimodality → | paper Acc. (%) | paper FID_w |")  # fmt: skip
    row = next(line for line in lines if line.startswith("| Small model"))
    acc, fid_w = np.array([50.0, 62.5]), np.array([9.0, 12.5])
    assert row.startswith(f"| Small model | 2 | {acc.mean():.2f} ± {acc.std(ddof=1):.2f} | "
                          f"{fid_w.mean():.3f} ± {fid_w.std(ddof=1):.3f} |")  # fmt: skip
    assert row.endswith("| 42.01 | 3.57 |")
    assert "| other | 0 | — | — |" in text
    assert "Not yet measured in this repository: other." in text
    assert next(line for line in lines if line.startswith("| Real")).startswith(
        "| Real (reference) | 2 | 99.00 ± 0.00 | 0.070 ± 0.000 |"
    )


def test_distance_columns_show_generated_and_real_medians_where_reports_have_them(tmp_path):
    config = load_table(write_table(tmp_path))
    reports = [fake_report(0.5, 9.0), fake_report(0.6, 9.5)]
    for report, near in zip(reports, [0.19, 0.25], strict=True):
        report["memorisation"] = {"generated_median_m": near, "real_median_m": 0.064}
    reports[1]["separation"] = {"generated_median_m": 0.70, "real_median_m": 0.83}
    table = aggregate(config, {"small": {0: reports[0], 1: reports[1]}})
    small = table["rows"][0]["metrics"]
    assert small["nearest_clip"]["mean"] == pytest.approx(np.mean([0.19, 0.25]))
    assert small["nearest_clip"]["std"] == pytest.approx(np.std([0.19, 0.25], ddof=1))
    assert small["closest_pair"]["values"] == [0.70]  # the older report has no pair block
    assert table["references"][0]["metrics"]["closest_pair"]["mean"] == 0.83
    lines = table_markdown(table).splitlines()
    header = next(line for line in lines if line.startswith("| row"))
    assert "Multimodality → | Nearest clip (m) → | Closest pair (m) → |" in header
    row = next(line for line in lines if line.startswith("| Small model"))
    assert "| 0.220 ± 0.042 | 0.700 (n = 1) |" in row
    # reports without either block (as before the checks existed): no such columns
    plain = aggregate(config, {"small": {0: fake_report(0.5, 9.0)}})
    assert {m["key"] for m in plain["metrics"]}.isdisjoint({"nearest_clip", "closest_pair"})


def test_table_command_writes_markdown_json_and_figure(tmp_path):
    from cli.experiment import write_table as write_outputs

    config = load_table(write_table(tmp_path))
    runs = tmp_path / "runs"
    _finished_run(runs, config, config.rows[0], 0, fake_report(0.5, 9.0))
    paths = write_outputs(config, runs, tmp_path / "out" / "tiny")
    assert [p.name for p in paths] == ["tiny.md", "tiny.json", "tiny.png"]
    assert paths[2].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    table = json.loads(paths[1].read_text())
    assert table["rows"][0]["metrics"]["accuracy"]["values"] == [50.0]
    assert "50.00 (n = 1)" in paths[0].read_text()


# --- scheduling, with a stand-in for main.py --------------------------------------------

FAKE_MAIN = textwrap.dedent(
    """\
    import json, os, sys
    from pathlib import Path

    argv = sys.argv[1:]
    def value(option):
        return argv[argv.index(option) + 1]
    with open(os.environ["FAKE_CALLS"], "a") as calls:
        calls.write(json.dumps(argv) + "\\n")
    if argv[0] == "train":
        out, budget = Path(value("--out")), int(value("--iterations"))
        start = 0
        if "--resume" in argv:
            start = json.loads((out / "model.json").read_text())["iteration"]
        elif (out / "training_state.safetensors").exists():
            sys.exit("already holds a run")
        out.mkdir(parents=True, exist_ok=True)
        stop = budget
        if os.environ.get("FAKE_CRASH") and os.environ["FAKE_CRASH"] in str(out):
            stop = budget // 2
        for iteration in range(start + 1, stop + 1):
            with open(out / "metrics.jsonl", "a") as log:
                log.write(json.dumps({"iteration": iteration}) + "\\n")
        (out / "training_state.safetensors").write_bytes(b"-")
        (out / "model.json").write_text(json.dumps({"iteration": stop}))
        precision = {"requested": "auto", "precision": "fp32"}
        (out / "run.json").write_text(json.dumps({"training": {"resolved_precision": precision}}))
        sys.exit(1 if stop < budget else 0)
    if argv[0] in ("prepare", "train-recognizer"):
        if os.environ.get("FAKE_PREREQUISITE_FAIL"):
            sys.exit(3)
        if argv[0] == "train-recognizer" and os.environ.get("FAKE_RECOGNIZER_FAIL"):
            sys.exit(4)
        if argv[0] == "train-recognizer" and os.environ.get("FAKE_RECOGNIZER_WAITS"):
            import time  # a long training: until two runs have trained beside it
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline:
                lines = Path(os.environ["FAKE_CALLS"]).read_text().splitlines()
                if sum(json.loads(line)[0] == "train" for line in lines) >= 2:
                    break
                time.sleep(0.05)
        if os.environ.get("FAKE_PREREQUISITE_HANG"):  # a long training, until stopped
            Path(os.environ["FAKE_PREREQUISITE_HANG"]).write_text(str(os.getpid()))
            import time
            time.sleep(600)
        out = Path(value("--out"))
        if argv[0] == "prepare":
            out.mkdir(parents=True)
        else:
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_bytes(os.environ.get("FAKE_RECOGNIZER_BYTES", "weights").encode())
            with open(os.environ["FAKE_CALLS"], "a") as calls:
                calls.write(json.dumps(["(recogniser written)"]) + "\\n")
    if argv[0] == "evaluate":
        seed = int(Path(value("--checkpoint")).parent.name.removeprefix("seed"))
        section = {"accuracy": 0.5 + 0.1 * seed, "fid_w": 3.0 + seed, "fid_m": 6.0, "fid_a": None,
                   "diversity": {"mean": 5.0}, "multimodality": {"mean": 1.0}}
        report = {"generated": section, "real": section}
        recognizer = Path(value("--recognizer"))
        if recognizer.is_file():  # as `evaluate` records it
            import hashlib
            report.update(recognizer=str(recognizer),
                          recognizer_sha256=hashlib.sha256(recognizer.read_bytes()).hexdigest())
        Path(value("--out")).write_text(json.dumps(report))
    """
)


@pytest.fixture
def fake_main(tmp_path, monkeypatch):
    script = tmp_path / "fake_main.py"
    script.write_text(FAKE_MAIN, encoding="utf-8")
    calls = tmp_path / "calls.jsonl"
    monkeypatch.setenv("FAKE_CALLS", str(calls))
    monkeypatch.delenv("FAKE_CRASH", raising=False)

    def read_calls() -> list[list[str]]:
        if not calls.exists():
            return []
        lines = calls.read_text().splitlines()
        calls.unlink()
        return [json.loads(line) for line in lines]

    return (sys.executable, str(script)), read_calls


def _runner(config, runs, main, jobs=2, results=None, rows=None, seeds=None):
    from cli.experiment import TableRunner

    return TableRunner(config, runs, jobs=jobs, threads=1, main=main, say=lambda line: None,
                       results=results, rows=rows, seeds=seeds)  # fmt: skip


def _mtimes(folder: Path) -> dict[Path, int]:
    return {p: p.stat().st_mtime_ns for p in folder.rglob("*") if p.is_file()}


def test_runner_trains_and_evaluates_then_retrains_nothing(tmp_path, fake_main):
    main, calls = fake_main
    config = load_table(write_table(tmp_path))
    runs = tmp_path / "runs"
    report = _runner(config, runs, main).run()
    everything = ["small/seed0", "small/seed1", "other/seed0", "other/seed1"]
    assert sorted(report["trained"]) == sorted(report["evaluated"]) == sorted(everything)
    assert report["failed"] == [] and report["skipped"] == []
    assert [s.status for s in table_states(runs, config)] == ["done"] * 4
    assert sorted(c[0] for c in calls()) == ["evaluate"] * 4 + ["train"] * 4
    assert not list(runs.rglob("experiment.lock")) and not list(runs.rglob("*.partial.json"))
    # each subprocess's cost is recorded beside its log, and the table sums them
    run = run_folder(runs, config, config.rows[0], 0)
    costs = [json.loads(line) for line in (run / "costs.jsonl").read_text().splitlines()]
    assert [c["command"] for c in costs] == ["train", "evaluate"]
    assert all(c["exit_status"] == 0 and c["cpu_s"] > 0 and c["wall_s"] >= c["cpu_s"] / 4
               for c in costs)  # fmt: skip
    assert run_costs(run)["train_cpu_s"] == pytest.approx(costs[0]["cpu_s"])
    table = aggregate(config, finished_evaluations(runs, config), finished_costs(runs, config))
    every = [run_costs(s.path) for s in table_states(runs, config)]
    assert table["cost"]["recorded_runs"] == table["cost"]["finished_runs"] == 4
    assert table["cost"]["precisions"] == ["fp32"]  # from each run's run.json
    assert table["cost"]["train_cpu_h"] == pytest.approx(
        sum(c["train_cpu_s"] for c in every) / 3600
    )
    assert "What the finished runs cost: training" in table_markdown(table)
    assert ", trained in fp32." in table_markdown(table)
    before = _mtimes(runs)
    again = _runner(config, runs, main).run()
    assert again["trained"] == again["evaluated"] == []
    assert sorted(again["skipped"]) == sorted(everything)
    assert calls() == [] and _mtimes(runs) == before
    # new evaluation settings: evaluated again, not trained again
    evaluate_more = write_table(tmp_path, TABLE.replace("per_class = 2", "per_class = 3"))
    report = _runner(load_table(evaluate_more), runs, main).run()
    assert report["trained"] == [] and len(report["evaluated"]) == 4
    assert {c[0] for c in calls()} == {"evaluate"}


def test_an_interrupted_run_is_resumed_and_a_raised_budget_continues(
    tmp_path, fake_main, monkeypatch
):
    main, calls = fake_main
    config = load_table(write_table(tmp_path))
    runs = tmp_path / "runs"
    crashing = run_folder(runs, config, config.rows[1], 1)
    monkeypatch.setenv("FAKE_CRASH", str(crashing))
    report = _runner(config, runs, main, jobs=1).run()
    assert report["failed"] == ["other/seed1"] and len(report["evaluated"]) == 3
    state = table_states(runs, config)[-1]
    assert (state.status, state.iteration) == ("partial", 2)
    calls()
    monkeypatch.delenv("FAKE_CRASH")
    done = {p: t for p, t in _mtimes(runs).items() if crashing not in p.parents}
    report = _runner(config, runs, main).run()
    assert report["trained"] == report["evaluated"] == ["other/seed1"]
    (train, evaluate) = calls()
    assert train[0] == "train" and train[-1] == "--resume" and evaluate[0] == "evaluate"
    assert {p: t for p, t in _mtimes(runs).items() if p in done} == done
    lines = (run_folder(runs, config, config.rows[1], 1) / "metrics.jsonl").read_text().splitlines()
    assert [json.loads(line)["iteration"] for line in lines] == [1, 2, 3, 4]
    # a raised budget resumes every run and evaluates it again
    longer = load_table(write_table(tmp_path, TABLE.replace("iterations = 4", "iterations = 6")))
    report = _runner(longer, runs, main).run()
    trains = [c for c in calls() if c[0] == "train"]
    assert len(report["trained"]) == 4 and all(c[-1] == "--resume" for c in trains)


def test_other_training_settings_train_another_folder_and_foreign_folders_are_refused(
    tmp_path, fake_main
):
    main, calls = fake_main
    config = load_table(write_table(tmp_path))
    runs = tmp_path / "runs"
    _runner(config, runs, main).run()
    calls()
    before = _mtimes(runs)
    changed = load_table(write_table(tmp_path, TABLE.replace("sinusoidal", "factored")))
    small = changed.rows[0]
    assert run_folder(runs, changed, small, 0) != run_folder(runs, config, config.rows[0], 0)
    report = _runner(changed, runs, main).run()
    assert sorted(report["trained"]) == ["small/seed0", "small/seed1"]
    assert sorted(c[0] for c in calls()) == ["evaluate"] * 2 + ["train"] * 2
    assert {p: t for p, t in _mtimes(runs).items() if p in before} == before  # untouched
    # a folder that holds a run the runner did not start, or one trained with a forged hash
    foreign = run_folder(runs, changed, small, 0)
    (foreign / "experiment.json").unlink()
    with pytest.raises(ExperimentConfigError, match=r"holds a run the experiment runner did not"):
        _runner(changed, runs, main).run()
    marker = {"train_hash": "0" * 16}
    (foreign / "experiment.json").write_text(json.dumps(marker))
    with pytest.raises(ExperimentConfigError, match=r"seed0 was trained with other settings"):
        _runner(changed, runs, main).run()
    assert calls() == []


SHARING = TABLE.replace('title = "A tiny table"', 'title = "Another table"').replace(
    'name = "other"\nmodel = "action2motion"', 'name = "third"\nmodel = "csgn"'
)


def test_finished_runs_are_kept_in_results_and_count_without_their_run_folders(tmp_path, fake_main):
    import shutil

    from cli.experiment import write_table as write_outputs

    main, calls = fake_main
    config = load_table(write_table(tmp_path))
    runs, results, out = tmp_path / "runs", tmp_path / "results", tmp_path / "out" / "tiny"
    _runner(config, runs, main, results=results).run()
    calls()
    small = config.rows[0]
    kept = results_folder(results, config, small, 1)
    assert sorted(p.name for p in kept.iterdir()) == sorted(
        [config.evaluation_file(small), "costs.jsonl", "experiment.json", "metrics.jsonl",
         "run.json"]
    )  # fmt: skip
    run = run_folder(runs, config, small, 1)
    for name in ("costs.jsonl", "metrics.jsonl", config.evaluation_file(small)):
        assert (kept / name).read_bytes() == (run / name).read_bytes()
    first = json.loads(write_outputs(config, runs, out, results)[1].read_text())
    shutil.rmtree(runs)  # the machine is gone; the committed results are not
    states = table_states(runs, config, results)
    assert [s.status for s in states] == ["done"] * 4
    assert all(str(results) in s.detail for s in states)
    assert table_states(runs, config) == [
        s.__class__(s.row, s.seed, s.path, "missing") for s in states
    ]
    again = _runner(config, runs, main, results=results).run()
    assert sorted(again["skipped"]) == ["other/seed0", "other/seed1", "small/seed0",
                                              "small/seed1"]  # fmt: skip
    assert calls() == []
    second = json.loads(write_outputs(config, runs, out, results)[1].read_text())
    assert second["rows"] == first["rows"] and second["cost"] == first["cost"]
    # without the results, the table would lose its rows: it is not replaced
    with pytest.raises(ExperimentConfigError, match=r"tiny.json lists 4 finished runs, .* holds 0"):
        write_outputs(config, runs, out)
    assert json.loads(out.with_suffix(".json").read_text()) == second
    emptied = json.loads(write_outputs(config, runs, out, force=True)[1].read_text())
    assert emptied["cost"]["finished_runs"] == 0


def test_the_table_is_written_again_after_each_evaluation(tmp_path, fake_main):
    import argparse

    from cli.experiment import TableRunner, table_writer

    main, calls = fake_main
    config = load_table(write_table(tmp_path))
    runs, out = tmp_path / "runs", tmp_path / "out" / "tiny"
    args = argparse.Namespace(runs=runs, out=out, results=None, force=False)
    lines, listed = [], []

    def say(line: str) -> None:
        lines.append(line)
        if line.startswith("tiny: wrote"):
            table = json.loads(out.with_suffix(".json").read_text())
            listed.append(sum(len(row["seeds"]) for row in table["rows"]))

    TableRunner(config, runs, jobs=1, threads=1, main=main, say=say,
                on_evaluated=table_writer(args, say)).run()  # fmt: skip
    assert listed == [1, 2, 3, 4]  # a runner stopped after any run leaves the table current
    assert f"tiny: wrote {out.with_suffix('.md')}" in lines[-1]
    # a table listing more runs than are found is kept, with a line why; the runs go on
    for path in runs.rglob("evaluation-*.json"):
        path.unlink()
    lines.clear()
    TableRunner(config, runs, jobs=1, threads=1, main=main, say=say, rows=("small",),
                seeds=(0,), on_evaluated=table_writer(args, say)).run()  # fmt: skip
    assert [c[0] for c in calls() if c[0] == "evaluate"][-1:] == ["evaluate"]
    assert lines[-1].startswith("tiny: table not written: ")
    assert "tiny.json lists 4 finished runs" in lines[-1] and listed == [1, 2, 3, 4]
    # a table that cannot be written (here: its folder is a file) does not stop the runs
    blocked = argparse.Namespace(runs=runs, out=tmp_path / "a_file" / "tiny", results=None,
                                 force=False)  # fmt: skip
    (tmp_path / "a_file").write_text("")
    for path in runs.rglob("evaluation-*.json"):
        path.unlink()
    lines.clear()
    report = TableRunner(config, runs, jobs=1, threads=1, main=main, say=say,
                         on_evaluated=table_writer(blocked, say)).run()  # fmt: skip
    assert len(report["evaluated"]) == 4 and report["failed"] == []
    assert sum(line.startswith("tiny: table not written: ") for line in lines) == 4


def test_rows_chosen_on_the_command_line_run_alone_and_in_that_order(tmp_path, fake_main):
    from cli.experiment import TableRunner

    main, calls = fake_main
    config = load_table(write_table(tmp_path))
    runs = tmp_path / "runs"
    report = _runner(config, runs, main, jobs=1, rows=("other", "small")).run()
    assert report["trained"] == ["other/seed0", "other/seed1", "small/seed0", "small/seed1"]
    calls()
    for path in runs.rglob("*"):
        if path.is_file():
            path.unlink()
    report = _runner(config, runs, main, rows=("other",)).run()
    assert sorted(report["trained"]) == ["other/seed0", "other/seed1"]
    assert {c[c.index("--model") + 1] for c in calls() if c[0] == "train"} == {"action2motion"}
    with pytest.raises(ExperimentConfigError, match=r"^--rows: nope: no such row in tiny \(rows: "
                       r"other, small\)$"):  # fmt: skip
        TableRunner(config, runs, rows=("nope",))


def test_seeds_chosen_on_the_command_line_run_alone(tmp_path, fake_main):
    from cli.experiment import TableRunner

    main, calls = fake_main
    config = load_table(write_table(tmp_path))
    runs = tmp_path / "runs"
    report = _runner(config, runs, main, jobs=1, rows=("small",), seeds=(1,)).run()
    assert report["trained"] == ["small/seed1"]
    trained = [c for c in calls() if c[0] == "train"]
    assert [c[c.index("--seed") + 1] for c in trained] == ["1"]
    report = _runner(config, runs, main, jobs=1, seeds=(0, 1)).run()
    assert report["skipped"] == ["small/seed1"]
    assert sorted(report["trained"]) == ["other/seed0", "other/seed1", "small/seed0"]
    with pytest.raises(ExperimentConfigError, match=r"^--seeds: 7: no such seed in tiny \(seeds: "
                       r"0, 1\)$"):  # fmt: skip
        TableRunner(config, runs, seeds=(7,))


def _with_prerequisites(tmp_path: Path) -> str:
    cache, weights = tmp_path / "made" / "cache", tmp_path / "made" / "rec.safetensors"
    return (
        TABLE.replace('data = "synthetic"', f'data = "{cache}"')
        .replace('recognizer = "default"', f'recognizer = "{weights}"')
        .replace(
            "[[rows]]",
            f"""[[prerequisites]]
output = "{cache}"
command = "prepare --dataset bvh --source {tmp_path} --out {cache}"

[[prerequisites]]
output = "{weights}"
command = "train-recognizer --data {cache} --persons 1 --threads 1 --out {weights}"

[[rows]]""",
            1,
        )
    )


def test_prerequisites_are_made_once_before_any_run(tmp_path, fake_main, monkeypatch, capsys):
    from cli.experiment import check_inputs, load_checked

    main, calls = fake_main
    config = load_checked(write_table(tmp_path, _with_prerequisites(tmp_path)))
    assert [p.argv[0] for p in config.prerequisites] == ["prepare", "train-recognizer"]
    check_inputs(config)  # missing, but made by the prerequisites
    runs = tmp_path / "runs"
    monkeypatch.setenv("FAKE_PREREQUISITE_FAIL", "1")
    report = _runner(config, runs, main).run()
    assert report["failed"] == [config.prerequisites[0].output] and report["trained"] == []
    assert [c[0] for c in calls()] == ["prepare"]  # nothing after the failed one
    monkeypatch.delenv("FAKE_PREREQUISITE_FAIL")
    report = _runner(config, runs, main).run()
    first = calls()
    made = [c[0] for c in first]
    assert not any("--resume" in c for c in first)  # nothing to resume yet
    assert made[0] == "prepare" and "prepare" not in made[1:] and "train-recognizer" in made
    assert len(report["trained"]) == 4 and report["failed"] == []
    assert (tmp_path / "made" / "rec.safetensors").read_bytes() == b"weights"
    costs = (runs / "_prerequisites" / "costs.jsonl").read_text().splitlines()
    assert [json.loads(line)["command"] for line in costs] == ["prepare", "prepare",
                                                               "train-recognizer"]  # fmt: skip
    (tmp_path / "made" / "rec.safetensors").unlink()  # only the missing one is made again
    import main as entry

    assert entry.main(["experiment", "status", str(config.path), "--runs", str(runs),
                       "--results", str(tmp_path / "results")]) == 0  # fmt: skip
    printed = capsys.readouterr().out
    assert f"prerequisite {tmp_path / 'made' / 'cache'}: present" in printed
    assert f"prerequisite {tmp_path / 'made' / 'rec.safetensors'}: missing (run makes" in printed
    _runner(config, runs, main).run()
    assert [c[0] for c in calls()] == ["train-recognizer", "(recogniser written)"]
    # a recogniser training killed before its end left its state: the next run resumes it
    (tmp_path / "made" / "rec.safetensors").unlink()
    (tmp_path / "made" / "rec.training_state.safetensors").write_bytes(b"-")
    log = runs / "_prerequisites" / "rec.safetensors.log"
    with open(log, "a") as stream:
        stream.write(" 14%|#4        | 91/640 [00:37<1:53:42]\r")  # where the kill left it
    assert entry.main(["experiment", "status", str(config.path), "--runs", str(runs),
                       "--results", str(tmp_path / "results")]) == 0  # fmt: skip
    assert (f"prerequisite {tmp_path / 'made' / 'rec.safetensors'}: missing, its training "
            "unfinished, its state unreadable (") in capsys.readouterr().out  # fmt: skip
    # a real state's header: epochs done and, at the median of the last 10 epochs, the rest
    import torch

    from core.checkpoint import save_tensors

    state = tmp_path / "made" / "rec.training_state.safetensors"
    seconds = [300.0, *[100.0 + 2 * k for k in range(11)]]  # median of the last 10: 111
    log_entries = [{"epoch": k, "seconds": s} for k, s in enumerate(seconds)]
    save_tensors(state, {"w": torch.zeros(1)}, {"iteration": 12, "layout": {},
                 "recognizer_training": {"config": {"epochs": 80}, "log": log_entries}})  # fmt: skip
    assert entry.main(["experiment", "status", str(config.path), "--runs", str(runs),
                       "--results", str(tmp_path / "results")]) == 0  # fmt: skip
    left = round((80 - 12) * 111 / 60)  # 126 min
    assert (f"rec.safetensors: missing, its training unfinished at epoch 12 of 80; about "
            f"{left // 60} h {left % 60} min left at 111 s per epoch (run resumes it first)"
            ) in capsys.readouterr().out  # fmt: skip
    state.write_bytes(b"-")
    _runner(config, runs, main).run()
    call, _ = calls()
    assert call[0] == "train-recognizer" and call[-1] == "--resume"
    last = log.read_text().split("\n")[-2]
    assert last.startswith("$ main.py train-recognizer ") and last.endswith(" --resume")


def test_runs_train_beside_the_recogniser_and_are_evaluated_once_it_is_written(
    tmp_path, fake_main, monkeypatch
):
    from cli.experiment import load_checked

    main, calls = fake_main
    config = load_checked(write_table(tmp_path, _with_prerequisites(tmp_path)))
    assert config.trains_with(config.prerequisites[0].output)  # the data
    assert not config.trains_with(config.prerequisites[1].output)  # only evaluations use it
    monkeypatch.setenv("FAKE_RECOGNIZER_WAITS", "1")
    report = _runner(config, tmp_path / "runs", main, jobs=2).run()
    order = [c[0] for c in calls()]
    assert len(report["trained"]) == len(report["evaluated"]) == 4 and report["failed"] == []
    written = order.index("(recogniser written)")
    assert order[0] == "prepare" and order.index("train-recognizer") < written
    assert order[:written].count("train") >= 2  # trained while the recogniser trained
    assert "evaluate" not in order[:written] and order.count("evaluate") == 4
    # a recogniser that cannot be made: the runs still train, none is evaluated
    monkeypatch.delenv("FAKE_RECOGNIZER_WAITS")
    monkeypatch.setenv("FAKE_RECOGNIZER_FAIL", "1")
    (tmp_path / "made" / "rec.safetensors").unlink()
    report = _runner(config, tmp_path / "fresh", main, jobs=2).run()
    assert len(report["trained"]) == 4 and report["evaluated"] == []
    assert sorted(report["failed"]) == sorted([config.prerequisites[1].output,
                                               *report["trained"]])  # fmt: skip
    assert "evaluate" not in [c[0] for c in calls()]


def test_reports_scored_by_a_recogniser_since_retrained_are_done_again(
    tmp_path, fake_main, monkeypatch, capsys
):
    import shutil

    from cli.experiment import load_checked

    main, calls = fake_main
    config = load_checked(write_table(tmp_path, _with_prerequisites(tmp_path)))
    runs, results = tmp_path / "runs", tmp_path / "results"
    weights, small = Path(config.prerequisites[1].output), config.rows[0]
    _runner(config, runs, main, results=results).run()
    calls()
    kept = json.loads((results_folder(results, config, small, 0) / config.evaluation_file(small))
                      .read_text())  # fmt: skip
    assert kept["recognizer_sha256"] == file_sha256(weights)
    # the same recogniser file, retrained with other weights: a finished run folder is
    # evaluated again, not trained again
    weights.write_bytes(b"other weights")
    (state, *_) = table_states(runs, config, results)
    assert (state.status, state.detail) == ("trained", f"evaluated with other weights of {weights}")
    # a new machine: only the results are left, and the recogniser is made again there
    shutil.rmtree(runs)
    weights.unlink()
    assert [s.status for s in table_states(runs, config, results)] == ["done"] * 4  # can't tell
    import main as entry

    assert entry.main(["experiment", "status", str(config.path), "--runs", str(runs),
                       "--results", str(results)]) == 0  # fmt: skip
    printed = capsys.readouterr().out
    assert printed.count("its recogniser is made again first, and the run is done again if") == 4
    monkeypatch.setenv("FAKE_RECOGNIZER_BYTES", "retrained elsewhere")
    report = _runner(config, runs, main, results=results).run()
    assert report["skipped"] == [] and report["failed"] == []
    assert len(report["trained"]) == len(report["evaluated"]) == 4
    order = [c[0] for c in calls()]
    assert order.index("(recogniser written)") < order.index("train")
    rescored = json.loads((results_folder(results, config, small, 0) / config.evaluation_file(small))
                          .read_text())  # fmt: skip
    assert rescored["recognizer_sha256"] == file_sha256(weights) != kept["recognizer_sha256"]
    # made again with the same weights (the same machine and precision): nothing to redo
    shutil.rmtree(runs)
    weights.unlink()
    report = _runner(config, runs, main, results=results).run()
    assert len(report["skipped"]) == 4 and report["trained"] == report["evaluated"] == []
    assert [c[0] for c in calls()] == ["train-recognizer", "(recogniser written)"]


def test_stopping_the_runner_stops_the_prerequisite_it_runs(tmp_path, fake_main, monkeypatch):
    import threading

    from cli.experiment import _raise_on_sigterm, load_checked

    main, calls = fake_main
    config = load_checked(write_table(tmp_path, _with_prerequisites(tmp_path)))
    pid_file = tmp_path / "prerequisite.pid"
    monkeypatch.setenv("FAKE_PREREQUISITE_HANG", str(pid_file))

    def stop_when_started() -> None:  # what a session's end or `kill` does to the runner
        deadline = time.monotonic() + 60
        while not pid_file.exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        os.kill(os.getpid(), signal.SIGTERM)

    previous = signal.signal(signal.SIGTERM, _raise_on_sigterm)  # as `experiment run` does
    try:
        threading.Thread(target=stop_when_started, daemon=True).start()
        with pytest.raises(SystemExit):
            _runner(config, tmp_path / "runs", main).run()
    finally:
        signal.signal(signal.SIGTERM, previous)
    child = int(pid_file.read_text())
    with pytest.raises(ProcessLookupError):  # terminated and reaped, not left running
        os.kill(child, 0)
    assert [c[0] for c in calls()] == ["prepare"]


@pytest.mark.parametrize(
    "old, new, message",
    [
        ("command = \"prepare", "command = \"sample", r"prerequisites\[0\]\.command: expected a "
         r"main.py command line starting with one of prepare, train-recognizer"),
        ("--out {cache}\"", "--out elsewhere\"", r"prerequisites\[0\]\.command: expected "
         r"exactly one '--out .*cache' \(the output\)"),
        ("--persons 1 --threads", "--persons 1 --thread", r"prerequisites\[1\]\.command: "
         r"unrecognized arguments: --thread"),
        ('output = "{weights}"', 'output = 3', r"prerequisites\[1\]\.output: expected a string"),
    ],
)  # fmt: skip
def test_bad_prerequisites_name_the_file_and_the_field(tmp_path, old, new, message):
    from cli.experiment import load_checked

    cache, weights = tmp_path / "made" / "cache", tmp_path / "made" / "rec.safetensors"
    old, new = (t.format(cache=cache, weights=weights) for t in (old, new))
    text = _with_prerequisites(tmp_path)
    assert old in text
    path = write_table(tmp_path, text.replace(old, new))
    with pytest.raises(ExperimentConfigError, match=rf"^{path}: {message}"):
        load_checked(path)


def test_tables_that_share_a_row_train_it_once_and_evaluate_it_per_setting(tmp_path, fake_main):
    main, calls = fake_main
    first = load_table(write_table(tmp_path))
    same = load_table(write_table(tmp_path, SHARING, "same"))
    assert first.run_key(first.rows[0]) == same.run_key(same.rows[0])  # "small" in both
    runs = tmp_path / "runs"
    report = _runner([first, same], runs, main).run()
    trains = [c for c in calls() if c[0] == "train"]
    assert len(trains) == 6  # small ×2 seeds once, other ×2, third ×2
    assert "tiny:small/seed0 (shared with same:small)" in report["trained"]
    assert [s.status for c in (first, same) for s in table_states(runs, c)] == ["done"] * 8
    found = finished_evaluations(runs, same)
    assert found["small"] == finished_evaluations(runs, first)["small"]  # the same report
    # other evaluation settings: the shared run is evaluated again, into its own file
    graded = load_table(write_table(tmp_path, SHARING.replace("per_class = 2", "per_class = 3"),
                                    "graded"))  # fmt: skip
    report = _runner([first, graded], runs, main).run()
    made = [c for c in calls()]
    assert {c[0] for c in made} == {"evaluate"} and len(made) == 4  # small and third, 2 seeds
    folder = run_folder(runs, first, first.rows[0], 0)
    assert sorted(p.name for p in folder.glob("evaluation-*.json")) == sorted(
        {first.evaluation_file(first.rows[0]), graded.evaluation_file(graded.rows[0])}
    )
    # the same run asked for with two budgets is refused before anything runs
    longer = load_table(write_table(tmp_path, SHARING.replace("iterations = 4", "iterations = 6"),
                                    "longer"))  # fmt: skip
    with pytest.raises(ExperimentConfigError, match=r"with another budget \(6 against 4"):
        _runner([first, longer], runs, main).run()
    assert calls() == []


def test_experiment_commands_report_bad_tables_in_one_line(tmp_path, capsys):
    import main

    bad = write_table(tmp_path, TABLE.replace('model = "action2motion"', 'model = "gcn"'), "bad")
    expected = (
        f"error: {bad}: rows[1] (other): argument --model: invalid choice: 'gcn' "
        "(choose from 'actformer', 'action2motion', 'actor', 'csgn')"
    )
    for action in ("run", "status", "table"):
        assert main.main(["experiment", action, str(bad), "--runs", str(tmp_path / "runs")]) == 2
        assert capsys.readouterr().err.strip().splitlines() == [expected]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]  # nothing written
    missing = write_table(tmp_path, TABLE.replace('"default"', '"no/such.safetensors"'), "missing")
    assert main.main(["experiment", "run", str(missing), "--runs", str(tmp_path / "runs")]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        f"error: {missing}: evaluation.recognizer: recogniser no/such.safetensors does not "
        "exist and no prerequisite makes it (see docs/paper-tables.md for the command that "
        "trains it)"
    ]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml", "missing.toml"]
    good = write_table(tmp_path)
    assert main.main(["experiment", "status", str(good), "--runs", str(tmp_path / "runs")]) == 0
    out = capsys.readouterr().out
    assert "4 runs (4 missing)" in out and "small  seed 0   missing" in out
    # and as a process: exit status 2, the one line on stderr
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    result = subprocess.run([sys.executable, str(ROOT / "main.py"), "experiment", "status",
                             str(bad)], capture_output=True, text=True, env=env, timeout=120)  # fmt: skip
    assert result.returncode == 2 and result.stderr.strip().splitlines() == [expected]


# --- the real commands on a tiny table ------------------------------------------------


def _tiny_cache_and_recognizer(folder: Path) -> tuple[Path, Path]:
    """A cache of synthetic 1P clips (4 per action per split) and a tiny recogniser."""
    from core.data.cache import CacheWriter
    from core.data.prepare import limb_clip
    from core.data.synthetic import synthetic_clips
    from core.recognition import RecognitionConfig, synthetic_split, train_recognizer
    from core.skeleton import NTU25

    motions, labels, names = synthetic_clips(1, 8, 0)
    cache = folder / "cache"
    with CacheWriter(cache, dataset="test", name="tiny", skeleton=NTU25,
                     representation="limbs", persons=1, fps=30.0) as writer:  # fmt: skip
        for i, (motion, label) in enumerate(zip(motions, labels, strict=True)):
            writer.add(limb_clip(motion, f"c{i}", ("train", "test")[i % 2], names[label]))
        writer.commit(tuple(names))
    train, test = synthetic_split(1, train_clips_per_action=2, test_clips_per_action=2)
    config = RecognitionConfig(epochs=1, iterations_per_epoch=1, widths=(8, 8), strides=(1, 2),
                               batch_size=8)  # fmt: skip
    recognizer = folder / "recognizer.safetensors"
    train_recognizer(train, test, recognizer, config)
    return cache, recognizer


@pytest.mark.slow
def test_a_tiny_table_end_to_end_with_an_interruption(tmp_path):
    cache, recognizer = _tiny_cache_and_recognizer(tmp_path)
    text = (
        TABLE.replace('data = "synthetic"', f'data = "{cache}"')
        .replace('recognizer = "default"', f'recognizer = "{recognizer}"')
        .replace("iterations = 4", "iterations = 2")
        .replace("--batch-size 4", "--batch-size 4 --kernels reference --checkpoint-every 1")
    )
    path = write_table(tmp_path, text)
    runs, out = tmp_path / "runs", tmp_path / "out" / "tiny"
    command = [sys.executable, str(ROOT / "main.py"), "experiment", "run", str(path),
               "--runs", str(runs), "--out", str(out), "--jobs", "1",
               "--results", str(tmp_path / "results")]  # fmt: skip
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    first = subprocess.Popen(command, env=env, start_new_session=True,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    config = load_table(path)
    small = config.rows[0]
    finished = run_folder(runs, config, small, 0) / config.evaluation_file(small)
    deadline = time.monotonic() + 240
    while not finished.exists() and first.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)
    os.killpg(first.pid, signal.SIGKILL)  # the runner and whatever it had started
    first.wait()
    assert finished.exists()
    kept = _mtimes(finished.parent)
    result = subprocess.run(command, env=env, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "already finished 1" in result.stdout.splitlines()[-1]
    assert _mtimes(finished.parent) == kept  # not retrained, not re-evaluated
    table = json.loads(out.with_suffix(".json").read_text())
    assert [row["seeds"] for row in table["rows"]] == [[0, 1], [0, 1]]
    assert "Not yet measured" not in out.with_suffix(".md").read_text()
    before = _mtimes(runs)
    result = subprocess.run(command, env=env, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0 and "trained 0, evaluated 0, already finished 4" in result.stdout
    assert _mtimes(runs) == before


def test_several_tables_in_one_command(tmp_path, capsys):
    import main

    first, same = write_table(tmp_path), write_table(tmp_path, SHARING, "same")
    runs = str(tmp_path / "runs")
    assert main.main(["experiment", "status", str(first), str(same), "--runs", runs]) == 0
    out = capsys.readouterr().out
    assert "tiny: 4 runs (4 missing)" in out and "same: 4 runs (4 missing)" in out
    config = load_table(same)
    assert f"small  seed 1   missing   -           {config.run_key(config.rows[0])}/seed1" in out
    assert main.main(["experiment", "status", str(first), str(first), "--runs", runs]) == 2
    assert capsys.readouterr().err.strip() == f"error: {first}: a table named tiny is given twice"
    out_flag = ["--out", str(tmp_path / "t")]
    assert main.main(["experiment", "table", str(first), str(same), "--runs", runs, *out_flag]) == 2
    assert "give one CONFIG with it" in capsys.readouterr().err
    assert not (tmp_path / "runs").exists()


ORDERED = TABLE.replace(
    "paper = { accuracy = 42.01, fid_w = 3.57 }", "paper = { accuracy = 40, fid_w = 5, fid_m = 20 }"
).replace(
    'name = "other"\nmodel = "action2motion"',
    'name = "other"\nmodel = "action2motion"\npaper = { accuracy = 30, fid_w = 8, fid_m = 10 }\n\n'
    '[[rows]]\nname = "third"\nmodel = "csgn"\npaper = { accuracy = 35 }',
)


def test_the_papers_orderings_are_read_against_the_seed_spread(tmp_path):
    config = load_table(write_table(tmp_path, ORDERED))
    evaluations = {
        "small": {0: fake_report(0.50, 4.0), 1: fake_report(0.52, 4.2)},
        "other": {0: fake_report(0.49, 6.0), 1: fake_report(0.53, 6.2)},
        "third": {0: fake_report(0.9, 1.0)},  # one seed: no verdict
    }
    table = aggregate(config, evaluations)
    verdicts = {(o["metric"], o["better"], o["worse"]): o["verdict"] for o in table["orderings"]}
    # accuracy 51 ± 1.4 against 51 ± 2.8: the paper's 40 > 30 is within the spread
    assert verdicts == {
        ("accuracy", "small", "other"): "within spread",
        ("accuracy", "small", "third"): "not measured",
        ("accuracy", "third", "other"): "not measured",
        ("fid_w", "small", "other"): "holds",  # 4.1 ± 0.14 against 6.1 ± 0.14
        ("fid_m", "other", "small"): "reversed",  # the paper's 10 < 20; ours 12.2 > 8.2
    }
    text = table_markdown(table)
    assert "| FID_m ↓ | other | Small model | reversed |" in text
    assert "Of 5 pairs: 1 holds, 1 reversed, 1 within spread, 2 not measured." in text


def test_figure_draws_a_spread_only_for_rows_with_two_seeds(tmp_path):
    import matplotlib.colors
    from matplotlib.container import ErrorbarContainer

    from viewers.table_plot import table_figure

    config = load_table(write_table(tmp_path))
    reports = {"small": {0: fake_report(0.5, 9.0), 1: fake_report(0.625, 12.5)},
               "other": {0: fake_report(0.4, 20.0)}}  # fmt: skip
    fig = table_figure(aggregate(config, reports))
    accuracy = fig.axes[0]
    bars = [c for c in accuracy.containers if not isinstance(c, ErrorbarContainer)]
    assert [round(b.get_height(), 6) for b in bars[0]] == [56.25, 40.0]
    (spread,) = [c for c in accuracy.containers if isinstance(c, ErrorbarContainer)]
    (segments,) = spread.lines[2]
    (((x0, low), (x1, high)),) = segments.get_segments()  # one error bar, on the first row
    std = np.std([50.0, 62.5], ddof=1)
    assert (x0, x1) == (0, 0) and (low, high) == pytest.approx((56.25 - std, 56.25 + std))
    notes = [(t.get_position(), t.get_text()) for t in accuracy.texts]
    assert notes == [((1, 40.0), "n = 1")]
    green = matplotlib.colors.to_rgba("tab:green")  # one reference: one line across the panel
    (real,) = [x for x in accuracy.lines if matplotlib.colors.to_rgba(x.get_color()) == green]
    assert list(real.get_ydata()) == [99.0, 99.0]


GROUPS = TABLE.replace(
    'name = "other"\nmodel = "action2motion"',
    'name = "other"\nmodel = "action2motion"\npersons = 3\n\n'
    '[[rows]]\nname = "third"\nmodel = "csgn"\npersons = 3\nrecognizer = "rec_3p.safetensors"',
)


def test_rows_of_other_person_counts_are_read_against_their_own_real_reference(tmp_path):
    import matplotlib.colors

    from viewers.table_plot import table_figure

    config = load_table(write_table(tmp_path, GROUPS))

    def report(real_fid: float) -> dict:
        made = fake_report(0.5, 9.0)
        made["real"]["fid_w"] = real_fid
        return made

    evaluations = {"small": {0: report(0.07), 1: report(0.07)},
                   "other": {0: report(1.25), 1: report(1.75)}, "third": {0: report(3.0)}}  # fmt: skip
    table = aggregate(config, evaluations)
    labels = [r["label"] for r in table["references"]]
    assert labels == ["Real (reference), 1P", "Real (reference), 3P, default",
                      "Real (reference), 3P, rec_3p.safetensors"]  # fmt: skip
    assert [r["rows"] for r in table["references"]] == [["small"], ["other"], ["third"]]
    fids = [r["metrics"]["fid_w"] for r in table["references"]]
    assert [f["mean"] for f in fids] == pytest.approx([0.07, 1.5, 3.0])  # never mixed
    assert fids[1]["std"] == pytest.approx(np.std([1.25, 1.75], ddof=1))
    text = table_markdown(table)
    assert "data `synthetic`, 1 and 3 persons (per row)," in text
    assert "| Real (reference), 3P, default | 2 | 99.00 ± 0.00 | 1.500 ± 0.354 |" in text
    fid_panel = table_figure(table).axes[1]
    green = matplotlib.colors.to_rgba("tab:green")
    segments = [seg for c in fid_panel.collections
                if tuple(c.get_color()[0]) == green for seg in c.get_segments()]  # fmt: skip
    assert np.array(segments).reshape(-1, 4)[:, [0, 2, 1]] == pytest.approx(
        np.array([[-0.45, 0.45, 0.07], [0.55, 1.45, 1.5], [1.55, 2.45, 3.0]])
    )  # a dashed segment over each bar at its own reference, no line across the panel
    assert not [x for x in fid_panel.lines if matplotlib.colors.to_rgba(x.get_color()) == green]


def test_fid_panels_spanning_orders_of_magnitude_are_drawn_on_a_log_axis(tmp_path):
    from viewers.table_plot import table_figure

    config = load_table(write_table(tmp_path))

    def panels(fids: dict[str, list[float]], real_fid: float) -> dict:
        evaluations = {}
        for name, values in fids.items():
            evaluations[name] = {seed: fake_report(0.5, fid) for seed, fid in enumerate(values)}
            for report in evaluations[name].values():
                report["real"].update(fid_w=real_fid, fid_m=real_fid)
        table = aggregate(config, evaluations)
        return {m["key"]: ax for m, ax in zip(table["metrics"], table_figure(table).axes,
                                                strict=False)}  # fmt: skip

    near = panels({"small": [9.0], "other": [20.0]}, real_fid=1.0)  # 20× apart: linear
    assert near["fid_w"].get_yscale() == "linear" and near["fid_w"].get_title() == "FID_w ↓"
    far = panels({"small": [9.0, 11.0], "other": []}, real_fid=0.07)  # 157× apart: log
    assert far["fid_w"].get_yscale() == "log" and far["fid_w"].get_title().endswith("(log scale)")
    assert far["accuracy"].get_yscale() == far["diversity"].get_yscale() == "linear"
    (note,) = [t for t in far["fid_w"].texts if t.get_text() == "not measured"]
    assert note.get_position() == (1, 0.02)  # at the panel's foot, whatever the scale
