"""bench.table_iteration: one measured iteration of a table run, reported as JSON."""

from __future__ import annotations

import json

import pytest


def test_one_iteration_is_measured_and_reported(capsys):
    from bench.table_iteration import main

    result = main(["--model", "action2motion", "--persons", "1", "--iterations", "2",
                   "--warmup", "0", "--precision", "fp32", "--kernels", "reference"])  # fmt: skip
    assert json.loads(capsys.readouterr().out.splitlines()[-1]) == result
    assert (result["model"], result["persons"], result["batch"]) == ("action2motion", 1, 32)
    assert len(result["cpu_s"]) == 2 and all(s > 0 for s in result["cpu_s"])
    assert result["cpu_s_median"] == pytest.approx(sum(result["cpu_s"]) / 2)
    assert result["precision"]["precision"] == "fp32" and result["warmup_iterations"] == 0
    assert result["machine"]["threads"] == 1 and result["machine"]["cpu"]


def test_bad_counts_are_refused(capsys):
    from bench.table_iteration import parse_args

    with pytest.raises(SystemExit):
        parse_args(["--iterations", "0"])
    assert "--iterations and --persons must be ≥ 1" in capsys.readouterr().err
