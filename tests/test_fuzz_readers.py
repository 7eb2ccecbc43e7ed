"""A short, seeded run of the reader fuzzer (`bench.fuzz`): for every file kind, a few dozen
mutated inputs in one memory-limited worker process, each accepted as a valid object or
refused with the reader's own error; no crash, hang, blow-up or non-finite value."""

from __future__ import annotations

import pytest

from bench.fuzz import FORMATS, Worker, campaign

INPUTS = 24  # per format: 11 formats, 264 inputs


@pytest.fixture(scope="module")
def worker():
    pool = Worker(memory_gib=2.0, timeout=30.0)
    yield pool
    pool.stop()


@pytest.mark.parametrize("fmt", FORMATS)
def test_every_input_is_accepted_or_refused(worker, fmt):
    report = campaign(fmt, INPUTS, seed=18, worker=worker)
    counts = report["counts"]
    bad = {k: report["examples"].get(k) for k in ("crash", "blowup", "hang", "nonfinite")}
    assert counts["accepted"] + counts["refused"] == INPUTS, bad
    assert counts["refused"] > 0
    for message in report["examples"]["refused"]:
        assert "\n" not in message
        assert (
            message.split(":")[0]
            .split(" ")[0]
            .endswith((".bvh", ".skeleton", ".npz", ".json", ".safetensors", ".jsonl", ".pkl"))
        ), message  # the message starts with the file's name
