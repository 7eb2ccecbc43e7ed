"""A training process killed during a checkpoint write, then resumed; one file mode for
every file of a run folder."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import torch
from toy_data import SMALL_D_WIDTHS, small_generator_config, toy_dataset

from core.atomic import file_mode, stale_temporaries
from core.checkpoint import load_tensors
from core.training import TRAINING_STATE, Trainer, TrainingConfig

pytestmark = pytest.mark.usefixtures("one_torch_thread")

ROOT = Path(__file__).resolve().parents[1]
ITERATIONS = 3

# The child trains the toy run (a checkpoint every iteration); its second training-state write puts half the file's bytes
# into the temporary file and blocks there, so the parent can kill it mid-write.
CHILD = textwrap.dedent(
    """
    import sys, time
    sys.path[:0] = [{root!r}, {tests!r}]
    import safetensors.torch
    import torch
    import core.checkpoint
    from test_crash_safe import make_trainer

    real, calls = core.checkpoint.save_file, []

    def blocking_save_file(tensors, path, metadata=None):
        if "training_state" in path:
            calls.append(path)
            if len(calls) == 2:
                data = safetensors.torch.save(tensors, metadata)
                with open(path, "wb") as f:
                    f.write(data[: len(data) // 2])
                time.sleep(120)
        return real(tensors, path, metadata=metadata)

    core.checkpoint.save_file = blocking_save_file
    torch.set_num_threads(1)
    make_trainer(sys.argv[1]).run()
    """
)


def make_trainer(out, iterations: int = ITERATIONS) -> Trainer:
    dataset = toy_dataset(persons=1, clips=6, classes=2)
    config = TrainingConfig(iterations=iterations, batch_size=4, checkpoint_every=1,
                            log_every=1, seed=3, precision="fp32")  # fmt: skip
    return Trainer(
        dataset,
        out,
        config,
        generator_config=small_generator_config(dataset),
        discriminator_widths=SMALL_D_WIDTHS,
    )


def _size(path: Path) -> int:
    try:
        return path.stat().st_size
    except FileNotFoundError:  # renamed into place meanwhile
        return 0


def _kill_during_second_checkpoint(out: Path, log: Path) -> None:
    script = CHILD.format(root=str(ROOT), tests=str(ROOT / "tests"))
    with open(log, "wb") as sink:
        child = subprocess.Popen([sys.executable, "-c", script, str(out)], cwd=ROOT,
                                 stdout=sink, stderr=subprocess.STDOUT)  # fmt: skip
    partial: list[Path] = []
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and child.poll() is None:
            # once the first checkpoint is in place, a training-state temporary is the second
            partial = [p for p in stale_temporaries(out) if p.name.startswith(f".{TRAINING_STATE}")]
            if partial and (out / TRAINING_STATE).exists() and _size(partial[0]) > 0:
                break
            time.sleep(0.005)
        assert child.poll() is None, log.read_text(errors="replace")[-2000:]
        assert partial, "the child never started its second checkpoint write"
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=30)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    assert child.returncode == -signal.SIGKILL


def test_killed_during_a_checkpoint_write_resumes_to_the_end(tmp_path, capsys):
    out = tmp_path / "run"
    _kill_during_second_checkpoint(out, tmp_path / "child.log")
    left = stale_temporaries(out)
    assert any(p.name.startswith(f".{TRAINING_STATE}.") for p in left)
    _, meta = load_tensors(out / TRAINING_STATE)  # the first checkpoint is intact
    assert meta["iteration"] == 1
    logged = [json.loads(x)["iteration"] for x in (out / "metrics.jsonl").read_text().splitlines()]
    assert logged == [1]  # a step is logged once its checkpoint is written

    resumed = make_trainer(out)
    resumed.resume()
    said = capsys.readouterr().out
    assert all(str(p) in said for p in left)
    assert stale_temporaries(out) == [] and resumed.iteration == 1
    resumed.run()
    assert resumed.iteration == ITERATIONS and stale_temporaries(out) == []
    _, meta = load_tensors(out / TRAINING_STATE)
    assert meta["iteration"] == ITERATIONS
    logged = [json.loads(x)["iteration"] for x in (out / "metrics.jsonl").read_text().splitlines()]
    assert logged == list(range(1, ITERATIONS + 1))

    straight = make_trainer(tmp_path / "straight")  # the kill changed nothing
    straight.run()
    for key, value in straight.generator.state_dict().items():
        assert torch.equal(value, resumed.generator.state_dict()[key]), key

    modes = {p.name: p.stat().st_mode & 0o777 for p in out.rglob("*") if p.is_file()}
    assert set(modes.values()) == {file_mode()}, modes


def test_every_file_of_a_run_folder_has_the_umask_mode(tmp_path):
    old = os.umask(0o027)
    try:
        make_trainer(tmp_path / "run", iterations=1).run()
        make_trainer(tmp_path / "run", iterations=2).resume()  # rewrites metrics.jsonl
    finally:
        os.umask(old)
    files = [p for p in (tmp_path / "run").rglob("*") if p.is_file()]
    assert {"metrics.jsonl", "run.json", TRAINING_STATE} <= {p.name for p in files}
    modes = {p.name: oct(p.stat().st_mode & 0o777) for p in files}
    assert set(modes.values()) == {oct(0o640)}, modes
